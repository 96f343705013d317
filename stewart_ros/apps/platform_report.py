"""What ``stewart-ros platform`` prints of a platform file at a pose: what a controller's author needs
beside the topic contract (the pose, the leg lengths, the stroke, the forces that hold the platform
at rest, cond(J)), as YAML with comments, so that a script can read it too. SI units, base frame,
legs in the order of the file's base_points."""

from __future__ import annotations

import numpy as np

from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import matrix_to_quaternion


def _numbers(values) -> str:
    return "[" + ", ".join(f"{float(v) + 0.0:.7g}" for v in values) + "]"  # + 0.0: no -0


def holding_forces(platform: Platform, position, rotation) -> np.ndarray:
    """N per leg, + = extension: the forces that hold the platform at rest at the pose (eq. 22 with no
    motion: gravity on the platform, its payload and the legs)."""
    zero = np.zeros(3)
    return np.asarray(
        inverse_dynamics(platform, np.asarray(position, float), np.asarray(rotation, float), zero, zero, zero, zero),
        dtype=float,
    )


def report(platform: Platform, name: str, position=None, rotation=None) -> str:
    """The YAML text; the pose defaults to home."""
    position = np.array(platform.home_position if position is None else position, dtype=float)
    rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    legs = inverse_kinematics(platform, position, rotation)
    lengths = legs.lengths
    inside = bool(np.all(lengths >= platform.min_leg_length) and np.all(lengths <= platform.max_leg_length))
    w, x, y, z = matrix_to_quaternion(rotation)
    forces = holding_forces(platform, position, rotation)
    at_home = np.array_equal(position, platform.home_position) and np.array_equal(rotation, np.eye(3))
    leg_mass = 6 * (platform.cylinder_mass + platform.piston_mass)
    lines = [
        f"# stewart-ros platform: {name}; SI units, base frame, legs leg_1..leg_6",
        "pose:" + ("  # home" if at_home else ""),
        f"  position: {_numbers(position)}  # m, the platform frame's origin",
        f"  orientation: {_numbers([x, y, z, w])}  # quaternion x, y, z, w",
        f"leg_lengths: {_numbers(lengths)}  # m",
        f"stroke: {_numbers([platform.min_leg_length, platform.max_leg_length])}  # m, min_leg_length and max_leg_length",
        f"within_stroke: {'true' if inside else 'false'}",
        f"holding_forces: {_numbers(forces)}  # N, + = extension: hold the platform at rest here",
        f"max_force: {platform.max_force:.7g}  # N per leg",
        f"jacobian_condition: {float(jacobian_condition(jacobian(legs))):.4g}  # cond(J); the nodes refuse poses above 500",
        f"mass: {{platform: {platform.platform_mass:.7g}, payload: {platform.payload_mass:.7g}, legs: {leg_mass:.7g}}}  # kg",
    ]
    return "\n".join(lines)
