"""``platform/markers``: the mechanism as a ``visualization_msgs/MarkerArray`` in the base frame, which
RViz and Foxglove draw without any /tf (fixed frame = the base frame).

Namespaces (each marker keeps its ns and id from message to message, so a viewer replaces it):

==========  ===  ==============================================================================
ns          id   marker
==========  ===  ==============================================================================
plates      0    the base plate (CYLINDER), as in the URDF (stewart_ros.description.urdf)
plates      1    the platform plate at the pose
hinges      0    the base hinges A_i (SPHERE_LIST, one colour per leg)
hinges      1    the platform hinges B_i at the pose
legs        i-1  leg i from A_i to B_i (CYLINDER), coloured by its force: blue = pull, grey = 0,
                 red = push, full colour at max_force (rerun_viz's colours); twice as thick at
                 a stroke limit
forces      i-1  the force of leg i on the platform (ARROW from B_i along the leg, 0.15 m at
                 max_force); DELETE when no forces are given or the force draws shorter than 1 um
desired     0    the desired platform plate (CYLINDER, translucent green); DELETE without a
                 desired pose
desired     1    the desired platform frame's axes (LINE_LIST, x red, y green, z blue)
==========  ===  ==============================================================================

Building the array costs a few milliseconds of Python (rclpy message objects): publish it at 10-30 Hz
of wall time, not with every state.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from stewart_ros.description.urdf import LEG_COLORS, MATERIALS, leg_geometry, plate_geometry
from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import matrix_to_quaternion

ARROW_LENGTH_AT_MAX_FORCE = 0.15  # m
SHORTEST_ARROW = 1e-6  # m: a shorter arrow has no direction a viewer can draw
GREY, RED, BLUE = (
    np.array([150.0, 150.0, 150.0]) / 255,
    np.array([220.0, 30.0, 30.0]) / 255,
    np.array([30.0, 80.0, 220.0]) / 255,
)
DESIRED_RGBA = (60 / 255, 200 / 255, 90 / 255, 0.35)
AXIS_RGBA = [(0.9, 0.1, 0.3, 1.0), (0.24, 0.7, 0.3, 1.0), (0.0, 0.5, 0.78, 1.0)]
AXIS_LENGTH = 0.05  # m


def force_rgb(forces, max_force: float) -> np.ndarray:
    """(6, 3) RGB in [0, 1]: blue for a pull, grey at zero, red for a push, full at max_force."""
    s = np.clip(np.asarray(forces, dtype=float) / max_force, -1.0, 1.0)[:, None]
    return np.where(s >= 0, GREY + s * (RED - GREY), GREY - s * (BLUE - GREY))


def _rgba(rgb, alpha: float = 1.0) -> ColorRGBA:
    r, g, b = (float(c) for c in rgb[:3])
    return ColorRGBA(r=r, g=g, b=b, a=float(alpha))


def _point(p) -> Point:
    x, y, z = (float(v) for v in p)
    return Point(x=x, y=y, z=z)


def _pose(position, rotation=None) -> Pose:
    pose = Pose(position=_point(position))
    if rotation is not None:
        w, x, y, z = matrix_to_quaternion(np.asarray(rotation, dtype=float)).tolist()
        pose.orientation = Quaternion(x=x, y=y, z=z, w=w)
    return pose


def _along(direction) -> Quaternion:
    """The rotation taking z onto the unit vector: half way between them (legs never point straight
    down, where it is undefined)."""
    x, y, z = (float(v) for v in direction)
    w, qx, qy = 1.0 + z, -y, x
    norm = math.sqrt(w * w + qx * qx + qy * qy)
    return Quaternion(x=qx / norm, y=qy / norm, z=0.0, w=w / norm)


def _marker(header: Header, ns: str, id_: int, kind: int, **fields) -> Marker:
    return Marker(header=header, ns=ns, id=id_, type=kind, action=Marker.ADD, **fields)


def _deleted(header: Header, ns: str, id_: int) -> Marker:
    return Marker(header=header, ns=ns, id=id_, action=Marker.DELETE)


def _plate(header, ns, id_, points, legs_above: bool, position, rotation, rgba) -> Marker:
    plate = plate_geometry(points, legs_above)
    centre = np.asarray(position, dtype=float) + np.asarray(rotation, dtype=float) @ plate.centre
    return _marker(
        header,
        ns,
        id_,
        Marker.CYLINDER,
        pose=_pose(centre, rotation),
        scale=Vector3(x=2 * plate.radius, y=2 * plate.radius, z=plate.thickness),
        color=_rgba(rgba, rgba[3]),
    )


def platform_markers(
    platform: Platform,
    position,
    rotation,
    forces=None,
    desired_position=None,
    desired_rotation=None,
    stamp_ns: int = 0,
    frame_id: str = "base",
    at_limit=None,
) -> MarkerArray:
    """The markers of the module docstring for one state.

    position (3,) m and rotation (3, 3) are the platform pose in the base frame; forces (6,) N the
    leg forces (None: grey legs, no arrows); desired_position and desired_rotation the desired pose
    (None: the desired markers are deleted); stamp_ns the header stamp (simulation time, ns);
    at_limit (6,) bool which legs are at a stroke limit (default: from the lengths)."""
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)
    legs = inverse_kinematics(platform, position, rotation)
    tops = position + legs.offsets
    geometry = leg_geometry(platform)
    leg_rgb = np.tile(GREY, (6, 1)) if forces is None else force_rgb(forces, platform.max_force)
    if at_limit is None:
        at_limit = (legs.lengths <= platform.min_leg_length + 1e-9) | (legs.lengths >= platform.max_leg_length - 1e-9)
    hinge_colors = [_rgba(np.array(c) / 255) for c in LEG_COLORS]
    hinge_scale = Vector3(x=2 * geometry.hinge_radius, y=2 * geometry.hinge_radius, z=2 * geometry.hinge_radius)

    markers = [
        _plate(header, "plates", 0, platform.base_points, True, np.zeros(3), np.eye(3), MATERIALS["stewart_base"]),
        _plate(header, "plates", 1, platform.platform_points, False, position, rotation, MATERIALS["stewart_platform"]),
        _marker(
            header,
            "hinges",
            0,
            Marker.SPHERE_LIST,
            pose=_pose(np.zeros(3)),
            scale=hinge_scale,
            color=_rgba((1.0, 1.0, 1.0)),
            points=[_point(p) for p in platform.base_points],
            colors=hinge_colors,
        ),
        _marker(
            header,
            "hinges",
            1,
            Marker.SPHERE_LIST,
            pose=_pose(np.zeros(3)),
            scale=hinge_scale,
            color=_rgba((1.0, 1.0, 1.0)),
            points=[_point(p) for p in tops],
            colors=hinge_colors,
        ),
    ]
    for k in range(6):
        diameter = 2 * geometry.tube_radius * (2.0 if at_limit[k] else 1.0)
        pose = Pose(position=_point((platform.base_points[k] + tops[k]) / 2), orientation=_along(legs.directions[k]))
        markers.append(
            _marker(
                header,
                "legs",
                k,
                Marker.CYLINDER,
                pose=pose,
                color=_rgba(leg_rgb[k]),
                scale=Vector3(x=diameter, y=diameter, z=float(legs.lengths[k])),
            )
        )
    scale = ARROW_LENGTH_AT_MAX_FORCE / platform.max_force
    for k in range(6):
        length = None if forces is None else float(forces[k]) * scale
        if length is None or not math.isfinite(length) or abs(length) < SHORTEST_ARROW:
            markers.append(_deleted(header, "forces", k))
            continue
        tip = tops[k] + legs.directions[k] * length
        markers.append(
            _marker(
                header,
                "forces",
                k,
                Marker.ARROW,
                pose=_pose(np.zeros(3)),
                points=[_point(tops[k]), _point(tip)],
                color=_rgba(leg_rgb[k]),
                scale=Vector3(x=0.004, y=0.008, z=0.0),
            )
        )
    if desired_position is None or desired_rotation is None:
        markers += [_deleted(header, "desired", 0), _deleted(header, "desired", 1)]
    else:
        desired_position = np.asarray(desired_position, dtype=float)
        desired_rotation = np.asarray(desired_rotation, dtype=float)
        markers.append(
            _plate(
                header, "desired", 0, platform.platform_points, False, desired_position, desired_rotation, DESIRED_RGBA
            )
        )
        ends = [desired_position + AXIS_LENGTH * desired_rotation[:, axis] for axis in range(3)]
        markers.append(
            _marker(
                header,
                "desired",
                1,
                Marker.LINE_LIST,
                pose=_pose(np.zeros(3)),
                scale=Vector3(x=0.003, y=0.0, z=0.0),
                color=_rgba((1.0, 1.0, 1.0)),
                points=[_point(p) for end in ends for p in (desired_position, end)],
                colors=[_rgba(c) for c in AXIS_RGBA for _ in range(2)],
            )
        )
    return MarkerArray(markers=markers)
