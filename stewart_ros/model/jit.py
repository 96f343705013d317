"""numba's ``njit`` for the model's compiled kernels, or plain Python where numba is missing.

Every kernel is compiled with ``cache=True`` (the machine code is kept next to the source, so a
process loads it in well under a second) and ``nogil=True`` (a thread computing a kernel, e.g. one
checking a long trajectory, leaves the interpreter to the control loop).
"""

from __future__ import annotations

try:
    from numba import njit as _numba_njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the model usable without it
    HAVE_NUMBA = False
    _numba_njit = None


def njit(function=None, **options):
    """``numba.njit(cache=True, nogil=True, **options)``; the function unchanged without numba."""
    if _numba_njit is None:
        return function if function is not None else (lambda f: f)
    options = {"cache": True, "nogil": True, **options}
    return _numba_njit(**options)(function) if function is not None else _numba_njit(**options)
