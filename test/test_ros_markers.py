"""platform/markers as stewart_ros.ros.markers builds them: every marker in the base frame, legs from
A_i to B_i coloured by force, force arrows at B_i along the legs, plates and the desired pose where
they belong. The expected geometry is computed here from the hinge points and the pose directly."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from scipy.spatial.transform import Rotation
from visualization_msgs.msg import Marker, MarkerArray

from stewart_ros.model.platform import paper_platform
from stewart_ros.ros.markers import ARROW_LENGTH_AT_MAX_FORCE, platform_markers

PLATFORM = paper_platform()
POSITION = PLATFORM.home_position + np.array([0.01, -0.02, 0.015])
ROTATION = Rotation.from_euler("xyz", [8, -5, 15], degrees=True).as_matrix()
FORCES = np.array([50.0, -30.0, 0.0, 200.0, -400.0, 1e-9])
DESIRED_POSITION = PLATFORM.home_position + np.array([0.0, 0.0, 0.02])
DESIRED_ROTATION = Rotation.from_euler("z", 10, degrees=True).as_matrix()


def quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    assert math.isclose(x * x + y * y + z * z + w * w, 1.0, abs_tol=1e-12)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def vector(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z])


def by_key(array: MarkerArray) -> dict:
    markers = {(m.ns, m.id): m for m in array.markers}
    assert len(markers) == len(array.markers), "two markers share an ns and id"
    return markers


@pytest.fixture(scope="module")
def markers():
    array = platform_markers(
        PLATFORM, POSITION, ROTATION, FORCES, DESIRED_POSITION, DESIRED_ROTATION, stamp_ns=1_234_567_890
    )
    # What goes over the wire: a well-formed message.
    return by_key(deserialize_message(serialize_message(array), MarkerArray))


def test_every_marker_is_in_the_base_frame_at_the_stamp(markers):
    assert {key[0] for key in markers} == {"plates", "hinges", "legs", "forces", "desired"}
    for marker in markers.values():
        assert marker.header.frame_id == "base"
        assert (marker.header.stamp.sec, marker.header.stamp.nanosec) == (1, 234_567_890)


def test_legs_run_from_the_base_hinges_to_the_platform_hinges(markers):
    tops = POSITION + PLATFORM.platform_points @ ROTATION.T
    for k in range(6):
        leg = markers["legs", k]
        assert leg.type == Marker.CYLINDER and leg.action == Marker.ADD
        axis = quaternion_matrix(leg.pose.orientation)[:, 2]
        centre, half = vector(leg.pose.position), leg.scale.z / 2
        np.testing.assert_allclose(centre - half * axis, PLATFORM.base_points[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(centre + half * axis, tops[k], rtol=0, atol=1e-12)
        assert leg.scale.x == leg.scale.y > 0
    np.testing.assert_allclose([vector(p) for p in markers["hinges", 0].points], PLATFORM.base_points, atol=1e-15)
    np.testing.assert_allclose([vector(p) for p in markers["hinges", 1].points], tops, atol=1e-12)


def test_legs_are_coloured_by_force(markers):
    colour = [markers["legs", k].color for k in range(6)]
    push, pull, zero, full_push, beyond_pull = colour[0], colour[1], colour[2], colour[3], colour[4]
    assert push.r > push.g and push.r > push.b  # red
    assert pull.b > pull.r and pull.b > pull.g  # blue
    assert zero.r == zero.g == zero.b  # grey
    # Full colour at max_force (200 N) and beyond, and a harder push is redder.
    assert full_push.r > push.r and full_push.g < push.g
    assert beyond_pull.b > pull.b
    grey = platform_markers(PLATFORM, POSITION, ROTATION)
    assert all(m.color.r == m.color.g == m.color.b for m in grey.markers if m.ns == "legs")


def test_force_arrows_push_the_platform_along_the_legs(markers):
    tops = POSITION + PLATFORM.platform_points @ ROTATION.T
    for k in range(6):
        arrow = markers["forces", k]
        if k in (2, 5):  # no force (1e-9 N draws 1e-12 m): nothing to draw
            assert arrow.action == Marker.DELETE
            continue
        assert arrow.type == Marker.ARROW and arrow.action == Marker.ADD
        start, end = (vector(p) for p in arrow.points)
        direction = (tops[k] - PLATFORM.base_points[k]) / np.linalg.norm(tops[k] - PLATFORM.base_points[k])
        np.testing.assert_allclose(start, tops[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            end - start, direction * FORCES[k] * ARROW_LENGTH_AT_MAX_FORCE / 200.0, rtol=0, atol=1e-12
        )


def test_plates_and_the_desired_pose(markers):
    base, top, desired = markers["plates", 0], markers["plates", 1], markers["desired", 0]
    # The base plate lies under the base hinges, the platform plates over their hinges, turned with
    # the pose they show.
    assert abs(base.pose.position.z + base.scale.z / 2 - PLATFORM.base_points[:, 2].mean()) < 1e-12
    for plate, position, rotation in ((top, POSITION, ROTATION), (desired, DESIRED_POSITION, DESIRED_ROTATION)):
        np.testing.assert_allclose(quaternion_matrix(plate.pose.orientation), rotation, atol=1e-12)
        lower_face = vector(plate.pose.position) - plate.scale.z / 2 * rotation[:, 2]
        hinge_plane = position + rotation @ [0.0, 0.0, PLATFORM.platform_points[:, 2].mean()]
        assert abs(np.dot(lower_face - hinge_plane, rotation[:, 2])) < 1e-12
        hinge_radius = np.max(np.hypot(PLATFORM.platform_points[:, 0], PLATFORM.platform_points[:, 1]))
        assert plate.scale.x == plate.scale.y > 2 * hinge_radius
    assert desired.color.a < 1.0  # see-through, so the platform shows through it
    axes = markers["desired", 1]
    assert axes.type == Marker.LINE_LIST and len(axes.points) == 6 == len(axes.colors)
    for axis in range(3):
        start, end = vector(axes.points[2 * axis]), vector(axes.points[2 * axis + 1])
        np.testing.assert_allclose(start, DESIRED_POSITION, atol=1e-15)
        np.testing.assert_allclose((end - start) / np.linalg.norm(end - start), DESIRED_ROTATION[:, axis], atol=1e-12)


def test_without_forces_or_desired_pose_their_markers_are_deleted():
    markers = by_key(platform_markers(PLATFORM, POSITION, ROTATION, frame_id="stewart/base"))
    assert all(markers["forces", k].action == Marker.DELETE for k in range(6))
    assert markers["desired", 0].action == markers["desired", 1].action == Marker.DELETE
    assert {m.header.frame_id for m in markers.values()} == {"stewart/base"}


def test_a_leg_at_a_stroke_limit_is_drawn_thicker():
    lengths_at = dict(at_limit=np.array([True, False, False, False, False, False]))
    markers = by_key(platform_markers(PLATFORM, POSITION, ROTATION, **lengths_at))
    assert markers["legs", 0].scale.x == 2 * markers["legs", 1].scale.x
