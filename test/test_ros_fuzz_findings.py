"""Regression tests for what the fuzz of test_ros_fuzz.py found, each its own small run over DDS."""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from reference import legs_and_condition
from ros_helpers import BIN, STARTUP_TIMEOUT, Processes, RosSession, TopicLog, wait_for_graph, wait_until
from support.fuzzing import DEPTH, HOME, MS, SYNC_TIMEOUT, pose_message, reliable, rrd_contents, twist_message


def test_state_controller_refuses_a_twist_that_would_overflow_the_dynamics(tmp_path):
    """A pose at home and a twist of 1e160 m/s of the same stamp (found by the fuzz when it overflowed
    the dynamics and killed the node). By the contract (msg_docs: measured states) it is refused,
    faster than max_state_speed: counted in states_rejected, nothing published for it; the node goes
    on and answers the next state. (Nor does a larger max_state_speed let an overflow through: the
    twist's norm, which squares what the dynamics square, overflows first.)"""
    ros = RosSession()
    processes = Processes(tmp_path)
    try:
        node = ros.node("overflow_probe")
        poses = node.create_publisher(PoseStamped, "platform/pose", reliable(DEPTH["state"]))
        twists = node.create_publisher(TwistStamped, "platform/twist", reliable(DEPTH["state"]))
        forces = TopicLog(node, Float64MultiArray, "leg_forces")
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        ros.add(node)
        processes.start("inverse_dynamics", {"trigger": "state", "state_topic": "pose_twist"})
        wait_for_graph(
            node,
            lambda n: (
                poses.get_subscription_count() and twists.get_subscription_count() and n.count_publishers("leg_forces")
            ),
            "the controller",
            processes,
        )

        def send(k: int, twist) -> None:  # states 1 ms apart, as from a 1 kHz simulator
            poses.publish(pose_message(HOME, [0.0, 0.0, 0.0, 1.0], (0, k * MS)))
            twists.publish(twist_message(twist, (0, k * MS)))

        def counted(key: str, at_least: int) -> dict:  # this node's status (the fuzz's controllers run in namespaces)
            def values(array):
                return next(
                    (
                        {kv.key: kv.value for kv in s.values}
                        for s in array.status
                        if s.hardware_id == "/inverse_dynamics"
                        and int(dict((kv.key, kv.value) for kv in s.values)[key]) >= at_least
                    ),
                    None,
                )

            return values(
                diagnostics.wait_for(lambda a: values(a) is not None, SYNC_TIMEOUT, what=f"{key} >= {at_least}")
            )

        # Until the controller has matched this subscriber it answers nothing (discovery is not
        # simultaneous on both sides): the state at rest again until it is answered, once per stamp.
        wait_until(lambda: send(1, [0.0] * 6) or len(forces), STARTUP_TIMEOUT, "the answer to a state at rest", 0.1)
        send(2, [1e160, 0.0, 0.0, 0.0, 0.0, 0.0])
        counted("states_rejected", 1)  # taken before the next state replaces it (depth 1)
        send(3, [0.0] * 6)
        forces.wait_count(2, SYNC_TIMEOUT)
        values = counted("commands_published", 2)
        assert (values["commands_published"], values["commands_withheld"], values["states_rejected"]) == (
            "2",
            "0",
            "1",
        ), values
        answers = forces.snapshot()
        assert len(answers) == 2 and all(np.all(np.isfinite(m.data)) for m in answers), (
            answers
        )  # none for the refused state
        assert processes.started[0].running(), processes.describe()
    finally:
        processes.close()
        ros.close()


def test_rerun_viz_reports_in_diagnostics(tmp_path):
    ros = RosSession()
    processes = Processes(tmp_path)
    try:
        node = ros.node("viz_probe")
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        poses = node.create_publisher(PoseStamped, "platform/pose", reliable(DEPTH["state"]))
        ros.add(node)
        viz = processes.start(
            "rerun_viz", {"output": "save", "rrd_path": str(tmp_path / "viz.rrd")}, executable=BIN / "rerun_viz"
        )
        wait_until(lambda: poses.get_subscription_count() or not viz.running(), STARTUP_TIMEOUT, "rerun_viz")
        poses.publish(pose_message([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], (1, 0)))  # ignored by rerun_viz
        wait_until(lambda: "ignored" in viz.output() or not viz.running(), 30.0, "rerun_viz ignoring the pose")
        # The first status that counts it (published within a second), then the newest after a second more.
        counted, _ = diagnostics.find(
            lambda a: any(
                s.hardware_id == "/rerun_viz"
                and any(kv.key == "messages_ignored" and kv.value != "0" for kv in s.values)
                for s in a.status
            ),
            30.0,
            what="rerun_viz counting the ignored pose",
        )
        diagnostics.wait_for(
            lambda a: any(s.hardware_id == "/rerun_viz" for s in a.status), 30.0, counted + 1, what="a later status"
        )
        found = [s for a in diagnostics.snapshot() for s in a.status if s.hardware_id == "/rerun_viz"]
        assert viz.running(), viz.describe()
        values = {kv.key: kv.value for kv in found[-1].values}
        assert values["messages_ignored"] == "1" and values["states_logged"] == "0", values
    finally:
        processes.close()
        ros.close()


