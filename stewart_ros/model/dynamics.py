"""Closed-form dynamics of the Stewart platform, M(x) x'' + C(x, x') x' + G(x) = J^T tau (paper eq. 20).

Coordinates are twist coordinates: x' = [v; w], the velocity of the platform origin (its centre of
mass) and the platform's angular velocity, both in the base frame; x'' = [a; w'] their time
derivatives. SI units throughout. The model follows the paper's Newton-Euler / Taghirad derivation
(eqs. 9, 14-22, 24) with the appendix coefficients corrected; each correction is proved by the tests
(kinetic energy of the 13 bodies, power balance, MuJoCo), and the README says why:

* m_ce = (m1 c1^2 + m2 (l - c2)^2) / l^2       (printed: 2/l^2 (m1 c1^2 + m2 c2^2))
* m_co = m2 (l - c2) / l - I_xx / l^2 - m_ce     (printed with the printed m_ce)
* C_i  = -(2/l) m_co (s^T x_i') [s]x^2 - (m2 c2 / l^2) s x_i'^T [s]x^2
                                              (printed: 2/l^2, and x_i^T for x_i'^T)

The per-leg loop is compiled with numba (a numpy evaluation of one state costs ~50 numpy calls of
~1 us each, too slow for a 1 kHz simulator stepping RK4); without numba it runs as plain Python.
The public functions accept leading batch dimensions (N samples of a trajectory at once).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from stewart_ros.model.kinematics import LegGeometry, inverse_kinematics
from stewart_ros.model.platform import Platform

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; this keeps the model usable without it

    def njit(*args, **kwargs):
        return args[0] if args and callable(args[0]) else (lambda function: function)


class DynamicsTerms(NamedTuple):
    """M, C x' and G of eq. (20) at a state."""

    mass_matrix: np.ndarray  # (..., 6, 6) M(x), eq. (21a); blocks in kg, kg*m, kg*m^2
    coriolis: np.ndarray  # (..., 6) C(x, x') x', eq. (21b); N and N*m
    gravity: np.ndarray  # (..., 6) G(x), eq. (21c); N and N*m
    jacobian: np.ndarray  # (..., 6, 6) J, rows [s_i, b_i x s_i]; J^T maps leg forces to the wrench


# -- the per-state kernel -----------------------------------------------------------------------


@njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _add_leg_wrench(wrench, b, f):
    """wrench += J_i^T f with J_i = [E, -[b_i]x] (eq. 16): the force f at B_i and its moment b_i x f."""
    wrench[0] += f[0]
    wrench[1] += f[1]
    wrench[2] += f[2]
    wrench[3] += b[1] * f[2] - b[2] * f[1]
    wrench[4] += b[2] * f[0] - b[0] * f[2]
    wrench[5] += b[0] * f[1] - b[1] * f[0]


