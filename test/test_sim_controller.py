"""The controller core (stewart_ros.sim.controller) without ROS: hold, trajectories, setpoints, time
jumps, the checks on measured states, and computed torque.

Oracles: holding forces from virtual work (test_sim_simulation.holding_forces); the closed loop's
error against the critically damped solution e(t) = e0 (1 + w t) exp(-w t) that computed torque with
kp = w^2, kd = 2 w imposes; setpoint rates against a straight-line motion; the rest from msg_docs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.layout import SAMPLE
from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.rotations import exp_so3
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import SampledTrajectory
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.controller import (
    STATE_LENGTH_MARGIN,
    Controller,
    ControllerConfig,
    Rejected,
    prepare_trajectory,
)
from stewart_ros.sim.simulation import Simulation, SimulationConfig

import reference
from support.statics import holding_forces

PLATFORM = paper_platform()
HOME = PLATFORM.home_position
MS = 1_000_000


def at_rest(position, rotation=np.eye(3)) -> np.ndarray:
    return PlatformState.at_rest(position, rotation).packed()


def line(start, velocity, duration, count=11) -> SampledTrajectory:
    times = np.linspace(0.0, duration, count)
    positions = np.asarray(start) + np.outer(times, velocity)
    return SampledTrajectory(times, positions, np.tile(np.eye(3), (count, 1, 1)))


def test_holding_at_home_gives_the_forces_of_virtual_work():
    controller = Controller(PLATFORM)
    assert controller.update(0, at_rest(HOME))
    np.testing.assert_allclose(controller.forces, holding_forces(PLATFORM, HOME), rtol=0, atol=1e-6)
    assert controller.mode == "hold" and controller.used_feedback
    feed_forward = Controller(PLATFORM, ControllerConfig(kp=0.0, kd=0.0))
    assert feed_forward.update(0) and not feed_forward.used_feedback
    np.testing.assert_allclose(feed_forward.forces, holding_forces(PLATFORM, HOME), rtol=0, atol=1e-6)


def test_with_a_payload_set_at_run_time_the_hold_carries_it():
    controller = Controller(PLATFORM)
    assert controller.update(0, at_rest(HOME))
    controller.set_platform(PLATFORM.replace(**payload_fields(1.5, [-0.02, 0.03, 0.04])))
    assert controller.update(MS, at_rest(HOME))
    expected = reference.holding_forces(HOME, np.eye(3), reference.CONTRACT.with_payload(1.5, [-0.02, 0.03, 0.04]))
    np.testing.assert_allclose(controller.forces, expected, rtol=0, atol=1e-6)
    assert np.abs(controller.forces - holding_forces(PLATFORM, HOME)).min() > 0.1  # every leg carries some


def test_a_known_wrench_is_left_to_itself_by_the_feed_forward():
    controller = Controller(PLATFORM)
    wrench = [4.0, -3.0, 6.0, 0.2, -0.1, 0.3]
    controller.set_wrench(wrench)
    assert controller.update(0, at_rest(HOME))
    np.testing.assert_allclose(
        controller.forces, reference.holding_forces(HOME, np.eye(3), wrench=wrench), rtol=0, atol=1e-6
    )
    with pytest.raises(ValueError):
        controller.set_wrench([1.0, float("inf"), 0, 0, 0, 0])


def test_feedback_closes_an_error_as_the_critically_damped_solution():
    """Start 2 mm below the held pose, at rest: with kp = w^2 and kd = 2 w the error follows
    e0 (1 + w t) exp(-w t). A 0.1 ms control period keeps the zero-order hold's lag (~T/2) small."""
    w = 50.0
    e0 = -0.002
    simulation = Simulation(
        PLATFORM,
        SimulationConfig(physics_step=1e-4, commands_expire=False),
        PlatformState.at_rest(HOME + [0.0, 0.0, e0]),
    )
    controller = Controller(PLATFORM, ControllerConfig(kp=w * w, kd=2 * w))
    loop = ClosedLoop(simulation, controller, 100_000)
    errors, times = [], []
    for _ in range(1500):
        loop.step()
        times.append(simulation.time_ns * 1e-9)
        errors.append(simulation.state.position[2] - HOME[2])
    times, errors = np.array(times), np.array(errors)
    expected = e0 * (1 + w * times) * np.exp(-w * times)
    print(
        f"closed-loop error against the critically damped solution: max {np.abs(errors - expected).max() / abs(e0):.2%} of e0"
    )
    assert np.abs(errors - expected).max() < 0.005 * abs(e0)  # a gain 10 % off is several % of e0
    assert np.all(errors < 0)  # critically damped: no overshoot


