"""The hand-written CDR decoders (leg_forces in the simulator, trajectories in the controller) agree
with rclpy's own serialization on every message, well-formed or not; the serialized state messages
are the messages."""

import numpy as np
import pytest
from geometry_msgs.msg import Transform, Twist
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from stewart_ros.ros.cdr import leg_forces_from_cdr, trajectory_from_cdr
from stewart_ros.ros.conversions import MessageError, leg_forces_to_array, parse_trajectory

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
dimensions = st.lists(
    st.builds(
        MultiArrayDimension,
        label=st.text(max_size=12),
        size=st.sampled_from([0, 1, 6, 7, 2**32 - 1]),
        stride=st.integers(0, 2**32 - 1),
    ),
    max_size=3,
)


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


@pytest.mark.parametrize(
    "data", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00\x05\x00\x00\x00", b"\x01\x02\x03\x04" * 8]
)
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
@given(
    position=st.lists(FINITE, min_size=3, max_size=3),
    rotation_vector=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    stamp=STAMPS,
    frame=FRAMES,
)
def test_serialized_pose_is_the_message(position, rotation_vector, stamp, frame):
    from stewart_ros.model.rotations import exp_so3
    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.conversions import pose_stamped

    rotation = exp_so3(np.array(rotation_vector))
    x = PlatformState(np.array(position), rotation, np.zeros(3), np.zeros(3)).packed()
    same_as_rclpy(pose_stamped(position, rotation, stamp, frame), StateMessages(frame, "platform").pose(x, stamp))


@settings(max_examples=200, deadline=None)
@given(values=st.lists(FINITE, min_size=6, max_size=6), stamp=STAMPS, frame=FRAMES)
def test_serialized_twist_is_the_message(values, stamp, frame):
    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.conversions import twist_stamped

    x = PlatformState(np.zeros(3), np.eye(3), np.array(values[:3]), np.array(values[3:])).packed()
    same_as_rclpy(twist_stamped(values[:3], values[3:], stamp, frame), StateMessages(frame, "platform").twist(x, stamp))


@settings(max_examples=200, deadline=None)
@given(values=st.lists(FINITE, min_size=18, max_size=18), stamp=STAMPS)
def test_serialized_joint_state_and_clock_are_the_messages(values, stamp):
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    from stewart_ros.ros.cdr import clock_cdr, joint_state_cdr
    from stewart_ros.ros.conversions import joint_state
    from stewart_ros.ros.stamps import ns_to_stamp

    lengths, rates, forces = values[:6], values[6:12], values[12:]
    same_as_rclpy(joint_state(lengths, rates, forces, stamp), joint_state_cdr(lengths, rates, forces, stamp))
    same_as_rclpy(Clock(clock=ns_to_stamp(stamp, Time)), clock_cdr(stamp))


@settings(max_examples=200, deadline=None)
@given(forces=st.lists(FINITE, min_size=6, max_size=6))
def test_serialized_command_is_the_message_and_decodes(forces):
    from stewart_ros.ros.cdr import leg_forces_cdr

    raw = leg_forces_cdr(forces)
    same_as_rclpy(Float64MultiArray(data=forces), raw)
    assert leg_forces_from_cdr(raw).tolist() == forces


# -- the controller's trajectory decoder -----------------------------------------------------------


def mostly(good, bad):
    """Values from good nine times in ten: each message has many places to go wrong."""
    return st.integers(0, 9).flatmap(lambda pick: good if pick else bad)


ANY_FLOAT = mostly(st.floats(-2, 2), floats)
NEAR_UNIT = mostly(
    st.sampled_from([(0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0005), (0.0, 0.6, 0.0, 0.8)]),
    st.sampled_from(
        [(0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.01), (1e300, 1e300, 0.0, 0.0), (float("nan"), 0.0, 0.0, 1.0)]
    ),
)


