"""Leg stroke limits as mechanical end stops (pure numpy).

A leg that reaches its minimum or maximum length stops there: the pose is projected back onto the
limit (forward kinematics with that leg's length clamped, from the current pose), and the velocity
component that drives the leg further out is removed by an inelastic impulse. That impulse is the
one of least kinetic energy change that makes the leg rate zero:

    dx' = -M^-1 J_L^T (J_L M^-1 J_L^T)^-1 J_L x'       (J_L: the rows of J of the stopped legs)

so the other legs and the platform keep every motion the stop does not forbid.

``enforce_stroke_limits`` is the projection in numpy; ``enforce_stroke_limits_into`` the same one
compiled, operation for operation (BLAS where numpy's ``@`` calls it, numpy's own LAPACK for the
solves: stewart_ros.model.lapack), which the simulation and the batch kernels step with.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.dynamics import _dynamics_terms_kernel, dynamics_terms
from stewart_ros.model.jit import njit
from stewart_ros.model.kinematics import forward_kinematics, inverse_kinematics
from stewart_ros.model.lapack import solve_into
from stewart_ros.model.layout import LOADS_SIZE, PLATFORM, STATE
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import exp_so3_into
from stewart_ros.model.state import PlatformState


class StrokeLimitResult(NamedTuple):
    state: PlatformState
    at_min: np.ndarray  # (6,) bool, legs held at their minimum length
    at_max: np.ndarray  # (6,) bool, legs held at their maximum length
    ok: bool  # False when the projection failed (forward kinematics did not converge)


def enforce_stroke_limits(platform: Platform, state: PlatformState, tolerance: float = 1e-12) -> StrokeLimitResult:
    lengths = inverse_kinematics(platform, state.position, state.rotation).lengths
    at_min = lengths < platform.min_leg_length + tolerance
    at_max = lengths > platform.max_leg_length - tolerance
    if not (np.any(at_min) or np.any(at_max)):
        return StrokeLimitResult(state, at_min, at_max, True)
    target = np.clip(lengths, platform.min_leg_length, platform.max_leg_length)
    fk = forward_kinematics(platform, target, state.position, state.rotation, tolerance=1e-13)
    if not fk.converged:
        return StrokeLimitResult(state, at_min, at_max, False)
    terms = dynamics_terms(platform, fk.position, fk.rotation, state.velocity, state.angular_velocity)
    twist = np.concatenate([state.velocity, state.angular_velocity])
    rates = terms.jacobian @ twist
    # Only legs moving further past their limit are stopped; a leg moving back in is free.
    stopped = (at_max & (rates > 0)) | (at_min & (rates < 0))
    if np.any(stopped):
        J = terms.jacobian[stopped]
        inverse_mass_Jt = np.linalg.solve(terms.mass_matrix, J.T)
        twist = twist - inverse_mass_Jt @ np.linalg.solve(J @ inverse_mass_Jt, J @ twist)
    return StrokeLimitResult(PlatformState(fk.position, fk.rotation, twist[:3], twist[3:]), at_min, at_max, True)


# -- compiled --------------------------------------------------------------------------------------
# The numpy code above, operation for operation: inverse_kinematics' R B_i by BLAS (numpy's stacked
# ``@`` is a gemv per leg) and its sums of squares left to right, the Newton steps of
# forward_kinematics, and products of one row and one column by a dot product as numpy's matmul has
# them. Statuses of enforce_stroke_limits_into:
LIMITS_FREE, LIMITS_PROJECTED, LIMITS_FAILED, LIMITS_SINGULAR = 0, 1, 2, 3
_FK_TOLERANCE, _FK_ITERATIONS = 1e-13, 50


@njit
def _legs_in_numpy_order(constants, p, R, offsets, lengths, directions):
    """inverse_kinematics' offsets R B_i, lengths and directions (6, 3), bit for bit."""
    base_points = constants[PLATFORM.base_points].reshape((6, 3))
    platform_points = constants[PLATFORM.platform_points]
    vector = np.empty(3)
    for i in range(6):
        offset = np.dot(R, np.ascontiguousarray(platform_points[3 * i : 3 * i + 3]))
        for a in range(3):
            offsets[i, a] = offset[a]
            vector[a] = (p[a] + offset[a]) - base_points[i, a]
        lengths[i] = np.sqrt(vector[0] * vector[0] + vector[1] * vector[1] + vector[2] * vector[2])
        for a in range(3):
            directions[i, a] = vector[a] / lengths[i]


@njit
def _jacobian_into(offsets, directions, J):
    """kinematics.jacobian: rows [s_i, b_i x s_i]."""
    for i in range(6):
        b0, b1, b2 = offsets[i, 0], offsets[i, 1], offsets[i, 2]
        s0, s1, s2 = directions[i, 0], directions[i, 1], directions[i, 2]
        J[i, 0], J[i, 1], J[i, 2] = s0, s1, s2
        J[i, 3], J[i, 4], J[i, 5] = b1 * s2 - b2 * s1, b2 * s0 - b0 * s2, b0 * s1 - b1 * s0


