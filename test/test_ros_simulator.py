"""The simulator node over real DDS, against the contract of msg_docs/README.md.

In this process (SimulatorNode on a test context, spun in an executor thread): lockstep stepping,
the ~/reset service, stroke limits, stale commands under both timeout policies, rejected commands.
As its own process: parameters from a --params-file, --help, bad parameters, SIGINT/SIGTERM.
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import paper_platform
from stewart_ros.ros.simulator_node import SimulatorNode

from ros_helpers import (
    BIN,
    COMMANDS,
    NEGATIVE_MASS,
    PROMPT_EXIT_S,
    STARTUP_TIMEOUT,
    WARN,
    RosSession,
    TopicLog,
    assert_help_lists,
    assert_refused_at_start,
    child_environment,
    pose_arrays,
    stamp_ns,
    startup_runs,
    static_forces,
    statuses,
    wait_for_graph,
    wait_for_status,
    wait_until,
    warm_numba_cache,
)

STATUS = "simulator: state"
MS = 1_000_000  # ns
# The parameters of the simulator in the contract (msg_docs/README.md).
CONTRACT_PARAMETERS = (
    "platform_file",
    "initial_position",
    "initial_orientation",
    "mode",
    "physics_step",
    "integrator",
    "control_period",
    "publish_rate",
    "real_time_factor",
    "command_timeout",
    "timeout_policy",
    "force_limit_policy",
    "publish_clock",
    "lockstep_resend_period",
    "base_frame",
    "platform_frame",
)


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()  # node processes then load the dynamics instead of compiling it in a callback


class SimulatorProbe:
    """The other side of the simulator's topics: records its state and diagnostics, sends leg_forces."""

    def __init__(self, ros: RosSession, namespace: str | None = None):
        self.ros = ros
        self.node = ros.node("simulator_probe", **({"namespace": namespace} if namespace else {}))
        self.joints = TopicLog(self.node, JointState, "joint_states")
        self.poses = TopicLog(self.node, PoseStamped, "platform/pose")
        self.twists = TopicLog(self.node, TwistStamped, "platform/twist")
        self.diagnostics = TopicLog(self.node, DiagnosticArray, "/diagnostics")
        self.publisher = self.node.create_publisher(Float64MultiArray, "leg_forces", COMMANDS)
        self.reset = self.node.create_client(Trigger, "simulator/reset")
        self.parameters = self.node.create_client(GetParameters, "simulator/get_parameters")

    def send(self, forces) -> None:
        self.publisher.publish(Float64MultiArray(data=[float(f) for f in forces]))

    def first_state(self, timeout: float = STARTUP_TIMEOUT) -> JointState:
        """Wait until both directions are matched: a state has arrived and leg_forces has a subscriber."""
        self.ros.wait_until(
            lambda: self.publisher.get_subscription_count() >= 1, timeout, "the simulator's leg_forces subscription"
        )
        return self.joints.wait_for(timeout=timeout, what="a first state")

    def step(self, forces, timeout: float = 10.0) -> JointState:
        """Lockstep: one command, and the state one control period later."""
        last = stamp_ns(self.joints.latest().header.stamp)
        start = len(self.joints)
        self.send(forces)
        return self.joints.wait_for(lambda m: stamp_ns(m.header.stamp) > last, timeout, start, "the next state")


def make_simulator(ros: RosSession, **parameters) -> SimulatorNode:
    overrides = [Parameter(name, value=value) for name, value in parameters.items()]
    return SimulatorNode(context=ros.context, parameter_overrides=overrides)


def start(ros: RosSession, **parameters) -> tuple[SimulatorNode, SimulatorProbe]:
    simulator = make_simulator(ros, **parameters)
    probe = SimulatorProbe(ros)
    ros.add(simulator, probe.node)
    return simulator, probe


# -- in this process: lockstep -------------------------------------------------------------------


