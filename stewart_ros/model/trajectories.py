"""Desired platform motions with analytic derivatives.

A trajectory is sampled at times t (s, any shape) and returns a :class:`TrajectorySample`: pose of the
platform frame in the base frame, its twist and the twist's derivative (base frame, SI units).
Before its start a trajectory holds its first pose, after its end its last one, at rest.
"""

from __future__ import annotations

import bisect
import math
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


def hold(position, rotation) -> "SampledTrajectory":
    """A pose held at rest, forever."""
    return SampledTrajectory(np.zeros(1), np.asarray(position, dtype=float)[None], np.asarray(rotation, dtype=float)[None])


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """J_l(r) of SO(3): d/dt exp(r) = [J_l(r) r']x exp(r), so w = J_l(r) r' (base frame)."""
    if r.ndim == 1:
        x, y, z = r.tolist()
        t2 = x * x + y * y + z * z
        if t2 < 1e-8:
            a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
        else:
            t = math.sqrt(t2)
            a, b = (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t * t2)
        return np.array([
            [1 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1 - b * (x * x + y * y)],
        ])  # fmt: skip
    theta2 = np.sum(r * r, axis=-1)[..., None, None]
    small = theta2 < 1e-8
    theta = np.sqrt(np.where(small, 1.0, theta2))
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(theta)) / np.where(small, 1.0, theta2))
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (theta - np.sin(theta)) / (theta * np.where(small, 1.0, theta2)))
    k = _skew(r)
    return np.eye(3) + a * k + b * (k @ k)


def _angular_motion(r, dr, ddr):
    """Angular velocity and acceleration (base frame) of R = exp(r) R0 with r, r', r'' given:
    w = J_l(r) r', w' = J_l(r) r'' + (d/dt J_l(r)) r', the last term by a central difference along r'."""
    jl = _left_jacobian(r)
    h = 1e-6
    djl = (_left_jacobian(r + h * dr) - _left_jacobian(r - h * dr)) / (2 * h)
    return (jl @ dr[..., None])[..., 0], (jl @ ddr[..., None] + djl @ dr[..., None])[..., 0]


def _skew(v):
    from stewart_ros.model.rotations import skew

    return skew(v)


def _quintic_coefficients(p0, v0, a0, p1, v1, a1, T):
    """Coefficients c_0..c_5 (stacked on axis -2) of the quintic on [0, T] matching value, first and
    second derivative at both ends; T has a trailing axis of 1."""
    d = p1 - p0 - v0 * T - 0.5 * a0 * T**2
    e = v1 - v0 - a0 * T
    f = a1 - a0
    c3 = (10 * d - 4 * e * T + 0.5 * f * T**2) / T**3
    c4 = (-15 * d + 7 * e * T - f * T**2) / T**4
    c5 = (6 * d - 3 * e * T + 0.5 * f * T**2) / T**5
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5], axis=-2)


def _polynomial(coefficients, tau):
    """Value, first and second derivative of sum_j c_j tau^j; coefficients (..., 6, D), tau (...,)."""
    tau = np.asarray(tau, dtype=float)[..., None, None]
    j = np.arange(6.0)[:, None]
    powers = tau ** np.maximum(j, 0)
    first = j * tau ** np.maximum(j - 1, 0)
    second = j * (j - 1) * tau ** np.maximum(j - 2, 0)
    return tuple(np.sum(coefficients * w, axis=-2) for w in (powers, first, second))