def test_leg_forces_with_a_layout_dimension_of_size_0_is_rejected(tmp_path):
    ros = RosSession()
    processes = Processes(tmp_path)
    try:
        node = ros.node("layout_probe")
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        commands = node.create_publisher(Float64MultiArray, "leg_forces", reliable(DEPTH["commands"]))
        ros.add(node)
        simulator = processes.start("simulator", {"mode": "lockstep"}, executable=BIN / "simulator")
        wait_until(
            lambda: commands.get_subscription_count() or not simulator.running(), STARTUP_TIMEOUT, "the simulator"
        )
        message = Float64MultiArray(data=[1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
        message.layout.dim = [MultiArrayDimension(label="legs", size=0, stride=0)]

        def counted():
            # Sent again until counted: discovery is not simultaneous on both sides, and a command sent
            # before the simulator has matched this node is lost. Every copy must be refused.
            commands.publish(message)
            for array in reversed(diagnostics.snapshot()):
                for status in array.status:
                    if status.hardware_id == "/simulator":
                        values = {kv.key: kv.value for kv in status.values}
                        if int(values["commands_received"]) + int(values["commands_rejected"]) >= 1:
                            return values
            return None

        values = wait_until(counted, SYNC_TIMEOUT, "the simulator counting the command", interval=0.2)
        assert int(values["commands_rejected"]) >= 1 and values["commands_received"] == "0", values
    finally:
        processes.close()
        ros.close()


def _viz_last_logged(diagnostics: TopicLog) -> float | None:
    """rerun_viz's newest last_logged_stamp (s) in /diagnostics, or None."""
    for array in reversed(diagnostics.snapshot()):
        for status in array.status:
            if status.name == "rerun_viz: logging":
                values = {kv.key: kv.value for kv in status.values}
                return None if values["last_logged_stamp"] == "none" else float(values["last_logged_stamp"])
    return None


def _logged_pose_stamps(rrd) -> list[int]:
    """The sim_time (ns) of every /world/platform row of an .rrd."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    stamps = []
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static and chunk.entity_path == "/world/platform":
            stamps += chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist()
    return sorted(stamps)


def test_rerun_viz_does_not_log_non_finite_joint_states(tmp_path):
    rrd = tmp_path / "viz.rrd"
    ros = RosSession()
    processes = Processes(tmp_path)
    try:
        node = ros.node("viz_probe")
        poses = node.create_publisher(PoseStamped, "platform/pose", reliable(DEPTH["state"]))
        joints = node.create_publisher(JointState, "joint_states", reliable(DEPTH["state"]))
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        ros.add(node)
        viz = processes.start(
            "rerun_viz", {"output": "save", "rrd_path": str(rrd), "max_rate": 1000.0}, executable=BIN / "rerun_viz"
        )
        lengths = legs_and_condition(HOME, np.eye(3))[0].tolist()

        def send(k: int, good: bool) -> None:  # the pose first, as the simulator does
            stamp = (0, k * MS)
            joint = JointState(
                name=[f"leg_{i}" for i in range(1, 7)],
                position=lengths if good else [math.nan] * 6,
                effort=[2.5] * 6 if good else [math.nan] * 6,
            )
            joint.header.stamp.sec, joint.header.stamp.nanosec = stamp
            poses.publish(pose_message(HOME, [0.0, 0.0, 0.0, 1.0], stamp))
            joints.publish(joint)

        # Discovery is not simultaneous on both sides: a state sent before rerun_viz has matched this
        # node is lost. A first state (1 ms), sent until rerun_viz says it logged it, is the handshake.
        def handshake() -> bool:
            send(1, True)
            return _viz_last_logged(diagnostics) == 0.001 or not viz.running()

        wait_until(handshake, STARTUP_TIMEOUT, "rerun_viz logging a first state", interval=0.2)
        for k, good in ((10, True), (20, False), (30, True)):  # good, NaN, good: 10 ms apart
            send(k, good)
        wait_until(
            lambda: _viz_last_logged(diagnostics) == 0.030 or not viz.running(),
            SYNC_TIMEOUT,
            "rerun_viz logging the state at 30 ms",
            interval=0.05,
        )
        assert viz.stop() == 0
        rows, nonfinite, _ = rrd_contents(rrd)
        logged = sorted(set(_logged_pose_stamps(rrd)) - {1 * MS})
        print(
            f"\nrerun_viz after a NaN joint_states: {rows} rows, poses logged at {logged} ns, non-finite values {nonfinite}"
        )
        assert logged == [10 * MS, 30 * MS] and not nonfinite, (logged, nonfinite)  # the two good states only
    finally:
        processes.close()
        ros.close()
