"""Finishing a Rerun recording file (.rrd) for the viewer."""

from __future__ import annotations

import subprocess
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