def test_lockstep_in_process_advances_one_control_period_per_command(ros, platform):
    simulator, probe = start(ros, mode="lockstep")
    first = probe.first_state()
    home = platform.home_position
    assert stamp_ns(first.header.stamp) == 0
    assert list(first.name) == [f"leg_{i}" for i in range(1, 7)]
    np.testing.assert_allclose(first.position, inverse_kinematics(platform, home, np.eye(3)).lengths, atol=1e-12)
    assert list(first.velocity) == [0.0] * 6 and list(first.effort) == [0.0] * 6

    tau = static_forces(platform, home)
    for k in range(1, 6):
        state = probe.step(tau)
        assert stamp_ns(state.header.stamp) == k * MS  # control_period 1 ms per command
        assert list(state.effort) == tau.tolist()  # the force applied over the step, exactly
    pose = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == 5 * MS, what="the pose at 5 ms")
    position, quaternion = pose_arrays(pose)
    assert pose.header.frame_id == "base"
    np.testing.assert_allclose(position, home, atol=1e-9)  # held at rest by the static forces
    np.testing.assert_allclose(quaternion, [0, 0, 0, 1], atol=1e-9)


def test_a_payload_set_at_run_time_is_carried_and_a_bad_one_refused(ros, platform):
    """ros2 param set simulator payload: the next steps carry it (held at home by the forces of virtual
    work with the payload's weight, reference.py); a malformed payload is refused with the reason."""
    import reference

    simulator, probe = start(ros, mode="lockstep")
    probe.first_state()
    home = platform.home_position
    refused = simulator.set_parameters([Parameter("payload", value=[2.0, 0.1])])[0]
    assert not refused.successful and "payload" in refused.reason, refused
    (result,) = simulator.set_parameters([Parameter("payload", value=[2.0, 0.01, -0.02, 0.05])])
    assert result.successful, result.reason
    loaded = reference.holding_forces(home, np.eye(3), reference.CONTRACT.with_payload(2.0, [0.01, -0.02, 0.05]))
    for _ in range(5):
        probe.step(loaded)
    last = stamp_ns(probe.joints.latest().header.stamp)
    pose = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == last, what="the pose of the last step")
    np.testing.assert_allclose(pose_arrays(pose)[0], home, atol=1e-9)
    # The platform's own forces no longer hold it: it sinks under the payload.
    for _ in range(5):
        probe.step(static_forces(platform, home))
    last = stamp_ns(probe.joints.latest().header.stamp)
    pose = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == last, what="the pose of the last step")
    assert home[2] - pose_arrays(pose)[0][2] > 1e-6


def test_a_wrench_on_platform_wrench_is_carried_and_a_bad_one_refused(ros, platform):
    """A WrenchStamped in the base frame: held at home by the forces of virtual work less the wrench
    (reference.py) from the next step; one in an unknown frame is refused and counted, and the last
    stays."""
    from geometry_msgs.msg import WrenchStamped

    import reference

    simulator, probe = start(ros, mode="lockstep")
    probe.first_state()
    publisher = probe.node.create_publisher(WrenchStamped, "platform/wrench", 10)
    home, values = platform.home_position, [4.0, -3.0, 6.0, 0.2, -0.1, 0.3]

    def message(frame: str) -> WrenchStamped:
        wrench = WrenchStamped()
        wrench.header.frame_id = frame
        (
            wrench.wrench.force.x,
            wrench.wrench.force.y,
            wrench.wrench.force.z,
            wrench.wrench.torque.x,
            wrench.wrench.torque.y,
            wrench.wrench.torque.z,
        ) = values
        return wrench

    counts = simulator.simulation.counts  # in this process: what the node's core has taken
    for frame, key in (("base", "wrenches_received"), ("world", "wrenches_rejected")):
        # Sent until taken: the subscription may not have matched this publisher yet.
        ros.wait_until(lambda: counts[key] >= 1 or publisher.publish(message(frame)), 10.0, f"the {frame} wrench taken")
    assert simulator.simulation.wrench.tolist() == values  # the refused ones left it as it was
    forces = reference.holding_forces(home, np.eye(3), wrench=values)
    for _ in range(5):
        probe.step(forces)
    last = stamp_ns(probe.joints.latest().header.stamp)
    pose = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == last, what="the pose of the last step")
    np.testing.assert_allclose(pose_arrays(pose)[0], home, atol=1e-9)
    status = wait_for_status(probe.diagnostics, STATUS, lambda s: int(s.values["wrenches_rejected"]) >= 1)
    assert "frame_id 'world'" in status.values["last_error"] and status.values["wrench"].endswith("in base"), status


