"""Computed-torque control of the platform: leg forces that make the platform follow a desired
motion, with feedback on the measured state.

    x''_cmd = x''_d + kd (x'_d - x') + kp (x_d (-) x)
    tau     = J^-T [M(x) x''_cmd + C(x, x') x' + G(x)]           (paper eq. 22 at the measured state)

x_d (-) x is the position difference and, for the orientation, the rotation vector of R_d R^T (base
frame, so it pairs with the base-frame angular velocity). With kp = kd = 0 the law is the paper's
pure feed-forward, tau = J^-T [M(x_d) x''_d + C(x_d, x'_d) x'_d + G(x_d)], which needs no
measurement.
"""

from __future__ import annotations

import numpy as np

from stewart_ros.model.dynamics import inverse_dynamics_into, packed_constants, unpack_state
from stewart_ros.model.jit import njit
from stewart_ros.model.layout import SAMPLE, SAMPLE_SIZE, STATE_SIZE, no_loads, pack_fields
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import log_so3, log_so3_into
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import TrajectorySample


def pose_error(desired_position, desired_rotation, position, rotation) -> np.ndarray:
    """[p_d - p; log(R_d R^T)] (m, rad; base frame)."""
    return np.concatenate([desired_position - position, log_so3(desired_rotation @ np.swapaxes(rotation, -1, -2))])


@njit
def computed_torque_into(constants, loads, desired, measured, kp, kd, tau, error):
    """tau (6) <- the leg forces (N) of the law above for a packed desired sample (layout.SAMPLE: pose,
    twist, and the twist's derivative) and a packed measured state (layout.STATE), and error (6) <-
    x_d (-) x (m, rad); ``loads`` (layout.LOADS) the loads the forces leave to them (a known external
    wrench). With kp = kd = 0, ``measured`` is not read (feed-forward) and error is left as it is.
    Returns whether the forces are finite (a state whose dynamics overflow gives none); raises
    LinAlgError where J is singular."""
    M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
    command = np.empty(6)
    acceleration, angular_acceleration = desired[SAMPLE.acceleration], desired[SAMPLE.angular_acceleration]
    if kp == 0.0 and kd == 0.0:
        p, R, v, w = unpack_state(desired[:STATE_SIZE])  # a sample starts with a state
        for a in range(3):
            command[a] = acceleration[a]
            command[3 + a] = angular_acceleration[a]
        inverse_dynamics_into(constants, loads, p, R, v, w, command, M, C, G, J, tau)
        return _finite(tau)
    p, R, v, w = unpack_state(measured)
    p_d, R_d = desired[SAMPLE.position], desired[SAMPLE.rotation].reshape((3, 3))
    v_d, w_d = desired[SAMPLE.velocity], desired[SAMPLE.angular_velocity]
    relative = np.empty((3, 3))
    for a in range(3):
        for c in range(3):
            relative[a, c] = R_d[a, 0] * R[c, 0] + R_d[a, 1] * R[c, 1] + R_d[a, 2] * R[c, 2]
    log_so3_into(relative, error[3:6])
    for a in range(3):
        error[a] = p_d[a] - p[a]
        command[a] = acceleration[a] + kd * (v_d[a] - v[a]) + kp * error[a]
        command[3 + a] = angular_acceleration[a] + kd * (w_d[a] - w[a]) + kp * error[3 + a]
    inverse_dynamics_into(constants, loads, p, R, v, w, command, M, C, G, J, tau)
    return _finite(tau)


@njit
def _finite(values):
    for value in values:
        if not np.isfinite(value):
            return False
    return True


def computed_torque(
    platform: Platform, desired: TrajectorySample, measured: PlatformState | None, kp: float, kd: float
) -> np.ndarray:
    """Leg forces (N) for one desired sample; ``measured`` may be None only when kp = kd = 0."""
    feedback = kp != 0 or kd != 0
    if feedback and measured is None:
        raise ValueError("feedback gains are set but there is no measured state")
    packed = pack_fields(np.empty(SAMPLE_SIZE), SAMPLE, desired)
    state = measured.packed() if measured is not None and feedback else packed[:STATE_SIZE]
    tau = np.empty(6)
    computed_torque_into(packed_constants(platform), no_loads(), packed, state, float(kp), float(kd), tau, np.empty(6))
    return tau