@st.composite
def trajectories(draw):
    """Trajectory messages of every shape the contract refuses, and well-formed ones: joint names,
    point count, per-point counts of transforms/velocities/accelerations, times, values."""
    names = draw(mostly(st.just(["platform"]), st.sampled_from([[], ["leg_1"], ["platform", "platform"]])))
    message = MultiDOFJointTrajectory(joint_names=names)
    message.header.stamp.sec, message.header.stamp.nanosec = (
        draw(st.integers(0, 2**31 - 1)),
        draw(st.integers(0, 10**9 - 1)),
    )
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
            t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (
                draw(ANY_FLOAT) for _ in range(6)
            )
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
    for name in (
        "times_ns",
        "positions",
        "rotations",
        "velocities",
        "angular_velocities",
        "accelerations",
        "angular_accelerations",
    ):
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
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.stamps import ns_to_stamp, stamp_to_ns

    ns = stamp_to_ns(Time(sec=sec, nanosec=nanosec))
    assert stamp_to_ns(ns_to_stamp(ns, Time)) == ns
    home = PlatformState(np.array([0.0, 0.0, 0.38]), np.eye(3), np.zeros(3), np.zeros(3)).packed()
    answer = deserialize_message(StateMessages("base", "platform").pose(home, ns), PoseStamped)
    assert stamp_to_ns(answer.header.stamp) == ns
    if ns < 2**31 * 10**9:
        assert answer.header.stamp.nanosec < 10**9  # normalised wherever it can be


# -- nav_msgs/Odometry: the controllers' state in one message ------------------------------------------

QUATERNION_PARTS = st.one_of(st.floats(-1, 1), st.sampled_from([np.nan, np.inf, 0.0, 2.0]))


def odometry_message(stamp, frame, child, position, quaternion, linear, angular):
    """An Odometry built field by field in rclpy (the reference for both directions)."""
    from nav_msgs.msg import Odometry

    message = Odometry()
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(int(stamp), 10**9)
    message.header.frame_id, message.child_frame_id = frame, child
    p, o = message.pose.pose.position, message.pose.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    t = message.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in linear)
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in angular)
    return message


