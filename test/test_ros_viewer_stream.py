"""The viewers' stream (stewart_ros.ros.viewer_stream, msg_docs "The viewers' stream"): which stamps it
carries, and that each viewer/ topic is its 1 kHz topic thinned, checked against the 1 kHz topics a
probe records from the running simulator and inverse-dynamics node."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter

from stewart_ros.ros.viewer_stream import Slots

from ros_helpers import TopicLog, stamp_ns, warm_numba_cache

MS = 1_000_000


def first_of_each_period(stamps: list[int], period_ns: int) -> list[int]:
    """The contract's rule written out: the first stamp at or after each multiple of the period."""
    chosen, taken_slots = [], set()
    for stamp in stamps:
        if stamp // period_ns not in taken_slots:
            taken_slots.add(stamp // period_ns)
            chosen.append(stamp)
    return chosen


@pytest.mark.parametrize("step_ms", [1, 3, 7])
def test_the_stream_takes_the_first_stamp_of_each_period(step_ms):
    stamps = [k * step_ms * MS for k in range(200)]
    slots = Slots(100.0)
    assert [s for s in stamps if slots.take(s)] == first_of_each_period(stamps, 10 * MS)


def test_a_stamp_sent_again_goes_out_again_and_time_going_back_starts_over():
    slots = Slots(100.0)
    assert slots.take(0) and slots.take(0)  # lockstep re-sends the state of t = 0 while it waits
    assert not slots.take(MS)  # the rest of the slot is not
    assert slots.take(10 * MS) and not slots.take(11 * MS)
    assert slots.take(2 * MS)  # back in time (a reset clock, a looped bag): a new start
    assert not Slots(0.0).take(0)  # rate 0: no stream


def test_the_commands_message_is_a_joint_state_of_efforts():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from stewart_ros.ros import cdr, conversions

    forces = [1.5, -2.0, 3.25, 0.0, 199.0, -7.0]
    message = deserialize_message(cdr.leg_efforts_cdr(forces, 12_000_000_007), JointState)
    assert (message.header.stamp.sec, message.header.stamp.nanosec, message.header.frame_id) == (12, 7, "")
    assert list(message.name) == conversions.LEG_NAMES and list(message.effort) == forces
    assert len(message.position) == 0 and len(message.velocity) == 0


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()


def test_each_viewer_topic_is_its_1khz_topic_thinned(ros):
    """A lockstep simulator and the inverse-dynamics node answering each state in this process (so
    that every state is published, one step per command): of each 10 ms of simulation time, the
    viewer/ topics carry exactly the 1 kHz message of the first stamp, the same values; the
    commands, stamped with the start of the step that ends at a streamed state, are what that
    state's joint_states effort says was applied (nothing clamps at home)."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode
    from stewart_ros.ros.simulator_node import SimulatorNode

    probe = ros.node("stream_probe")
    logs = {
        topic: TopicLog(probe, kind, topic)
        for topic, kind in (
            ("platform/pose", PoseStamped),
            ("platform/twist", TwistStamped),
            ("joint_states", JointState),
            ("leg_forces", Float64MultiArray),
            ("platform/desired_pose", PoseStamped),
            ("platform/desired_twist", TwistStamped),
            ("viewer/platform/pose", PoseStamped),
            ("viewer/platform/twist", TwistStamped),
            ("viewer/joint_states", JointState),
            ("viewer/leg_force_commands", JointState),
            ("viewer/platform/desired_pose", PoseStamped),
            ("viewer/platform/desired_twist", TwistStamped),
        )
    }
    ros.add(probe)
    # Started once the probe listens to every topic: the lockstep loop holds at t = 0 until the
    # controller's first command, which waits for the simulator to have matched it.
    ros.wait_until(lambda: probe.count_subscribers("viewer/platform/desired_twist") == 1, 10.0, "the probe")
    simulator = SimulatorNode(context=ros.context, parameter_overrides=[Parameter("mode", value="lockstep")])
    controller = InverseDynamicsNode(context=ros.context)
    ros.wait_until(
        lambda: all(log.subscription.get_publisher_count() for log in logs.values()), 30.0, "every topic matched"
    )
    ros.add(simulator, controller)
    ros.wait_until(
        lambda: (
            logs["viewer/platform/pose"].messages
            and stamp_ns(logs["viewer/platform/pose"].latest().header.stamp) >= 400 * MS
        ),
        120.0,
        "400 ms simulated",
    )
    ros.executor.remove_node(simulator)
    ros.executor.remove_node(controller)
    simulator.stop()
    by_stamp = {
        topic: {stamp_ns(m.header.stamp): m for m in log.snapshot()}
        for topic, log in logs.items()
        if topic != "leg_forces"
    }
    states = sorted(by_stamp["platform/pose"])
    window = [s for s in first_of_each_period(states, 10 * MS) if 10 * MS <= s <= 390 * MS]
    assert window == list(range(10 * MS, 391 * MS, 10 * MS)), window[:5]  # one step per command: every 1 ms
    for thinned, full in (
        ("viewer/platform/pose", "platform/pose"),
        ("viewer/platform/twist", "platform/twist"),
        ("viewer/joint_states", "joint_states"),
        ("viewer/platform/desired_pose", "platform/desired_pose"),
        ("viewer/platform/desired_twist", "platform/desired_twist"),
    ):
        carried = [s for s in sorted(by_stamp[thinned]) if 10 * MS <= s <= 390 * MS]
        assert carried == window, (thinned, sorted(set(carried) ^ set(window))[:5])
        for s in carried:
            assert by_stamp[thinned][s] == by_stamp[full][s], (thinned, s)
    commands = {s: np.array(m.effort) for s, m in by_stamp["viewer/leg_force_commands"].items()}
    sent = {tuple(m.data) for m in logs["leg_forces"].snapshot()}
    for s in window:
        assert s - MS in commands, s
        applied = np.array(by_stamp["joint_states"][s].effort)  # over the step (s - 1 ms, s]
        np.testing.assert_array_equal(commands[s - MS], applied)
        assert tuple(commands[s - MS]) in sent  # ... and it is a command the controller sent
    # Not destroyed here: a callback the executor had taken before remove_node may still run, and
    # would publish through a destroyed handle. The session's close stops the executor first.