class SampledTrajectory:
    """A trajectory through given poses at given times, interpolated smoothly.

    Between two points the position follows the quintic that matches position, velocity and
    acceleration at both ends. The orientation follows R(t) = exp(r(t)) R_k, with r(t) the quintic
    rotation vector that matches the orientation, angular velocity and angular acceleration of both
    ends (the end's acceleration mapped to first order). At a point's time the sample is that
    point's values exactly. Velocities and accelerations not given are estimated: position
    derivatives from a not-a-knot cubic spline, angular velocities by central differences on SO(3),
    angular accelerations by differences of those. Before the first point and after the last the
    end pose holds at rest.
    """

    def __init__(self, times, positions, rotations, velocities=None, angular_velocities=None,
                 accelerations=None, angular_accelerations=None):  # fmt: skip
        from scipy.interpolate import CubicSpline

        from stewart_ros.model.rotations import log_so3

        self.times = np.asarray(times, dtype=float)
        n = self.times.size
        self.positions = np.asarray(positions, dtype=float).reshape(n, 3)
        self.rotations = np.asarray(rotations, dtype=float).reshape(n, 3, 3)
        if n > 1 and np.any(np.diff(self.times) <= 0):
            raise ValueError("trajectory times must strictly increase")
        if n >= 2:
            spline = CubicSpline(self.times, self.positions, axis=0, bc_type="not-a-knot" if n >= 4 else "natural")
        zeros = np.zeros((n, 3))
        self.velocities = (np.asarray(velocities, dtype=float).reshape(n, 3) if velocities is not None
                           else spline(self.times, 1) if n >= 2 else zeros)  # fmt: skip
        self.accelerations = (np.asarray(accelerations, dtype=float).reshape(n, 3) if accelerations is not None
                              else spline(self.times, 2) if n >= 2 else zeros)  # fmt: skip
        if n >= 2 and (angular_velocities is None or angular_accelerations is None):
            # A not-a-knot spline through the rotation vectors relative to the first point (valid while
            # the motion stays within pi of it): w = J_l(r) r', w' = J_l(r) r'' + (J_l(r))' r'.
            r = log_so3(self.rotations @ self.rotations[0].T)
            rotation_spline = CubicSpline(self.times, r, axis=0, bc_type="not-a-knot" if n >= 4 else "natural")
            r, dr, ddr = (rotation_spline(self.times, order) for order in range(3))
            estimated_w, estimated_dw = _angular_motion(r, dr, ddr)
        self.angular_velocities = (np.asarray(angular_velocities, dtype=float).reshape(n, 3)
                                   if angular_velocities is not None else estimated_w if n >= 2 else zeros)  # fmt: skip
        self.angular_accelerations = (np.asarray(angular_accelerations, dtype=float).reshape(n, 3)
                                      if angular_accelerations is not None else estimated_dw if n >= 2 else zeros)  # fmt: skip
        # Per segment k (points k, k+1): the end rotation vector and its derivatives, r(0) = 0.
        if n >= 2:
            rho = log_so3(self.rotations[1:] @ np.swapaxes(self.rotations[:-1], -1, -2))
            inverse = np.linalg.inv(_left_jacobian(rho))
            rho_rate = (inverse @ self.angular_velocities[1:, :, None])[..., 0]
            rho_acceleration = (inverse @ self.angular_accelerations[1:, :, None])[..., 0]
            T = np.diff(self.times)[:, None]
            # Per segment: 6 coefficients of the 3 position and the 3 rotation-vector components.
            self._coefficients = np.concatenate([
                _quintic_coefficients(self.positions[:-1], self.velocities[:-1], self.accelerations[:-1],
                                      self.positions[1:], self.velocities[1:], self.accelerations[1:], T),
                _quintic_coefficients(np.zeros_like(rho), self.angular_velocities[:-1], self.angular_accelerations[:-1],
                                      rho, rho_rate, rho_acceleration, T),
            ], axis=-1)  # fmt: skip
        self._time_list = self.times.tolist()

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    def __call__(self, t) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            return self._sample_one(float(t))
        shape = t.shape
        t = t.reshape(-1)
        n = self.times.size
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, max(n - 2, 0))
        position, rotation = self.positions[k].copy(), self.rotations[k].copy()
        velocity, angular_velocity = np.zeros((t.size, 3)), np.zeros((t.size, 3))
        acceleration, angular_acceleration = np.zeros((t.size, 3)), np.zeros((t.size, 3))
        before, after = t < self.times[0], t >= self.times[-1]
        inside = ~before & ~after
        if n >= 2 and np.any(inside):
            i = k[inside]
            value, rate, second = _polynomial(self._coefficients[i], t[inside] - self.times[i])
            position[inside], velocity[inside], acceleration[inside] = value[:, :3], rate[:, :3], second[:, :3]
            rotation[inside] = exp_so3(value[:, 3:]) @ self.rotations[i]
            angular_velocity[inside], angular_acceleration[inside] = _angular_motion(value[:, 3:], rate[:, 3:], second[:, 3:])
        if np.any(after):
            position[after], rotation[after] = self.positions[-1], self.rotations[-1]
        reshape = lambda a, tail: a.reshape(shape + tail)  # noqa: E731
        return TrajectorySample(
            reshape(position, (3,)), reshape(rotation, (3, 3)), reshape(velocity, (3,)),
            reshape(angular_velocity, (3,)), reshape(acceleration, (3,)), reshape(angular_acceleration, (3,)),
        )  # fmt: skip

    def _sample_one(self, t: float) -> TrajectorySample:
        """The same as the batch path for one time, without its masks (~10x faster; 1 kHz nodes)."""
        z = np.zeros(3)
        if t < self._time_list[0] or t >= self._time_list[-1] or len(self._time_list) == 1:
            k = 0 if t < self._time_list[0] else -1
            return TrajectorySample(self.positions[k].copy(), self.rotations[k].copy(), z, z.copy(), z.copy(), z.copy())
        k = bisect.bisect_right(self._time_list, t) - 1
        tau = t - self._time_list[k]
        powers = np.array([1.0, tau, tau**2, tau**3, tau**4, tau**5])
        first = np.array([0.0, 1.0, 2 * tau, 3 * tau**2, 4 * tau**3, 5 * tau**4])
        second = np.array([0.0, 0.0, 2.0, 6 * tau, 12 * tau**2, 20 * tau**3])
        c = self._coefficients[k]
        value, rate, acceleration = powers @ c, first @ c, second @ c
        w, dw = _angular_motion(value[3:], rate[3:], acceleration[3:])
        return TrajectorySample(value[:3], exp_so3(value[3:]) @ self.rotations[k], rate[:3], w, acceleration[:3], dw)