@settings(max_examples=300, deadline=None)
@given(
    position=st.lists(FINITE, min_size=3, max_size=3),
    rotation_vector=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    twist=st.lists(FINITE, min_size=6, max_size=6),
    stamp=STAMPS,
    frame=FRAMES,
    child=FRAMES,
)
def test_serialized_odometry_is_the_message_with_the_twist_in_the_child_frame(
    position, rotation_vector, twist, stamp, frame, child
):
    """REP 105: the twist of an Odometry is in child_frame_id. The state's twist is in the base
    frame, so the message carries R^T v and R^T w."""
    from scipy.spatial.transform import Rotation

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages

    rotation = Rotation.from_rotvec(rotation_vector).as_matrix()
    x, y, z, w = Rotation.from_matrix(rotation).as_quat(canonical=True)
    velocity, angular_velocity = np.array(twist[:3]), np.array(twist[3:])
    message = odometry_message(
        stamp, frame, child, position, [x, y, z, w], rotation.T @ velocity, rotation.T @ angular_velocity
    )
    state = PlatformState(np.array(position), rotation, velocity, angular_velocity).packed()
    raw = StateMessages(frame, child).odometry(state, stamp)
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    back = deserialize_message(raw, Odometry)
    assert len(raw) == len(serialize_message(message))
    assert (back.header, back.child_frame_id) == (message.header, message.child_frame_id)
    got = [
        back.pose.pose.position.x,
        back.pose.pose.position.y,
        back.pose.pose.position.z,
        back.pose.pose.orientation.x,
        back.pose.pose.orientation.y,
        back.pose.pose.orientation.z,
        back.pose.pose.orientation.w,
        back.twist.twist.linear.x,
        back.twist.twist.linear.y,
        back.twist.twist.linear.z,
        back.twist.twist.angular.x,
        back.twist.twist.angular.y,
        back.twist.twist.angular.z,
    ]
    want = [*position, x, y, z, w, *(rotation.T @ velocity), *(rotation.T @ angular_velocity)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert not any(back.pose.covariance) and not any(back.twist.covariance)


@settings(max_examples=400, deadline=None)
@given(
    position=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, np.inf])), min_size=3, max_size=3),
    quaternion=st.lists(QUATERNION_PARTS, min_size=4, max_size=4),
    twist=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, -np.inf])), min_size=6, max_size=6),
    stamp=STAMPS,
    frame=FRAMES,
    child=FRAMES,
)
def test_odometry_decoder_agrees_with_rclpys_message(position, quaternion, twist, stamp, frame, child):
    """The raw decoder against rclpy's own deserialisation of the same bytes: the same state (twist
    turned into the base frame) or a refusal where the contract refuses (not finite, quaternion norm
    off 1 by more than 1e-3)."""
    from scipy.spatial.transform import Rotation

    from stewart_ros.ros.cdr import odometry_from_cdr
    from stewart_ros.ros.conversions import MessageError

    raw = serialize_message(odometry_message(stamp, frame, child, position, quaternion, twist[:3], twist[3:]))
    q = np.array(quaternion, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        acceptable = (
            np.all(np.isfinite(position))
            and np.all(np.isfinite(twist))
            and np.all(np.isfinite(q))
            and abs(np.linalg.norm(q) - 1.0) <= 1e-3
        )
    if not acceptable:
        with pytest.raises(MessageError):
            odometry_from_cdr(raw)
        return
    stamp_ns, got_frame, got_child, p, R, v, w = odometry_from_cdr(raw)
    rotation = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    assert (stamp_ns, got_frame, got_child) == (stamp, frame, child)
    np.testing.assert_allclose(p, position, rtol=0, atol=0)
    np.testing.assert_allclose(R, rotation, atol=1e-12)
    np.testing.assert_allclose(v, rotation @ np.array(twist[:3]), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(w, rotation @ np.array(twist[3:]), rtol=1e-12, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    position=st.lists(FINITE, min_size=3, max_size=3),
    rotation_vector=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    twist=st.lists(FINITE, min_size=6, max_size=6),
    stamp=STAMPS,
    frame=FRAMES,
    child=FRAMES,
)
def test_the_simulators_message_templates_are_the_messages(position, rotation_vector, twist, stamp, frame, child):
    """StateMessages (the simulator's packing for fixed frames) against rclpy reading the bytes back
    as the messages the general functions build, and the Odometry built in rclpy."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from scipy.spatial.transform import Rotation

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.conversions import pose_stamped, twist_stamped

    rotation = Rotation.from_rotvec(rotation_vector).as_matrix()
    x = PlatformState(np.array(position), rotation, np.array(twist[:3]), np.array(twist[3:])).packed()
    messages = StateMessages(frame, child)
    same_as_rclpy(pose_stamped(position, rotation, stamp, frame), messages.pose(x, stamp))
    same_as_rclpy(twist_stamped(twist[:3], twist[3:], stamp, frame), messages.twist(x, stamp))
    got = deserialize_message(messages.odometry(x, stamp), Odometry)
    # The Odometry built field by field in rclpy (REP 105: the twist in the child frame).
    quaternion = Rotation.from_matrix(rotation).as_quat(canonical=True)
    linear, angular = rotation.T @ np.array(twist[:3]), rotation.T @ np.array(twist[3:])
    want = odometry_message(stamp, frame, child, position, quaternion, linear, angular)
    assert (got.header, got.child_frame_id) == (want.header, want.child_frame_id)
    np.testing.assert_allclose(
        [got.pose.pose.orientation.w, got.twist.twist.linear.x, got.twist.twist.angular.z],
        [want.pose.pose.orientation.w, want.twist.twist.linear.x, want.twist.twist.angular.z],
        rtol=1e-12,
        atol=1e-12,
    )


@settings(max_examples=300, deadline=None)
@given(
    position=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, np.inf])), min_size=3, max_size=3),
    quaternion=st.lists(QUATERNION_PARTS, min_size=4, max_size=4),
    twist=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, -np.inf])), min_size=6, max_size=6),
    stamp=STAMPS,
    frame=FRAMES,
    child=FRAMES,
)
def test_the_fast_odometry_decoder_agrees_with_the_general_one(position, quaternion, twist, stamp, frame, child):
    from stewart_ros.ros.cdr import odometry_from_cdr, odometry_state_from_cdr
    from stewart_ros.ros.conversions import MessageError

    raw = serialize_message(odometry_message(stamp, frame, child, position, quaternion, twist[:3], twist[3:]))
    try:
        general = odometry_from_cdr(raw)
    except MessageError:
        with pytest.raises(MessageError):
            odometry_state_from_cdr(raw)
        return
    stamp_ns, got_frame, state = odometry_state_from_cdr(raw)
    assert (stamp_ns, got_frame) == general[:2]
    np.testing.assert_allclose(
        state, np.concatenate([general[3], general[4].ravel(), general[5], general[6]]), rtol=1e-12, atol=1e-12
    )
    for cut in (len(raw) - 1, len(raw) // 2, 20):  # truncated: refused, as the general decoder does
        with pytest.raises(MessageError):
            odometry_state_from_cdr(raw[:cut])


# -- rerun_viz's decoders of the stamped state, joint states -----------------------------------------


@settings(max_examples=300, deadline=None)
@given(
    position=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, np.inf])), min_size=3, max_size=3),
    quaternion=st.lists(QUATERNION_PARTS, min_size=4, max_size=4),
    twist=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, -np.inf])), min_size=6, max_size=6),
    stamp=STAMPS,
    frame=FRAMES,
)
def test_the_stamped_state_decoders_agree_with_the_message_path(position, quaternion, twist, stamp, frame):
    """pose_stamped_from_cdr and twist_stamped_from_cdr against rclpy's message of the same bytes
    through pose_to_arrays and twist_to_arrays: the same arrays, or a refusal of both."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.serialization import deserialize_message

    from stewart_ros.ros.cdr import pose_stamped_from_cdr, twist_stamped_from_cdr
    from stewart_ros.ros.conversions import pose_to_arrays, twist_to_arrays

    pose = PoseStamped()
    pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(stamp, 10**9)
    pose.header.frame_id = frame
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in position)
    o = pose.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    twisted = TwistStamped(header=pose.header)
    t = twisted.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (float(v) for v in twist)
    for message, decode, reference in (
        (pose, pose_stamped_from_cdr, lambda m: pose_to_arrays(m.pose)),
        (twisted, twist_stamped_from_cdr, lambda m: twist_to_arrays(m.twist)),
    ):
        raw = serialize_message(message)
        try:
            expected = reference(deserialize_message(raw, type(message)))
        except MessageError:
            with pytest.raises(MessageError):
                decode(raw)
            continue
        got_stamp, *got = decode(raw)
        assert got_stamp == stamp
        for a, b in zip(got, expected):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)
        for cut in (len(raw) - 1, len(raw) // 2, 6):
            with pytest.raises(MessageError):
                decode(raw[:cut])


@settings(max_examples=300, deadline=None)
@given(
    names=st.one_of(st.just([f"leg_{i}" for i in range(1, 7)]), st.lists(FRAMES, max_size=7)),
    arrays=st.tuples(*[st.lists(st.one_of(FINITE, st.sampled_from([np.nan, np.inf])), max_size=8)] * 3),
    stamp=STAMPS,
    frame=st.one_of(st.just(""), FRAMES),
)
def test_the_joint_state_decoder_agrees_with_rclpys_message(names, arrays, stamp, frame):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from stewart_ros.ros.cdr import joint_state_from_cdr

    message = JointState(name=names, position=arrays[0], velocity=arrays[1], effort=arrays[2])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 10**9)
    message.header.frame_id = frame
    raw = serialize_message(message)
    back = deserialize_message(raw, JointState)
    got_stamp, got_names, *got = joint_state_from_cdr(raw)
    assert (got_stamp, got_names) == (stamp, list(back.name))
    for a, b in zip(got, (back.position, back.velocity, back.effort)):
        np.testing.assert_array_equal(a, np.array(b, dtype=float))
    for cut in (len(raw) // 2, 10):  # (rclpy's bytes may end in a few more than the message holds)
        with pytest.raises(MessageError):
            joint_state_from_cdr(raw[:cut])


@settings(max_examples=100, deadline=None)
@given(values=st.lists(st.one_of(FINITE, st.sampled_from([np.nan, -np.inf])), min_size=18, max_size=18), stamp=STAMPS)
def test_the_simulators_joint_state_is_read_by_the_direct_path_as_by_the_general_one(values, stamp):
    from stewart_ros.ros import cdr, conversions

    raw = cdr.joint_state_cdr(values[:6], values[6:12], values[12:], stamp)
    fast = cdr.joint_state_from_cdr(raw)
    general = cdr.joint_state_from_cdr(raw + bytes(8))  # another length: the general path
    assert fast[:2] == general[:2] == (stamp, conversions.LEG_NAMES)
    for a, b, want in zip(fast[2:], general[2:], (values[:6], values[6:12], values[12:])):
        np.testing.assert_array_equal(a, want)
        np.testing.assert_array_equal(b, want)
    for cut in (len(raw) - 1, len(raw) - 48, 100):
        with pytest.raises(MessageError):
            cdr.joint_state_from_cdr(raw[:cut])