@njit
def _forward_kinematics_into(constants, target, p, R):
    """forward_kinematics(tolerance=1e-13) from the pose p, R (overwritten with the result): whether it
    converged."""
    offsets, directions, J = np.empty((6, 3)), np.empty((6, 3)), np.empty((6, 6))
    lengths, error, step = np.empty(6), np.empty((6, 1)), np.empty((6, 1))
    turn = np.empty((3, 3))
    for iteration in range(_FK_ITERATIONS + 1):
        _legs_in_numpy_order(constants, p, R, offsets, lengths, directions)
        residual = 0.0
        for i in range(6):
            error[i, 0] = target[i] - lengths[i]
            residual = max(residual, abs(error[i, 0])) if np.isfinite(error[i, 0]) else np.inf
        if not np.isfinite(residual):
            return False
        if residual <= _FK_TOLERANCE:
            return True
        if iteration == _FK_ITERATIONS:
            return False
        _jacobian_into(offsets, directions, J)
        if not solve_into(J, error, step):
            return False
        for a in range(3):
            p[a] = p[a] + step[a, 0]
        exp_so3_into(step[3, 0], step[4, 0], step[5, 0], turn)
        R[:, :] = np.dot(turn, R)
    return False


@njit
def _row_times_column(row, column):
    """row @ column of a (1, n) and an (n, 1) or (n,) array, which numpy's matmul takes as a dot product."""
    return np.dot(np.ascontiguousarray(row), np.ascontiguousarray(column))


@njit
def enforce_stroke_limits_into(constants, x, out, at_min, at_max):
    """out <- the packed state x (layout.STATE) with the stroke limits of ``constants`` (layout.PLATFORM)
    enforced, as enforce_stroke_limits does; at_min, at_max (6, bool) <- the legs at their limits.
    Returns LIMITS_FREE (out = x), LIMITS_PROJECTED, LIMITS_FAILED (forward kinematics did not converge:
    out = x) or LIMITS_SINGULAR (the impulse's system is singular: out = x)."""
    out[:] = x
    p, R = np.ascontiguousarray(x[STATE.position]), np.ascontiguousarray(x[STATE.rotation]).reshape((3, 3))
    offsets, lengths, directions = np.empty((6, 3)), np.empty(6), np.empty((6, 3))
    _legs_in_numpy_order(constants, p, R, offsets, lengths, directions)
    low, high = constants[PLATFORM.min_leg_length], constants[PLATFORM.max_leg_length]
    limited = False
    target = np.empty(6)
    for i in range(6):
        at_min[i] = lengths[i] < low + 1e-12
        at_max[i] = lengths[i] > high - 1e-12
        limited = limited or at_min[i] or at_max[i]
        target[i] = min(max(lengths[i], low), high)
    if not limited:
        return LIMITS_FREE
    p, R = p.copy(), R.copy()
    if not _forward_kinematics_into(constants, target, p, R):
        return LIMITS_FAILED
    M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
    _dynamics_terms_kernel(
        constants, np.zeros(LOADS_SIZE), p, R, x[STATE.velocity], x[STATE.angular_velocity], M, C, G, J
    )
    twist = np.empty(6)
    twist[:3], twist[3:] = x[STATE.velocity], x[STATE.angular_velocity]
    rates = np.dot(J, twist)
    stopped = np.zeros(6, dtype=np.bool_)
    count = 0
    for i in range(6):
        stopped[i] = (at_max[i] and rates[i] > 0) or (at_min[i] and rates[i] < 0)
        count += stopped[i]
    if count:
        rows = np.empty((count, 6))
        k = 0
        for i in range(6):
            if stopped[i]:
                rows[k] = J[i]
                k += 1
        inverse_mass_Jt = np.empty((6, count))
        if not solve_into(M, np.ascontiguousarray(rows.T), inverse_mass_Jt):
            return LIMITS_SINGULAR
        system, rows_twist = np.empty((count, count)), np.empty((count, 1))
        if count == 1:
            system[0, 0] = _row_times_column(rows[0], inverse_mass_Jt[:, 0])
            rows_twist[0, 0] = _row_times_column(rows[0], twist)
        else:
            system[:, :] = np.dot(rows, inverse_mass_Jt)
            rows_twist[:, 0] = np.dot(rows, twist)
        impulse = np.empty((count, 1))
        if not solve_into(system, rows_twist, impulse):
            return LIMITS_SINGULAR
        if count == 1:  # numpy's matmul multiplies an (n, 1) by a (1,) itself
            for a in range(6):
                twist[a] = twist[a] - inverse_mass_Jt[a, 0] * impulse[0, 0]
        else:
            change = np.dot(inverse_mass_Jt, np.ascontiguousarray(impulse[:, 0]))
            for a in range(6):
                twist[a] = twist[a] - change[a]
    out[STATE.position] = p
    out[STATE.rotation] = R.ravel()
    out[STATE.velocity] = twist[:3]
    out[STATE.angular_velocity] = twist[3:]
    return LIMITS_PROJECTED
