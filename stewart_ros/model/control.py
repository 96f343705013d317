"""Computed-torque control of the platform (pure numpy): leg forces that make the platform follow a
desired motion, with feedback on the measured state.

    x''_cmd = x''_d + kd (x'_d - x') + kp (x_d (-) x)
    tau     = J^-T [M(x) x''_cmd + C(x, x') x' + G(x)]           (paper eq. 22 at the measured state)

x_d (-) x is the position difference and, for the orientation, the rotation vector of R_d R^T (base
frame, so it pairs with the base-frame angular velocity). With kp = kd = 0 the law is the paper's
pure feed-forward, tau = J^-T [M(x_d) x''_d + C(x_d, x'_d) x'_d + G(x_d)], which needs no
measurement.
"""

from __future__ import annotations

import numpy as np

from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.integrators import PlatformState
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import log_so3
from stewart_ros.model.trajectories import TrajectorySample


def pose_error(desired_position, desired_rotation, position, rotation) -> np.ndarray:
    """[p_d - p; log(R_d R^T)] (m, rad; base frame)."""
    return np.concatenate([desired_position - position, log_so3(desired_rotation @ np.swapaxes(rotation, -1, -2))])


def computed_torque(
    platform: Platform, desired: TrajectorySample, measured: PlatformState | None, kp: float, kd: float
) -> np.ndarray:
    """Leg forces (N) for one desired sample; ``measured`` may be None only when kp = kd = 0."""
    if kp == 0 and kd == 0:
        return inverse_dynamics(platform, *desired)
    if measured is None:
        raise ValueError("feedback gains are set but there is no measured state")
    error = pose_error(desired.position, desired.rotation, measured.position, measured.rotation)
    rate_error = np.concatenate([desired.velocity - measured.velocity, desired.angular_velocity - measured.angular_velocity])
    command = np.concatenate([desired.acceleration, desired.angular_acceleration]) + kd * rate_error + kp * error
    return inverse_dynamics(platform, *measured, command[:3], command[3:])
