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

from typing import Any, Callable, NamedTuple

import numpy as np

from stewart_ros.model.dynamics import acceleration_into, forward_acceleration, packed_constants, unpack_state
from stewart_ros.model.jit import njit
from stewart_ros.model.layout import STATE_SIZE, no_loads
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import euler_to_matrix, exp_so3_times, matrix_to_euler
from stewart_ros.model.state import PlatformState, state_views

INTEGRATORS = ("rk4", "semi-implicit", "paper-euler")


Forces = Callable[[float], np.ndarray]


@njit
def _dexp_inv_into(theta, w, out):
    """out <- the inverse of the right-trivialised differential of exp on so(3) applied to w, to the
    order RK4 needs: w - theta x w / 2 + theta x (theta x w) / 12."""
    t0, t1, t2 = theta[0], theta[1], theta[2]
    c0, c1, c2 = t1 * w[2] - t2 * w[1], t2 * w[0] - t0 * w[2], t0 * w[1] - t1 * w[0]
    out[0] = w[0] - 0.5 * c0 + (t1 * c2 - t2 * c1) / 12.0
    out[1] = w[1] - 0.5 * c1 + (t2 * c0 - t0 * c2) / 12.0
    out[2] = w[2] - 0.5 * c2 + (t0 * c1 - t1 * c0) / 12.0


@njit
def rk4_into(constants, loads, x, tau0, tau_half, tau1, h, out):
    """out <- one RK4 step of h seconds from the packed state x (layout.STATE) of the platform of
    ``constants`` under ``loads`` (layout.PLATFORM, layout.LOADS; the loads held over the step), with
    the leg forces tau0 at its start, tau_half at its middle and tau1 at its end. Stages k = 1..4 evaluate eq. (24) at
    p + c dp_(k-1), exp(c theta_(k-1)) R, v + c dv_(k-1), w + c dw_(k-1) (c = 0, h/2, h/2, h), with
    theta_k = dexp^-1(c theta_(k-1), w_k)."""
    p, R, v, w = unpack_state(x)
    M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
    acc = np.empty((4, 6))  # [a; w'] of each stage
    rate = np.empty((4, 3))  # dp/dt of each stage: its velocity
    turn = np.empty((4, 3))  # d theta / dt of each stage
    ps, vs, ws, th = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    Rs = np.empty((3, 3))
    acceleration_into(constants, loads, p, R, v, w, tau0, M, C, G, J, acc[0])
    for a in range(3):
        rate[0, a] = v[a]
        turn[0, a] = w[a]
    for k in range(1, 4):
        c = h if k == 3 else 0.5 * h
        for a in range(3):
            th[a] = c * turn[k - 1, a]
            ps[a] = p[a] + c * rate[k - 1, a]
            vs[a] = v[a] + c * acc[k - 1, a]
            ws[a] = w[a] + c * acc[k - 1, 3 + a]
        exp_so3_times(th[0], th[1], th[2], R, Rs)
        acceleration_into(constants, loads, ps, Rs, vs, ws, tau1 if k == 3 else tau_half, M, C, G, J, acc[k])
        for a in range(3):
            rate[k, a] = vs[a]
        _dexp_inv_into(th, ws, turn[k])
    p_new, R_new, v_new, w_new = unpack_state(out)
    sixth = h / 6.0
    for a in range(3):
        p_new[a] = p[a] + sixth * (rate[0, a] + 2.0 * rate[1, a] + 2.0 * rate[2, a] + rate[3, a])
        v_new[a] = v[a] + sixth * (acc[0, a] + 2.0 * acc[1, a] + 2.0 * acc[2, a] + acc[3, a])
        w_new[a] = w[a] + sixth * (acc[0, 3 + a] + 2.0 * acc[1, 3 + a] + 2.0 * acc[2, 3 + a] + acc[3, 3 + a])
        th[a] = sixth * (turn[0, a] + 2.0 * turn[1, a] + 2.0 * turn[2, a] + turn[3, a])
    exp_so3_times(th[0], th[1], th[2], R, R_new)


