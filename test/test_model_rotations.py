"""Rotation conversions (stewart_ros.model.rotations) against hand-built matrices, scipy.linalg.expm
and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import expm

from stewart_ros.model.rotations import (
    axis_angle_to_matrix,
    euler_rates_to_angular_velocity,
    euler_to_matrix,
    exp_so3,
    log_so3,
    matrix_to_axis_angle,
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_matrix,
    rotation_angle_between,
    skew,
)


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(g):
    c, s = np.cos(g), np.sin(g)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def vee(K):
    return np.array([K[2, 1] - K[1, 2], K[0, 2] - K[2, 0], K[1, 0] - K[0, 1]]) / 2


def quaternion_matrix_by_hand(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


RNG = np.random.default_rng(1)
# Angles up to just below pi (log returns angles in [0, pi]).
ROTATION_VECTORS = [
    angle * axis / np.linalg.norm(axis) for angle, axis in zip((0.1, 1.0, 2.5, 3.1), RNG.normal(size=(4, 3)))
]


def test_skew_is_the_cross_product():
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-15)
    assert_allclose(skew(a), -skew(a).T)
    assert skew(np.zeros((4, 2, 3))).shape == (4, 2, 3, 3)


@pytest.mark.parametrize("phi", ROTATION_VECTORS)
def test_exp_is_the_matrix_exponential_and_log_inverts_it(phi):
    assert_allclose(exp_so3(phi), expm(skew(phi)), atol=1e-14)
    assert_allclose(log_so3(exp_so3(phi)), phi, atol=1e-13)
    # Batches.
    assert_allclose(exp_so3(np.stack([phi, -phi])), np.stack([expm(skew(phi)), expm(-skew(phi))]), atol=1e-14)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-6, 9.9e-5, 1e-4, 1.01e-4, 1e-3])
def test_exp_and_log_near_zero(angle):
    # Around the switch to the Taylor series (theta^2 < 1e-8, theta < 1e-4) exp must stay exact.
    axis = np.array([0.36, -0.48, 0.8])
    phi = angle * axis
    R = exp_so3(phi)
    assert_allclose(R, expm(skew(phi)), rtol=0, atol=1e-16)
    assert_allclose(R.T @ R, np.eye(3), atol=2e-16)
    assert_allclose(log_so3(R), phi, rtol=1e-9, atol=1e-18)
    # The first-order term is exact to rounding: (R - R^T)/2 = sin(theta) [axis]x.
    assert_allclose(vee(R), np.sin(angle) * axis, rtol=1e-12, atol=1e-20)


@pytest.mark.parametrize("gap", [0.0, 1e-12, 1e-8, 1e-5, 1e-3])
def test_exp_and_log_near_pi(gap):
    axis = np.array([2.0, -1.0, 2.0]) / 3
    R = exp_so3((np.pi - gap) * axis)
    assert_allclose(R, expm(skew((np.pi - gap) * axis)), atol=1e-14)
    phi = log_so3(R)
    assert np.linalg.norm(phi) <= np.pi + 1e-15
    assert_allclose(np.linalg.norm(phi), np.pi - gap, atol=1e-7)
    # At pi the axis is defined up to sign; exp(log(R)) = R either way.
    assert_allclose(exp_so3(phi), R, atol=1e-7 if gap == 0 else 1e-12)
    assert abs(abs(phi @ axis) / np.linalg.norm(phi) - 1) < 1e-7


def test_quaternion_round_trip_and_convention():
    for _ in range(20):
        q = RNG.normal(size=4)
        R = quaternion_to_matrix(q)
        assert_allclose(R, quaternion_matrix_by_hand(q), atol=1e-14)  # (w, x, y, z), normalised first
        back = matrix_to_quaternion(R)
        assert back[0] >= 0
        assert_allclose(np.linalg.norm(back), 1, rtol=1e-15)
        assert_allclose(back, np.sign(q[0]) * q / np.linalg.norm(q), atol=1e-14)
    # A quarter turn about z: (cos 45, 0, 0, sin 45).
    assert_allclose(matrix_to_quaternion(Rz(np.pi / 2)), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)


def test_euler_angles_are_the_papers_fixed_axis_roll_pitch_yaw():
    for _ in range(20):
        e = RNG.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi])
        R = euler_to_matrix(e)
        assert_allclose(R, Rz(e[2]) @ Ry(e[1]) @ Rx(e[0]), atol=1e-14)
        assert_allclose(matrix_to_euler(R), e, atol=1e-12)
    batch = RNG.uniform(-1, 1, (5, 3))
    assert_allclose(matrix_to_euler(euler_to_matrix(batch)), batch, atol=1e-13)


def test_axis_angle_round_trip():
    for phi in ROTATION_VECTORS:
        angle = np.linalg.norm(phi)
        R = axis_angle_to_matrix(phi * 7.0, angle)  # the axis is normalised
        assert_allclose(R, expm(skew(phi)), atol=1e-14)
        axis, back = matrix_to_axis_angle(R)
        assert_allclose(back, angle, atol=1e-13)
        assert_allclose(axis, phi / angle, atol=1e-12)
    axis, angle = matrix_to_axis_angle(np.eye(3))
    assert angle == 0 and np.all(np.isfinite(axis)) and np.linalg.norm(axis) == 1


@pytest.mark.parametrize("seed", range(5))
def test_euler_rates_give_the_angular_velocity_of_the_rotation(seed):
    rng = np.random.default_rng(seed)
    e0 = rng.uniform([-2, -1.2, -2], [2, 1.2, 2])
    rates = rng.normal(size=3)

    def R(t):
        return Rz(e0[2] + t * rates[2]) @ Ry(e0[1] + t * rates[1]) @ Rx(e0[0] + t * rates[0])

    h = 1e-4
    R_dot = (8 * (R(h) - R(-h)) - (R(2 * h) - R(-2 * h))) / (12 * h)
    w = vee(R_dot @ R(0).T)
    assert_allclose(euler_rates_to_angular_velocity(e0, rates), w, atol=1e-10)
    # A rotation about one fixed axis only: the rates are the angular velocity (the paper's assumption).
    assert_allclose(euler_rates_to_angular_velocity(np.array([0.3, 0, 0]), [1.0, 0, 0]), [1.0, 0, 0], atol=1e-15)


def test_rotation_angle_between():
    a, b = ROTATION_VECTORS[1], ROTATION_VECTORS[2]
    Ra, Rb = exp_so3(a), exp_so3(b)
    expected = np.linalg.norm(log_so3(Ra.T @ Rb))
    assert_allclose(rotation_angle_between(Ra, Rb), expected, rtol=1e-13)
    # Small angles keep their digits (arccos of the trace would lose half of them).
    assert_allclose(rotation_angle_between(Ra, exp_so3([0, 0, 1e-9]) @ Ra), 1e-9, rtol=1e-6)
    assert rotation_angle_between(Ra, Ra) == 0
    assert_allclose(rotation_angle_between(np.eye(3), Rx(np.pi)), np.pi, atol=1e-15)


def test_single_rotation_fast_paths_equal_the_batch_paths():
    """One rotation takes closed-form code, a batch goes through scipy: both must agree everywhere,
    including near 0 and near pi where the formulas are delicate."""
    rng = np.random.default_rng(7)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0, np.pi, 30), [0.0, 1e-9, 1e-5, np.pi - 1e-9, np.pi - 1e-5, np.pi, 1e-3, 2.0, 3.0, 3.1]]
    )
    vectors = axes * angles[:, None]
    batch_R = exp_so3(vectors)
    for k, vector in enumerate(vectors):
        R = exp_so3(vector)
        np.testing.assert_allclose(R, batch_R[k], atol=1e-14)
        np.testing.assert_allclose(matrix_to_quaternion(R), matrix_to_quaternion(R[None])[0], atol=1e-14)
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-14)
        # Near pi the rotation vector is only defined up to its sign: compare the rotations.
        np.testing.assert_allclose(exp_so3(log_so3(R)), R, atol=1e-12)
        if angles[k] < np.pi - 1e-6:
            np.testing.assert_allclose(log_so3(R), log_so3(R[None])[0], atol=1e-12)
