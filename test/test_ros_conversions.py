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