def test_an_actuator_model_reports_the_force_that_acts(ros, platform):
    """actuator_time_constant T: joint_states' effort after k steps of a held command c is the
    first-order response c (1 - exp(-k dt / T)), not c (msg_docs)."""
    simulator, probe = start(ros, mode="lockstep", actuator_time_constant=0.02)
    probe.first_state()
    command = static_forces(platform, platform.home_position)
    for k in range(1, 4):
        state = probe.step(command)
        np.testing.assert_allclose(state.effort, command * (1 - math.exp(-k * 1e-3 / 0.02)), rtol=1e-12)


def test_with_a_sensor_model_the_state_topics_carry_the_measurement_and_ground_truth_the_state(ros, platform):
    simulator, probe = start(
        ros, mode="lockstep", sensor_seed=5, sensor_length_quantum=1e-4, sensor_position_noise=1e-4
    )
    truth_joints = TopicLog(probe.node, JointState, "ground_truth/joint_states")
    truth_poses = TopicLog(probe.node, PoseStamped, "ground_truth/platform/pose")
    probe.first_state()
    ros.wait_until(
        lambda: simulator.output.truth[0].subscribers and simulator.output.truth[2].subscribers,
        STARTUP_TIMEOUT,
        "the ground-truth subscriptions",
    )
    home, command = platform.home_position, static_forces(platform, platform.home_position)
    for _ in range(3):
        state = probe.step(command)
    stamp = stamp_ns(state.header.stamp)
    true_state = truth_joints.wait_for(lambda m: stamp_ns(m.header.stamp) == stamp, what="the true joint state")
    measured_pose = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == stamp, what="the measured pose")
    true_pose = truth_poses.wait_for(lambda m: stamp_ns(m.header.stamp) == stamp, what="the true pose")
    lengths = np.array(state.position)
    np.testing.assert_allclose(lengths / 1e-4, np.round(lengths / 1e-4), rtol=0, atol=1e-6)  # quantised
    assert np.abs(lengths - np.array(true_state.position)).max() <= 0.5e-4 + 1e-12
    assert np.abs(np.array(true_state.position) / 1e-4 - np.round(np.array(true_state.position) / 1e-4)).max() > 1e-3
    np.testing.assert_allclose(pose_arrays(true_pose)[0], home, atol=1e-9)  # held at home
    offset = np.abs(pose_arrays(measured_pose)[0] - pose_arrays(true_pose)[0]).max()
    assert 1e-6 < offset < 1e-3, offset  # ~1e-4 m of noise per axis


def test_reset_returns_to_initial_pose_at_rest_and_time_runs_on(ros, platform):
    initial = np.array([0.0, 0.0, 0.39])
    simulator, probe = start(ros, mode="lockstep", initial_position=initial.tolist())
    probe.first_state()
    push = static_forces(platform, initial) + 1.0  # 1 N more on every leg: the platform rises
    for _ in range(30):
        state = probe.step(push)
    assert stamp_ns(state.header.stamp) == 30 * MS
    moved = probe.poses.wait_for(lambda m: stamp_ns(m.header.stamp) == 30 * MS, what="the pose at 30 ms")
    assert pose_arrays(moved)[0][2] - initial[2] > 1e-4  # it did move (about 0.4 mm)

    count = len(probe.poses)
    response = probe.ros.call(probe.reset, Trigger.Request())
    assert response.success, response.message

    # The state after the reset: the initial pose, at rest, at the same simulation time (the clock
    # is not set back).
    lengths = inverse_kinematics(platform, initial, np.eye(3)).lengths
    after = probe.poses.wait_for(
        lambda m: np.array_equal(pose_arrays(m)[0], initial), start=count, what="the initial pose after the reset"
    )
    assert stamp_ns(after.header.stamp) == 30 * MS
    np.testing.assert_array_equal(pose_arrays(after)[1], [0.0, 0.0, 0.0, 1.0])
    probe.joints.wait_for(
        lambda m: (
            stamp_ns(m.header.stamp) == 30 * MS
            and list(m.velocity) == [0.0] * 6
            and np.allclose(m.position, lengths, atol=1e-12)
        ),
        what="joint_states at rest after the reset",
    )
    probe.twists.wait_for(
        lambda m: stamp_ns(m.header.stamp) == 30 * MS and m.twist.linear.z == 0.0 and m.twist.angular.x == 0.0,
        what="a zero twist after the reset",
    )

    # Going on from rest: one step under the static forces of the initial pose barely moves it
    # (had the velocity of ~0.03 m/s survived the reset, it would be off by ~30 um).
    state = probe.step(static_forces(platform, initial))
    assert stamp_ns(state.header.stamp) == 31 * MS
    np.testing.assert_allclose(state.position, lengths, atol=1e-9)
    np.testing.assert_allclose(state.velocity, 0.0, atol=1e-9)


