"""Kinematics of the Stewart platform: legs from a pose (paper eqs. 1-6), the Jacobian, and the pose
from six leg lengths.

Pose: ``position`` (3,) is the platform frame's origin (the platform's centre of mass) in the base
frame, m; ``rotation`` (3, 3) maps platform-frame vectors to the base frame. Twist: ``velocity`` (3,)
of that origin and ``angular_velocity`` (3,), both in the base frame (m/s, rad/s). Leading batch
dimensions are allowed everywhere.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import PLATFORM, STATE
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import exp_so3


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (written out: np.cross costs several times more for small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


class LegGeometry(NamedTuple):
    """The six legs at one pose, all in the base frame."""

    offsets: np.ndarray  # (..., 6, 3) b_i = R @ B_i: from the platform origin to B_i, m
    vectors: np.ndarray  # (..., 6, 3) l_i s_i: from A_i to B_i, m (eq. 2)
    lengths: np.ndarray  # (..., 6) l_i, m (eq. 3)
    directions: np.ndarray  # (..., 6, 3) s_i, unit vectors from A_i to B_i


def inverse_kinematics(platform: Platform, position: np.ndarray, rotation: np.ndarray) -> LegGeometry:
    """Leg vectors, lengths and unit vectors of a platform pose (eqs. 1-3)."""
    position = np.asarray(position, dtype=float)
    offsets = np.asarray(rotation, dtype=float)[..., None, :, :] @ platform.platform_points[..., None]
    offsets = offsets[..., 0]
    vectors = position[..., None, :] + offsets - platform.base_points  # eq. (2)
    lengths = np.sqrt(np.sum(vectors * vectors, axis=-1))  # eq. (3)
    return LegGeometry(offsets, vectors, lengths, vectors / lengths[..., None])


def leg_lengths(platform: Platform, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Leg lengths l_i (m) of a platform pose (eq. 3)."""
    return inverse_kinematics(platform, position, rotation).lengths


def jacobian(legs: LegGeometry) -> np.ndarray:
    """J (..., 6, 6) with leg rates = J @ [velocity; angular_velocity]. Row i is [s_i, b_i x s_i]
    (appendix: J^T has columns [s_i; b_i x s_i]); J^T maps leg forces to the platform wrench."""
    return np.concatenate([legs.directions, cross(legs.offsets, legs.directions)], axis=-1)


def leg_rates(legs: LegGeometry, velocity: np.ndarray, angular_velocity: np.ndarray) -> np.ndarray:
    """l_i' (m/s): the hinge velocity v_bi = v_p + w x b_i (eq. 6) projected on s_i (eq. 5)."""
    hinge_velocities = hinge_point_velocities(legs, velocity, angular_velocity)
    return np.sum(hinge_velocities * legs.directions, axis=-1)


def hinge_point_velocities(legs: LegGeometry, velocity: np.ndarray, angular_velocity: np.ndarray) -> np.ndarray:
    """v_bi = v_p + w x b_i (eq. 6), (..., 6, 3), m/s in the base frame."""
    velocity = np.asarray(velocity, dtype=float)
    angular_velocity = np.asarray(angular_velocity, dtype=float)
    return velocity[..., None, :] + cross(angular_velocity[..., None, :], legs.offsets)


def leg_angular_velocities(legs: LegGeometry, hinge_velocities: np.ndarray) -> np.ndarray:
    """w_i = s_i x v_bi / l_i (eq. 5 solved for w_i, with no spin about the leg), rad/s."""
    return cross(legs.directions, hinge_velocities) / legs.lengths[..., None]


def jacobian_condition(jacobian_matrix: np.ndarray) -> np.ndarray:
    """2-norm condition number of J (>= 1; inf when singular). J mixes units (rows [s_i, b_i x s_i]:
    1 and m), so the number depends on the platform's size; compare it only for one platform."""
    singular = np.linalg.svd(jacobian_matrix, compute_uv=False)
    with np.errstate(divide="ignore"):
        return singular[..., 0] / singular[..., -1]


class ForwardKinematicsResult(NamedTuple):
    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3)
    converged: bool
    iterations: int
    residual: float  # max |l_i(pose) - l_i| at the returned pose, m