def test_a_trajectory_waits_for_its_start_then_ends_in_a_hold():
    controller = Controller(PLATFORM, ControllerConfig(kp=0.0, kd=0.0))
    velocity = np.array([0.0, 0.0, 0.01])
    controller.set_trajectory(line(HOME, velocity, 0.5), start_ns=100 * MS)
    controller.update(50 * MS)
    assert controller.mode == "hold" and controller.pending is not None
    np.testing.assert_array_equal(controller.desired[SAMPLE.position], HOME)
    controller.update(300 * MS)
    assert controller.mode == "trajectory" and controller.pending is None
    np.testing.assert_allclose(controller.desired[SAMPLE.position], HOME + 0.2 * velocity, atol=1e-12)
    np.testing.assert_allclose(controller.desired[SAMPLE.velocity], velocity, atol=1e-12)
    controller.update(900 * MS)  # after its end: the last pose, at rest
    np.testing.assert_allclose(controller.desired[SAMPLE.position], HOME + 0.5 * velocity, atol=1e-12)
    np.testing.assert_array_equal(controller.desired[12:], np.zeros(12))


def test_the_end_of_a_trajectory_is_said_once_at_its_last_point():
    """A user watching a run learns from the log that the motion is over (msg_docs: after a
    trajectory ends the node holds its final pose)."""
    heard = []
    controller = Controller(
        PLATFORM, ControllerConfig(kp=0.0, kd=0.0), log=lambda level, text: heard.append((level, text))
    )
    controller.set_trajectory(line(HOME, [0.0, 0.0, 0.01], 0.5), start_ns=100 * MS)
    for t_ms in range(0, 600, 1):  # the motion runs from 100 ms to 600 ms
        controller.update(t_ms * MS)
    assert heard == []
    for t_ms in range(600, 800, 1):
        controller.update(t_ms * MS)
    assert heard == [("info", "trajectory complete at t = 0.600 s: holding its final pose")]
    controller.set_trajectory(line(HOME, [0.0, 0.01, 0.0], 0.2), start_ns=900 * MS)  # a new one is said again
    for t_ms in range(800, 1200, 1):
        controller.update(t_ms * MS)
    assert heard[1:] == [("info", "trajectory complete at t = 1.100 s: holding its final pose")]
    controller.set_trajectory(line(HOME, [0.0, 0.01, 0.0], 0.2), start_ns=1300 * MS)
    controller.update(1400 * MS)
    controller.update(1000 * MS)  # time went back before its end: that trajectory never completes
    controller.update(2000 * MS)
    assert [level for level, _ in heard[2:]] == ["warning"] and "jumped back" in heard[2][1]
    # A motion given as a function (stewart_ros.simulate's) ends at its duration.
    from stewart_ros.model.trajectories import PaperSectionIV
    from stewart_ros.sim.api import _SampledCallable

    heard.clear()
    controller = Controller(
        PLATFORM, ControllerConfig(kp=0.0, kd=0.0), log=lambda level, text: heard.append((level, text))
    )
    controller.pending = (_SampledCallable(PaperSectionIV(HOME)), 0)
    for t_ms in range(0, 1100, 10):
        controller.update(t_ms * MS)
    assert heard == [("info", "trajectory complete at t = 1.000 s: holding its final pose")]


def test_setpoints_on_a_straight_line_give_its_velocity():
    controller = Controller(PLATFORM, ControllerConfig(kp=0.0, kd=0.0))
    velocity = np.array([0.004, -0.002, 0.003])
    for k in range(5):
        controller.add_setpoint(k * 10 * MS, HOME + velocity * k * 0.01, np.eye(3))
    assert controller.mode == "setpoint" and controller.counts["setpoints_received"] == 5
    controller.update(45 * MS)
    np.testing.assert_allclose(controller.desired[SAMPLE.position], HOME + velocity * 0.045, atol=1e-12)
    np.testing.assert_allclose(controller.desired[SAMPLE.velocity], velocity, atol=1e-10)
    np.testing.assert_allclose(controller.desired[SAMPLE.acceleration], 0.0, atol=1e-7)
    with pytest.raises(Rejected, match="does not increase"):
        controller.add_setpoint(40 * MS, HOME, np.eye(3))
    with pytest.raises(Rejected, match="stroke limits"):
        controller.add_setpoint(60 * MS, HOME + [0.0, 0.0, 0.2], np.eye(3))
    with pytest.raises(Rejected, match="singularity"):
        controller.add_setpoint(70 * MS, HOME, exp_so3(np.array([0.0, 0.0, math.pi / 2])))
    assert controller.counts["setpoints_rejected"] == 3 and "setpoint rejected" in controller.last_error


def test_time_going_back_holds_the_pose_being_tracked_and_forgets_the_rest():
    controller = Controller(PLATFORM)
    velocity = np.array([0.0, 0.01, 0.0])
    controller.set_trajectory(line(HOME, velocity, 1.0), start_ns=0)
    controller.update(400 * MS, at_rest(HOME))
    tracked = controller.desired[SAMPLE.position].copy()
    assert not controller.time_jumped
    assert controller.update(100 * MS, at_rest(HOME))
    assert controller.time_jumped and controller.mode == "hold" and not controller.used_feedback
    np.testing.assert_allclose(controller.desired[SAMPLE.position], tracked, atol=1e-15)
    np.testing.assert_array_equal(controller.desired[12:], np.zeros(12))


