"""Desired platform motions with analytic derivatives.

A trajectory is sampled at times t (s, any shape) and returns a :class:`TrajectorySample`: pose of the
platform frame in the base frame, its twist and the twist's derivative (base frame, SI units).
Before its start a trajectory holds its first pose, after its end its last one, at rest.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.rotations import exp_so3, log_so3


class TrajectorySample(NamedTuple):
    position: np.ndarray  # (..., 3) m
    rotation: np.ndarray  # (..., 3, 3)
    velocity: np.ndarray  # (..., 3) m/s
    angular_velocity: np.ndarray  # (..., 3) rad/s
    acceleration: np.ndarray  # (..., 3) m/s^2
    angular_acceleration: np.ndarray  # (..., 3) rad/s^2


def _fixed_axis_motion(t, start_position, start_rotation, displacement, axis_angle, profile) -> TrajectorySample:
    """p = p0 + d u(t), R = exp(u(t) phi) R0: a straight line and a rotation about a fixed axis (in
    the base frame), both following the scalar profile u(t) with derivatives u', u''."""
    u, du, ddu = profile(np.asarray(t, dtype=float))
    u, du, ddu = u[..., None], du[..., None], ddu[..., None]
    phi = np.asarray(axis_angle, dtype=float)
    return TrajectorySample(
        start_position + u * displacement,
        exp_so3(u * phi) @ start_rotation,
        du * displacement,
        du * phi,  # angular velocity of a rotation about a fixed axis: u' phi, exactly
        ddu * displacement,
        ddu * phi,
    )


class PaperSinusoid:
    """Paper Section III, eq. (23): z = z0 + A sin(2 pi f t), A = 5 mm, f = 1 Hz, no rotation."""

    def __init__(self, home_position, amplitude: float = 0.005, frequency: float = 1.0, duration: float = 1.0):
        self.home_position = np.asarray(home_position, dtype=float)
        self.amplitude, self.frequency, self.duration = amplitude, frequency, duration

    def __call__(self, t) -> TrajectorySample:
        def profile(t):
            inside = (t >= 0) & (t <= self.duration)  # the derivatives at the ends are the formula's
            t = np.clip(t, 0.0, self.duration)
            w = 2 * np.pi * self.frequency
            return np.sin(w * t), np.where(inside, w * np.cos(w * t), 0.0), np.where(inside, -w * w * np.sin(w * t), 0.0)

        return _fixed_axis_motion(t, self.home_position, np.eye(3), np.array([0.0, 0.0, self.amplitude]), np.zeros(3), profile)


class PaperSectionIV:
    """Paper Section IV, eqs. (27)-(28): in 1 s the platform rises 30 mm and turns 10 degrees about x,
    both along the cubic u(t) = 3 t^2 - 2 t^3 (z = 382.5 + 90 t^2 - 60 t^3 mm; theta = pi/6 t^2 - pi/9 t^3)."""

    def __init__(self, home_position, rise: float = 0.030, angle: float = np.pi / 18, duration: float = 1.0):
        self.home_position = np.asarray(home_position, dtype=float)
        self.rise, self.angle, self.duration = rise, angle, duration

    def __call__(self, t) -> TrajectorySample:
        T = self.duration

        def profile(t):
            inside = (t >= 0) & (t <= T)
            tau = np.clip(t, 0.0, T) / T
            return (
                3 * tau**2 - 2 * tau**3,
                np.where(inside, (6 * tau - 6 * tau**2) / T, 0.0),
                np.where(inside, (6 - 12 * tau) / T**2, 0.0),
            )

        return _fixed_axis_motion(
            t, self.home_position, np.eye(3), np.array([0.0, 0.0, self.rise]), np.array([self.angle, 0.0, 0.0]), profile
        )


class QuinticMove:
    """Rest-to-rest move between two poses in ``duration`` s from ``start_time``: a straight line and a
    rotation about the fixed axis log(R1 R0^T), along u = 10 s^3 - 15 s^4 + 6 s^5 (zero velocity and
    acceleration at both ends)."""

    def __init__(self, start_position, start_rotation, end_position, end_rotation, duration: float, start_time: float = 0.0):
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration!r}")
        self.start_position = np.asarray(start_position, dtype=float)
        self.start_rotation = np.asarray(start_rotation, dtype=float)
        self.displacement = np.asarray(end_position, dtype=float) - self.start_position
        self.axis_angle = log_so3(np.asarray(end_rotation, dtype=float) @ self.start_rotation.T)
        self.duration, self.start_time = float(duration), float(start_time)

    def __call__(self, t) -> TrajectorySample:
        T = self.duration

        def profile(t):
            s = np.clip((t - self.start_time) / T, 0.0, 1.0)
            return (
                10 * s**3 - 15 * s**4 + 6 * s**5,
                (30 * s**2 - 60 * s**3 + 30 * s**4) / T,
                (60 * s - 180 * s**2 + 120 * s**3) / T**2,
            )

        return _fixed_axis_motion(t, self.start_position, self.start_rotation, self.displacement, self.axis_angle, profile)
