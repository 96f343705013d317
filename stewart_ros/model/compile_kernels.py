"""Compile the numba kernels into their on-disk cache: ``python -m stewart_ros.model.compile_kernels``.

`make venv` runs this once, so that no node compiles them (~10 s) at its first command, inside a
callback, on a fresh install. Every signature the package calls is exercised: one state and batches.
"""

import numpy as np

from stewart_ros.model.dynamics import dynamics_terms, forward_acceleration, inverse_dynamics
from stewart_ros.model.integrators import (
    PaperEulerState,
    PlatformState,
    paper_euler_step,
    rk4_step,
    semi_implicit_euler_step,
)
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.stroke_limits import enforce_stroke_limits


def main() -> None:
    platform = paper_platform()
    state = PlatformState.at_rest(platform.home_position)
    zero = np.zeros(3)
    tau = inverse_dynamics(platform, *state, zero, zero)
    inverse_dynamics(platform, *(np.array([x, x]) for x in (*state, zero, zero)))
    forward_acceleration(platform, *state, tau)
    forward_acceleration(platform, *(np.array([x, x]) for x in (*state, tau)))
    dynamics_terms(platform, *state)
    forces = lambda t: tau  # noqa: E731
    rk4_step(platform, state, 0.0, 1e-3, forces)
    semi_implicit_euler_step(platform, state, 0.0, 1e-3, forces)
    paper_euler_step(platform, PaperEulerState.from_state(state), 0.0, 1e-3, forces)
    enforce_stroke_limits(platform, state)
    print("numba kernels compiled and cached")


if __name__ == "__main__":
    main()
