"""What a Dask worker of a sweep does before its first chunk: load the batch kernels from numba's cache.

A worker plugin, not a call on the workers there are: Dask sets it up on every worker that joins the
cluster later too (the one a nanny starts again after a worker was killed, one added to a running
scheduler), so no chunk of a sweep waits for its worker to load the kernels. This module imports
dask.distributed: the engine imports it only for a cluster.
"""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

NAME = "stewart-ros-warm-kernels"


class WarmKernels(WorkerPlugin):
    """Loads the batch kernels (stewart_ros.sweep.engine.warm_worker) as the worker starts; ``seconds``
    is how long that took there."""

    name = NAME

    def __init__(self) -> None:
        self.seconds = float("nan")

    def setup(self, worker) -> None:
        from stewart_ros.sweep.engine import warm_worker

        self.seconds = warm_worker()


def warm_seconds(dask_worker) -> float:
    """The seconds a worker's WarmKernels took (NaN where it has none): for Client.run, which passes
    the worker as ``dask_worker``."""
    plugin = dask_worker.plugins.get(NAME)
    return plugin.seconds if plugin is not None else float("nan")
