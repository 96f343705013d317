"""A URDF of a platform, and the joint positions that put its tree in a given platform pose.

URDF describes a tree; the Stewart platform is six closed loops (base - leg - platform). The loops
are cut at the platform hinges B_i (the spherical joints, which the tree leaves out):

* ``base`` (the root link, base frame {A}): the base plate, a disc at the base hinge circle with
  the hinges A_i on its upper face.
* Each leg i is a chain from ``base``: the universal joint at A_i as two revolute joints,
  ``leg_i_universal_x`` then ``leg_i_universal_y``, and the prismatic joint ``leg_i`` along the
  leg, whose position is the leg length l_i (m), as in the simulator's ``joint_states``.

      base --leg_i_universal_x--> leg_i_cross --leg_i_universal_y--> leg_i_cylinder --leg_i--> leg_i_piston

  The first revolute joint sits at A_i, turned so that at the platform's home pose the leg points
  along the cylinder's z axis with both universal angles zero (far from the universal joint's
  singularity at 90 degrees). ``leg_i_cylinder`` (origin A_i, z along the leg from A_i to B_i)
  carries the cylinder tube; ``leg_i_piston`` (origin B_i once ``leg_i`` = l_i, same axes) the
  piston rod, reaching back into the tube.
* The platform is a six-joint chain from ``base``: prismatic ``platform_x``, ``platform_y``,
  ``platform_z`` (the position of the platform frame's origin, m, in the base frame), then
  revolute ``platform_yaw`` (about z), ``platform_pitch`` (y), ``platform_roll`` (x), so that
  R = Rz(yaw) Ry(pitch) Rx(roll), the paper's Euler angles. Pitch at +-90 degrees is that chain's
  singularity, far outside any Stewart platform's workspace. Six joints instead of a ``floating``
  joint because robot_state_publisher publishes /tf only for joints it gets positions of in
  ``joint_states``, and a floating joint has no scalar position. ``platform`` (the platform frame
  {B}, origin at its centre of mass) carries the platform plate, the hinges B_i and the inertia.

Only the platform link has an inertial: the model gives each leg body's mass and centre of mass
but only the sum of their transverse moments of inertia. This description is for showing the
mechanism; the dynamics are the model's. Joint limits are the stroke limits for ``leg_i`` and the
geometric reach elsewhere; velocity limits are not known to the model and are set to a bound no
motion reaches.

Because the platform chain already gives /tf ``base -> ... -> platform``, a node that also
broadcasts ``base -> platform`` directly next to robot_state_publisher gives ``platform`` two
parents: do one or the other.
"""

from __future__ import annotations

import math
import weakref
import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np

from stewart_ros.model.kinematics import cross, inverse_kinematics
from stewart_ros.model.platform import Platform

LEGS = range(1, 7)
LEG_JOINTS = tuple(f"leg_{i}" for i in LEGS)
UNIVERSAL_JOINTS = tuple(f"leg_{i}_universal_{axis}" for i in LEGS for axis in "xy")
PLATFORM_JOINTS = ("platform_x", "platform_y", "platform_z", "platform_yaw", "platform_pitch", "platform_roll")
# Leg lengths first: a reader of the first six entries of joint_states still gets the legs.
JOINT_NAMES = LEG_JOINTS + UNIVERSAL_JOINTS + PLATFORM_JOINTS

LEG_COLORS = [(230, 25, 75), (60, 180, 75), (255, 200, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180)]
MATERIALS = {
    "stewart_base": (0.47, 0.47, 0.47, 1.0),
    "stewart_platform": (0.16, 0.47, 0.86, 1.0),
    "stewart_cylinder": (0.25, 0.25, 0.28, 1.0),
    "stewart_piston": (0.80, 0.80, 0.82, 1.0),
    **{f"stewart_leg_{i}": (*(c / 255 for c in LEG_COLORS[i - 1]), 1.0) for i in LEGS},
}
VELOCITY_BOUND = 100.0  # m/s or rad/s: URDF requires a velocity limit; the model has none


class PlateGeometry(NamedTuple):
    """A disc at a hinge circle, in its own frame (base frame for the base, platform frame for the
    platform)."""

    centre: np.ndarray  # (3,) m
    radius: float  # m
    thickness: float  # m


class LegGeometry(NamedTuple):
    tube_length: float  # m, from A_i along the leg
    tube_radius: float  # m
    rod_length: float  # m, from B_i back along the leg
    rod_radius: float  # m
    hinge_radius: float  # m, the spheres drawn at A_i and B_i


