"""Fixed-step integrators of the forward dynamics (paper eq. 24).

* ``rk4`` (default): classical Runge-Kutta 4 with the orientation advanced on SO(3) by the
  Runge-Kutta-Munthe-Kaas scheme (the rotation is R = exp([theta]x) R_n, theta integrated with the
  inverse of the exponential's differential). Fourth order in position and orientation; the rotation
  stays orthonormal to machine precision.
* ``semi-implicit``: symplectic (semi-implicit) Euler, one force evaluation per step: cheap real-time
  stepping, first order, no energy drift on average.
* ``paper-euler``: the paper's scheme for reproduction only (eqs. 25-26 and its Section IV Euler-angle
  iteration): Euler angles as the orientation variable and their rates taken as the angular velocity.
  That identification holds only for rotation about one fixed axis, and explicit Euler on an unstable
  system drifts: expect millimetres and degrees of error over the paper's 1 s example.

Leg forces over a step come from a callable ``forces(t) -> (6,)`` (N). RK4 evaluates it at t,
t + dt/2 and t + dt; the Euler schemes at t only (a zero-order hold over the step).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from stewart_ros.model.dynamics import forward_acceleration, forward_acceleration_kernel, kernel_constants, njit
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import euler_to_matrix, matrix_to_euler

INTEGRATORS = ("rk4", "semi-implicit", "paper-euler")


class PlatformState(NamedTuple):
    """Platform state: pose of the platform frame and its twist, SI units, base frame."""

    position: np.ndarray  # (3,) m
    rotation: np.ndarray  # (3, 3)
    velocity: np.ndarray  # (3,) m/s, of the platform origin (centre of mass)
    angular_velocity: np.ndarray  # (3,) rad/s

    @classmethod
    def at_rest(cls, position, rotation=None) -> "PlatformState":
        return cls(
            np.array(position, dtype=float),
            np.eye(3) if rotation is None else np.array(rotation, dtype=float),
            np.zeros(3),
            np.zeros(3),
        )

    def is_finite(self) -> bool:
        return bool(all(np.all(np.isfinite(x)) for x in self))


Forces = Callable[[float], np.ndarray]


@njit(cache=True)
def _exp_so3(phi):
    theta2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    if theta2 < 1e-8:  # Taylor series where sin(t)/t and (1 - cos t)/t^2 cancel
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        theta = np.sqrt(theta2)
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta2
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    return np.eye(3) + a * K + b * (K @ K)


@njit(cache=True)
def _dexp_inv(theta, w):
    """Inverse of the right-trivialised differential of exp on so(3), to the order RK4 needs:
    w - theta x w / 2 + theta x (theta x w) / 12."""
    tw = np.cross(theta, w)
    return w - 0.5 * tw + np.cross(theta, tw) / 12.0


@njit(cache=True)
def _rk4_step_kernel(A, B, I, g, scalars, p, R, v, w, tau0, tau_half, tau1, h):
    f = forward_acceleration_kernel
    # Stage 1 at (p, R, v, w).
    acc1 = f(A, B, I, g, scalars, p, R, v, w, tau0)
    dp1, dv1, dth1 = v, acc1[:3], w
    # Stage 2: half a step along stage 1; the rotation is exp(h/2 theta_1) R.
    th = 0.5 * h * dth1
    p2, v2, w2 = p + 0.5 * h * dp1, v + 0.5 * h * dv1, w + 0.5 * h * acc1[3:]
    acc2 = f(A, B, I, g, scalars, p2, _exp_so3(th) @ R, v2, w2, tau_half)
    dp2, dv2, dth2 = v2, acc2[:3], _dexp_inv(th, w2)
    # Stage 3.
    th = 0.5 * h * dth2
    p3, v3, w3 = p + 0.5 * h * dp2, v + 0.5 * h * dv2, w + 0.5 * h * acc2[3:]
    acc3 = f(A, B, I, g, scalars, p3, _exp_so3(th) @ R, v3, w3, tau_half)
    dp3, dv3, dth3 = v3, acc3[:3], _dexp_inv(th, w3)
    # Stage 4.
    th = h * dth3
    p4, v4, w4 = p + h * dp3, v + h * dv3, w + h * acc3[3:]
    acc4 = f(A, B, I, g, scalars, p4, _exp_so3(th) @ R, v4, w4, tau1)
    dp4, dv4, dth4 = v4, acc4[:3], _dexp_inv(th, w4)

    p_new = p + h / 6.0 * (dp1 + 2.0 * dp2 + 2.0 * dp3 + dp4)
    v_new = v + h / 6.0 * (dv1 + 2.0 * dv2 + 2.0 * dv3 + dv4)
    w_new = w + h / 6.0 * (acc1[3:] + 2.0 * acc2[3:] + 2.0 * acc3[3:] + acc4[3:])
    R_new = _exp_so3(h / 6.0 * (dth1 + 2.0 * dth2 + 2.0 * dth3 + dth4)) @ R
    return p_new, R_new, v_new, w_new


@njit(cache=True)
def _semi_implicit_euler_kernel(A, B, I, g, scalars, p, R, v, w, tau, h):
    acc = forward_acceleration_kernel(A, B, I, g, scalars, p, R, v, w, tau)
    v_new = v + h * acc[:3]
    w_new = w + h * acc[3:]
    return p + h * v_new, _exp_so3(h * w_new) @ R, v_new, w_new


def _arrays(state: PlatformState):
    return tuple(np.ascontiguousarray(x, dtype=float) for x in state)


def rk4_step(platform: Platform, state: PlatformState, t: float, dt: float, forces: Forces) -> PlatformState:
    """One RK4 (Munthe-Kaas on SO(3)) step of dt seconds from time t."""
    taus = [np.ascontiguousarray(forces(time), dtype=float) for time in (t, t + 0.5 * dt, t + dt)]
    return PlatformState(*_rk4_step_kernel(*kernel_constants(platform), *_arrays(state), *taus, float(dt)))


def semi_implicit_euler_step(
    platform: Platform, state: PlatformState, t: float, dt: float, forces: Forces
) -> PlatformState:
    """One semi-implicit Euler step: velocities first, then the pose with the new velocities."""
    tau = np.ascontiguousarray(forces(t), dtype=float)
    return PlatformState(*_semi_implicit_euler_kernel(*kernel_constants(platform), *_arrays(state), tau, float(dt)))


class PaperEulerState(NamedTuple):
    """The paper's iteration variables (Section IV): chi = [x_p; alpha, beta, gamma] and its rate."""

    position: np.ndarray
    euler: np.ndarray  # (alpha, beta, gamma), rad; R = Rz(gamma) Ry(beta) Rx(alpha)
    velocity: np.ndarray
    euler_rates: np.ndarray  # taken as the angular velocity, as the paper does

    @classmethod
    def from_state(cls, state: PlatformState) -> "PaperEulerState":
        return cls(state.position.copy(), matrix_to_euler(state.rotation), state.velocity.copy(), state.angular_velocity.copy())

    def to_state(self) -> PlatformState:
        return PlatformState(self.position, euler_to_matrix(self.euler), self.velocity, self.euler_rates)


