"""Leg stroke limits as mechanical end stops (pure numpy).

A leg that reaches its minimum or maximum length stops there: the pose is projected back onto the
limit (forward kinematics with that leg's length clamped, from the current pose), and the velocity
component that drives the leg further out is removed by an inelastic impulse. That impulse is the
one of least kinetic energy change that makes the leg rate zero:

    dx' = -M^-1 J_L^T (J_L M^-1 J_L^T)^-1 J_L x'       (J_L: the rows of J of the stopped legs)

so the other legs and the platform keep every motion the stop does not forbid.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.dynamics import dynamics_terms
from stewart_ros.model.integrators import PlatformState
from stewart_ros.model.kinematics import forward_kinematics, inverse_kinematics
from stewart_ros.model.platform import Platform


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