def plate_geometry(points: np.ndarray, legs_above: bool) -> PlateGeometry:
    """The plate of six hinges: a disc 15 % wider than the hinge circle, one tenth of its radius
    thick, with the hinges on the face towards the legs (the upper face of the base plate, the lower
    face of the platform plate)."""
    points = np.asarray(points, dtype=float)
    middle = points.mean(axis=0)
    radius = float(np.max(np.hypot(points[:, 0] - middle[0], points[:, 1] - middle[1])))
    thickness = 0.1 * radius
    side = -1.0 if legs_above else 1.0
    centre = np.array([middle[0], middle[1], middle[2] + side * thickness / 2])
    return PlateGeometry(centre, 1.15 * radius, thickness)


def leg_geometry(platform: Platform) -> LegGeometry:
    """Tube and rod sized so that the rod stays in the tube at the longest stroke and neither pokes
    past the far hinge at the shortest (where the platform's stroke allows both)."""
    shortest, longest = platform.min_leg_length, platform.max_leg_length
    rod = 0.9 * shortest
    tube = min(longest - rod + 0.05 * shortest, 0.9 * shortest)
    radius = 0.035 * shortest
    return LegGeometry(tube, radius, rod, 0.6 * radius, 1.2 * radius)


def _home_leg_turn(platform: Platform) -> tuple[np.ndarray, np.ndarray]:
    """Per leg, the pitch and yaw (rad) of the universal joint's mount: Rz(yaw) Ry(pitch) turns z
    onto the leg's direction at the platform's home pose."""
    s = inverse_kinematics(platform, platform.home_position, platform.home_rotation).directions
    pitch = np.arccos(np.clip(s[:, 2], -1.0, 1.0))
    yaw = np.arctan2(s[:, 1], s[:, 0])
    return pitch, yaw


