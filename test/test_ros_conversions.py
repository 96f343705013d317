"""The hand-written CDR decoders (leg_forces in the simulator, trajectories in the controller) agree
with rclpy's own serialization on every message, well-formed or not; the serialized state messages
are the messages."""

import numpy as np
import pytest
from hypothesis import given, settings
from geometry_msgs.msg import Transform, Twist
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from stewart_ros.ros.conversions import (
    MessageError,
    leg_forces_from_cdr,
    leg_forces_to_array,
    parse_trajectory,
    trajectory_from_cdr,
)

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
dimensions = st.lists(
    st.builds(MultiArrayDimension, label=st.text(max_size=12), size=st.sampled_from([0, 1, 6, 7, 2**32 - 1]),
              stride=st.integers(0, 2**32 - 1)), max_size=3)  # fmt: skip


@settings(max_examples=400, deadline=None)
@given(data=st.lists(floats, max_size=9), dims=dimensions, offset=st.sampled_from([0, 0, 0, 1, 6]))
def test_decoder_agrees_with_the_message_path(data, dims, offset):
    message = Float64MultiArray(data=data)
    message.layout.dim = dims
    message.layout.data_offset = offset
    try:
        expected = leg_forces_to_array(message)
    except MessageError as error:
        with pytest.raises(MessageError):
            leg_forces_from_cdr(serialize_message(message))
        expected = error
    else:
        np.testing.assert_array_equal(leg_forces_from_cdr(serialize_message(message)), expected)


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00\x05\x00\x00\x00", b"\x01\x02\x03\x04" * 8])
def test_garbage_is_refused(data):
    with pytest.raises(MessageError):
        leg_forces_from_cdr(data)


def test_truncated_messages_are_refused():
    good = serialize_message(Float64MultiArray(data=[1.0] * 6))
    for cut in range(len(good)):
        with pytest.raises(MessageError):
            leg_forces_from_cdr(good[:cut])


# -- the simulator's serialized state messages -----------------------------------------------------

FINITE = st.floats(-1e6, 1e6, allow_nan=False)
STAMPS = st.integers(0, 2**31 * 10**9 - 1)  # a non-negative simulation time that fits a Time
FRAMES = st.text(st.characters(codec="ascii", exclude_categories=["Cc"]), max_size=13)


def same_as_rclpy(message, raw: bytes) -> None:
    """rclpy reads our bytes back as the message, and serializes the message to as many bytes (the
    padding rclpy writes is left uninitialised, so the bytes themselves may differ there)."""
    from rclpy.serialization import deserialize_message

    assert len(raw) == len(serialize_message(message))
    assert deserialize_message(raw, type(message)) == message


@settings(max_examples=200, deadline=None)
@given(position=st.lists(FINITE, min_size=3, max_size=3), rotation_vector=st.lists(st.floats(-3, 3), min_size=3,
       max_size=3), stamp=STAMPS, frame=FRAMES)  # fmt: skip
def test_serialized_pose_is_the_message(position, rotation_vector, stamp, frame):
    from stewart_ros.model.rotations import exp_so3
    from stewart_ros.ros.conversions import pose_stamped, pose_stamped_cdr

    rotation = exp_so3(np.array(rotation_vector))
    same_as_rclpy(pose_stamped(position, rotation, stamp, frame), pose_stamped_cdr(position, rotation, stamp, frame))


@settings(max_examples=200, deadline=None)
@given(values=st.lists(FINITE, min_size=6, max_size=6), stamp=STAMPS, frame=FRAMES)
def test_serialized_twist_is_the_message(values, stamp, frame):
    from stewart_ros.ros.conversions import twist_stamped, twist_stamped_cdr

    same_as_rclpy(twist_stamped(values[:3], values[3:], stamp, frame),
                  twist_stamped_cdr(values[:3], values[3:], stamp, frame))  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(values=st.lists(FINITE, min_size=18, max_size=18), stamp=STAMPS)
