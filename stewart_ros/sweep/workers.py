"""What a Dask worker of a sweep does before its first chunk: load the batch kernels from numba's cache.

A worker plugin, not a call on the workers there are: Dask sets it up on every worker that joins the
cluster later too (the one a nanny starts again after a worker was killed, one added to a running
scheduler), so no chunk of a sweep waits for its worker to load the kernels. This module imports
dask.distributed: the engine imports it only for a cluster.
"""

from __future__ import annotations

import time

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

NAME = "stewart-ros-warm-kernels"


def warm_worker() -> float:
    """Load the batch kernels (from numba's cache) on a Dask worker before its first chunk: seconds."""
    started = time.perf_counter()
    from stewart_ros.model.trajectories import stationary
    from stewart_ros.sim.batch import simulate_batch
    from stewart_ros.sim.sensors import SensorConfig

    simulate_batch(
        stationary(np.array([0.0, 0.0, 0.3825]), np.eye(3)),
        duration=0.002,
        sensors=[SensorConfig(), SensorConfig(delay=1e-3)],
        threads=1,
    )
    from stewart_ros.model.tracking import warm_tracking

    warm_tracking()
    return time.perf_counter() - started


class WarmKernels(WorkerPlugin):
    """Loads the batch kernels (warm_worker) as the worker starts; ``seconds``
    is how long that took there."""

    name = NAME

    def __init__(self) -> None:
        self.seconds = float("nan")

    def setup(self, worker) -> None:
        self.seconds = warm_worker()


def warm_seconds(dask_worker) -> float:
    """The seconds a worker's WarmKernels took (NaN where it has none): for Client.run, which passes
    the worker as ``dask_worker``."""
    plugin = dask_worker.plugins.get(NAME)
    return plugin.seconds if plugin is not None else float("nan")
