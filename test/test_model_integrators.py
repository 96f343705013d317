"""The fixed-step integrators (stewart_ros.model.integrators): accuracy on the paper's Section IV
round trip, order of convergence against an independent high-accuracy reference (scipy's DOP853 on
a unit-quaternion state), orthonormality of the rotation, the paper's Euler scheme, and landing on
output times."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from stewart_ros.model.dynamics import forward_acceleration, inverse_dynamics
from stewart_ros.model.integrators import integrate, rk4_step, semi_implicit_euler_step
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, QuinticMove

PLATFORM = paper_platform()
HOME = PLATFORM.home_position
SECTION_IV = PaperSectionIV(HOME)


def section_iv_forces(t):
    """The inverse-dynamics forces of the Section IV motion at exactly the time asked for (so RK4's
    stages see the forces at t, t + dt/2 and t + dt)."""
    return inverse_dynamics(PLATFORM, *SECTION_IV(t))


def initial_state(trajectory, t=0.0):
    s = trajectory(t)
    return PlatformState(s.position, s.rotation, s.velocity, s.angular_velocity)


def angle_between(R1, R2):
    """Rotation angle between two rotation matrices (scipy, not the model's rotations module)."""
    return Rotation.from_matrix(np.swapaxes(R1, -1, -2) @ R2).magnitude()


def pose_errors(solution, trajectory):
    reference = trajectory(solution.times)
    position = np.linalg.norm(solution.position - reference.position, axis=-1)
    return position, angle_between(solution.rotation, reference.rotation)


@pytest.fixture(scope="module")
def section_iv_rk4():
    times = np.linspace(0.0, 1.0, 101)
    return integrate(PLATFORM, initial_state(SECTION_IV), section_iv_forces, times, dt=1e-3, method="rk4")


def test_rk4_reproduces_the_section_iv_motion_from_its_inverse_dynamics_forces(section_iv_rk4):
    position, angle = pose_errors(section_iv_rk4, SECTION_IV)
    print(
        f"Section IV round trip, RK4 at 1 ms: max position error {position.max() * 1e3:.2e} mm, "
        f"max angle error {np.degrees(angle.max()):.2e} deg"
    )
    assert position.max() <= 1e-7  # 1e-4 mm
    assert np.degrees(angle.max()) <= 1e-4
    # The motion is the paper's: 30 mm up and 10 degrees about x at t = 1 s.
    assert_allclose(section_iv_rk4.position[-1], HOME + [0, 0, 0.030], atol=1e-9)
    assert_allclose(Rotation.from_matrix(section_iv_rk4.rotation[-1]).as_rotvec(), [np.pi / 18, 0, 0], atol=1e-8)


def test_paper_euler_scheme_drifts_on_the_section_iv_round_trip(section_iv_rk4):
    times = section_iv_rk4.times
    solution = integrate(PLATFORM, initial_state(SECTION_IV), section_iv_forces, times, dt=1e-3, method="paper-euler")
    position, angle = pose_errors(solution, SECTION_IV)
    rk4_position, rk4_angle = pose_errors(section_iv_rk4, SECTION_IV)
    print(
        f"Section IV round trip, paper's Euler at 1 ms: max position error {position.max() * 1e3:.3f} mm, "
        f"max angle error {np.degrees(angle.max()):.3f} deg"
    )
    assert np.all(np.isfinite(position)) and np.all(np.isfinite(angle))
    assert position.max() > 10 * rk4_position.max() and angle.max() > 10 * rk4_angle.max()
    assert 0.1e-3 <= position.max() <= 2e-3
    assert 0.5 <= np.degrees(angle.max()) <= 5.0


# -- order of convergence ------------------------------------------------------------------------

# A smooth force: the static forces at home plus slow sinusoids, different in every leg.
STATIC = inverse_dynamics(PLATFORM, HOME, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
PHASES = np.arange(6) * 1.1


def smooth_forces(t):
    return STATIC + 0.3 * np.sin(2 * np.pi * 1.5 * t + PHASES)


START = PlatformState(
    HOME + np.array([0.002, -0.001, 0.003]),
    Rotation.from_rotvec([0.02, -0.03, 0.05]).as_matrix(),
    np.array([0.01, 0.02, -0.01]),
    np.array([0.1, -0.2, 0.15]),
)
DURATION = 0.3


@pytest.fixture(scope="module")
def reference_end_state():
    """The end state from scipy's DOP853 at rtol 1e-13 on (p, unit quaternion, v, w), with
    q' = (1/2) [0, w] * q for the base-frame angular velocity: independent of the model's RKMK."""

    def rhs(t, y):
        p, q, v, w = y[:3], y[3:7], y[7:10], y[10:13]
        R = Rotation.from_quat(q, scalar_first=True).as_matrix()  # normalises q
        a, alpha = forward_acceleration(PLATFORM, p, R, v, w, smooth_forces(t))
        qw, qv = q[0], q[1:]
        q_dot = 0.5 * np.concatenate([[-w @ qv], qw * w + np.cross(w, qv)])
        return np.concatenate([v, q_dot, a, alpha])

    q0 = Rotation.from_matrix(START.rotation).as_quat(scalar_first=True)
    y0 = np.concatenate([START.position, q0, START.velocity, START.angular_velocity])
    result = solve_ivp(rhs, (0.0, DURATION), y0, method="DOP853", rtol=1e-13, atol=1e-15)
    assert result.success
    y = result.y[:, -1]
    return y[:3], Rotation.from_quat(y[3:7], scalar_first=True).as_matrix(), y[7:10], y[10:13]


def end_error(method, dt, reference):
    solution = integrate(PLATFORM, START, smooth_forces, np.array([0.0, DURATION]), dt=dt, method=method)
    p, R, v, w = reference
    # Position (m) and attitude (rad) errors, scaled together: both are ~1e-1 of the motion's size.
    return np.linalg.norm(solution.position[-1] - p) + 0.1 * angle_between(solution.rotation[-1], R)


def test_rk4_is_fourth_order(reference_end_state):
    errors = [end_error("rk4", dt, reference_end_state) for dt in (0.02, 0.01, 0.005)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    print(
        f"RK4 end errors at dt = 20, 10, 5 ms: {errors[0]:.2e}, {errors[1]:.2e}, {errors[2]:.2e}; ratios {ratios[0]:.1f}, {ratios[1]:.1f}"
    )
    assert errors[2] > 1e-13  # still above the reference's own error
    for ratio in ratios:
        assert 13 < ratio < 19  # 2^4 = 16


def test_semi_implicit_euler_is_first_order(reference_end_state):
    errors = [end_error("semi-implicit", dt, reference_end_state) for dt in (0.002, 0.001, 0.0005)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    print(
        f"semi-implicit Euler end errors at dt = 2, 1, 0.5 ms: {errors[0]:.2e}, {errors[1]:.2e}, {errors[2]:.2e}; ratios {ratios[0]:.2f}, {ratios[1]:.2f}"
    )
    for ratio in ratios:
        assert 1.8 < ratio < 2.2


@pytest.mark.parametrize("step", [rk4_step, semi_implicit_euler_step], ids=["rk4", "semi-implicit"])
def test_rotation_stays_orthonormal(step):
    # 1000 steps of a 20-degree turn about a skew axis, driven by its inverse-dynamics forces (an
    # open-loop force on its own would let the unstable platform run away).
    end = Rotation.from_rotvec(np.radians(20) * np.array([1.0, 1.0, 1.0]) / np.sqrt(3)).as_matrix()
    move = QuinticMove(HOME, np.eye(3), HOME + [0.005, -0.005, 0.01], end, duration=1.0)
    state = initial_state(move)
    for k in range(1000):
        state = step(PLATFORM, state, k * 1e-3, 1e-3, lambda t: inverse_dynamics(PLATFORM, *move(t)))
    R = state.rotation
    assert state.is_finite()
    assert angle_between(R, np.eye(3)) > np.radians(15)  # it did turn
    assert np.abs(R.T @ R - np.eye(3)).max() <= 1e-12
    assert abs(np.linalg.det(R) - 1) <= 1e-12


# -- output times --------------------------------------------------------------------------------


def test_integrate_lands_exactly_on_output_times_that_are_not_multiples_of_dt():
    times = np.array([0.0, 0.0123, 0.05, 0.0571, 0.1003])
    dt = 0.01
    solution = integrate(PLATFORM, initial_state(SECTION_IV), section_iv_forces, times, dt=dt, method="rk4")
    assert_array_equal(solution.times, times)
    # The states are those of the motion at those times (a state at a neighbouring multiple of dt
    # would be off by ~v * 1 ms ~ 1e-5 m).
    position, angle = pose_errors(solution, SECTION_IV)
    assert position.max() < 1e-9 and angle.max() < 1e-8
    # And they are what stepping by hand gives: steps of dt, shortened to land on each output time.
    state, t = initial_state(SECTION_IV), 0.0
    for index, t_out in enumerate(times[1:], start=1):
        while t_out - t > 1e-12:
            h = min(dt, t_out - t)
            state = rk4_step(PLATFORM, state, t, h, section_iv_forces)
            t = t_out if h == t_out - t else t + h
        assert_allclose(solution.position[index], state.position, rtol=0, atol=1e-14)
        assert_allclose(solution.rotation[index], state.rotation, rtol=0, atol=1e-14)
        assert_allclose(solution.velocity[index], state.velocity, rtol=0, atol=1e-14)
    # The reported accelerations are the trajectory's.
    reference = SECTION_IV(times)
    assert_allclose(solution.acceleration, reference.acceleration, atol=1e-6)
    assert_allclose(solution.angular_acceleration, reference.angular_acceleration, atol=1e-5)
