"""The 13 bodies of the mechanism (platform, six cylinders, six pistons) and a payload, from first
principles and independent of stewart_ros.model.dynamics: the leg geometry, the bodies' velocities,
and the kinetic and potential energy (J) that the dynamics tests differentiate. Poses and twists are
in the base frame; the platform's twist is that of its origin (its centre of mass)."""

import numpy as np


def legs(platform, p, R):
    """b_i = R B_i, A_i, l_i and s_i for a pose (batch over leading axes)."""
    b = np.einsum("...jk,ik->...ij", R, platform.platform_points)
    d = np.asarray(p)[..., None, :] + b - platform.base_points
    length = np.linalg.norm(d, axis=-1)
    return b, length, d / length[..., None]


def body_velocities(platform, p, R, v, w):
    """Velocities of the 13 bodies: (v, w) of the platform; per leg the cylinder's centre of mass
    velocity, the piston's, the leg's angular velocity and the leg's rate of extension."""
    b, length, s = legs(platform, p, R)
    hinge = np.asarray(v)[..., None, :] + np.cross(np.asarray(w)[..., None, :], b)  # dB_i/dt
    rate = np.sum(hinge * s, axis=-1)  # l_i'
    s_dot = (hinge - rate[..., None] * s) / length[..., None]  # d/dt (d_i / l_i)
    leg_w = np.cross(s, s_dot)  # no spin about the leg axis
    v_cylinder = platform.cylinder_com_distance * s_dot  # d/dt (A_i + c1 s_i)
    v_piston = rate[..., None] * s + (length - platform.piston_com_distance)[..., None] * s_dot
    return v_cylinder, v_piston, leg_w, rate


def kinetic_energy_13(platform, p, R, v, w):
    """Total kinetic energy of the platform, six cylinders and six pistons, J."""
    v, w = np.asarray(v, dtype=float), np.asarray(w, dtype=float)
    inertia = R @ platform.platform_inertia @ np.swapaxes(R, -1, -2)
    platform_ke = 0.5 * platform.platform_mass * np.sum(v * v, axis=-1) + 0.5 * np.einsum(
        "...i,...ij,...j->...", w, inertia, w
    )
    # The payload: a rigid body at R c from the origin, inertia about its centre of mass.
    r = np.einsum("...jk,k->...j", R, platform.payload_com)
    v_payload = v + np.cross(w, r)
    payload_inertia = R @ platform.payload_inertia @ np.swapaxes(R, -1, -2)
    payload_ke = 0.5 * platform.payload_mass * np.sum(v_payload * v_payload, axis=-1) + 0.5 * np.einsum(
        "...i,...ij,...j->...", w, payload_inertia, w
    )
    v_cylinder, v_piston, leg_w, _ = body_velocities(platform, p, R, v, w)
    leg_ke = (
        0.5 * platform.cylinder_mass * np.sum(v_cylinder**2, axis=-1)
        + 0.5 * platform.piston_mass * np.sum(v_piston**2, axis=-1)
        + 0.5 * platform.leg_transverse_inertia * np.sum(leg_w**2, axis=-1)
    )
    return platform_ke + payload_ke + np.sum(leg_ke, axis=-1)


def potential_energy_13(platform, p, R):
    """Gravitational potential energy of the 13 bodies, J, zero at the base origin."""
    _, length, s = legs(platform, p, R)
    A = platform.base_points
    cylinders = A + platform.cylinder_com_distance * s
    pistons = A + (length - platform.piston_com_distance)[..., None] * s
    g = platform.gravity
    payload = np.asarray(p) + np.einsum("...jk,k->...j", R, platform.payload_com)
    return -(
        platform.platform_mass * np.asarray(p) @ g
        + platform.payload_mass * payload @ g
        + np.sum(platform.cylinder_mass * cylinders @ g + platform.piston_mass * pistons @ g, axis=-1)
    )
