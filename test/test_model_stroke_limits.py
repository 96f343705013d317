"""The end stops compiled (enforce_stroke_limits_into, what the simulation and the batch kernels step
with) against the numpy projection they were ported from, bit for bit; and the projection's contract:
the pose lands on the limit, the legs that moved on past it stop there, the impulse is along
M^-1 J_L^T.

Oracles: the numpy code (an earlier implementation, kept as the reference: ``enforce_stroke_limits``),
the leg lengths and Jacobian of test/reference.py (no stewart_ros), and the impulse's definition."""

from __future__ import annotations

import dataclasses

import numpy as np

from stewart_ros.model.dynamics import dynamics_terms, packed_constants
from stewart_ros.model.kinematics import forward_kinematics, inverse_kinematics
from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.rotations import exp_so3
from stewart_ros.model.state import PlatformState
from stewart_ros.model.stroke_limits import (
    LIMITS_FREE,
    LIMITS_PROJECTED,
    enforce_stroke_limits,
    enforce_stroke_limits_into,
)

import reference


def _states_at_the_limits(count: int, seed: int = 2):
    """(platform, state) pairs: random poses near home with one to three legs moved onto, just past or
    just short of a stroke limit, random twists, half of them with a payload."""
    rng = np.random.default_rng(seed)
    base = paper_platform()
    while count:
        platform = (
            base
            if count % 2
            else dataclasses.replace(base, **payload_fields(rng.uniform(0, 2), rng.normal(size=3) * 0.02))
        )
        rotation, position = exp_so3(rng.normal(size=3) * 0.1), base.home_position + rng.normal(size=3) * 0.03
        target = inverse_kinematics(platform, position, rotation).lengths
        for i in rng.choice(6, rng.integers(1, 4), replace=False):
            beyond = rng.uniform(-1e-12, 1e-4)
            target[i] = platform.max_leg_length + beyond if rng.random() < 0.5 else platform.min_leg_length - beyond
        fk = forward_kinematics(platform, target, position, rotation)
        if fk.converged:
            count -= 1
            yield platform, PlatformState(fk.position, fk.rotation, rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.5)


def test_the_compiled_end_stop_is_the_numpy_one_bit_for_bit():
    statuses = []
    for platform, state in _states_at_the_limits(300):
        expected = enforce_stroke_limits(platform, state)
        out, at_min, at_max = np.empty(18), np.empty(6, dtype=bool), np.empty(6, dtype=bool)
        status = enforce_stroke_limits_into(packed_constants(platform), state.packed(), out, at_min, at_max)
        statuses.append(status)
        assert expected.ok == (status in (LIMITS_FREE, LIMITS_PROJECTED))
        assert np.array_equal(at_min, expected.at_min) and np.array_equal(at_max, expected.at_max)
        if expected.ok:
            assert np.array_equal(out, expected.state.packed())
    assert statuses.count(LIMITS_PROJECTED) > 250


def test_the_projection_lands_on_the_limit_and_stops_the_legs_there():
    checked = 0
    for platform, state in _states_at_the_limits(60, seed=5):
        out, at_min, at_max = np.empty(18), np.empty(6, dtype=bool), np.empty(6, dtype=bool)
        if (
            enforce_stroke_limits_into(packed_constants(platform), state.packed(), out, at_min, at_max)
            != LIMITS_PROJECTED
        ):
            continue
        projected = PlatformState.from_packed(out)
        lengths, _ = reference.legs_and_condition(projected.position, projected.rotation)
        assert np.all(np.abs(lengths[at_max] - platform.max_leg_length) < 1e-12)
        assert np.all(np.abs(lengths[at_min] - platform.min_leg_length) < 1e-12)
        before = np.concatenate([state.velocity, state.angular_velocity])
        twist = np.concatenate([projected.velocity, projected.angular_velocity])
        J = reference.jacobian(projected.position, projected.rotation)
        # The legs moving on past their stop at the projected pose are stopped (rate zero); the others
        # keep what the impulse leaves them.
        stopped = (at_max & (J @ before > 0)) | (at_min & (J @ before < 0))
        assert np.all(np.abs((J @ twist)[stopped]) < 1e-12 * max(1.0, np.abs(before).max()))
        # The change of twist is M^-1 J_L^T lambda: M times it lies in the span of the stopped legs' rows.
        terms = dynamics_terms(
            platform, projected.position, projected.rotation, projected.velocity, projected.angular_velocity
        )
        change = terms.mass_matrix @ (twist - before)
        rows = J[stopped]
        fitted, *_ = np.linalg.lstsq(rows.T, change, rcond=None) if len(rows) else (np.zeros(0),)
        assert np.allclose(rows.T @ fitted, change, atol=1e-9 * max(1.0, np.abs(change).max()))
        checked += 1
    assert checked > 40