def _mount_rotations(pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(6, 3, 3) Rz(yaw) Ry(pitch)."""
    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    zero = np.zeros_like(pitch)
    return np.stack(
        [
            np.stack([cy * cp, -sy, cy * sp], axis=-1),
            np.stack([sy * cp, cy, sy * sp], axis=-1),
            np.stack([-sp, zero, cp], axis=-1),
        ],
        axis=-2,
    )


def _number(value: float) -> str:
    # repr: the shortest text that reads back as the same double, so the tree is exact to rounding.
    return repr(float(value))


def _vector(values) -> str:
    return " ".join(_number(v) for v in values)


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_vector(xyz), rpy=_vector(rpy))


def _visual(link: ET.Element, name: str, shape: str, size: dict, material: str, xyz=(0.0, 0.0, 0.0)) -> None:
    visual = ET.SubElement(link, "visual", name=name)
    _origin(visual, xyz)
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, shape, {key: _number(value) for key, value in size.items()})
    ET.SubElement(visual, "material", name=material)


def _joint(
    robot: ET.Element,
    name: str,
    kind: str,
    parent: str,
    child: str,
    axis,
    xyz=(0.0, 0.0, 0.0),
    rpy=(0.0, 0.0, 0.0),
    limit: tuple[float, float, float] | None = None,
) -> None:
    """limit: (lower, upper, effort); continuous joints have none."""
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, xyz, rpy)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "axis", xyz=_vector(axis))
    if limit is not None:
        lower, upper, effort = limit
        ET.SubElement(
            joint,
            "limit",
            lower=_number(lower),
            upper=_number(upper),
            effort=_number(effort),
            velocity=_number(VELOCITY_BOUND),
        )


def robot_description(
    platform: Platform, base_frame: str = "base", platform_frame: str = "platform", name: str = "stewart_platform"
) -> str:
    """The URDF (an XML document as text) of the platform, with the tree of the module docstring.
    ``base_frame`` and ``platform_frame`` name the root link and the platform link (the simulator's
    frame ids); the other links are named after the legs and the platform chain."""
    robot = ET.Element("robot", name=name)
    for material, rgba in MATERIALS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=material), "color", rgba=_vector(rgba))

    legs = leg_geometry(platform)
    base = ET.SubElement(robot, "link", name=base_frame)
    plate = plate_geometry(platform.base_points, legs_above=True)
    _visual(
        base,
        "base_plate",
        "cylinder",
        {"radius": plate.radius, "length": plate.thickness},
        "stewart_base",
        plate.centre,
    )
    for i, point in zip(LEGS, platform.base_points):
        _visual(base, f"hinge_A{i}", "sphere", {"radius": legs.hinge_radius}, f"stewart_leg_{i}", point)

    pitch, yaw = _home_leg_turn(platform)
    for k, i in enumerate(LEGS):
        cross, cylinder, piston = f"leg_{i}_cross", f"leg_{i}_cylinder", f"leg_{i}_piston"
        ET.SubElement(robot, "link", name=cross)
        tube = ET.SubElement(robot, "link", name=cylinder)
        _visual(
            tube,
            f"leg_{i}_tube",
            "cylinder",
            {"radius": legs.tube_radius, "length": legs.tube_length},
            "stewart_cylinder",
            (0.0, 0.0, legs.tube_length / 2),
        )
        rod = ET.SubElement(robot, "link", name=piston)
        _visual(
            rod,
            f"leg_{i}_rod",
            "cylinder",
            {"radius": legs.rod_radius, "length": legs.rod_length},
            "stewart_piston",
            (0.0, 0.0, -legs.rod_length / 2),
        )
        quarter = (-math.pi / 2, math.pi / 2, 0.0)
        _joint(
            robot,
            f"leg_{i}_universal_x",
            "revolute",
            base_frame,
            cross,
            (1, 0, 0),
            xyz=platform.base_points[k],
            rpy=(0.0, pitch[k], yaw[k]),
            limit=quarter,
        )
        _joint(robot, f"leg_{i}_universal_y", "revolute", cross, cylinder, (0, 1, 0), limit=quarter)
        _joint(
            robot,
            f"leg_{i}",
            "prismatic",
            cylinder,
            piston,
            (0, 0, 1),
            limit=(platform.min_leg_length, platform.max_leg_length, platform.max_force),
        )

    reach = (
        platform.max_leg_length
        + float(np.max(np.linalg.norm(platform.base_points, axis=1)))
        + float(np.max(np.linalg.norm(platform.platform_points, axis=1)))
    )
    chain = [
        base_frame,
        "platform_x_link",
        "platform_y_link",
        "platform_z_link",
        "platform_yaw_link",
        "platform_pitch_link",
        platform_frame,
    ]
    for link in chain[1:-1]:
        ET.SubElement(robot, "link", name=link)
    top = ET.SubElement(robot, "link", name=platform_frame)
    inertial = ET.SubElement(top, "inertial")
    _origin(inertial)
    ET.SubElement(inertial, "mass", value=_number(platform.platform_mass))
    inertia = platform.platform_inertia
    ET.SubElement(
        inertial,
        "inertia",
        ixx=_number(inertia[0, 0]),
        ixy=_number(inertia[0, 1]),
        ixz=_number(inertia[0, 2]),
        iyy=_number(inertia[1, 1]),
        iyz=_number(inertia[1, 2]),
        izz=_number(inertia[2, 2]),
    )
    plate = plate_geometry(platform.platform_points, legs_above=False)
    _visual(
        top,
        "platform_plate",
        "cylinder",
        {"radius": plate.radius, "length": plate.thickness},
        "stewart_platform",
        plate.centre,
    )
    for i, point in zip(LEGS, platform.platform_points):
        _visual(top, f"hinge_B{i}", "sphere", {"radius": legs.hinge_radius}, f"stewart_leg_{i}", point)
    axes = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 1), (0, 1, 0), (1, 0, 0)]
    for k, (joint, axis) in enumerate(zip(PLATFORM_JOINTS, axes)):
        if k < 3:
            _joint(robot, joint, "prismatic", chain[k], chain[k + 1], axis, limit=(-reach, reach, 0.0))
        else:
            _joint(robot, joint, "continuous", chain[k], chain[k + 1], axis)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _yaw_pitch_roll(rotation: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) of R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-pi/2, pi/2]."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = np.asarray(rotation, dtype=float).tolist()
    return math.atan2(r10, r00), math.atan2(-r20, math.hypot(r00, r10)), math.atan2(r21, r22)


class _Legs(NamedTuple):
    lengths: np.ndarray  # (6,) m
    local: np.ndarray  # (6, 3) leg directions in each universal joint's mount frame
    directions: np.ndarray  # (6, 3) in the base frame
    offsets: np.ndarray  # (6, 3) b_i = R B_i


# A Platform is immutable and hashed by identity; joint_states may be published at 1 kHz.
_MOUNTS: "weakref.WeakKeyDictionary[Platform, np.ndarray]" = weakref.WeakKeyDictionary()


def _to_mounts(platform: Platform) -> np.ndarray:
    """(6, 3, 3) M_i^T, with M_i the frame of leg i's first universal axis in the base frame."""
    to_mounts = _MOUNTS.get(platform)
    if to_mounts is None:
        to_mounts = _MOUNTS[platform] = np.ascontiguousarray(
            _mount_rotations(*_home_leg_turn(platform)).transpose(0, 2, 1)
        )
    return to_mounts


def _legs(platform: Platform, position, rotation) -> _Legs:
    legs = inverse_kinematics(platform, position, rotation)
    local = (_to_mounts(platform) @ legs.directions[:, :, None])[:, :, 0]
    return _Legs(legs.lengths, local, legs.directions, legs.offsets)


def _positions(legs: _Legs, position, rotation) -> np.ndarray:
    x, y, z = legs.local[:, 0], legs.local[:, 1], legs.local[:, 2]
    # Rx(a) Ry(b) z = (sin b, -sin a cos b, cos a cos b) is the leg direction in the mount frame.
    universal = np.stack([np.arctan2(-y, z), np.arctan2(x, np.hypot(y, z))], axis=1)
    yaw, pitch, roll = _yaw_pitch_roll(rotation)
    return np.concatenate([legs.lengths, universal.ravel(), np.asarray(position, dtype=float), [yaw, pitch, roll]])


def _velocities(platform: Platform, legs: _Legs, rotation, velocity, angular_velocity) -> np.ndarray:
    velocity = np.asarray(velocity, dtype=float)
    hinge_velocities = velocity + cross(np.asarray(angular_velocity, dtype=float), legs.offsets)
    rates = np.sum(hinge_velocities * legs.directions, axis=1)
    # A unit vector's rate is its velocity's part across it, over the length.
    turning = (hinge_velocities - rates[:, None] * legs.directions) / legs.lengths[:, None]
    local_rate = (_to_mounts(platform) @ turning[:, :, None])[:, :, 0]
    x, y, z = legs.local[:, 0], legs.local[:, 1], legs.local[:, 2]
    dx, dy, dz = local_rate[:, 0], local_rate[:, 1], local_rate[:, 2]
    across = np.hypot(y, z)
    universal = np.stack([(y * dz - z * dy) / (across * across), dx * across - x * (y * dy + z * dz) / across], axis=1)
    yaw, pitch, _ = _yaw_pitch_roll(rotation)
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    wx, wy, wz = (float(w) for w in angular_velocity)
    # omega = yaw' z + Rz(yaw) (pitch' y + Ry(pitch) roll' x), solved for the three rates.
    roll_rate = (cy * wx + sy * wy) / cp
    pitch_rate = -sy * wx + cy * wy
    yaw_rate = wz + sp * roll_rate
    return np.concatenate([rates, universal.ravel(), velocity, [yaw_rate, pitch_rate, roll_rate]])


def joint_positions(platform: Platform, position, rotation) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and positions (m or rad) of every joint of :func:`robot_description`'s tree at the
    platform pose (position (3,) m of the platform origin in the base frame, rotation (3, 3)
    platform to base): publish them in ``joint_states`` for robot_state_publisher. The order is
    :data:`JOINT_NAMES`: the six leg lengths first."""
    return JOINT_NAMES, _positions(_legs(platform, position, rotation), position, rotation)


def joint_velocities(
    platform: Platform, position, rotation, velocity, angular_velocity
) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and rates (m/s or rad/s) of every joint, in the order of :func:`joint_positions`, for
    the twist (velocity (3,) m/s of the platform origin, angular_velocity (3,) rad/s, both in the
    base frame)."""
    return JOINT_NAMES, _velocities(platform, _legs(platform, position, rotation), rotation, velocity, angular_velocity)


def joint_state(
    platform: Platform, position, rotation, velocity, angular_velocity
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(names, positions, velocities) of :func:`joint_positions` and :func:`joint_velocities` with
    one inverse kinematics."""
    legs = _legs(platform, position, rotation)
    return (
        JOINT_NAMES,
        _positions(legs, position, rotation),
        _velocities(platform, legs, rotation, velocity, angular_velocity),
    )
