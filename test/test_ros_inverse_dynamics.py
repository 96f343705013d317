"""The inverse_dynamics node over real DDS, against the contract of msg_docs/README.md.

In this process: the node answering states it is given (trigger state), and a closed loop of
SimulatorNode and InverseDynamicsNode in one executor. As processes: use_sim_time with the
simulator's /clock, feed-forward forces equal to the offline `stewart-ros inverse`, --help, bad
parameters, SIGINT/SIGTERM.
"""

from __future__ import annotations

import signal

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros import csv_io
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV, QuinticMove
from stewart_ros.ros import conversions
from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode
from stewart_ros.ros.simulator_node import SimulatorNode

from ros_helpers import (
    BIN,
    COMMANDS,
    DEEP,
    LATCHED,
    NEGATIVE_MASS,
    PROMPT_EXIT_S,
    STARTUP_TIMEOUT,
    TopicLog,
    assert_help_lists,
    assert_refused_at_start,
    pose_arrays,
    run_command,
    stamp_ns,
    startup_runs,
    static_forces,
    wait_for_graph,
    wait_for_status,
    wait_until,
    warm_numba_cache,
)

MS = 1_000_000  # ns
STATUS = "inverse_dynamics: controller"
CONTRACT_PARAMETERS = (
    "platform_file",
    "trigger",
    "state_topic",
    "rate",
    "kp",
    "kd",
    "hold_position",
    "hold_orientation",
    "setpoint_window",
    "state_timeout",
    "max_state_speed",
    "max_state_angular_speed",
    "base_frame",
)


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()  # node processes then load the dynamics instead of compiling it in a callback


def overrides(**parameters) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in parameters.items()]


def state_messages(position, quaternion_xyzw, stamp: int):
    pose = conversions.pose_stamped(position, conversions.quaternion_xyzw_to_matrix(quaternion_xyzw), stamp, "base")
    twist = conversions.twist_stamped(np.zeros(3), np.zeros(3), stamp, "base")
    return pose, twist


# -- in this process ---------------------------------------------------------------------------------


def test_in_process_answers_each_state_stamp_once_with_the_holding_forces(ros, platform):
    """trigger state: one leg_forces per new state stamp (pose and twist alike); a re-sent stamp is
    not answered again. At rest at the held pose the command is the static forces there."""
    node = InverseDynamicsNode(
        context=ros.context, parameter_overrides=overrides(trigger="state", state_topic="pose_twist")
    )
    probe = ros.node("state_source")
    forces = TopicLog(probe, Float64MultiArray, "leg_forces", COMMANDS)
    desired = TopicLog(probe, PoseStamped, "platform/desired_pose")
    pose_publisher = probe.create_publisher(PoseStamped, "platform/pose", 10)
    twist_publisher = probe.create_publisher(TwistStamped, "platform/twist", 10)
    ros.add(node, probe)
    ros.wait_until(
        lambda: (
            pose_publisher.get_subscription_count()
            and twist_publisher.get_subscription_count()
            and probe.count_publishers("leg_forces")
        ),
        STARTUP_TIMEOUT,
        "the node's subscriptions",
    )

    def send(stamp: int) -> None:
        pose, twist = state_messages(platform.home_position, [0, 0, 0, 1], stamp)
        pose_publisher.publish(pose)
        twist_publisher.publish(twist)

    send(1000 * MS)
    first = forces.wait_for(what="the answer to the first state")
    np.testing.assert_allclose(first.data, static_forces(platform, platform.home_position), rtol=0, atol=1e-9)
    held = desired.wait_for(what="the desired pose of the first command")
    assert stamp_ns(held.header.stamp) == 1000 * MS  # trigger state: the node's time is the state stamp
    np.testing.assert_array_equal(pose_arrays(held)[0], platform.home_position)

    send(1000 * MS)  # re-sent: no second answer
    send(1001 * MS)
    desired.wait_for(lambda m: stamp_ns(m.header.stamp) == 1001 * MS, what="the answer to the next stamp")
    forces.wait_count(2)
    assert len(forces) == 2, [list(m.data) for m in forces.snapshot()]
    assert [stamp_ns(m.header.stamp) for m in desired.snapshot()] == [1000 * MS, 1001 * MS]

    # A payload set at run time (ros2 param set inverse_dynamics payload ...): the hold carries it.
    import reference

    (result,) = node.set_parameters(overrides(payload=[1.5, -0.02, 0.03, 0.04]))
    assert result.successful, result.reason
    send(1002 * MS)
    forces.wait_count(3)
    loaded = reference.holding_forces(
        platform.home_position, np.eye(3), reference.CONTRACT.with_payload(1.5, [-0.02, 0.03, 0.04])
    )
    np.testing.assert_allclose(forces.snapshot()[2].data, loaded, rtol=0, atol=1e-6)
    # And a known wrench as feed-forward: the legs carry what the wrench does not.
    wrench = [4.0, -3.0, 6.0, 0.2, -0.1, 0.3]
    (result,) = node.set_parameters(overrides(feedforward_wrench=wrench))
    assert result.successful, result.reason
    send(1003 * MS)
    forces.wait_count(4)
    both = reference.holding_forces(
        platform.home_position, np.eye(3), reference.CONTRACT.with_payload(1.5, [-0.02, 0.03, 0.04]), wrench=wrench
    )
    np.testing.assert_allclose(forces.snapshot()[3].data, both, rtol=0, atol=1e-6)


