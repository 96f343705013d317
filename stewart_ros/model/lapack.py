"""numpy's own LAPACK solver, callable from compiled kernels: ``solve_into``.

The end stops (stewart_ros.model.stroke_limits) were numpy code, and a batched run must equal a
single one bit for bit, so both now run one compiled projection. numba's ``np.linalg.solve`` calls
scipy's copy of OpenBLAS, whose LU factorisation differs from numpy's in the last bit in about one
solve in seven; numpy's ``np.linalg.solve`` calls ``dgesv`` of the OpenBLAS bundled with numpy
(scipy-openblas64: 64-bit integers, symbols ``scipy_*64_``). The kernels call that same ``dgesv``
through a symbol of our own, ``stewart_ros_dgesv``, bound here before any kernel is loaded: so a
cached kernel calls it by name in every process. Where numpy has another LAPACK (a distribution's
build), the symbol is bound to a compiled Gaussian elimination with partial pivoting instead: the
results then differ from numpy's in the last bits, and are the same for every caller of the kernels.
"""

from __future__ import annotations

import ctypes
import glob
import os

import llvmlite.binding as llvm
import numpy as np
from numba import cfunc, types

from stewart_ros.model.jit import njit

SYMBOL = "stewart_ros_dgesv"
_INT = types.CPointer(types.int64)
_DOUBLE = types.CPointer(types.float64)
_SIGNATURE = types.void(
    _INT, _INT, _DOUBLE, _INT, _INT, _DOUBLE, _INT, _INT
)  # dgesv_(n, nrhs, a, lda, ipiv, b, ldb, info)


def _numpy_dgesv() -> int | None:
    """The address of dgesv in the OpenBLAS numpy links (its wheels' scipy-openblas64), or None."""
    directory = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in sorted(glob.glob(os.path.join(directory, "*openblas64*"))):
        try:
            return ctypes.cast(ctypes.CDLL(path).scipy_dgesv_64_, ctypes.c_void_p).value
        except (OSError, AttributeError):
            continue
    return None


@cfunc(_SIGNATURE, cache=True)
def _eliminate(n_, nrhs_, a_, lda_, ipiv_, b_, ldb_, info_):  # pragma: no cover - where numpy has no scipy-openblas64
    """dgesv's contract (column major, 64-bit integers) by Gaussian elimination with partial pivoting."""
    n, nrhs, lda, ldb = n_[0], nrhs_[0], lda_[0], ldb_[0]
    info_[0] = 0
    for col in range(n):
        pivot, largest = col, abs(a_[col + col * lda])
        for r in range(col + 1, n):
            if abs(a_[r + col * lda]) > largest:
                pivot, largest = r, abs(a_[r + col * lda])
        ipiv_[col] = pivot + 1
        if largest == 0.0:
            info_[0] = col + 1
            return
        if pivot != col:
            for c in range(n):
                a_[col + c * lda], a_[pivot + c * lda] = a_[pivot + c * lda], a_[col + c * lda]
            for c in range(nrhs):
                b_[col + c * ldb], b_[pivot + c * ldb] = b_[pivot + c * ldb], b_[col + c * ldb]
        for r in range(col + 1, n):
            factor = a_[r + col * lda] / a_[col + col * lda]
            for c in range(col + 1, n):
                a_[r + c * lda] -= factor * a_[col + c * lda]
            for c in range(nrhs):
                b_[r + c * ldb] -= factor * b_[col + c * ldb]
    for c in range(nrhs):
        for r in range(n - 1, -1, -1):
            total = b_[r + c * ldb]
            for k in range(r + 1, n):
                total -= a_[r + k * lda] * b_[k + c * ldb]
            b_[r + c * ldb] = total / a_[r + r * lda]


_address = _numpy_dgesv()
NUMPY_LAPACK = _address is not None  # whether the kernels solve with numpy's own dgesv
llvm.add_symbol(SYMBOL, _address if NUMPY_LAPACK else _eliminate.address)
_dgesv = types.ExternalFunction(SYMBOL, _SIGNATURE)


@njit
def solve_into(A, B, out):
    """out (n, k) <- A^-1 B for A (n, n) and B (n, k), C order, as ``np.linalg.solve(A, B)`` computes it
    (numpy's dgesv on the column-major copies). Returns False, out undefined, where A is singular
    (numpy raises LinAlgError there)."""
    n, k = A.shape[0], B.shape[1]
    a, b = np.empty((n, n)), np.empty((k, n))  # column major: a[j, i] = A[i, j]
    for i in range(n):
        for j in range(n):
            a[j, i] = A[i, j]
        for j in range(k):
            b[j, i] = B[i, j]
    ints = np.array([n, k, 0], dtype=np.int64)  # n (= lda = ldb), nrhs, info
    pivots = np.empty(n, dtype=np.int64)
    _dgesv(
        ints[0:].ctypes,
        ints[1:].ctypes,
        a.ctypes,
        ints[0:].ctypes,
        pivots.ctypes,
        b.ctypes,
        ints[0:].ctypes,
        ints[2:].ctypes,
    )
    if ints[2] != 0:
        return False
    for i in range(n):
        for j in range(k):
            out[i, j] = b[j, i]
    return True