def test_leg_driven_against_its_stroke_limit_stops_there_and_is_reported(ros, platform):
    simulator, probe = start(ros, mode="lockstep")
    probe.first_state()
    tau = static_forces(platform, platform.home_position)
    tau[0] += 50.0  # leg 1 pushes out hard: it reaches max_leg_length after ~45 ms
    states = [probe.step(tau) for _ in range(150)]
    positions = np.array([s.position for s in states])
    velocities = np.array([s.velocity for s in states])
    assert positions.max() <= platform.max_leg_length + 1e-9, positions.max() - platform.max_leg_length
    assert positions.min() >= platform.min_leg_length - 1e-9
    at_limit = positions[:, 0] >= platform.max_leg_length - 1e-9
    assert at_limit.sum() >= 50, f"leg_1 at its limit in only {at_limit.sum()} of 150 states"
    # An inelastic end stop: the leg does not move on outwards.
    assert velocities[at_limit, 0].max() <= 1e-9
    assert not at_limit[-1] or positions[-1, 0] <= platform.max_leg_length + 1e-12

    status = wait_for_status(
        probe.diagnostics,
        STATUS,
        lambda s: "leg_1" in s.values.get("legs_at_limit", ""),
        what="reporting leg_1 at its limit",
    )
    assert status.level == WARN, status
    assert "stroke limit" in status.message and status.values["last_error"] == "", status


def test_in_process_lockstep_leaves_the_executor_time_for_the_other_timers(monkeypatch):
    """Lockstep with the controller in process steps in batches from a timer that is always due. On
    the executor the node's main picks for it (executor_for), the diagnostics check (every
    Diagnostics.CHECK_PERIOD) must still run: on rclpy's EventsExecutor it ran in a quarter of them."""
    import rclpy
    from rclpy.context import Context

    from stewart_ros.ros.diagnostics import Diagnostics
    from stewart_ros.ros.node_main import make_executor
    from stewart_ros.ros.simulator_node import executor_for, warm_up

    warm_up()  # as the node's main does before it starts: no compiler inside the measured window
    checks = []
    update = Diagnostics.update
    monkeypatch.setattr(Diagnostics, "update", lambda self: (checks.append(time.monotonic()), update(self)))
    context = Context()
    rclpy.init(args=[], context=context)
    simulator = SimulatorNode(
        context=context,
        parameter_overrides=[Parameter("mode", value="lockstep"), Parameter("controller", value="computed_torque")],
    )
    executor = make_executor(executor_for(simulator), context)
    try:
        executor.add_node(simulator)
        started = time.monotonic()
        while time.monotonic() - started < 2.0:
            executor.spin_once(timeout_sec=0.1)
        elapsed = time.monotonic() - started
        advanced = simulator.simulation.time_ns * 1e-9
    finally:
        simulator.stop()
        executor.shutdown(timeout_sec=1.0)
        simulator.destroy_node()
        rclpy.shutdown(context=context)
    periods = elapsed / Diagnostics.CHECK_PERIOD
    assert advanced > 0.1, "the lockstep loop did not run"
    assert len(checks) >= periods / 2, f"{len(checks)} diagnostics checks in {periods:.0f} periods"


def test_the_once_a_second_refresh_reads_the_count_of_every_publisher_of_the_node(ros, monkeypatch):
    """The simulator publishes a topic only while its count says somebody listens; the count comes
    from matched events, and the refresh in its once-a-second diagnostics mends one that an event left
    wrong. Every publisher the node has (rclpy's own list, the oracle) is refreshed, but for the three
    that publish whether or not anybody listens."""
    from stewart_ros.ros.topics import ListenedPublisher

    refreshed = []
    refresh = ListenedPublisher.refresh
    monkeypatch.setattr(ListenedPublisher, "refresh", lambda self: (refreshed.append(self.topic), refresh(self)))
    simulator = make_simulator(ros, mode="lockstep", controller="computed_torque", publish_clock=True)
    try:
        simulator.diagnostic_status(full_period=True)
        always_published = {"/parameter_events", "/diagnostics", "/robot_description"}
        names = {p.topic_name for p in simulator.publishers} - always_published
        assert sorted(simulator.resolve_topic_name(t) for t in refreshed) == sorted(names)
    finally:
        simulator.stop()
        simulator.destroy_node()


