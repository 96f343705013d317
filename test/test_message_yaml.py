"""stewart_ros.ros.message_yaml without a ROS graph: messages filled from the YAML `ros2 topic pub`
takes and dumped as `ros2 topic echo` prints them. Oracles: the message classes' own fields and
defaults, and ros2's conventions (integers for floating-point fields, 'now' and 'auto')."""

from __future__ import annotations

import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros.ros.message_yaml import (
    MessageFieldError,
    element_type,
    fill_message,
    load_values,
    message_class,
    message_to_data,
    to_yaml,
)


def test_nested_fields_sequences_and_integers_for_floats():
    message = fill_message(
        MultiDOFJointTrajectory(),
        load_values(
            "{header: {frame_id: base}, joint_names: [platform], points: [{transforms: [{translation: {z: 0.39}, "
            "rotation: {w: 1}}], time_from_start: {sec: 1}}]}"
        ),
    )
    assert message.header.frame_id == "base" and list(message.joint_names) == ["platform"]
    point = message.points[0]
    assert point.transforms[0].translation.z == 0.39 and point.transforms[0].rotation.w == 1.0
    assert point.time_from_start.sec == 1 and point.velocities == []
    assert list(fill_message(Float64MultiArray(), {"data": [1, 2.5]}).data) == [1.0, 2.5]


def test_now_and_auto_take_the_clock():
    stamp = Time(sec=12, nanosec=34)
    wrench = fill_message(WrenchStamped(), {"header": {"stamp": "now", "frame_id": "platform"}}, now=lambda: stamp)
    assert wrench.header.stamp == stamp and wrench.header.frame_id == "platform"
    assert fill_message(WrenchStamped(), {"header": "auto"}, now=lambda: stamp).header.stamp == stamp


@pytest.mark.parametrize(
    "values, says",
    [
        ({"wrench": {"forc": {"x": 1.0}}}, "wrench.forc: Wrench has no such field (it has force, torque)"),
        ({"wrench": {"force": {"x": "fast"}}}, "wrench.force.x: expected a number"),
        ({"wrench": {"force": {"x": True}}}, "wrench.force.x: expected a number"),
        ({"header": {"stamp": {"sec": 1.5}}}, "header.stamp.sec: expected an integer"),
        ({"header": {"stamp": {"sec": 2**40}}}, "header.stamp.sec: 1099511627776 does not fit this field"),
        ({"header": {"frame_id": 3}}, "header.frame_id: expected a string"),
        ({"wrench": 5}, "wrench: expected a mapping"),
        ({"header": "now"}, "header: expected a mapping"),
    ],
)
def test_values_that_do_not_fit_name_the_field(values, says):
    with pytest.raises(MessageFieldError) as refused:
        fill_message(WrenchStamped(), values)
    assert says in str(refused.value)


def test_types_and_yaml_errors_are_said():
    assert message_class("nav_msgs/msg/Odometry") is Odometry and message_class("nav_msgs/Odometry") is Odometry
    for name in ("nav_msgs/msg/NoSuch", "no_such_package/msg/X", "Odometry"):
        with pytest.raises(MessageFieldError):
            message_class(name)
    with pytest.raises(MessageFieldError, match="not YAML"):
        load_values("{wrench: [")
    assert element_type("sequence<rcl_interfaces/FloatingPointRange, 1>") == ("rcl_interfaces/FloatingPointRange", True)
    assert element_type("double[36]") == ("double", True) and element_type("string") == ("string", False)


def test_what_echo_prints_reads_back_as_the_message():
    odometry = Odometry(child_frame_id="platform")
    odometry.pose.pose.position.z = 0.3825
    odometry.pose.covariance[0] = 1e-6
    data = yaml.safe_load(to_yaml(message_to_data(odometry)))
    assert data["child_frame_id"] == "platform" and data["pose"]["pose"]["position"]["z"] == 0.3825
    assert len(data["pose"]["covariance"]) == 36 and data["pose"]["covariance"][0] == 1e-6
    assert "covariance: [" in to_yaml(message_to_data(odometry))  # a list of numbers on one line
    assert fill_message(Odometry(), data) == odometry
