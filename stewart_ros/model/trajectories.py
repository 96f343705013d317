"""Desired platform motions with analytic derivatives.

A trajectory is sampled at times t (s, any shape) and returns a :class:`TrajectorySample`: pose of the
platform frame in the base frame, its twist and the twist's derivative (base frame, SI units).
Before its start a trajectory holds its first pose, after its end its last one, at rest.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import POINT, POINT_SIZE, SAMPLE, SAMPLE_SIZE, fields
from stewart_ros.model.rotations import exp_so3, exp_so3_times, left_jacobian_into, log_so3, log_so3_into


class Motion(Protocol):
    """A desired motion as the controller follows it: its sample at t s from its start."""

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """Write the sample at t (s) into ``out``, a packed row of layout.SAMPLE (base frame, SI)."""
        ...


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
            return (
                np.sin(w * t),
                np.where(inside, w * np.cos(w * t), 0.0),
                np.where(inside, -w * w * np.sin(w * t), 0.0),
            )

        return _fixed_axis_motion(
            t, self.home_position, np.eye(3), np.array([0.0, 0.0, self.amplitude]), np.zeros(3), profile
        )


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

    def __init__(
        self, start_position, start_rotation, end_position, end_rotation, duration: float, start_time: float = 0.0
    ):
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

        return _fixed_axis_motion(
            t, self.start_position, self.start_rotation, self.displacement, self.axis_angle, profile
        )


# The analytic motions the trajectory publisher offers by name (its ``trajectory`` parameter).
BUILT_IN = ("section3", "section4", "quintic")


def built_in_motion(name: str, home_position, duration: float = 1.0, target_position=None, target_rotation=None):
    """(motion, duration s) of a built-in motion by name, from the platform's home: "section3" (eq. 23)
    and "section4" (eqs. 27-28), 1 s each, or "quintic", a rest-to-rest move of ``duration`` s to the
    target pose (default: home). ValueError for another name."""
    home = np.asarray(home_position, dtype=float)
    if name == "quintic":
        target = home if target_position is None else np.asarray(target_position, dtype=float)
        motion: QuinticMove | PaperSinusoid | PaperSectionIV = QuinticMove(
            home, np.eye(3), target, np.eye(3) if target_rotation is None else target_rotation, duration
        )
        return motion, float(duration)
    if name in ("section3", "section4"):
        motion = PaperSinusoid(home) if name == "section3" else PaperSectionIV(home)
        return motion, motion.duration
    raise ValueError(f"trajectory {name!r}: expected one of {', '.join(BUILT_IN)}, or a CSV file")


def sample_motion(motion, duration: float, sample_period: float) -> tuple[np.ndarray, TrajectorySample]:
    """(times (N + 1,) s, samples) of a motion at N = round(duration / sample_period) equal steps, as the
    trajectory publisher sends it."""
    count = max(int(round(duration / sample_period)), 1)
    times = np.arange(count + 1) * (duration / count)
    return times, motion(times)


def stationary(position, rotation) -> "SampledTrajectory":
    """A pose held at rest, forever."""
    return SampledTrajectory(
        np.zeros(1), np.asarray(position, dtype=float)[None], np.asarray(rotation, dtype=float)[None]
    )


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
        return np.array(
            [
                [1 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
                [b * x * y + a * z, 1 - b * (x * x + z * z), b * y * z - a * x],
                [b * x * z - a * y, b * y * z + a * x, 1 - b * (x * x + y * y)],
            ]
        )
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


# -- compiled sampling ----------------------------------------------------------------------------
# A sample is packed as layout.SAMPLE (pose, twist and the twist's derivative), a trajectory's points as
# layout.POINT (the time, then a sample). The controllers sample once per control period, where
# numpy's per-call cost (~1 us a call, ~100 calls) was most of the loop's time.
_JACOBIAN_STEP = 1e-6  # of the central difference that gives d/dt J_l(r) along r'


@njit
def _quintic(p0, v0, a0, p1, v1, a1, T, tau):
    """Value, first and second derivative at tau of the quintic on [0, T] that matches value, first
    and second derivative at both ends."""
    d = p1 - p0 - v0 * T - 0.5 * a0 * T * T
    e = v1 - v0 - a0 * T
    f = a1 - a0
    c3 = (10.0 * d - 4.0 * e * T + 0.5 * f * T * T) / T**3
    c4 = (-15.0 * d + 7.0 * e * T - f * T * T) / T**4
    c5 = (6.0 * d - 3.0 * e * T + 0.5 * f * T * T) / T**5
    value = p0 + tau * (v0 + tau * (0.5 * a0 + tau * (c3 + tau * (c4 + tau * c5))))
    rate = v0 + tau * (a0 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
    second = a0 + tau * (6.0 * c3 + tau * (12.0 * c4 + tau * 20.0 * c5))
    return value, rate, second


@njit
def _angular_motion_into(r, dr, ddr, out):
    """The angular velocity and acceleration of the sample out <- w = J_l(r) r', w' = J_l(r) r'' +
    (d/dt J_l(r)) r' (base frame), the derivative of J_l by a central difference along r'."""
    angular_velocity, angular_acceleration = out[SAMPLE.angular_velocity], out[SAMPLE.angular_acceleration]
    jl, plus, minus = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    left_jacobian_into(r[0], r[1], r[2], jl)
    h = _JACOBIAN_STEP
    left_jacobian_into(r[0] + h * dr[0], r[1] + h * dr[1], r[2] + h * dr[2], plus)
    left_jacobian_into(r[0] - h * dr[0], r[1] - h * dr[1], r[2] - h * dr[2], minus)
    for a in range(3):
        w = 0.0
        dw = 0.0
        for c in range(3):
            w += jl[a, c] * dr[c]
            dw += jl[a, c] * ddr[c] + (plus[a, c] - minus[a, c]) / (2.0 * h) * dr[c]
        angular_velocity[a] = w
        angular_acceleration[a] = dw


@njit
def _solve3(A, b, out):
    """out <- A^-1 b for a 3x3 A, by its adjugate."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    inverse = np.empty((3, 3))
    inverse[0, 0], inverse[1, 0], inverse[2, 0] = c00 / det, c01 / det, c02 / det
    inverse[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) / det
    inverse[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) / det
    inverse[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
    inverse[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
    inverse[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
    inverse[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
    for a in range(3):
        out[a] = inverse[a, 0] * b[0] + inverse[a, 1] * b[1] + inverse[a, 2] * b[2]


@njit
def sample_points_into(points, t, out):
    """out (layout.SAMPLE) <- the sample at time t (s) of the trajectory through ``points`` (n,
    layout.POINT); see SampledTrajectory for the interpolation."""
    n = points.shape[0]
    time = POINT.time
    if n == 1 or t < points[0, time] or t >= points[n - 1, time]:
        k = 0 if t < points[0, time] else n - 1
        out[SAMPLE.position] = points[k, POINT.position]
        out[SAMPLE.rotation] = points[k, POINT.rotation]
        for at_rest in (SAMPLE.velocity, SAMPLE.angular_velocity, SAMPLE.acceleration, SAMPLE.angular_acceleration):
            out[at_rest] = 0.0
        return
    low, high = 0, n - 1  # points[low].time <= t < points[high].time
    while high - low > 1:
        middle = (low + high) // 2
        if points[middle, time] <= t:
            low = middle
        else:
            high = middle
    k0, k1 = points[low], points[low + 1]
    T, tau = k1[time] - k0[time], t - k0[time]
    p0, v0, a0 = k0[POINT.position], k0[POINT.velocity], k0[POINT.acceleration]
    p1, v1, a1 = k1[POINT.position], k1[POINT.velocity], k1[POINT.acceleration]
    position, velocity, acceleration = out[SAMPLE.position], out[SAMPLE.velocity], out[SAMPLE.acceleration]
    for a in range(3):
        position[a], velocity[a], acceleration[a] = _quintic(p0[a], v0[a], a0[a], p1[a], v1[a], a1[a], T, tau)
    # The rotation vector r(tau) of R(t) R_k^T: from 0 with the start's w, w' to rho = log(R_k+1 R_k^T)
    # with J_l(rho)^-1 applied to the end's w, w'.
    R0, R1 = k0[POINT.rotation].reshape((3, 3)), k1[POINT.rotation].reshape((3, 3))
    relative = np.empty((3, 3))
    for a in range(3):
        for c in range(3):
            relative[a, c] = R1[a, 0] * R0[c, 0] + R1[a, 1] * R0[c, 1] + R1[a, 2] * R0[c, 2]
    rho, rho_rate, rho_acceleration, jl = np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3))
    log_so3_into(relative, rho)
    left_jacobian_into(rho[0], rho[1], rho[2], jl)
    _solve3(jl, k1[POINT.angular_velocity], rho_rate)
    _solve3(jl, k1[POINT.angular_acceleration], rho_acceleration)
    w0, dw0 = k0[POINT.angular_velocity], k0[POINT.angular_acceleration]
    r, dr, ddr = np.empty(3), np.empty(3), np.empty(3)
    for a in range(3):
        r[a], dr[a], ddr[a] = _quintic(0.0, w0[a], dw0[a], rho[a], rho_rate[a], rho_acceleration[a], T, tau)
    exp_so3_times(r[0], r[1], r[2], R0, out[SAMPLE.rotation].reshape((3, 3)))
    _angular_motion_into(r, dr, ddr, out)


@njit
def _sample_points_many(points, times, out):
    for k in range(times.shape[0]):
        sample_points_into(points, times[k], out[k])


def unpack_samples(packed: np.ndarray) -> TrajectorySample:
    """The TrajectorySample (views) of packed samples (..., layout.SAMPLE)."""
    return TrajectorySample(*fields(packed, SAMPLE))


class SampledTrajectory:
    """A trajectory through given poses at given times, interpolated smoothly.

    Between two points the position follows the quintic that matches position, velocity and
    acceleration at both ends. The orientation follows R(t) = exp(r(t)) R_k, with r(t) the quintic
    rotation vector that matches the orientation, angular velocity and angular acceleration of both
    ends (the end's acceleration mapped to first order). At a point's time the sample is that
    point's values exactly. Velocities and accelerations not given are estimated: position
    derivatives from a not-a-knot cubic spline, angular velocities and accelerations from a spline
    through the rotation vectors relative to the first point. Before the first point and after the
    last the end pose holds at rest.

    Times in s from the trajectory's start; poses of the platform frame in the base frame, SI units.
    """

    def __init__(
        self,
        times,
        positions,
        rotations,
        velocities=None,
        angular_velocities=None,
        accelerations=None,
        angular_accelerations=None,
    ):
        from scipy.interpolate import CubicSpline

        from stewart_ros.model.rotations import log_so3

        times = np.asarray(times, dtype=float).reshape(-1)
        n = times.size
        if n == 0:
            raise ValueError("a trajectory needs at least one point")
        if n > 1 and np.any(np.diff(times) <= 0):
            raise ValueError("trajectory times must strictly increase")
        self.points = points = np.zeros((n, POINT_SIZE))
        points[:, POINT.time] = times
        points[:, POINT.position] = np.asarray(positions, dtype=float).reshape(n, 3)
        points[:, POINT.rotation] = np.asarray(rotations, dtype=float).reshape(n, 9)
        positions, rotations = self.positions, self.rotations
        if n >= 2 and (velocities is None or accelerations is None):
            spline = CubicSpline(times, positions, axis=0, bc_type="not-a-knot" if n >= 4 else "natural")
        if velocities is not None:
            points[:, POINT.velocity] = np.asarray(velocities, dtype=float).reshape(n, 3)
        elif n >= 2:
            points[:, POINT.velocity] = spline(times, 1)
        if accelerations is not None:
            points[:, POINT.acceleration] = np.asarray(accelerations, dtype=float).reshape(n, 3)
        elif n >= 2:
            points[:, POINT.acceleration] = spline(times, 2)
        if n >= 2 and (angular_velocities is None or angular_accelerations is None):
            # A not-a-knot spline through the rotation vectors relative to the first point (valid while
            # the motion stays within pi of it): w = J_l(r) r', w' = J_l(r) r'' + (J_l(r))' r'.
            r = log_so3(rotations @ rotations[0].T)
            rotation_spline = CubicSpline(times, r, axis=0, bc_type="not-a-knot" if n >= 4 else "natural")
            r, dr, ddr = (rotation_spline(times, order) for order in range(3))
            estimated_w, estimated_dw = _angular_motion(r, dr, ddr)
        if angular_velocities is not None:
            points[:, POINT.angular_velocity] = np.asarray(angular_velocities, dtype=float).reshape(n, 3)
        elif n >= 2:
            points[:, POINT.angular_velocity] = estimated_w
        if angular_accelerations is not None:
            points[:, POINT.angular_acceleration] = np.asarray(angular_accelerations, dtype=float).reshape(n, 3)
        elif n >= 2:
            points[:, POINT.angular_acceleration] = estimated_dw

    times = property(lambda self: self.points[:, POINT.time])
    positions = property(lambda self: self.points[:, POINT.position])
    rotations = property(lambda self: self.points[:, POINT.rotation].reshape(-1, 3, 3))
    velocities = property(lambda self: self.points[:, POINT.velocity])
    angular_velocities = property(lambda self: self.points[:, POINT.angular_velocity])
    accelerations = property(lambda self: self.points[:, POINT.acceleration])
    angular_accelerations = property(lambda self: self.points[:, POINT.angular_acceleration])

    @property
    def start_time(self) -> float:
        return float(self.points[0, POINT.time])

    @property
    def end_time(self) -> float:
        return float(self.points[-1, POINT.time])

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """out (24,) <- the packed sample at t (s): what a control loop calls, with no allocation."""
        sample_points_into(self.points, t, out)

    def __call__(self, t) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (SAMPLE_SIZE,))
        _sample_points_many(self.points, np.ascontiguousarray(t.reshape(-1)), out.reshape(-1, SAMPLE_SIZE))
        return unpack_samples(out)


class SetpointEstimator:
    """Desired motion from a stream of timed poses: velocity and acceleration estimated by a
    least-squares quadratic through the last ``window`` poses (the rotation as rotation vectors
    relative to the newest pose). Sampled up to ``horizon`` s past the newest pose it extrapolates,
    further on it holds the newest pose at rest (the stream has stopped). Times in s."""

    def __init__(self, window: int = 5, horizon: float = 0.1):
        if window < 1:
            raise ValueError("window must be at least 1")
        self.window, self.horizon = int(window), float(horizon)
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.rotations: list[np.ndarray] = []
        self._fit: np.ndarray | None = None  # (3, 6): constant, linear, quadratic coefficients

    def add(self, t: float, position, rotation) -> None:
        if self.times and t <= self.times[-1]:
            raise ValueError(f"setpoint time {t} does not increase (last {self.times[-1]})")
        self.times.append(float(t))
        self.positions.append(np.asarray(position, dtype=float))
        self.rotations.append(np.asarray(rotation, dtype=float))
        del self.times[: -self.window], self.positions[: -self.window], self.rotations[: -self.window]
        self._fit = None

    def clear(self) -> None:
        self.times.clear()
        self.positions.clear()
        self.rotations.clear()
        self._fit = None

    def __len__(self) -> int:
        return len(self.times)

    def _coefficients(self) -> np.ndarray:
        """The fit, once per new setpoint (sampling happens every control period)."""
        if self._fit is None:
            s = np.array(self.times) - self.times[-1]
            degree = min(2, len(s) - 1)
            basis = np.vander(s, degree + 1, increasing=True)  # columns 1, s, s^2
            relative = log_so3(np.array(self.rotations) @ self.rotations[-1].T)
            coefficients, *_ = np.linalg.lstsq(basis, np.hstack([np.array(self.positions), relative]), rcond=None)
            self._fit = np.zeros((3, 6))
            self._fit[: degree + 1] = coefficients
        return self._fit

    def sample_into(self, t: float, out: np.ndarray) -> None:
        """out (24,) <- the packed sample (as SampledTrajectory.sample_into) at t (s)."""
        if not self.times:
            raise ValueError("no setpoint yet")
        newest_t, newest_p, newest_R = self.times[-1], self.positions[-1], self.rotations[-1]
        if len(self.times) == 1 or t - newest_t > self.horizon:
            out[SAMPLE.position], out[SAMPLE.rotation] = newest_p, newest_R.ravel()
            for at_rest in (SAMPLE.velocity, SAMPLE.angular_velocity, SAMPLE.acceleration, SAMPLE.angular_acceleration):
                out[at_rest] = 0.0
            return
        _setpoint_sample_into(self._coefficients(), newest_R, t - newest_t, out)

    def __call__(self, t: float) -> TrajectorySample:
        out = np.empty(SAMPLE_SIZE)
        self.sample_into(t, out)
        return unpack_samples(out)


@njit
def _setpoint_sample_into(coefficients, newest_rotation, u, out):
    """out <- the quadratic fit at u s past the newest setpoint: position c0 + c1 u + c2 u^2, rotation
    exp(r(u)) R_newest, w = J_l(r) r', w' = J_l(r) r'' (the fit's J_l' r' term is left out, as r' and
    r'' of a short quadratic are both small)."""
    value, rate = np.empty(6), np.empty(6)
    for a in range(6):
        value[a] = coefficients[0, a] + coefficients[1, a] * u + coefficients[2, a] * u * u
        rate[a] = coefficients[1, a] + 2.0 * coefficients[2, a] * u
    jl = np.empty((3, 3))
    left_jacobian_into(value[3], value[4], value[5], jl)
    position, velocity, acceleration = out[SAMPLE.position], out[SAMPLE.velocity], out[SAMPLE.acceleration]
    angular_velocity, angular_acceleration = out[SAMPLE.angular_velocity], out[SAMPLE.angular_acceleration]
    for a in range(3):
        position[a] = value[a]
        velocity[a] = rate[a]
        acceleration[a] = 2.0 * coefficients[2, a]
        angular_velocity[a] = jl[a, 0] * rate[3] + jl[a, 1] * rate[4] + jl[a, 2] * rate[5]
        angular_acceleration[a] = 2.0 * (
            jl[a, 0] * coefficients[2, 3] + jl[a, 1] * coefficients[2, 4] + jl[a, 2] * coefficients[2, 5]
        )
    exp_so3_times(value[3], value[4], value[5], newest_rotation, out[SAMPLE.rotation].reshape((3, 3)))
