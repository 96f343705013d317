"""Finishing a Rerun recording file (.rrd) for the viewer."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

from stewart_ros.viz.server import rerun_executable


def optimize_rrd(source: Path, destination: Path) -> None:
    """Write source compacted to destination (``rerun rrd optimize``): a recording logged state by
    state holds a chunk per entity and state, which the viewer then loads one by one."""
    result = subprocess.run(
        [rerun_executable(), "rrd", "optimize", str(source), "-o", str(destination)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if result.returncode != 0 or not Path(destination).exists():
        raise RuntimeError(f"rerun rrd optimize {source} failed: {result.stderr[-2000:]}")


def add_footer(path: Path, timeout: float = 300.0) -> None:
    """Give path, a recording written without its footer (``save(..., write_footer=False)``) and
    closed, the footer: the index of its chunks that ``rerun rrd verify`` asks for and that
    ``rerun.chunk.RrdReader`` reads. Rerun's file writer keeps that index in memory from the first
    chunk to the file's close (~2 KB a chunk here, in steps as its buffers double), so a recording
    that runs for long is written without it and indexed here, by another process, once it is closed.

    ``rerun rrd filter`` with nothing filtered writes the same chunks again, unchanged and in order,
    with the footer (~12 ms per MB here; ``optimize`` would also merge them) into a temporary file
    beside path that then replaces it: path is whole at every moment, with or without the footer.
    RuntimeError, path unchanged, where that fails or takes longer than timeout s."""
    path = Path(path)
    descriptor, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(descriptor)
    indexed = Path(name)
    try:
        try:
            result = subprocess.run(
                [rerun_executable(), "rrd", "filter", str(path), "-o", str(indexed)],
                capture_output=True,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:  # run() has killed it
            raise RuntimeError(f"rerun rrd filter {path} took longer than {timeout:.1f} s") from None
        if result.returncode != 0:
            raise RuntimeError(f"rerun rrd filter {path} failed: {result.stderr[-2000:]}")
        os.chmod(indexed, path.stat().st_mode & 0o777)  # mkstemp's 0600: the file keeps its own
        os.replace(indexed, path)
    finally:
        indexed.unlink(missing_ok=True)
