"""Kinematics (stewart_ros.model.kinematics) against finite differences and hand-written geometry.

Twist direction for derivatives: a displacement [dp; dphi] moves the pose to (p + dp, exp([dphi]x) R),
with exp from scipy (not from the model)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from stewart_ros.model.kinematics import (
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_condition,
    leg_rates,
)
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid, QuinticMove

PLATFORM = paper_platform()
HOME = PLATFORM.home_position


def rotvec(phi):
    return Rotation.from_rotvec(np.asarray(phi, dtype=float)).as_matrix()


def lengths_by_hand(p, R):
    """|p + R B_i - A_i|, one leg at a time."""
    return np.array([np.linalg.norm(p + R @ PLATFORM.platform_points[i] - PLATFORM.base_points[i]) for i in range(6)])


def derivative(f, h):
    """Fourth-order central difference."""
    return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)


def random_pose(rng, position_range=0.02, angle_range=np.radians(10)):
    p = HOME + rng.uniform(-position_range, position_range, 3)
    R = Rotation.from_euler("xyz", rng.uniform(-angle_range, angle_range, 3)).as_matrix()
    return p, R


def test_inverse_kinematics_matches_the_geometry_written_by_hand():
    rng = np.random.default_rng(0)
    p, R = random_pose(rng)
    legs = inverse_kinematics(PLATFORM, p, R)
    assert_allclose(legs.offsets, PLATFORM.platform_points @ R.T, atol=1e-15)
    assert_allclose(legs.vectors, p + PLATFORM.platform_points @ R.T - PLATFORM.base_points, atol=1e-15)
    assert_allclose(legs.lengths, lengths_by_hand(p, R), rtol=1e-14)
    assert_allclose(np.linalg.norm(legs.directions, axis=1), 1.0, rtol=1e-15)
    assert_allclose(legs.directions * legs.lengths[:, None], legs.vectors, atol=1e-15)
    # Batches: a (4,) batch equals four single evaluations.
    poses = [random_pose(rng) for _ in range(4)]
    batch = inverse_kinematics(PLATFORM, np.array([q[0] for q in poses]), np.array([q[1] for q in poses]))
    for k, (q, Q) in enumerate(poses):
        assert_allclose(batch.lengths[k], lengths_by_hand(q, Q), rtol=1e-14)


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_is_the_derivative_of_the_leg_lengths(seed):
    rng = np.random.default_rng(seed)
    p, R = random_pose(rng)
    J = jacobian(inverse_kinematics(PLATFORM, p, R))
    # Column k: d l / d(twist coordinate k). h = 1e-4: truncation ~ h^4 l^(5) / 30 ~ 1e-16 / (0.3 m)^4
    # rounding ~ eps * 0.3 / h ~ 1e-12; entries are ~0.1-1.
    numeric = np.array(
        [derivative(lambda h: lengths_by_hand(*((p + h * e[:3]), rotvec(h * e[3:]) @ R)), 1e-4) for e in np.eye(6)]
    ).T
    assert_allclose(J, numeric, rtol=0, atol=1e-10)


def test_leg_rates_are_the_time_derivative_of_the_leg_lengths_along_trajectories():
    end = rotvec(np.radians(12) * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]))
    trajectories = [
        PaperSectionIV(HOME),
        PaperSinusoid(HOME),
        QuinticMove(HOME, np.eye(3), HOME + [0.01, -0.02, 0.015], end, duration=0.8),
    ]
    times = np.linspace(0.05, 0.75, 15)
    for trajectory in trajectories:
        s = trajectory(times)
        rates = leg_rates(inverse_kinematics(PLATFORM, s.position, s.rotation), s.velocity, s.angular_velocity)

        def lengths(dt):
            q = trajectory(times + dt)
            return inverse_kinematics(PLATFORM, q.position, q.rotation).lengths

        numeric = derivative(lengths, 1e-4)
        assert np.abs(rates).max() > 1e-3
        assert_allclose(rates, numeric, rtol=0, atol=1e-10)
        # leg_rates is J @ twist.
        J = jacobian(inverse_kinematics(PLATFORM, s.position, s.rotation))
        assert_allclose(
            rates, np.einsum("nij,nj->ni", J, np.concatenate([s.velocity, s.angular_velocity], axis=1)), atol=1e-15
        )


def test_forward_kinematics_inverts_inverse_kinematics():
    rng = np.random.default_rng(42)
    iterations = []
    for _ in range(30):
        p, R = random_pose(rng)
        result = forward_kinematics(PLATFORM, lengths_by_hand(p, R))
        iterations.append(result.iterations)
        assert result.converged
        assert result.residual <= 1e-12
        assert_allclose(result.position, p, rtol=0, atol=1e-9)
        assert Rotation.from_matrix(result.rotation.T @ R).magnitude() <= 1e-9
        assert_allclose(result.rotation.T @ result.rotation, np.eye(3), atol=1e-14)
    print(f"forward kinematics from home: {min(iterations)}-{max(iterations)} Newton iterations (30 random poses)")
    assert max(iterations) <= 10  # Newton converges quadratically this close to home


def test_forward_kinematics_reports_failure_instead_of_raising():
    home_lengths = lengths_by_hand(HOME, np.eye(3))
    # A guess where every leg lies in the base plane (J has a zero column): Newton diverges.
    flat = forward_kinematics(PLATFORM, home_lengths, np.array([0.0, 0.0, 0.06675]), np.eye(3))
    # A guess a quarter-turn away about z.
    turned = forward_kinematics(PLATFORM, home_lengths, HOME, rotvec([0, 0, np.pi / 2]))
    # Unreachable lengths: legs 1 and 2 share no pose, since |B_1 - B_2| >= |l_2 - l_1| - |A_1 - A_2|
    # fails: 0.146 m < 0.99 m - 0.09 m.
    unreachable = home_lengths.copy()
    unreachable[0], unreachable[1] = 0.01, 1.0
    A, B = PLATFORM.base_points, PLATFORM.platform_points
    assert np.linalg.norm(B[0] - B[1]) < abs(unreachable[1] - unreachable[0]) - np.linalg.norm(A[0] - A[1])
    far = forward_kinematics(PLATFORM, unreachable)
    negative = forward_kinematics(PLATFORM, np.r_[home_lengths[:5], -0.3])
    nan = forward_kinematics(PLATFORM, np.full(6, np.nan))
    wrong_shape = forward_kinematics(PLATFORM, home_lengths[:5])
    for result in (flat, turned, far, negative, nan, wrong_shape):
        assert result.converged is False
        assert not result.residual <= 1e-12
    print(
        f"FK failures: flat guess residual {flat.residual:.1e} m after {flat.iterations} iterations, "
        f"turned guess {turned.residual:.1e} m, unreachable lengths {far.residual:.1e} m"
    )


def test_forward_kinematics_convergence_is_honest_on_another_branch():
    # From a guess mirrored through the base, Newton finds the mirror-image assembly: a genuine
    # solution of the same lengths, reported as converged with the residual it really has.
    home_lengths = lengths_by_hand(HOME, np.eye(3))
    result = forward_kinematics(PLATFORM, home_lengths, HOME * [1, 1, -1], np.eye(3))
    assert result.converged
    assert result.position[2] < 0
    assert_allclose(lengths_by_hand(result.position, result.rotation), home_lengths, rtol=0, atol=1e-12)


def test_jacobian_condition_is_moderate_at_home_and_huge_at_a_singularity():
    at_home = jacobian_condition(jacobian(inverse_kinematics(PLATFORM, HOME, np.eye(3))))
    # All six B_i at the height of the A_i: every leg horizontal, so no leg resists a vertical
    # velocity (the v_z column of J, the legs' z components, vanishes).
    height = PLATFORM.base_points[0, 2] - PLATFORM.platform_points[0, 2]
    legs = inverse_kinematics(PLATFORM, np.array([0.0, 0.0, height]), np.eye(3))
    assert_allclose(legs.directions[:, 2], 0, atol=1e-15)
    singular = jacobian_condition(jacobian(legs))
    print(f"cond(J): {at_home:.1f} at home, {singular:.1e} with the legs flat")
    assert np.isfinite(at_home) and 1 <= at_home < 1e3
    assert singular > 1e10
    # Condition numbers of a batch.
    both = jacobian_condition(np.stack([jacobian(inverse_kinematics(PLATFORM, HOME, np.eye(3))), jacobian(legs)]))
    assert_allclose(both[0], at_home)
