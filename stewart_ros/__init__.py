"""Stewart platform simulation with ROS 2 Jazzy interfaces (Jing & Li, IEEE Access 2022).

Without ROS: ``stewart_ros.simulate(trajectory)`` runs the platform under the computed-torque
controller (or ``controller=`` a law of your own) and returns arrays; ``stewart_ros.simulate_batch``
runs many such runs at once, ``stewart_ros.rollout`` many platforms open loop (stewart_ros.sim.batch);
``stewart_ros.load_platform()`` reads a platform file (the paper's by default), and
``stewart_ros.PlatformState`` is a state (pose and twist, base frame) to start from. The model itself
is in ``stewart_ros.model``.
"""

__all__ = [
    "BatchRun",
    "PlatformState",
    "Rollout",
    "Run",
    "load_platform",
    "rollout",
    "run_seed",
    "simulate",
    "simulate_batch",
]


def __getattr__(name: str):
    # Imported on first use: the ROS nodes and the bag tools import this package too, and need not
    # pay for numba and scipy unless they use them.
    if name in ("simulate", "Run"):
        from stewart_ros.sim import api

        return getattr(api, name)
    if name in ("rollout", "simulate_batch", "run_seed", "Rollout", "BatchRun"):
        from stewart_ros.sim import batch

        return getattr(batch, name)
    if name == "PlatformState":
        from stewart_ros.model.state import PlatformState

        return PlatformState
    if name == "load_platform":
        from stewart_ros.model.platform import default_platform_path, load_platform

        return lambda path=None: load_platform(path or default_platform_path())
    raise AttributeError(f"module 'stewart_ros' has no attribute {name!r}")