def test_in_process_closed_loop_follows_a_trajectory(ros, platform):
    """SimulatorNode (lockstep) and InverseDynamicsNode (trigger state) in one executor, with a
    trajectory published from the test: the platform arrives where the trajectory ends."""
    home = platform.home_position
    target = home + np.array([0.0, 0.0, 0.005])
    simulator = SimulatorNode(context=ros.context, parameter_overrides=overrides(mode="lockstep"))
    controller = InverseDynamicsNode(context=ros.context, parameter_overrides=overrides(trigger="state"))
    probe = ros.node("planner")
    poses = TopicLog(probe, PoseStamped, "platform/pose")
    trajectory_publisher = probe.create_publisher(MultiDOFJointTrajectory, "platform/trajectory", LATCHED)
    ros.add(simulator, controller, probe)
    # The loop starts by itself (the simulator re-sends its first state until answered) and holds home.
    poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= 50 * MS, STARTUP_TIMEOUT, what="the loop running")

    times = np.arange(201) * 1e-3
    move = QuinticMove(home, np.eye(3), target, np.eye(3), 0.2)(times)
    trajectory_publisher.publish(conversions.trajectory_message(np.arange(201) * MS, move))  # zero stamp: now
    start = len(poses)
    moving = poses.wait_for(lambda m: m.pose.position.z > home[2] + 1e-4, 30.0, start, what="the move starting")
    end = stamp_ns(moving.header.stamp) + 400 * MS
    arrived = poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= end, 60.0, start, what="the move done")
    position, quaternion = pose_arrays(arrived)
    assert np.abs(position - target).max() < 1e-5, position - target  # computed torque: well below 0.01 mm
    np.testing.assert_allclose(quaternion, [0, 0, 0, 1], atol=1e-6)
    assert controller.controller.counts["trajectories_received"] == 1


# -- processes: use_sim_time ---------------------------------------------------------------------------


def test_use_sim_time_stamps_follow_the_simulation_clock(ros, processes):
    """inverse_dynamics with use_sim_time and trigger timer against a realtime simulator: what it
    publishes is stamped with simulation time, close to the simulator's /clock."""
    probe = ros.node("clock_watch")
    clock = TopicLog(probe, Clock, "/clock")
    desired = TopicLog(probe, PoseStamped, "platform/desired_pose")
    ros.add(probe)
    processes.start("simulator", {"mode": "realtime", "publish_clock": True})
    processes.start("inverse_dynamics", {"use_sim_time": True, "trigger": "timer"})
    desired.wait_for(timeout=STARTUP_TIMEOUT, what="a first desired pose")
    clock.wait_count(100, timeout=STARTUP_TIMEOUT)  # both subscriptions of this process are flowing
    start = len(desired)
    desired.wait_count(start + 300, timeout=60.0)

    clock_messages = clock.snapshot()
    clock_values = np.array([stamp_ns(m.clock) for m in clock_messages])
    clock_sent = np.array(clock.sent[: len(clock_values)])
    messages, sent = desired.snapshot(start)[:300], np.array(desired.sent[start : start + 300])
    stamps = np.array([stamp_ns(m.header.stamp) for m in messages])
    assert stamps.max() < 3600e9, "stamps are not simulation time (which starts at 0 with the simulator)"
    assert np.all(np.diff(stamps) >= 0)
    # rclpy's sim time is the latest /clock message: every stamp is a clock value of the simulator,
    # a whole number of its 1 ms physics steps (a wall or steady clock would not be).
    assert np.all(stamps % MS == 0), stamps[stamps % MS != 0][:5]
    # (Not every stamp is a /clock message seen here: /clock has depth 10, and on a loaded machine this
    # process misses stretches of the 1 kHz stream.)
    # Each stamp against the /clock the simulator had sent when the controller sent the pose (both by
    # their source timestamps, so that this process's own lag does not count): the controller's clock
    # behind the simulator's, negative.
    index = np.searchsorted(clock_sent, sent, side="right") - 1
    lag = (stamps[index >= 0] - clock_values[index[index >= 0]]) * 1e-9
    assert lag.size >= 250, f"{lag.size} of 300 desired poses sent after a /clock seen here"
    print(
        f"use_sim_time: {len(stamps)} desired_pose stamps, all on the simulator's clock; off the /clock the "
        f"simulator had sent by median {np.median(lag) * 1e3:.1f} ms, max {np.abs(lag).max() * 1e3:.1f} ms"
    )
    assert np.abs(lag).max() < 2.0, lag  # s of simulation time: close to the clock


