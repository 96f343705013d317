"""numba's ``njit`` for the model's compiled kernels, or plain Python where numba is missing.

Every kernel is compiled with ``cache=True`` (the machine code is kept next to the source, so a
process loads it in well under a second) and ``nogil=True`` (a thread computing a kernel, e.g. one
checking a long trajectory, leaves the interpreter to the control loop).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

# The modules with kernels. numba keys a cached kernel on its own file only: one that calls a kernel of
# another file (rk4 calls the dynamics) would load stale machine code after that file changed, and
# crash. So the caches of all of them go together: when any of their sources changes, every one of
# their cache files is removed before a kernel is loaded.
_PACKAGE = Path(__file__).resolve().parent.parent
_KERNEL_DIRECTORIES = (_PACKAGE / "model", _PACKAGE / "sim", _PACKAGE / "ros")


def _drop_stale_caches() -> None:
    sources = sorted(path for directory in _KERNEL_DIRECTORIES for path in directory.glob("*.py"))
    digest = hashlib.sha1(b"".join(path.read_bytes() for path in sources)).hexdigest()
    stamp = _PACKAGE / "model" / "__pycache__" / "numba_sources.sha1"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for directory in _KERNEL_DIRECTORIES:
            for cached in (directory / "__pycache__").glob("*.nb[ic]"):
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba keeps its caches elsewhere then
        pass


_drop_stale_caches()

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
