"""The hand-written CDR decoder of leg_forces agrees with rclpy's own serialization on every
message, well-formed or not."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from stewart_ros.ros.conversions import MessageError, leg_forces_from_cdr, leg_forces_to_array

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