def test_measured_states_the_mechanism_cannot_have_are_refused():
    controller = Controller(PLATFORM)
    controller.check_pose(HOME, np.eye(3))
    controller.check_twist(np.array([0.0, 0.0, 99.0]), np.array([990.0, 0.0, 0.0]))
    # Raised until the longest leg is half the margin beyond its limit (noise of a real measurement):
    # accepted; 20 mm higher: refused.
    heights = HOME[2] + np.arange(0.0, 0.2, 1e-4)
    longest = np.array([leg_lengths(PLATFORM, [HOME[0], HOME[1], z], np.eye(3)).max() for z in heights])
    high = np.array([HOME[0], HOME[1], heights[np.argmax(longest > PLATFORM.max_leg_length + STATE_LENGTH_MARGIN / 2)]])
    controller.check_pose(high, np.eye(3))
    with pytest.raises(Rejected, match="stroke limits"):
        controller.check_pose(high + [0.0, 0.0, 0.02], np.eye(3))
    with pytest.raises(Rejected, match="max_state_speed"):
        controller.check_twist(np.array([0.0, 101.0, 0.0]), np.zeros(3))
    with pytest.raises(Rejected, match="max_state_angular_speed"):
        controller.check_twist(np.zeros(3), np.array([0.0, 0.0, 1010.0]))
    assert controller.counts["states_rejected"] == 3


def test_an_old_measurement_is_not_used():
    controller = Controller(PLATFORM, ControllerConfig(state_timeout=0.1))
    assert controller.update(500 * MS, at_rest(HOME + [0.001, 0.0, 0.0]), measured_ns=350 * MS)
    assert not controller.used_feedback
    np.testing.assert_allclose(controller.forces, holding_forces(PLATFORM, HOME), atol=1e-6)  # feed-forward
    assert controller.update(600 * MS, at_rest(HOME + [0.001, 0.0, 0.0]), measured_ns=550 * MS)
    assert controller.used_feedback and controller.errors[0] == pytest.approx(1.0)  # mm


def test_no_finite_forces_means_nothing_to_send():
    controller = Controller(PLATFORM)
    state = at_rest(HOME)
    state[12] = 1e200  # m/s: finite, but its dynamics overflow
    assert not controller.update(0, state)
    assert controller.counts["commands_withheld"] == 1 and controller.counts["commands_published"] == 0


def test_a_path_through_a_singularity_between_good_points_is_refused():
    # 80 deg to 100 deg about z: both ends are fine, the path passes the singular 90 deg.
    rotations = np.array([exp_so3(np.array([0.0, 0.0, math.radians(a)])) for a in (80.0, 100.0)])
    with pytest.raises(Rejected, match="the path at t = "):
        prepare_trajectory(PLATFORM, [0.0, 1.0], [HOME, HOME], rotations)
    with pytest.raises(Rejected, match="point 1: leg_"):
        prepare_trajectory(PLATFORM, [0.0, 1.0], [HOME, HOME + [0.0, 0.0, 0.2]], np.tile(np.eye(3), (2, 1, 1)))
    with pytest.raises(Rejected, match="increase"):
        prepare_trajectory(PLATFORM, [0.0, 0.0], [HOME, HOME], np.tile(np.eye(3), (2, 1, 1)))
    accepted = prepare_trajectory(PLATFORM, [0.0, 1.0], [HOME, HOME + [0.0, 0.0, 0.01]], np.tile(np.eye(3), (2, 1, 1)))
    assert accepted.end_time == 1.0


def test_command_rate_judges_whole_periods_from_the_first_command():
    """A controller that waited 2 s for its first state and then gave all its commands is not behind;
    one that gives 300 of 1000 a second is, and says the rate; time going back starts over."""
    from stewart_ros.sim.controller import CommandRate

    s = 1_000_000_000
    rate = CommandRate()
    assert rate.below_half(1 * s, 0, 1000.0) is None  # no state yet: no period begins
    assert rate.below_half(int(2.2 * s), 200, 1000.0) is None  # the first period starts here
    assert rate.below_half(int(3.2 * s), 1200, 1000.0) is None  # 1000 in 1 s
    assert rate.below_half(int(4.2 * s), 1500, 1000.0) == pytest.approx(300.0)
    assert rate.below_half(int(4.5 * s), 1510, 1000.0) is None  # 0.3 s: too short to judge, dropped
    assert rate.below_half(int(5.5 * s), 2500, 1000.0) is None
    assert rate.below_half(1 * s, 2600, 1000.0) is None  # time went back: a new start
    assert rate.below_half(2 * s, 2700, 1000.0) == pytest.approx(100.0)
    assert rate.below_half(3 * s, 2800, None) is None  # no rate due known (no state period yet)