@njit(cache=True)
def _dynamics_terms_kernel(
    base_points, platform_points, inertia_body, gravity, scalars, p, R, v, w, M, coriolis, grav, J
):
    """Fill M, C x', G and J (eqs. 9, 14-21) for one state; scalars = (m, m1, m2, c1, c2, I_xx)."""
    m, m1, m2, c1, c2, ixx = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4], scalars[5]

    # Moving platform, eq. (9): M_p = diag(m E, A_I_p), C_p x' = [0; w x A_I_p w], G_p = [-m g; 0].
    inertia = R @ inertia_body @ R.T  # A_I_p = A_R_B B_I_p A_R_B^T
    M[:, :] = 0.0
    coriolis[:] = 0.0
    grav[:] = 0.0
    for a in range(3):
        M[a, a] = m
        grav[a] = -m * gravity[a]
        for c in range(3):
            M[3 + a, 3 + c] = inertia[a, c]
    spin = _cross(w, inertia @ w)
    for a in range(3):
        coriolis[3 + a] = spin[a]

    for i in range(6):
        # Leg geometry, eqs. (1)-(3), and the hinge velocity x_i' = v + w x b_i, eqs. (6), (15).
        b = R @ platform_points[i]
        leg = p + b - base_points[i]
        l = np.sqrt(leg[0] ** 2 + leg[1] ** 2 + leg[2] ** 2)
        s = leg / l
        x_dot = v + _cross(w, b)
        l_dot = s[0] * x_dot[0] + s[1] * x_dot[1] + s[2] * x_dot[2]  # eq. (5) along s_i
        transverse = x_dot - l_dot * s  # (E - s s^T) x_i' = -[s]x^2 x_i'

        # Coefficients of eq. (14), corrected (module docstring). M_i = m2 s s^T - (I_xx/l^2 + m_ce) [s]x^2
        # = k E + (m2 - k) s s^T, since -[s]x^2 = E - s s^T.
        m_ce = (m1 * c1**2 + m2 * (l - c2) ** 2) / l**2
        k = m_ce + ixx / l**2
        m_co = m2 * (l - c2) / l - ixx / l**2 - m_ce
        m_ge = (c1 * m1 + m2 * (l - c2)) / l

        # M_li = J_i^T M_i J_i (eq. 19): J_i = [E, -[b]x], so J_i^T M_i J_i = k J_i^T J_i + (m2 - k) u u^T
        # with u = J_i^T s = [s; b x s] and J_i^T J_i = [[E, -[b]x], [[b]x, -[b]x^2]].
        u = np.empty(6)
        u[:3] = s
        u[3:] = _cross(b, s)
        bb = b[0] ** 2 + b[1] ** 2 + b[2] ** 2
        for a in range(6):
            for c in range(6):
                M[a, c] += (m2 - k) * u[a] * u[c]
        for a in range(3):
            M[a, a] += k
            for c in range(3):
                M[3 + a, 3 + c] += k * ((bb if a == c else 0.0) - b[a] * b[c])
        # -[b]x in the upper right block, [b]x in the lower left one.
        M[0, 4] += k * b[2]
        M[0, 5] -= k * b[1]
        M[1, 3] -= k * b[2]
        M[1, 5] += k * b[0]
        M[2, 3] += k * b[1]
        M[2, 4] -= k * b[0]
        M[4, 0] += k * b[2]
        M[5, 0] -= k * b[1]
        M[3, 1] -= k * b[2]
        M[5, 1] += k * b[0]
        M[3, 2] += k * b[1]
        M[4, 2] -= k * b[0]

        # C_li x' = J_i^T (M_i J_i' x' + C_i x_i') (eq. 19), with J_i' x' = w x (w x b_i) (derivative of 16)
        # and C_i x_i' = (2/l) m_co l' (E - s s^T) x_i' + (m2 c2 / l^2) |(E - s s^T) x_i'|^2 s (eq. 14).
        centripetal = _cross(w, _cross(w, b))
        s_centripetal = s[0] * centripetal[0] + s[1] * centripetal[1] + s[2] * centripetal[2]
        transverse2 = transverse[0] ** 2 + transverse[1] ** 2 + transverse[2] ** 2
        leg_coriolis = (
            k * centripetal
            + (m2 - k) * s_centripetal * s
            + (2.0 / l) * m_co * l_dot * transverse
            + (m2 * c2 / l**2) * transverse2 * s
        )
        _add_leg_wrench(coriolis, b, leg_coriolis)

        # G_li = J_i^T G_i, G_i = (m_ge [s]x^2 - m2 s s^T) g (eq. 14).
        s_g = s[0] * gravity[0] + s[1] * gravity[1] + s[2] * gravity[2]
        leg_gravity = -m_ge * (gravity - s_g * s) - m2 * s_g * s
        _add_leg_wrench(grav, b, leg_gravity)

        for a in range(6):
            J[i, a] = u[a]


@njit(cache=True)
def _dynamics_terms_batch(base_points, platform_points, inertia_body, gravity, scalars, P, R, V, W, M, C, G, J):
    for n in range(P.shape[0]):
        _dynamics_terms_kernel(
            base_points, platform_points, inertia_body, gravity, scalars, P[n], R[n], V[n], W[n], M[n], C[n], G[n], J[n]
        )


@njit(cache=True)
def inverse_dynamics_kernel(base_points, platform_points, inertia_body, gravity, scalars, p, R, v, w, acc):
    """tau = J^-T [M x'' + C x' + G] (eq. 22) for one state; compiled."""
    M = np.empty((6, 6))
    C = np.empty(6)
    G = np.empty(6)
    J = np.empty((6, 6))
    _dynamics_terms_kernel(base_points, platform_points, inertia_body, gravity, scalars, p, R, v, w, M, C, G, J)
    return np.linalg.solve(J.T.copy(), M @ acc + C + G)


@njit(cache=True)
def _inverse_dynamics_batch(base_points, platform_points, inertia_body, gravity, scalars, P, R, V, W, A, tau):
    for n in range(P.shape[0]):
        tau[n] = inverse_dynamics_kernel(base_points, platform_points, inertia_body, gravity, scalars, P[n], R[n], V[n], W[n], A[n])


@njit(cache=True)
def forward_acceleration_kernel(base_points, platform_points, inertia_body, gravity, scalars, p, R, v, w, tau):
    """[a; w'] = M^-1 [J^T tau - C x' - G] (eq. 24) for one state; compiled, for the integrators."""
    M = np.empty((6, 6))
    C = np.empty(6)
    G = np.empty(6)
    J = np.empty((6, 6))
    _dynamics_terms_kernel(base_points, platform_points, inertia_body, gravity, scalars, p, R, v, w, M, C, G, J)
    return np.linalg.solve(M, J.T @ tau - C - G)


@njit(cache=True)
def _forward_acceleration_batch(base_points, platform_points, inertia_body, gravity, scalars, P, R, V, W, tau, A):
    for n in range(P.shape[0]):
        A[n] = forward_acceleration_kernel(base_points, platform_points, inertia_body, gravity, scalars, P[n], R[n], V[n], W[n], tau[n])


# -- the public, batch-aware functions ----------------------------------------------------------