def test_diagnostics_are_published_at_once_on_a_change_of_level(ros, platform):
    """Lockstep: a rejected command turns the level to WARN. Published at once, the status counts
    the commands received until then; published by a periodic timer, it counts those of the ~1 s
    of stepping that follow (the test keeps stepping until the status comes)."""
    simulator, probe = start(ros, mode="lockstep")
    probe.first_state()
    tau = static_forces(platform, platform.home_position)
    for _ in range(50):
        probe.step(tau)
    start_index = len(probe.diagnostics)
    probe.publisher.publish(Float64MultiArray(data=[1.0] * 5))  # rejected
    for _ in range(1000):  # keep the simulation going (~1 ms per step) until the status comes
        probe.step(tau)
        found = [s for s in statuses(probe.diagnostics, STATUS, start_index) if s.values["commands_rejected"] == "1"]
        if found:
            break
    assert found, "no diagnostics reported the rejected command"
    assert found[0].level == WARN, found[0]
    assert found[0].values["commands_received"] == "50", found[0].values


# -- in this process: realtime, stale and rejected commands ---------------------------------------


def _realtime(ros, **parameters):
    # 200 Hz state publishing keeps the in-process load low; physics still steps at 1 kHz.
    simulator, probe = start(ros, mode="realtime", publish_rate=200.0, **parameters)
    probe.first_state()
    return simulator, probe


def _applied(state: JointState, forces) -> bool:
    return list(state.effort) == [float(f) for f in forces]


def test_stale_command_goes_to_zero_forces_and_is_reported(ros, platform):
    simulator, probe = _realtime(ros, command_timeout=0.1)
    tau = static_forces(platform, platform.home_position)
    start = len(probe.joints)
    probe.send(tau)
    index, applied = probe.joints.find(lambda m: _applied(m, tau), start=start, what="the command applied")
    before = probe.joints.snapshot(index - 1)[0]  # the last state before it: held, zero forces
    assert list(before.effort) == [0.0] * 6
    zero = probe.joints.wait_for(
        lambda m: list(m.effort) == [0.0] * 6, start=index, what="zero forces once the command is stale"
    )
    # In simulation time, not wall time: the command arrived after `before` and no later than
    # `applied`; it is stale once older than 0.1 s.
    assert stamp_ns(zero.header.stamp) - stamp_ns(before.header.stamp) > 100 * MS
    assert stamp_ns(zero.header.stamp) - stamp_ns(applied.header.stamp) < 200 * MS
    status = wait_for_status(
        probe.diagnostics,
        STATUS,
        lambda s: s.values.get("stale_commands") == "True",
        what="reporting the stale command",
    )
    assert status.level == WARN and "stale" in status.message, status


def test_stale_command_is_held_with_timeout_policy_hold(ros, platform):
    simulator, probe = _realtime(ros, command_timeout=0.1, timeout_policy="hold")
    tau = static_forces(platform, platform.home_position)
    start = len(probe.joints)
    probe.send(tau)
    index, applied = probe.joints.find(lambda m: _applied(m, tau), start=start, what="the command applied")
    status = wait_for_status(
        probe.diagnostics,
        STATUS,
        lambda s: s.values.get("stale_commands") == "True",
        what="reporting the stale command",
    )
    assert status.level == WARN and "stale" in status.message, status
    # Stamps, not arrival order: a state published before the status can arrive after it.
    state = probe.joints.wait_for(
        lambda m: stamp_ns(m.header.stamp) - stamp_ns(applied.header.stamp) > 0.1e9,
        start=index,
        what="a state after the command went stale",
    )
    assert _applied(state, tau), list(state.effort)  # held, not zeroed
    assert all(_applied(m, tau) for m in probe.joints.snapshot(index))