def paper_euler_step(platform: Platform, state: PaperEulerState, t: float, dt: float, forces: Forces) -> PaperEulerState:
    """One step of the paper's scheme, eqs. (25)-(26), Euler angles as the orientation variable."""
    rotation = np.ascontiguousarray(euler_to_matrix(state.euler))  # Fig. 13, step 2
    tau = np.ascontiguousarray(forces(t), dtype=float)
    acc = forward_acceleration_kernel(
        *kernel_constants(platform),
        *(np.ascontiguousarray(x, dtype=float) for x in (state.position, rotation, state.velocity, state.euler_rates)),
        tau,
    )  # eq. (24), with w = [alpha', beta', gamma']
    linear, angular = acc[:3], acc[3:]
    return PaperEulerState(
        state.position + state.velocity * dt + 0.5 * linear * dt**2,  # eq. (26)
        state.euler + state.euler_rates * dt + 0.5 * angular * dt**2,
        state.velocity + linear * dt,  # eq. (25)
        state.euler_rates + angular * dt,
    )


class Solution(NamedTuple):
    """States at the output times: arrays with a leading time axis."""

    times: np.ndarray  # (N,) s
    position: np.ndarray  # (N, 3)
    rotation: np.ndarray  # (N, 3, 3)
    velocity: np.ndarray  # (N, 3)
    angular_velocity: np.ndarray  # (N, 3)
    acceleration: np.ndarray  # (N, 3), from eq. (24) at each output state and force
    angular_acceleration: np.ndarray  # (N, 3)