@functools.lru_cache(maxsize=32)
def kernel_constants(platform: Platform):
    """The platform as the compiled kernels take it: (A_i, B_i, B_I_p, g, (m, m1, m2, c1, c2, I_xx))."""
    scalars = np.array(
        [
            platform.platform_mass,
            platform.cylinder_mass,
            platform.piston_mass,
            platform.cylinder_com_distance,
            platform.piston_com_distance,
            platform.leg_transverse_inertia,
        ]
    )
    arrays = (platform.base_points, platform.platform_points, platform.platform_inertia, platform.gravity)
    return tuple(np.ascontiguousarray(a, dtype=float) for a in arrays) + (scalars,)


def _flatten(*arrays_and_tails):
    """Broadcast state arrays to common leading dimensions and flatten them to (N, ...)."""
    leading = np.broadcast_shapes(*(np.shape(a)[: np.ndim(a) - len(tail)] for a, tail in arrays_and_tails))
    flat = [
        np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), leading + tail).reshape((-1,) + tail))
        for a, tail in arrays_and_tails
    ]
    return leading, flat


def dynamics_terms(platform: Platform, position, rotation, velocity, angular_velocity) -> DynamicsTerms:
    """M(x), C(x, x') x', G(x) and J at a state (eqs. 9, 14-21)."""
    leading, (P, R, V, W) = _flatten(
        (position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,))
    )
    n = P.shape[0]
    M, C, G, J = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6, 6))
    _dynamics_terms_batch(*kernel_constants(platform), P, R, V, W, M, C, G, J)
    return DynamicsTerms(
        M.reshape(leading + (6, 6)), C.reshape(leading + (6,)), G.reshape(leading + (6,)), J.reshape(leading + (6, 6))
    )


def inverse_dynamics(
    platform: Platform, position, rotation, velocity, angular_velocity, acceleration, angular_acceleration
) -> np.ndarray:
    """Leg forces tau (..., 6), N, + = extension, that produce the given motion (eq. 22):
    tau = J^-T [M x'' + C x' + G]. Accelerations in m/s^2 and rad/s^2, base frame."""
    if np.ndim(position) == 1 and np.ndim(rotation) == 2:  # one state: skip the batch handling (~25 us)
        return inverse_dynamics_kernel(
            *kernel_constants(platform),
            *(np.ascontiguousarray(x, dtype=float) for x in (position, rotation, velocity, angular_velocity)),
            np.ascontiguousarray(np.concatenate([acceleration, angular_acceleration]), dtype=float),
        )
    accelerations = np.concatenate(np.broadcast_arrays(acceleration, angular_acceleration), axis=-1)
    leading, (P, R, V, W, A) = _flatten(
        (position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,)), (accelerations, (6,))
    )
    tau = np.empty((P.shape[0], 6))
    _inverse_dynamics_batch(*kernel_constants(platform), P, R, V, W, A, tau)
    return tau.reshape(leading + (6,))


def forward_acceleration(
    platform: Platform, position, rotation, velocity, angular_velocity, leg_forces
) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular acceleration (m/s^2, rad/s^2, base frame) under leg forces tau (N), eq. (24):
    x'' = M^-1 [J^T tau - C x' - G]."""
    if np.ndim(position) == 1 and np.ndim(rotation) == 2:  # one state: skip the batch handling
        acc = forward_acceleration_kernel(
            *kernel_constants(platform),
            *(np.ascontiguousarray(x, dtype=float) for x in (position, rotation, velocity, angular_velocity, leg_forces)),
        )
        return acc[:3], acc[3:]
    leading, (P, R, V, W, T) = _flatten(
        (position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,)), (leg_forces, (6,))
    )
    A = np.empty((P.shape[0], 6))
    _forward_acceleration_batch(*kernel_constants(platform), P, R, V, W, T, A)
    A = A.reshape(leading + (6,))
    return A[..., :3], A[..., 3:]


def kinetic_energy(platform: Platform, position, rotation, velocity, angular_velocity) -> np.ndarray:
    """Kinetic energy of the platform and the twelve leg bodies, J: (1/2) x'^T M x'."""
    mass_matrix = dynamics_terms(platform, position, rotation, velocity, angular_velocity).mass_matrix
    twist = np.concatenate(np.broadcast_arrays(velocity, angular_velocity), axis=-1)
    return 0.5 * np.einsum("...i,...ij,...j->...", twist, mass_matrix, twist)


def potential_energy(platform: Platform, position, rotation) -> np.ndarray:
    """Gravitational potential energy of the platform and the twelve leg bodies, J, zero at the base
    frame's origin."""
    cylinders, pistons = leg_centres_of_mass(platform, inverse_kinematics(platform, position, rotation))
    g = platform.gravity
    return -(
        platform.platform_mass * np.asarray(position, dtype=float) @ g
        + np.sum(platform.cylinder_mass * cylinders @ g + platform.piston_mass * pistons @ g, axis=-1)
    )


def leg_centres_of_mass(platform: Platform, legs: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Centres of mass (..., 6, 3), m in the base frame, of the cylinders (c_i1 from A_i along the
    leg) and the pistons (c_i2 from B_i back along the leg)."""
    s, l = legs.directions, legs.lengths[..., None]
    cylinders = platform.base_points + platform.cylinder_com_distance * s
    pistons = platform.base_points + (l - platform.piston_com_distance) * s
    return cylinders, pistons