def forward_kinematics(
    platform: Platform,
    lengths: np.ndarray,
    guess_position: np.ndarray | None = None,
    guess_rotation: np.ndarray | None = None,
    tolerance: float = 1e-12,
    max_iterations: int = 50,
) -> ForwardKinematicsResult:
    """Pose whose leg lengths are ``lengths`` (m), by Newton-Raphson from a guess (home by default).

    The step solves J @ [dp; dphi] = lengths - l(pose) and applies the rotation on SO(3)
    (R <- exp(dphi) R). Convergence is reported, never assumed: a guess on the wrong branch, a
    singular pose or unreachable lengths give ``converged=False``.
    """
    target = np.asarray(lengths, dtype=float)
    position = np.array(platform.home_position if guess_position is None else guess_position, dtype=float)
    rotation = np.array(np.eye(3) if guess_rotation is None else guess_rotation, dtype=float)
    if target.shape != (6,) or not np.all(np.isfinite(target)) or np.any(target <= 0):
        return ForwardKinematicsResult(position, rotation, False, 0, float("inf"))
    residual = np.inf
    for iteration in range(max_iterations + 1):
        legs = inverse_kinematics(platform, position, rotation)
        error = target - legs.lengths
        residual = float(np.max(np.abs(error)))
        if not np.isfinite(residual):
            break
        if residual <= tolerance:
            return ForwardKinematicsResult(position, rotation, True, iteration, residual)
        if iteration == max_iterations:
            break
        try:
            step = np.linalg.solve(jacobian(legs), error)
        except np.linalg.LinAlgError:
            break
        position = position + step[:3]
        rotation = exp_so3(step[3:]) @ rotation
    return ForwardKinematicsResult(position, rotation, False, iteration, residual)


@njit
def legs_into(constants, x, lengths, rates):
    """lengths (6) <- l_i (m, eq. 3) and rates (6) <- l_i' (m/s, eqs. 5-6) of the packed state x
    (layout.STATE); constants as packed_constants (layout.PLATFORM)."""
    p, R, v, w = x[STATE.position], x[STATE.rotation].reshape((3, 3)), x[STATE.velocity], x[STATE.angular_velocity]
    base_points, platform_points = constants[PLATFORM.base_points], constants[PLATFORM.platform_points]
    for i in range(6):
        q0, q1, q2 = platform_points[3 * i], platform_points[3 * i + 1], platform_points[3 * i + 2]  # B_i in {B}
        b0 = R[0, 0] * q0 + R[0, 1] * q1 + R[0, 2] * q2
        b1 = R[1, 0] * q0 + R[1, 1] * q1 + R[1, 2] * q2
        b2 = R[2, 0] * q0 + R[2, 1] * q1 + R[2, 2] * q2
        d0 = p[0] + b0 - base_points[3 * i]
        d1 = p[1] + b1 - base_points[3 * i + 1]
        d2 = p[2] + b2 - base_points[3 * i + 2]
        l = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        w0, w1, w2 = w[0], w[1], w[2]
        v0 = v[0] + w1 * b2 - w2 * b1
        v1 = v[1] + w2 * b0 - w0 * b2
        v2 = v[2] + w0 * b1 - w1 * b0
        lengths[i] = l
        rates[i] = (d0 * v0 + d1 * v1 + d2 * v2) / l


@njit
def legs_of_states(constants, states, lengths, rates):
    """lengths, rates (N, 6) <- legs_into of each packed state of states (N, layout.STATE)."""
    for k in range(states.shape[0]):
        legs_into(constants, states[k], lengths[k], rates[k])


@njit
def first_pose_outside(constants, positions, rotations, min_length, max_length, max_condition, info):
    """The index of the first pose (positions (n, 3), rotations (n, 3, 3)) with a leg outside
    [min_length, max_length] or with cond(J) > max_condition, or -1. info <- (leg index, its
    length) for a leg, (-1, cond(J)) for a singularity. Compiled without the interpreter lock: a
    long trajectory is checked beside a running control loop."""
    J = np.empty((6, 6))
    base_points, platform_points = constants[PLATFORM.base_points], constants[PLATFORM.platform_points]
    for n in range(positions.shape[0]):
        p, R = positions[n], rotations[n]
        for i in range(6):
            q0, q1, q2 = platform_points[3 * i], platform_points[3 * i + 1], platform_points[3 * i + 2]
            b0 = R[0, 0] * q0 + R[0, 1] * q1 + R[0, 2] * q2
            b1 = R[1, 0] * q0 + R[1, 1] * q1 + R[1, 2] * q2
            b2 = R[2, 0] * q0 + R[2, 1] * q1 + R[2, 2] * q2
            d0 = p[0] + b0 - base_points[3 * i]
            d1 = p[1] + b1 - base_points[3 * i + 1]
            d2 = p[2] + b2 - base_points[3 * i + 2]
            l = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if not (l >= min_length and l <= max_length):
                info[0], info[1] = i, l
                return n
            s0, s1, s2 = d0 / l, d1 / l, d2 / l
            J[i, 0], J[i, 1], J[i, 2] = s0, s1, s2
            J[i, 3], J[i, 4], J[i, 5] = b1 * s2 - b2 * s1, b2 * s0 - b0 * s2, b0 * s1 - b1 * s0
        # cond(J) = sqrt(lambda_max / lambda_min) of J^T J (numba's svd always computes U and V too).
        eigenvalues = np.linalg.eigvalsh(J.T @ J)
        condition = np.sqrt(eigenvalues[5] / eigenvalues[0]) if eigenvalues[0] > 0.0 else np.inf
        if not condition <= max_condition:
            info[0], info[1] = -1, condition
            return n
    return -1
