"""numba's ``njit`` for the model's compiled kernels, or plain Python where numba is missing.

Every kernel is compiled with ``cache=True`` (the machine code is kept next to the source, so a
process loads it in well under a second) and ``nogil=True`` (a thread computing a kernel, e.g. one
checking a long trajectory, leaves the interpreter to the control loop). Every kernel made here is
listed in KERNELS; ``cache_report`` says which of them were loaded from the cache and which
compiled, and why the cache could not serve those.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

# The modules with kernels. numba keys a cached kernel on its own file only: one that calls a kernel of
# another file (rk4 calls the dynamics) would load stale machine code after that file changed, and
# crash. So the caches of all of them go together: when any of their sources changes, every one of
# their cache files is removed before a kernel is loaded.
_PACKAGE = Path(__file__).resolve().parent.parent
_KERNEL_DIRECTORIES = (_PACKAGE / "model", _PACKAGE / "sim", _PACKAGE / "ros")


def _drop_stale_caches() -> bool:
    """Remove every cache file of the kernel modules when any of their sources changed; True when
    it did."""
    # Only the files that make kernels: an edit of a node or a docstring elsewhere keeps the caches.
    sources = sorted(
        path for directory in _KERNEL_DIRECTORIES for path in directory.glob("*.py") if b"njit" in path.read_bytes()
    )
    digest = hashlib.sha1(b"".join(path.read_bytes() for path in sources)).hexdigest()
    stamp = _PACKAGE / "model" / "__pycache__" / "numba_sources.sha1"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return False
        dropped = False
        for directory in _KERNEL_DIRECTORIES:
            for cached in (directory / "__pycache__").glob("*.nb[ic]"):
                cached.unlink(missing_ok=True)
                dropped = True
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
        return dropped
    except OSError:  # a read-only install: numba keeps its caches elsewhere then
        return False


_DROPPED_STALE = _drop_stale_caches()
# Each kernel's cache index as it was when the kernel was made, before it could load or compile (a
# compile rewrites it): what cache_report reads to say why a kernel was compiled.
_INDEXES_AT_START: dict[str, bytes | None] = {}


def _note_index(dispatcher) -> None:
    try:
        path = str(dispatcher._cache._cache_file._index_path)  # numba's IndexDataCacheFile (numba 0.68)
    except AttributeError:
        return
    try:
        _INDEXES_AT_START[path] = Path(path).read_bytes()
    except OSError:
        _INDEXES_AT_START[path] = None


try:
    from numba import njit as _numba_njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the model usable without it
    HAVE_NUMBA = False
    _numba_njit = None  # type: ignore[assignment]


KERNELS: list = []  # every numba dispatcher made by njit, in the order of their modules' imports


def njit(function=None, *, signature=None, **options):
    """``numba.njit(cache=True, nogil=True, **options)``; the function unchanged without numba.
    ``signature``: a function of numba.types giving the one signature to compile (at import, or load
    from the cache), for a kernel that takes arrays of any layout: it then compiles nothing more."""
    if _numba_njit is None:
        return function if function is not None else (lambda f: f)
    options = {"cache": True, "nogil": True, **options}

    def compiled(python_function):
        if signature is not None:
            from numba import types

            dispatcher = _numba_njit(signature(types), **options)(python_function)
        else:
            dispatcher = _numba_njit(**options)(python_function)
        KERNELS.append(dispatcher)
        _note_index(dispatcher)
        return dispatcher

    return compiled(function) if function is not None else compiled


@dataclass
class CacheReport:
    """What the kernels called so far in this process cost: each a ``module.function`` name. A
    kernel called only from other kernels is linked into their machine code and loaded with it, so it
    counts only when it was compiled."""

    loaded: list[str] = field(default_factory=list)  # signatures loaded from numba's on-disk cache
    compiled: list[str] = field(default_factory=list)  # signatures compiled in this process
    reasons: list[str] = field(default_factory=list)  # why the cache could not serve the compiled ones
    cache_directories: list[str] = field(default_factory=list)

    def summary(self, seconds: float) -> str:
        """One line for a log: ``numba kernels: 15 loaded from the cache, 0 compiled, in 1.3 s``, and
        for compiled kernels which and why."""
        line = f"numba kernels: {len(self.loaded)} loaded from the cache, {len(self.compiled)} compiled, in {seconds:.1f} s"
        if self.compiled:
            shown = ", ".join(self.compiled[:6]) + (
                f" and {len(self.compiled) - 6} more" if len(self.compiled) > 6 else ""
            )
            line += (
                f" (compiled: {shown}; why: {'; '.join(self.reasons) or 'unknown'}; cache: "
                f"{', '.join(self.cache_directories)})"
            )
        return line


def _name(dispatcher) -> str:
    function = dispatcher.py_func
    return f"{function.__module__.rsplit('.', 1)[-1]}.{function.__name__}"


def cache_report() -> CacheReport:
    """Which kernels this process has loaded from the cache and which it compiled (numba's dispatcher
    statistics, counted per signature), and why the cache could not serve the compiled ones."""
    report = CacheReport()
    directories: set[str] = set()
    reasons: dict[str, list[str]] = {}
    for dispatcher in KERNELS:
        stats = dispatcher.stats
        if stats.cache_hits or stats.cache_misses:
            directories.add(str(stats.cache_path))
        report.loaded += [_name(dispatcher)] * sum(stats.cache_hits.values())
        misses = sum(stats.cache_misses.values())
        if misses:
            report.compiled += [_name(dispatcher)] * misses
            reason = _why_not_cached(dispatcher)
            reasons.setdefault(reason, []).append(_name(dispatcher))
    report.cache_directories = sorted(directories)
    report.reasons = list(reasons)
    return report


def _why_not_cached(dispatcher) -> str:
    """Why numba's cache had no machine code for a kernel it compiled: where it looked, and what its
    index there (numba's own pickle: version, then source hash and entries) held."""
    if dispatcher.stats.cache_path is None:
        return "compiled without a cache (cache=False)"
    cache_path = Path(dispatcher.stats.cache_path)
    source = Path(dispatcher.py_func.__code__.co_filename)
    in_tree = source.parent / "__pycache__"
    if cache_path != in_tree:
        if os.environ.get("NUMBA_CACHE_DIR"):
            return "NUMBA_CACHE_DIR is set, so numba caches there, not next to the installed sources"
        return (
            "the installed package's __pycache__ is not writable, so numba caches in the user's cache "
            "directory instead (a later start loads from there)"
        )
    if _DROPPED_STALE:
        return "the sources changed since the cache was made, so it was dropped"
    try:
        cache = dispatcher._cache._cache_file  # numba's IndexDataCacheFile (an internal of numba 0.68)
        data = _INDEXES_AT_START.get(str(cache._index_path))
        if data is None:
            return "no cache yet (the install did not warm it; `python -m stewart_ros.apps.warmup` does)"
        stream = io.BytesIO(data)
        version = pickle.load(stream)
        data = stream.read()
    except Exception:  # another numba: its internals differ
        return "the cache could not be read"
    if version != cache._version:
        return f"the cache is of numba {version}, this is numba {cache._version}"
    try:
        stamp, overloads = pickle.loads(data)
    except Exception:
        return "the cache could not be read"
    if stamp != cache._source_stamp:
        return "the cache is of other sources"
    from numba.core.registry import cpu_target

    machine = cpu_target.target_context.codegen().magic_tuple()
    machines = {key[1] for key in overloads if isinstance(key, tuple) and len(key) > 1}
    if machines and machine not in machines:
        return f"the cache is for another CPU ({', '.join(sorted(m[1] for m in machines))}, this is {machine[1]})"
    return "the cache has no entry for that signature"