def test_serialized_joint_state_and_clock_are_the_messages(values, stamp):
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    from stewart_ros.ros.common import ns_to_stamp
    from stewart_ros.ros.conversions import clock_cdr, joint_state, joint_state_cdr

    lengths, rates, forces = values[:6], values[6:12], values[12:]
    same_as_rclpy(joint_state(lengths, rates, forces, stamp), joint_state_cdr(lengths, rates, forces, stamp))
    same_as_rclpy(Clock(clock=ns_to_stamp(stamp, Time)), clock_cdr(stamp))


@settings(max_examples=200, deadline=None)
@given(forces=st.lists(FINITE, min_size=6, max_size=6))
def test_serialized_command_is_the_message_and_decodes(forces):
    from stewart_ros.ros.conversions import leg_forces_cdr

    raw = leg_forces_cdr(forces)
    same_as_rclpy(Float64MultiArray(data=forces), raw)
    assert leg_forces_from_cdr(raw).tolist() == forces


# -- the controller's trajectory decoder -----------------------------------------------------------


def mostly(good, bad):
    """Values from good nine times in ten: each message has many places to go wrong."""
    return st.integers(0, 9).flatmap(lambda pick: good if pick else bad)


ANY_FLOAT = mostly(st.floats(-2, 2), floats)
NEAR_UNIT = mostly(st.sampled_from([(0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0005), (0.0, 0.6, 0.0, 0.8)]),
                   st.sampled_from([(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.01), (1e300, 1e300, 0.0, 0.0),
                                    (float("nan"), 0.0, 0.0, 1.0)]))  # fmt: skip


@st.composite
def trajectories(draw):
    """Trajectory messages of every shape the contract refuses, and well-formed ones: joint names,
    point count, per-point counts of transforms/velocities/accelerations, times, values."""
    names = draw(mostly(st.just(["platform"]), st.sampled_from([[], ["leg_1"], ["platform", "platform"]])))
    message = MultiDOFJointTrajectory(joint_names=names)
    message.header.stamp.sec, message.header.stamp.nanosec = draw(st.integers(0, 2**31 - 1)), draw(st.integers(0, 10**9 - 1))
    message.header.frame_id = draw(FRAMES)
    counts = draw(st.sampled_from([(1, 1, 1), (1, 0, 0), (1, 1, 0), (1, 0, 1)]))
    time = draw(mostly(st.integers(0, 10**9), st.integers(-(10**9), -1)))
    for _ in range(draw(mostly(st.integers(1, 5), st.just(0)))):
        point = MultiDOFJointTrajectoryPoint()
        c = draw(mostly(st.just(counts), st.tuples(*[st.integers(0, 2)] * 3)))

        def transform() -> Transform:
            t = Transform()
            t.translation.x, t.translation.y, t.translation.z = (draw(ANY_FLOAT) for _ in range(3))
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = draw(NEAR_UNIT)
            return t

        def twist() -> Twist:
            t = Twist()
            t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (draw(ANY_FLOAT) for _ in range(6))
            return t

        point.transforms = [transform() for _ in range(c[0])]
        point.velocities = [twist() for _ in range(c[1])]
        point.accelerations = [twist() for _ in range(c[2])]
        time += draw(mostly(st.sampled_from([10**6, 3 * 10**9 + 1]), st.sampled_from([0, -1])))
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(time, 10**9)
        message.points.append(point)
    return message


@settings(max_examples=600, deadline=None)
@given(message=trajectories())
def test_trajectory_decoder_agrees_with_the_message_path(message):
    """Same arrays for a good trajectory, the same reason for a bad one."""
    raw = serialize_message(message)
    try:
        expected = parse_trajectory(message)
    except MessageError as error:
        with pytest.raises(MessageError) as refused:
            trajectory_from_cdr(raw)
        assert str(refused.value) == str(error)
        return
    decoded = trajectory_from_cdr(raw)
    assert decoded.stamp_ns == expected.stamp_ns
    for name in ("times_ns", "positions", "rotations", "velocities", "angular_velocities", "accelerations",
                 "angular_accelerations"):  # fmt: skip
        np.testing.assert_array_equal(getattr(decoded, name), getattr(expected, name), err_msg=name)


