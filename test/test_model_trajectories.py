"""Desired motions (stewart_ros.model.trajectories): analytic derivatives against central finite
differences of each trajectory's own pose samples, the paper's formulas (eqs. 23, 27, 28), and
rest-to-rest behaviour of the quintic move."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid, QuinticMove

HOME = paper_platform().home_position
END_ROTATION = Rotation.from_rotvec(np.radians(15) * np.array([0.6, -0.64, 0.48])).as_matrix()
START_ROTATION = Rotation.from_rotvec([0.05, 0.02, -0.1]).as_matrix()

TRAJECTORIES = {
    "section-IV": PaperSectionIV(HOME),
    "sinusoid": PaperSinusoid(HOME),
    "quintic": QuinticMove(
        HOME + [0.003, 0, 0], START_ROTATION, HOME + [0.01, -0.02, 0.015], END_ROTATION, duration=0.8, start_time=0.1
    ),
}


def relative_rotation_vector(trajectory, times, dt):
    """phi(dt) with R(t + dt) = exp([phi]x) R(t), from scipy: phi'(0) = w and phi''(0) = w' for the
    base-frame angular velocity w ([w]x = R' R^T)."""
    R0 = trajectory(times).rotation
    R1 = trajectory(times + dt).rotation
    return Rotation.from_matrix(R1 @ np.swapaxes(R0, -1, -2)).as_rotvec()


@pytest.mark.parametrize("name", TRAJECTORIES)
def test_derivatives_match_finite_differences_of_the_pose(name):
    trajectory = TRAJECTORIES[name]
    times = np.linspace(0.13, 0.87, 25)  # inside every motion, away from its ends
    s = trajectory(times)
    h = 1e-3

    def position(dt):
        return trajectory(times + dt).position

    # Fourth-order first and second central differences; the motions vary on a ~1 s scale, so the
    # truncation (~h^4) and rounding (~eps * 0.4 m / h^2 ~ 1e-10) both stay below 1e-8.
    velocity = (8 * (position(h) - position(-h)) - (position(2 * h) - position(-2 * h))) / (12 * h)
    acceleration = (-position(2 * h) + 16 * position(h) - 30 * position(0) + 16 * position(-h) - position(-2 * h)) / (
        12 * h * h
    )
    assert_allclose(s.velocity, velocity, rtol=0, atol=1e-10)
    assert_allclose(s.acceleration, acceleration, rtol=0, atol=1e-7)

    def phi(dt):
        return relative_rotation_vector(trajectory, times, dt)

    angular_velocity = (8 * (phi(h) - phi(-h)) - (phi(2 * h) - phi(-2 * h))) / (12 * h)
    angular_acceleration = (-phi(2 * h) + 16 * phi(h) + 16 * phi(-h) - phi(-2 * h)) / (12 * h * h)  # phi(0) = 0
    assert_allclose(s.angular_velocity, angular_velocity, rtol=0, atol=1e-9)
    assert_allclose(s.angular_acceleration, angular_acceleration, rtol=0, atol=1e-6)
    # The rotations are rotations.
    assert_allclose(
        np.swapaxes(s.rotation, -1, -2) @ s.rotation, np.broadcast_to(np.eye(3), s.rotation.shape), atol=1e-14
    )


def test_section_iv_is_the_papers_cubic():
    t = np.linspace(0, 1, 11)
    s = TRAJECTORIES["section-IV"](t)
    # Eq. (27): z = 382.5 + 90 t^2 - 60 t^3 mm; eq. (28): theta = pi/6 t^2 - pi/9 t^3 about x.
    assert_allclose(s.position[:, 2], (382.5 + 90 * t**2 - 60 * t**3) * 1e-3, rtol=0, atol=1e-15)
    assert_allclose(s.position[:, :2], 0, atol=0)
    theta = np.pi / 6 * t**2 - np.pi / 9 * t**3
    assert_allclose(Rotation.from_matrix(s.rotation).as_rotvec(), np.stack([theta, 0 * t, 0 * t], axis=1), atol=1e-15)
    assert_allclose(s.velocity[:, 2], (180 * t - 180 * t**2) * 1e-3, atol=1e-15)
    assert_allclose(s.angular_acceleration[:, 0], np.pi / 3 - 2 * np.pi / 3 * t, atol=1e-14)
    # Starts and ends at rest: 30 mm and 10 degrees.
    assert_allclose(s.velocity[[0, -1]], 0, atol=1e-15)
    assert_allclose(s.angular_velocity[[0, -1]], 0, atol=1e-15)
    assert_allclose(theta[-1], np.radians(10))


def test_sinusoid_is_the_papers_eq_23():
    t = np.linspace(0, 1, 11)
    s = TRAJECTORIES["sinusoid"](t)
    assert_allclose(s.position[:, 2] - HOME[2], 0.005 * np.sin(2 * np.pi * t), atol=1e-16)
    assert_allclose(s.rotation, np.broadcast_to(np.eye(3), (11, 3, 3)), atol=0)
    assert_allclose(s.velocity[:, 2], 0.005 * 2 * np.pi * np.cos(2 * np.pi * t), atol=1e-15)


def test_quintic_move_starts_and_ends_at_rest_at_the_given_poses():
    move = TRAJECTORIES["quintic"]
    start, end = move(np.array([0.0, 0.1])), move(np.array([0.9, 1.5]))  # before/at the start, at/after the end
    for s, p, R in ((start, HOME + [0.003, 0, 0], START_ROTATION), (end, HOME + [0.01, -0.02, 0.015], END_ROTATION)):
        assert_allclose(s.position, np.broadcast_to(p, (2, 3)), atol=1e-15)
        assert_allclose(s.rotation, np.broadcast_to(R, (2, 3, 3)), atol=1e-15)
        for derivative in (s.velocity, s.angular_velocity, s.acceleration, s.angular_acceleration):
            assert_allclose(derivative, 0, atol=1e-15)
    # Midway it is moving, and the rotation is about the fixed axis log(R1 R0^T).
    mid = move(0.5)
    axis = Rotation.from_matrix(END_ROTATION @ START_ROTATION.T).as_rotvec()
    assert np.linalg.norm(mid.velocity) > 0.01
    assert_allclose(np.cross(mid.angular_velocity, axis), 0, atol=1e-15)
    assert_allclose(Rotation.from_matrix(mid.rotation @ START_ROTATION.T).as_rotvec(), 0.5 * axis, atol=1e-15)
    with pytest.raises(ValueError):
        QuinticMove(HOME, np.eye(3), HOME, np.eye(3), duration=0.0)


def test_samples_accept_scalars_and_arrays():
    for trajectory in TRAJECTORIES.values():
        scalar = trajectory(0.4)
        assert scalar.position.shape == (3,) and scalar.rotation.shape == (3, 3)
        grid = trajectory(np.full((2, 3), 0.4))
        assert grid.rotation.shape == (2, 3, 3, 3)
        assert_allclose(grid.angular_velocity[1, 2], scalar.angular_velocity)
