"""What the simulator publishes for RViz and Foxglove (stewart_ros.ros.viewer_topics), over real DDS,
against msg_docs/README.md and an independent reader: the URDF on ``robot_description`` as a late
subscriber receives it (transient local), parsed by yourdfpy and moved by yourdfpy's forward
kinematics to the joints of ``description/joint_states``, must put the platform link at the pose the
simulator publishes on ``platform/pose`` and every piston at its platform hinge B_i = p + R b_i of the
platform file; ``platform/markers`` must draw the legs at the lengths of ``joint_states``."""

from __future__ import annotations

import io

import numpy as np
import pytest
import yourdfpy
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from stewart_ros.model.platform import paper_platform
from stewart_ros.ros.simulator_node import SimulatorNode

from ros_helpers import LATCHED, RosSession, TopicLog, pose_arrays, stamp_ns, warm_numba_cache

TOLERANCE_M = 1e-9
# A pose away from home in every coordinate, so that a swapped axis or a transposed rotation shows.
POSITION = np.array([0.012, -0.008, 0.41])
QUATERNION_XYZW = Rotation.from_euler("xyz", [6.0, -4.0, 15.0], degrees=True).as_quat()


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()


def start_simulator(ros: RosSession) -> SimulatorNode:
    """A lockstep simulator with no controller: it holds its initial pose and re-sends it."""
    parameters = dict(
        mode="lockstep",
        initial_position=POSITION.tolist(),
        initial_orientation=QUATERNION_XYZW.tolist(),
        viewer_rate=50.0,
    )
    simulator = SimulatorNode(
        context=ros.context, parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()]
    )
    ros.add(simulator)
    return simulator


def test_a_late_viewer_gets_the_urdf_and_its_tree_stands_at_the_published_pose(ros):
    platform = paper_platform()
    start_simulator(ros)
    probe = ros.node("viewer_probe")
    poses = TopicLog(probe, PoseStamped, "platform/pose")
    legs = TopicLog(probe, JointState, "joint_states")
    ros.add(probe)
    pose = poses.wait_for(timeout=30.0, what="a pose")
    legs.wait_for(timeout=30.0, what="a joint state")
    # Subscribed only now, after the simulator has published it: transient local delivers it anyway.
    descriptions = TopicLog(probe, String, "robot_description", LATCHED)
    tree = TopicLog(probe, JointState, "description/joint_states")
    text = descriptions.wait_for(timeout=30.0, what="robot_description").data
    joints = tree.wait_for(timeout=30.0, what="description/joint_states")

    robot = yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False, build_collision_scene_graph=False)
    assert robot.validate(), robot.errors
    # Every joint of the tree that moves is in the message, so robot_state_publisher has all of /tf.
    assert set(joints.name) == set(robot.actuated_joint_names)
    assert len(joints.position) == len(joints.velocity) == len(joints.effort) == len(joints.name)
    assert stamp_ns(joints.header.stamp) == stamp_ns(pose.header.stamp) == 0  # lockstep time stands
    robot.update_cfg(dict(zip(joints.name, joints.position)))

    position, quaternion = pose_arrays(pose)
    np.testing.assert_allclose(position, POSITION, rtol=0, atol=TOLERANCE_M)
    rotation = Rotation.from_quat(quaternion).as_matrix()
    top = robot.get_transform("platform", "base")
    np.testing.assert_allclose(top[:3, 3], position, rtol=0, atol=TOLERANCE_M)
    np.testing.assert_allclose(top[:3, :3], rotation, rtol=0, atol=1e-9)
    by_name = dict(zip(joints.name, joints.position))
    for k in range(6):
        hinge = position + rotation @ platform.platform_points[k]
        piston = robot.get_transform(f"leg_{k + 1}_piston", "base")
        np.testing.assert_allclose(piston[:3, 3], hinge, rtol=0, atol=TOLERANCE_M)
        assert by_name[f"leg_{k + 1}"] == pytest.approx(
            np.linalg.norm(hinge - platform.base_points[k]), abs=TOLERANCE_M
        )
    # The platform is held at rest: every joint rate is zero; the legs carry no applied force yet.
    assert np.all(np.asarray(joints.velocity) == 0.0)
    assert np.all(np.asarray(joints.effort) == 0.0)


def test_markers_draw_the_legs_at_their_lengths_and_the_controllers_desired_pose(ros):
    platform = paper_platform()
    start_simulator(ros)
    probe = ros.node("marker_probe")
    legs = TopicLog(probe, JointState, "joint_states")
    arrays = TopicLog(probe, MarkerArray, "platform/markers")
    ros.add(probe)
    lengths = np.asarray(legs.wait_for(timeout=30.0, what="a joint state").position)

    def keyed(array: MarkerArray) -> dict:
        return {(m.ns, m.id): m for m in array.markers}

    markers = keyed(arrays.wait_for(timeout=30.0, what="markers"))
    assert all(m.header.frame_id == "base" for m in markers.values())
    for k in range(6):
        leg = markers[("legs", k)]
        assert leg.type == Marker.CYLINDER and leg.action == Marker.ADD
        assert leg.scale.z == pytest.approx(lengths[k], abs=TOLERANCE_M)
        # The cylinder's centre is half way between the hinges A_i and B_i.
        hinge = POSITION + Rotation.from_quat(QUATERNION_XYZW).as_matrix() @ platform.platform_points[k]
        centre = np.array([leg.pose.position.x, leg.pose.position.y, leg.pose.position.z])
        np.testing.assert_allclose(centre, (platform.base_points[k] + hinge) / 2, rtol=0, atol=TOLERANCE_M)
        assert markers[("forces", k)].action == Marker.DELETE  # no force applied
    assert markers[("desired", 0)].action == Marker.DELETE  # no controller, no desired pose

    # An external controller's desired pose: the simulator follows platform/desired_pose while
    # somebody shows the markers, and draws it.
    desired_position = POSITION + [0.0, 0.0, 0.01]
    publisher = probe.create_publisher(PoseStamped, "platform/desired_pose", 10)
    message = PoseStamped()
    message.header.frame_id = "base"
    message.pose.position.x, message.pose.position.y, message.pose.position.z = desired_position.tolist()
    message.pose.orientation.w = 1.0

    def origin(array: MarkerArray):
        """The first point of the desired frame's axes (LINE_LIST from the frame's origin), or None."""
        axes = keyed(array)[("desired", 1)]
        return np.array([axes.points[0].x, axes.points[0].y, axes.points[0].z]) if axes.action == Marker.ADD else None

    def drawn(array: MarkerArray) -> bool:
        publisher.publish(message)  # until the simulator's subscription is matched
        return origin(array) is not None

    array = arrays.wait_for(drawn, timeout=30.0, what="the desired pose drawn")
    np.testing.assert_allclose(origin(array), desired_position, rtol=0, atol=TOLERANCE_M)
    assert keyed(array)[("desired", 0)].action == Marker.ADD