def test_trajectory_arrays_are_the_points():
    """Against the points themselves, not the shared checks: times, positions, rotations (a turn of
    90 deg about z), and the twists."""
    message = MultiDOFJointTrajectory(joint_names=["platform"])
    for k in range(3):
        point = MultiDOFJointTrajectoryPoint()
        t = Transform()
        t.translation.x, t.translation.z = 0.01 * k, 0.38
        t.rotation.z, t.rotation.w = np.sin(np.pi / 4), np.cos(np.pi / 4)
        velocity, acceleration = Twist(), Twist()
        velocity.linear.x, velocity.angular.y = 0.01, 0.5 + k
        acceleration.linear.z, acceleration.angular.x = -1.0, 2.0
        point.transforms, point.velocities, point.accelerations = [t], [velocity], [acceleration]
        point.time_from_start.sec, point.time_from_start.nanosec = k, 5
        message.points.append(point)
    for parsed in (parse_trajectory(message), trajectory_from_cdr(serialize_message(message))):
        assert parsed.times_ns.tolist() == [5, 1_000_000_005, 2_000_000_005]
        np.testing.assert_allclose(parsed.positions, [[0.0, 0, 0.38], [0.01, 0, 0.38], [0.02, 0, 0.38]])
        np.testing.assert_allclose(parsed.rotations[1], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
        np.testing.assert_allclose(parsed.angular_velocities[:, 1], [0.5, 1.5, 2.5])
        np.testing.assert_allclose(parsed.velocities[:, 0], 0.01)
        np.testing.assert_allclose(parsed.accelerations, [[0, 0, -1.0]] * 3)
        np.testing.assert_allclose(parsed.angular_accelerations, [[2.0, 0, 0]] * 3)


def test_truncated_or_garbage_trajectories_are_refused():
    message = MultiDOFJointTrajectory(joint_names=["platform"])
    for k in range(2):
        point = MultiDOFJointTrajectoryPoint(transforms=[Transform()], velocities=[Twist()])
        point.transforms[0].rotation.w = 1.0
        point.time_from_start.nanosec = k
        message.points.append(point)
    good = serialize_message(message)
    assert trajectory_from_cdr(good).times_ns.tolist() == [0, 1]
    for cut in range(len(good)):
        with pytest.raises(MessageError):
            trajectory_from_cdr(good[:cut])
    with pytest.raises(MessageError, match="truncated"):
        trajectory_from_cdr(b"\x00\x01\x00\x00" + b"\xff" * 64)  # counts of 4 billion
    with pytest.raises(MessageError, match="not a CDR"):
        trajectory_from_cdr(b"\x05\x05\x00\x00" + good[4:])


@settings(max_examples=300, deadline=None)
@given(sec=st.integers(-(2**31), 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))
def test_an_answer_carries_the_time_of_any_stamp_it_answers(sec, nanosec):
    """A stamp may come in unnormalised (nanosec up to 2^32-1, so beyond sec's int32 range once
    normalised); what a node stamps with that time reads back as the same time."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PoseStamped

    from stewart_ros.ros.common import ns_to_stamp, stamp_to_ns
    from stewart_ros.ros.conversions import pose_stamped_cdr

    ns = stamp_to_ns(Time(sec=sec, nanosec=nanosec))
    assert stamp_to_ns(ns_to_stamp(ns, Time)) == ns
    answer = deserialize_message(pose_stamped_cdr([0.0, 0.0, 0.38], np.eye(3), ns, "base"), PoseStamped)
    assert stamp_to_ns(answer.header.stamp) == ns
    if ns < 2**31 * 10**9:
        assert answer.header.stamp.nanosec < 10**9  # normalised wherever it can be