def _bad_commands():
    dim = Float64MultiArray(data=[1.0] * 6)
    dim.layout.dim = [MultiArrayDimension(label="legs", size=7, stride=7)]
    offset = Float64MultiArray(data=[1.0] * 6)
    offset.layout.data_offset = 1
    return [
        Float64MultiArray(data=[1.0] * 5),
        Float64MultiArray(data=[1.0] * 7),
        Float64MultiArray(data=[1.0, 1.0, math.nan, 1.0, 1.0, 1.0]),
        Float64MultiArray(data=[1.0, 1.0, 1.0, math.inf, 1.0, 1.0]),
        dim,
        offset,
    ]


def test_bad_leg_forces_are_rejected_counted_and_the_previous_command_stays(ros, platform):
    simulator, probe = _realtime(ros, command_timeout=1000.0)
    tau = static_forces(platform, platform.home_position)
    start = len(probe.joints)
    probe.send(tau)
    probe.joints.wait_for(lambda m: _applied(m, tau), start=start, what="the good command applied")
    bad = _bad_commands()
    for message in bad:
        probe.publisher.publish(message)
    status = wait_for_status(
        probe.diagnostics,
        STATUS,
        lambda s: s.values.get("commands_rejected") == str(len(bad)),
        what=f"counting {len(bad)} rejected commands",
    )
    assert status.values["commands_received"] == "1", status
    assert "leg_forces rejected" in status.values["last_error"], status
    first = [s for s in statuses(probe.diagnostics, STATUS) if s.values["commands_rejected"] != "0"][0]
    assert first.level == WARN and "rejected" in first.message, first
    later = len(probe.joints)
    for k in range(3):  # still the good command, well after the bad ones
        state = probe.joints.wait_for(start=later + k, what="a state after the rejections")
        assert _applied(state, tau), list(state.effort)


def test_reset_in_realtime_forgets_the_command(ros, platform):
    simulator, probe = _realtime(ros, command_timeout=1000.0)
    push = static_forces(platform, platform.home_position) + 2.0
    probe.send(push)
    probe.poses.wait_for(
        lambda m: m.pose.position.z > platform.home_position[2] + 1e-3, start=0, what="the platform rising 1 mm"
    )
    assert probe.ros.call(probe.reset, Trigger.Request()).success
    count = len(probe.joints)
    before = stamp_ns(probe.joints.latest().header.stamp)
    lengths = inverse_kinematics(platform, platform.home_position, np.eye(3)).lengths
    # The held command is forgotten: forces zero (and the platform held at its initial pose) until
    # the next command; the simulation clock runs on.
    states = [probe.joints.wait_for(start=count + k, what="states after the reset") for k in range(20)]
    tail = states[-5:]
    assert all(list(s.effort) == [0.0] * 6 for s in tail), [list(s.effort) for s in tail]
    assert all(np.allclose(s.position, lengths, atol=1e-12) and list(s.velocity) == [0.0] * 6 for s in tail)
    assert stamp_ns(tail[-1].header.stamp) > before


# -- as a process ----------------------------------------------------------------------------------


def test_parameters_from_a_params_file(ros, processes, tmp_path, platform):
    params = tmp_path / "simulator.yaml"
    params.write_text(
        yaml.safe_dump(
            {"simulator": {"ros__parameters": {"mode": "lockstep", "physics_step": 0.0005, "control_period": 0.002}}}
        )
    )
    process = processes.start("simulator", ros_args=["--params-file", params])
    probe = SimulatorProbe(ros)
    ros.add(probe.node)
    wait_for_graph(probe.node, lambda n: n.count_publishers("joint_states") >= 1, "the simulator", processes)
    probe.first_state()

    response = ros.call(probe.parameters, GetParameters.Request(names=["mode", "physics_step", "control_period"]))
    assert [v.string_value for v in response.values[:1]] == ["lockstep"]
    assert [v.double_value for v in response.values[1:]] == [0.0005, 0.002]

    tau = static_forces(platform, platform.home_position)
    stamps = [stamp_ns(probe.step(tau).header.stamp) for _ in range(5)]
    assert stamps == [2 * MS * k for k in range(1, 6)], stamps  # control_period 2 ms per command
    status = wait_for_status(
        probe.diagnostics, STATUS, lambda s: s.values.get("commands_received") == "5", what="counting 5 commands"
    )
    assert status.values["steps"] == "20", status  # 4 physics steps of 0.5 ms per command
    assert status.values["mode"] == "lockstep"
    assert process.running(), process.describe()