class SetpointEstimator:
    """Desired motion from a stream of timed poses: velocity and acceleration estimated by a
    least-squares quadratic through the last ``window`` poses (the rotation as rotation vectors
    relative to the newest pose). Sampled up to ``horizon`` s past the newest pose it extrapolates,
    further on it holds the newest pose at rest (the stream has stopped)."""

    def __init__(self, window: int = 5, horizon: float = 0.1):
        if window < 1:
            raise ValueError("window must be at least 1")
        self.window, self.horizon = int(window), float(horizon)
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []

    def add(self, t: float, position, rotation) -> None:
        if self.times and t <= self.times[-1]:
            raise ValueError(f"setpoint time {t} does not increase (last {self.times[-1]})")
        self.times.append(float(t))
        self.positions.append(np.asarray(position, dtype=float))
        self.rotations.append(np.asarray(rotation, dtype=float))
        del self.times[: -self.window], self.positions[: -self.window], self.rotations[: -self.window]

    def clear(self) -> None:
        self.times.clear(), self.positions.clear(), self.rotations.clear()

    def __len__(self) -> int:
        return len(self.times)

    def __call__(self, t: float) -> TrajectorySample:
        from stewart_ros.model.rotations import log_so3

        if not self.times:
            raise ValueError("no setpoint yet")
        newest_t, newest_p, newest_R = self.times[-1], self.positions[-1], self.rotations[-1]
        if len(self.times) == 1 or t - newest_t > self.horizon:
            z = np.zeros(3)
            return TrajectorySample(newest_p.copy(), newest_R.copy(), z, z.copy(), z.copy(), z.copy())
        s = np.array(self.times) - newest_t
        degree = min(2, len(s) - 1)
        basis = np.vander(s, degree + 1, increasing=True)  # columns 1, s, s^2
        relative = log_so3(np.array(self.rotations) @ newest_R.T)
        coefficients, *_ = np.linalg.lstsq(basis, np.hstack([np.array(self.positions), relative]), rcond=None)
        if degree == 1:
            coefficients = np.vstack([coefficients, np.zeros(6)])
        u = t - newest_t
        value = coefficients[0] + coefficients[1] * u + coefficients[2] * u**2
        rate = coefficients[1] + 2 * coefficients[2] * u
        second = 2 * coefficients[2]
        jl = _left_jacobian(value[3:])
        return TrajectorySample(
            value[:3], exp_so3(value[3:]) @ newest_R, rate[:3], jl @ rate[3:], second[:3], jl @ second[3:]
        )