def test_trajectory_publisher_on_sim_time_stamps_from_the_first_clock(ros, processes):
    """trajectory_publisher with use_sim_time and a start delay: its trajectory is stamped on the
    simulation clock it gets, not on the 0 its clock reads before the first /clock (a motion that
    would start in the simulation's past)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    probe = ros.node("trajectory_clock")
    trajectories = TopicLog(probe, MultiDOFJointTrajectory, "platform/trajectory", LATCHED)
    clock = probe.create_publisher(Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ros.add(probe)
    publisher = processes.start(
        "trajectory_publisher",
        {"trajectory": "section4", "use_sim_time": True, "stamp_zero": False, "start_delay": 1.0},
    )
    now_ns = 5_000_000_000
    wait_until(
        lambda: clock.get_subscription_count() > 0 or not publisher.running(),
        STARTUP_TIMEOUT,
        "the publisher on /clock",
    )

    def tick():
        clock.publish(Clock(clock=Time(sec=now_ns // 1_000_000_000, nanosec=now_ns % 1_000_000_000)))
        return len(trajectories) > 0

    wait_until(tick, STARTUP_TIMEOUT, "the trajectory", interval=0.05)
    stamp = stamp_ns(trajectories.snapshot()[0].header.stamp)
    assert stamp == now_ns + 1_000_000_000, stamp  # the clock it got, plus start_delay


# -- processes: offline and online agree -----------------------------------------------------------


def test_feed_forward_forces_equal_the_offline_cli(ros, processes, tmp_path, platform):
    """Feed-forward (kp = kd = 0, trigger state, lockstep): the leg forces published at each sample
    time equal `stewart-ros inverse` on a CSV of the same trajectory samples."""
    count = 1001  # samples at 0, 1, ..., 1000 ms
    times_ns = np.arange(count) * MS
    times = times_ns * 1e-9
    sample = PaperSectionIV(platform.home_position)(times)

    probe = ros.node("planner")
    forces = TopicLog(probe, Float64MultiArray, "leg_forces", DEEP)
    joints = TopicLog(probe, JointState, "joint_states")
    diagnostics = TopicLog(probe, DiagnosticArray, "/diagnostics")
    trajectory_publisher = probe.create_publisher(MultiDOFJointTrajectory, "platform/trajectory", LATCHED)
    ros.add(probe)
    processes.start("simulator", {"mode": "lockstep"})
    processes.start("inverse_dynamics", {"trigger": "state", "kp": 0.0, "kd": 0.0, "wait_for_trajectory": True})
    wait_for_graph(
        probe,
        lambda n: (
            n.count_publishers("leg_forces")
            and n.count_subscribers("leg_forces")
            and trajectory_publisher.get_subscription_count()
        ),
        "the simulator and the node",
        processes,
    )
    joints.wait_for(timeout=STARTUP_TIMEOUT, what="the simulator's first state")
    # The node has spun for a second (its first diagnostics): it has found the simulator by now,
    # so its first command is not lost before the simulator's subscription matches it.
    wait_for_status(diagnostics, STATUS, lambda s: True, timeout=STARTUP_TIMEOUT)
    assert len(forces) == 0  # wait_for_trajectory: nothing before the motion

    trajectory_publisher.publish(conversions.trajectory_message(times_ns, sample))  # zero stamp: start now (t = 0)
    forces.wait_count(count + 1, timeout=120.0)  # 0 .. 1000 ms, and the hold after the end
    joints.wait_for(lambda m: stamp_ns(m.header.stamp) >= (count + 1) * MS, timeout=30.0, what="the last state")
    online = np.array([m.data for m in forces.snapshot()[: count + 1]])

    trajectory_csv, forces_csv = tmp_path / "trajectory.csv", tmp_path / "forces.csv"
    csv_io.write_columns(trajectory_csv, csv_io.trajectory_columns(times, sample))
    code, out, err, _ = run_command([BIN / "stewart-ros", "inverse", trajectory_csv, "-o", forces_csv])
    assert code == 0, err
    offline_times, offline = csv_io.read_forces(forces_csv)
    np.testing.assert_array_equal(offline_times, times)

    # The k-th command answers the state at k ms; the trajectory's last point (1000 ms) is where the
    # node already holds the end pose at rest, while the formula still has the end's deceleration.
    difference = np.abs(online[: count - 1] - offline[: count - 1]).max()
    print(f"feed-forward online vs offline: max |difference| {difference:.3e} N over {count - 1} samples")
    assert difference <= 1e-9, difference
    end = sample.position[-1], sample.rotation[-1]
    np.testing.assert_allclose(online[count - 1], static_forces(platform, *end), rtol=0, atol=1e-9)
    np.testing.assert_allclose(online[count], static_forces(platform, *end), rtol=0, atol=1e-9)
    # The simulator applied exactly these forces over the step after each sample time.
    applied = {stamp_ns(m.header.stamp): np.array(m.effort) for m in joints.snapshot()}
    for k in (0, 1, 500, count - 2):
        np.testing.assert_array_equal(applied[(k + 1) * MS], online[k])


# -- processes: command line ---------------------------------------------------------------------------

BAD_PARAMETERS = {
    "trigger:=bogus": "trigger",
    "kp:=-1.0": "kp",
    NEGATIVE_MASS: "platform_mass",
}


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    """--help and every bad parameter, run all at once (each is a ~1 s process start)."""
    return startup_runs("inverse_dynamics", BAD_PARAMETERS, tmp_path_factory.mktemp("platform"))


def test_help_lists_the_parameters(quick_runs):
    assert_help_lists(quick_runs["--help"], "inverse_dynamics", CONTRACT_PARAMETERS)


@pytest.mark.parametrize("argument", BAD_PARAMETERS)
def test_bad_parameter_exits_2_naming_it(quick_runs, argument):
    assert_refused_at_start(quick_runs[argument], BAD_PARAMETERS[argument])


# -- processes: signals ---------------------------------------------------------------------------------


def _start_in_namespaces(ros, processes, tags, parameters):
    probe = ros.node("signal_probe")
    logs = {tag: TopicLog(probe, Float64MultiArray, f"/{tag}/leg_forces", COMMANDS) for tag in tags}
    ros.add(probe)
    started = {
        tag: processes.start(
            "inverse_dynamics", parameters, ["-r", f"__ns:=/{tag}"], executable=BIN / "inverse_dynamics", tag=tag
        )
        for tag in tags
    }
    for tag in tags:
        wait_for_graph(
            probe,
            lambda n, t=tag: (
                n.count_publishers(f"/{t}/leg_forces") >= 1 and n.count_subscribers(f"/{t}/platform/trajectory") >= 1
            ),
            f"inverse_dynamics /{tag}",
            processes,
        )
    return started, logs


def test_sigint_and_sigterm_exit_0_promptly(ros, processes):
    # trigger timer: publishing at 1 kHz when the signal comes (with no simulator, trigger state would
    # have nothing to answer).
    started, logs = _start_in_namespaces(ros, processes, ("sigint", "sigterm"), {"trigger": "timer"})
    for log in logs.values():
        log.wait_count(100, timeout=STARTUP_TIMEOUT)
    results = {
        tag: started[tag].signal_and_wait(sig) for tag, sig in (("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM))
    }
    print(f"inverse_dynamics shutdown: {results}")
    for tag, (code, seconds) in results.items():
        assert code == 0, f"{tag}: exit {code}\n{started[tag].describe()}"
        assert seconds <= PROMPT_EXIT_S, f"{tag}: {seconds:.2f} s"
        assert "Traceback" not in started[tag].output(), started[tag].describe()


def test_sigterm_while_publishing_exits_0(ros, processes):
    """SIGTERM while the node is busy publishing (timer at 20 kHz: nearly always inside a callback)
    must still exit 0. (rclpy's handler shuts the context down at once, under the running callback,
    whose publish then raises: a node that takes that for a failure exits 1 nearly every time here.)"""
    tags = ("busy1", "busy2")
    started, logs = _start_in_namespaces(ros, processes, tags, {"trigger": "timer", "rate": 20000.0})
    for tag in tags:
        logs[tag].wait_for(timeout=STARTUP_TIMEOUT, what=f"/{tag} publishing")
    results = {tag: started[tag].signal_and_wait(signal.SIGTERM) for tag in tags}
    print(f"inverse_dynamics SIGTERM while publishing: {results}")
    for tag, (code, seconds) in results.items():
        assert code == 0 and seconds <= 5.0, f"{tag}: exit {code} after {seconds:.2f} s\n{started[tag].describe()}"