def integrate(
    platform: Platform,
    initial_state: PlatformState,
    forces: Forces,
    output_times: np.ndarray,
    dt: float = 1e-3,
    method: str = "rk4",
) -> Solution:
    """Integrate from output_times[0] with fixed steps of at most dt, landing exactly on every output
    time (a step is shortened where an output time falls inside it)."""
    if method not in INTEGRATORS:
        raise ValueError(f"unknown integrator {method!r}; choose one of {', '.join(INTEGRATORS)}")
    times = np.asarray(output_times, dtype=float)
    if times.ndim != 1 or times.size == 0 or np.any(np.diff(times) <= 0):
        raise ValueError("output_times must be a non-empty, strictly increasing 1-D array")
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    step = {"rk4": rk4_step, "semi-implicit": semi_implicit_euler_step, "paper-euler": paper_euler_step}[method]
    state = PaperEulerState.from_state(initial_state) if method == "paper-euler" else PlatformState(*_arrays(initial_state))
    records = []
    t = times[0]
    for index, t_out in enumerate(times):
        # Whole steps of dt up to the output time; a shorter last step lands on it exactly.
        n_steps = int(np.ceil((t_out - t) / dt - 1e-9)) if index else 0
        for k in range(n_steps):
            t_next = t_out if k == n_steps - 1 else t + dt
            state = step(platform, state, t, t_next - t, forces)
            t = t_next
        t = t_out
        records.append(state.to_state() if method == "paper-euler" else state)
    position, rotation, velocity, angular_velocity = (np.array(x) for x in zip(*records))
    tau = np.array([forces(time) for time in times])
    acceleration, angular_acceleration = forward_acceleration(platform, position, rotation, velocity, angular_velocity, tau)
    return Solution(times, position, rotation, velocity, angular_velocity, acceleration, angular_acceleration)


INTERPOLATIONS = ("cubic", "linear", "zoh")


def interpolated_forces(times: np.ndarray, forces: np.ndarray, kind: str = "cubic") -> Forces:
    """Leg forces between samples (times (N,) s, forces (N, 6) N) as a function of time.

    ``cubic`` (default) is a not-a-knot cubic spline: on forces sampled every 1 ms from a smooth
    motion it adds ~1e-9 mm to a 1 s round trip, where ``linear`` costs ~3e-3 mm. ``zoh`` holds each
    sample until the next (what a digital controller does). Outside the samples the end values hold.
    """
    from scipy.interpolate import CubicSpline

    times = np.asarray(times, dtype=float)
    forces = np.asarray(forces, dtype=float)
    if kind not in INTERPOLATIONS:
        raise ValueError(f"unknown interpolation {kind!r}; choose one of {', '.join(INTERPOLATIONS)}")
    if times.ndim != 1 or forces.shape != (times.size, 6) or times.size == 0:
        raise ValueError(f"expected times (N,) and forces (N, 6), got {times.shape} and {forces.shape}")
    if np.any(np.diff(times) <= 0):
        raise ValueError("sample times must strictly increase")
    if kind == "cubic" and times.size >= 2:
        spline = CubicSpline(times, forces, axis=0, bc_type="not-a-knot" if times.size >= 4 else "natural")
        return lambda t: spline(np.clip(t, times[0], times[-1]))
    if kind == "linear" and times.size >= 2:
        return lambda t: np.array([np.interp(t, times, forces[:, k]) for k in range(6)])

    def zero_order_hold(t):
        return forces[max(int(np.searchsorted(times, t + 1e-12, side="right")) - 1, 0)]

    return zero_order_hold