@njit
def semi_implicit_euler_into(constants, loads, x, tau, h, out):
    """out <- one semi-implicit Euler step from the packed state x (as rk4_into): velocities first,
    then the pose with the new velocities."""
    p, R, v, w = unpack_state(x)
    acc = np.empty(6)
    acceleration_into(
        constants, loads, p, R, v, w, tau, np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6)), acc
    )
    p_new, R_new, v_new, w_new = unpack_state(out)
    for a in range(3):
        v_new[a] = v[a] + h * acc[a]
        w_new[a] = w[a] + h * acc[3 + a]
        p_new[a] = p[a] + h * v_new[a]
    exp_so3_times(h * w_new[0], h * w_new[1], h * w_new[2], R, R_new)


# The loads of the steps below: none (never written; the kernels only read their loads).
_NO_LOADS = no_loads()


def rk4_step(platform: Platform, state: PlatformState, t: float, dt: float, forces: Forces) -> PlatformState:
    """One RK4 (Munthe-Kaas on SO(3)) step of dt seconds from time t."""
    taus = np.empty((3, 6))
    taus[0], taus[1], taus[2] = forces(t), forces(t + 0.5 * dt), forces(t + dt)
    out = np.empty(STATE_SIZE)
    rk4_into(packed_constants(platform), _NO_LOADS, state.packed(), taus[0], taus[1], taus[2], float(dt), out)
    return state_views(out)


def semi_implicit_euler_step(
    platform: Platform, state: PlatformState, t: float, dt: float, forces: Forces
) -> PlatformState:
    """One semi-implicit Euler step: velocities first, then the pose with the new velocities."""
    out = np.empty(STATE_SIZE)
    semi_implicit_euler_into(
        packed_constants(platform), _NO_LOADS, state.packed(), np.asarray(forces(t), dtype=float), float(dt), out
    )
    return state_views(out)


class PaperEulerState(NamedTuple):
    """The paper's iteration variables (Section IV): chi = [x_p; alpha, beta, gamma] and its rate."""

    position: np.ndarray
    euler: np.ndarray  # (alpha, beta, gamma), rad; R = Rz(gamma) Ry(beta) Rx(alpha)
    velocity: np.ndarray
    euler_rates: np.ndarray  # taken as the angular velocity, as the paper does

    @classmethod
    def from_state(cls, state: PlatformState) -> "PaperEulerState":
        return cls(
            state.position.copy(), matrix_to_euler(state.rotation), state.velocity.copy(), state.angular_velocity.copy()
        )

    def to_state(self) -> PlatformState:
        return PlatformState(self.position, euler_to_matrix(self.euler), self.velocity, self.euler_rates)


def paper_euler_step(
    platform: Platform, state: PaperEulerState, t: float, dt: float, forces: Forces
) -> PaperEulerState:
    """One step of the paper's scheme, eqs. (25)-(26), Euler angles as the orientation variable."""
    rotation = np.ascontiguousarray(euler_to_matrix(state.euler))  # Fig. 13, step 2
    # eq. (24), with w = [alpha', beta', gamma']
    linear, angular = forward_acceleration(
        platform, state.position, rotation, state.velocity, state.euler_rates, forces(t)
    )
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
    # The paper's Euler scheme steps a state of its own (PaperEulerState), the others a PlatformState.
    step: Callable[..., Any] = rk4_step
    if method == "semi-implicit":
        step = semi_implicit_euler_step
    elif method == "paper-euler":
        step = paper_euler_step
    state: Any = (
        PaperEulerState.from_state(initial_state)
        if method == "paper-euler"
        else PlatformState(*(np.asarray(x, dtype=float) for x in initial_state))
    )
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
    acceleration, angular_acceleration = forward_acceleration(
        platform, position, rotation, velocity, angular_velocity, tau
    )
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