BAD_PARAMETERS = {
    "mode:=bogus": "mode",
    "physics_step:=-1": "physics_step",
    "platform_file:=/nonexistent.yaml": "platform_file",
    NEGATIVE_MASS: "platform_mass",  # a platform YAML with a negative mass
}


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    """--help and every bad parameter, run all at once (each is a ~1 s process start)."""
    return startup_runs("simulator", BAD_PARAMETERS, tmp_path_factory.mktemp("platform"))


def test_help_lists_the_parameters(quick_runs):
    assert_help_lists(quick_runs["--help"], "simulator", CONTRACT_PARAMETERS)


@pytest.mark.parametrize("argument", BAD_PARAMETERS)
def test_bad_parameter_exits_2_naming_it(quick_runs, argument):
    assert_refused_at_start(quick_runs[argument], BAD_PARAMETERS[argument])


def test_sigint_and_sigterm_exit_0_promptly(ros, processes):
    """A realtime simulator per signal (each in its own namespace), running and publishing its state
    (from its physics thread) when the signal comes."""
    probe = ros.node("signal_probe")
    poses = {tag: TopicLog(probe, PoseStamped, f"/{tag}/platform/pose") for tag in ("sigint", "sigterm")}
    ros.add(probe)
    started = {
        tag: processes.start("simulator", {}, ["-r", f"__ns:=/{tag}"], executable=BIN / "simulator", tag=tag)
        for tag in poses
    }
    for log in poses.values():
        log.wait_count(100, timeout=STARTUP_TIMEOUT)
    results = {}
    for tag, sig in (("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM)):
        results[tag] = started[tag].signal_and_wait(sig)
    print(f"simulator shutdown: {results}")
    for tag, (code, seconds) in results.items():
        assert code == 0, f"{tag}: exit {code}\n{started[tag].describe()}"
        assert seconds <= PROMPT_EXIT_S, f"{tag}: {seconds:.2f} s"
        assert "Traceback" not in started[tag].output(), started[tag].describe()


def test_sigterm_during_a_lockstep_step_exits_0(ros, processes):
    """SIGTERM while the simulator is inside a command callback (a long lockstep step) must still exit 0."""
    process = processes.start(
        "simulator", {"mode": "lockstep", "control_period": 0.5}, executable=BIN / "simulator", tag="busy"
    )
    probe = SimulatorProbe(ros)
    ros.add(probe.node)
    wait_for_graph(probe.node, lambda n: n.count_publishers("joint_states") >= 1, "the simulator", processes)
    probe.first_state()
    probe.send([250.0] * 6)  # beyond max_force: the clamp warning marks the start of the 0.5 s step
    wait_until(lambda: "clamped" in process.output(), 30.0, "the simulator inside the step")
    code, seconds = process.signal_and_wait(signal.SIGTERM)
    print(f"simulator SIGTERM inside a step: exit {code} after {seconds:.2f} s")
    # The step in progress is finished first (~0.3 s alone, several times that on a loaded machine).
    assert code == 0 and seconds <= 5.0, f"exit {code} after {seconds:.2f} s\n{process.describe()}"


def test_sigint_while_the_kernels_compile_ends_the_node_promptly(processes, tmp_path):
    """A first start with no compiled kernels (an empty numba cache, as after colcon build): the node
    compiles before it subscribes, and SIGINT meanwhile ends it at once, exit 0."""
    env = dict(child_environment(), NUMBA_CACHE_DIR=str(tmp_path / "numba_cache"))
    process = processes.start("simulator", {}, executable=BIN / "simulator", env=env, tag="compiling")
    wait_until(
        lambda: "compiling or loading the numba kernels" in process.output() or not process.running(),
        STARTUP_TIMEOUT,
        "the node's warm-up",
    )
    time.sleep(1.0)  # into the compilation, which takes tens of seconds from an empty cache
    assert "kernels ready" not in process.output(), process.output()
    code, seconds = process.signal_and_wait(signal.SIGINT)
    print(f"SIGINT while compiling: exit {code} after {seconds:.2f} s")
    assert code == 0 and seconds <= PROMPT_EXIT_S, (code, seconds, process.output()[-2000:])
    assert "Traceback" not in process.output()
