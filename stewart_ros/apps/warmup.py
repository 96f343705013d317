"""``python -m stewart_ros.apps.warmup [--envs] [PLATFORM.yaml]``: compile every numba kernel of the
package, or load it from its on-disk cache, and say which.

Installing the package runs this on the built package (setup.py's build_py step, so `colcon build`,
`pip install --no-build-isolation` and `make venv` leave a warm cache next to the installed sources).
It warms the model's and the simulation's kernels (stewart_ros.sim.warmup, which the nodes call at
their start), the ROS message decoders' and, with ``--envs``, the Gymnasium environments'.
"""

from __future__ import annotations

import sys

import numpy as np


def compile_env_kernels(platform_file=None) -> float:
    """The environments' step, serial and parallel, with and without plant models (one signature
    each); returns the seconds it took."""
    import time

    from stewart_ros.envs.single import HoldEnv
    from stewart_ros.envs.vector import TrackVectorEnv
    from stewart_ros.model.platform import load_platform, paper_platform

    started = time.perf_counter()
    platform = paper_platform() if platform_file is None else load_platform(platform_file)
    for threads in (1, None):
        envs = TrackVectorEnv(2, duration=0.002, threads=threads, platform=platform)
        envs.reset(seed=0)
        envs.step(np.zeros((2, 6)))
    env = HoldEnv(duration=0.002, platform=platform)
    env.reset(seed=0)
    env.step(np.zeros(6))
    return time.perf_counter() - started


def main(argv: list[str]) -> int:
    from stewart_ros.model.jit import HAVE_NUMBA, cache_report
    from stewart_ros.sim.warmup import compile_kernels

    if not HAVE_NUMBA:
        print("numba is not installed: nothing to compile")
        return 3  # what setup.py's build step tells from a failure
    # The environments' kernels (~1-2 min to compile) only when asked (`make venv`): a package build
    # leaves them to the first environment, as a build may not have gymnasium.
    envs = "--envs" in argv
    argv = [a for a in argv if a != "--envs"]
    platform_file = argv[0] if argv else None
    seconds = compile_kernels(platform_file=platform_file)
    if envs:
        seconds += compile_env_kernels(platform_file)
    try:  # the nodes' message decoders (stewart_ros.ros needs the ROS message packages)
        from stewart_ros.ros.cdr import warm_up_decoders
    except ImportError as error:
        print(f"the ROS message decoders' kernel is not compiled ({error}): the nodes compile it at their first start")
    else:
        seconds += warm_up_decoders()
    print(cache_report().summary(seconds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
