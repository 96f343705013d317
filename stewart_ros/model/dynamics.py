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

A payload fixed to the platform (Platform.payload_*) moves the centre of mass of the platform's rigid
body off {B}'s origin; the twist coordinates stay those of {B}'s origin, and eq. (9) gains the offset
terms derived in docs/payload.md. An external wrench at {B}'s origin and friction in the legs'
prismatic joints are the kernels' ``loads`` (stewart_ros.model.layout.LOADS), an input of every call
beside the platform's constants (packed_constants): a simulation that applies them writes them, and
the constants stay the platform's.

The per-leg loop is compiled with numba (a numpy evaluation of one state costs ~50 numpy calls of
~1 us each, too slow for a 1 kHz simulator stepping RK4); without numba it runs as plain Python.
The public functions accept leading batch dimensions (N samples of a trajectory at once).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.kinematics import LegGeometry, inverse_kinematics
from stewart_ros.model.layout import LOADS, PLATFORM, PLATFORM_SIZE, STATE, no_loads, pack_loads
from stewart_ros.model.platform import Platform


class DynamicsTerms(NamedTuple):
    """M, C x' and G of eq. (20) at a state."""

    mass_matrix: np.ndarray  # (..., 6, 6) M(x), eq. (21a); blocks in kg, kg*m, kg*m^2
    coriolis: np.ndarray  # (..., 6) C(x, x') x', eq. (21b); N and N*m
    gravity: np.ndarray  # (..., 6) G(x), eq. (21c); N and N*m
    jacobian: np.ndarray  # (..., 6, 6) J, rows [s_i, b_i x s_i]; J^T maps leg forces to the wrench


# -- the per-state kernel -----------------------------------------------------------------------
# Written out in scalars, with no temporary arrays: numba turns every small numpy expression (a 3x3
# product, a cross product, np.linalg.solve) into an allocation or a BLAS/LAPACK call of ~1 us, and
# those, not the arithmetic (~2000 flops), were nearly all of an evaluation's cost.


@njit
def _add_leg_wrench(wrench, b0, b1, b2, f0, f1, f2):
    """wrench += J_i^T f with J_i = [E, -[b_i]x] (eq. 16): the force f at B_i and its moment b_i x f."""
    wrench[0] += f0
    wrench[1] += f1
    wrench[2] += f2
    wrench[3] += b1 * f2 - b2 * f1
    wrench[4] += b2 * f0 - b0 * f2
    wrench[5] += b0 * f1 - b1 * f0


@njit
def unpack_state(x):
    """Views (p, R, v, w) of a packed state x (layout.STATE): position, rotation, velocity and angular
    velocity, as PlatformState holds them."""
    return x[STATE.position], x[STATE.rotation].reshape((3, 3)), x[STATE.velocity], x[STATE.angular_velocity]


@njit
def _dynamics_terms_kernel(constants, loads, p, R, v, w, M, coriolis, grav, J):
    """Fill M, C x', G and J (eqs. 9, 14-21) for one state, with the platform's constants (layout.PLATFORM)
    and the loads on it (layout.LOADS)."""
    base_points = constants[PLATFORM.base_points].reshape((6, 3))
    platform_points = constants[PLATFORM.platform_points].reshape((6, 3))
    inertia_body = constants[PLATFORM.inertia].reshape((3, 3))
    gravity, moment_body = constants[PLATFORM.gravity], constants[PLATFORM.mass_moment]
    m, m1, m2 = constants[PLATFORM.mass], constants[PLATFORM.cylinder_mass], constants[PLATFORM.piston_mass]
    c1, c2 = constants[PLATFORM.cylinder_com_distance], constants[PLATFORM.piston_com_distance]
    ixx = constants[PLATFORM.leg_transverse_inertia]
    viscous, coulomb, coulomb_velocity = (
        loads[LOADS.viscous_friction],
        loads[LOADS.coulomb_friction],
        loads[LOADS.coulomb_velocity],
    )
    rubbing = viscous != 0.0 or coulomb != 0.0
    w0, w1, w2 = w[0], w[1], w[2]

    # Moving platform, eq. (9): M_p = diag(m E, A_I_p), C_p x' = [0; w x A_I_p w], G_p = [-m g; 0],
    # with A_I_p = A_R_B B_I_p A_R_B^T.
    for a in range(6):
        coriolis[a] = 0.0
        grav[a] = 0.0
        for c in range(6):
            M[a, c] = 0.0
    for a in range(3):
        M[a, a] = m
        grav[a] = -m * gravity[a]
        for c in range(3):
            total = 0.0
            for k in range(3):
                row = R[a, k]
                for j in range(3):
                    total += row * inertia_body[k, j] * R[c, j]
            M[3 + a, 3 + c] = total
    iw0 = M[3, 3] * w0 + M[3, 4] * w1 + M[3, 5] * w2
    iw1 = M[4, 3] * w0 + M[4, 4] * w1 + M[4, 5] * w2
    iw2 = M[5, 3] * w0 + M[5, 4] * w1 + M[5, 5] * w2
    coriolis[3] = w1 * iw2 - w2 * iw1
    coriolis[4] = w2 * iw0 - w0 * iw2
    coriolis[5] = w0 * iw1 - w1 * iw0
    if moment_body[0] != 0.0 or moment_body[1] != 0.0 or moment_body[2] != 0.0:
        # A payload moves the centre of mass off {B}'s origin, to c with h = m c (docs/payload.md):
        # M_p = [[m E, -[h]x], [[h]x, A_I_o]], C_p x' = [w x (w x h); w x A_I_o w], G_p = -[m g; h x g],
        # h = A_R_B B_h in the base frame, A_I_o the inertia about the origin (packed_constants).
        h0 = R[0, 0] * moment_body[0] + R[0, 1] * moment_body[1] + R[0, 2] * moment_body[2]
        h1 = R[1, 0] * moment_body[0] + R[1, 1] * moment_body[1] + R[1, 2] * moment_body[2]
        h2 = R[2, 0] * moment_body[0] + R[2, 1] * moment_body[1] + R[2, 2] * moment_body[2]
        M[0, 4], M[0, 5], M[1, 3], M[1, 5], M[2, 3], M[2, 4] = h2, -h1, -h2, h0, h1, -h0
        M[4, 0], M[5, 0], M[3, 1], M[5, 1], M[3, 2], M[4, 2] = h2, -h1, -h2, h0, h1, -h0
        wh0, wh1, wh2 = w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0
        coriolis[0] = w1 * wh2 - w2 * wh1
        coriolis[1] = w2 * wh0 - w0 * wh2
        coriolis[2] = w0 * wh1 - w1 * wh0
        g0, g1, g2 = gravity[0], gravity[1], gravity[2]
        grav[3] = -(h1 * g2 - h2 * g1)
        grav[4] = -(h2 * g0 - h0 * g2)
        grav[5] = -(h0 * g1 - h1 * g0)
    base_wrench, body_wrench = loads[LOADS.base_wrench], loads[LOADS.body_wrench]
    applied = False
    for k in range(6):
        applied = applied or base_wrench[k] != 0.0 or body_wrench[k] != 0.0
    if applied:
        # An external wrench [f; n] at {B}'s origin, given in {A} (A_w) and in {B} (B_w, turned into {A}
        # by R), moves to the right-hand side of eq. (20): M x'' + C x' + (G - w) = J^T tau.
        for a in range(3):
            force = base_wrench[a] + R[a, 0] * body_wrench[0] + R[a, 1] * body_wrench[1] + R[a, 2] * body_wrench[2]
            moment = base_wrench[3 + a] + R[a, 0] * body_wrench[3] + R[a, 1] * body_wrench[4] + R[a, 2] * body_wrench[5]
            grav[a] -= force
            grav[3 + a] -= moment

    g0, g1, g2 = gravity[0], gravity[1], gravity[2]
    for i in range(6):
        # Leg geometry, eqs. (1)-(3): b_i = R B_i, l_i s_i = p + b_i - A_i.
        q0, q1, q2 = platform_points[i, 0], platform_points[i, 1], platform_points[i, 2]
        b0 = R[0, 0] * q0 + R[0, 1] * q1 + R[0, 2] * q2
        b1 = R[1, 0] * q0 + R[1, 1] * q1 + R[1, 2] * q2
        b2 = R[2, 0] * q0 + R[2, 1] * q1 + R[2, 2] * q2
        d0 = p[0] + b0 - base_points[i, 0]
        d1 = p[1] + b1 - base_points[i, 1]
        d2 = p[2] + b2 - base_points[i, 2]
        l = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        s0, s1, s2 = d0 / l, d1 / l, d2 / l
        # Hinge velocity x_i' = v + w x b_i, eqs. (6), (15); its rate along s_i, eq. (5), and the rest.
        wb0, wb1, wb2 = w1 * b2 - w2 * b1, w2 * b0 - w0 * b2, w0 * b1 - w1 * b0
        x0, x1, x2 = v[0] + wb0, v[1] + wb1, v[2] + wb2
        l_dot = s0 * x0 + s1 * x1 + s2 * x2
        t0, t1, t2 = x0 - l_dot * s0, x1 - l_dot * s1, x2 - l_dot * s2  # (E - s s^T) x_i' = -[s]x^2 x_i'

        # Coefficients of eq. (14), corrected (module docstring). M_i = m2 s s^T - (I_xx/l^2 + m_ce) [s]x^2
        # = k E + (m2 - k) s s^T, since -[s]x^2 = E - s s^T.
        l2 = l * l
        m_ce = (m1 * c1 * c1 + m2 * (l - c2) * (l - c2)) / l2
        k = m_ce + ixx / l2
        m_co = m2 * (l - c2) / l - ixx / l2 - m_ce
        m_ge = (c1 * m1 + m2 * (l - c2)) / l
        mk = m2 - k

        # Row i of J, u = J_i^T s = [s; b x s].
        J[i, 0], J[i, 1], J[i, 2] = s0, s1, s2
        J[i, 3], J[i, 4], J[i, 5] = b1 * s2 - b2 * s1, b2 * s0 - b0 * s2, b0 * s1 - b1 * s0

        # M_li = J_i^T M_i J_i (eq. 19) = k J_i^T J_i + (m2 - k) u u^T, J_i^T J_i = [[E, -[b]x], [[b]x, -[b]x^2]].
        for a in range(6):
            ua = mk * J[i, a]
            for c in range(6):
                M[a, c] += ua * J[i, c]
        bb = b0 * b0 + b1 * b1 + b2 * b2
        M[0, 0] += k
        M[1, 1] += k
        M[2, 2] += k
        M[3, 3] += k * (bb - b0 * b0)
        M[4, 4] += k * (bb - b1 * b1)
        M[5, 5] += k * (bb - b2 * b2)
        M[3, 4] -= k * b0 * b1
        M[4, 3] -= k * b0 * b1
        M[3, 5] -= k * b0 * b2
        M[5, 3] -= k * b0 * b2
        M[4, 5] -= k * b1 * b2
        M[5, 4] -= k * b1 * b2
        # -[b]x in the upper right block, [b]x in the lower left one.
        M[0, 4] += k * b2
        M[0, 5] -= k * b1
        M[1, 3] -= k * b2
        M[1, 5] += k * b0
        M[2, 3] += k * b1
        M[2, 4] -= k * b0
        M[4, 0] += k * b2
        M[5, 0] -= k * b1
        M[3, 1] -= k * b2
        M[5, 1] += k * b0
        M[3, 2] += k * b1
        M[4, 2] -= k * b0

        # C_li x' = J_i^T (M_i J_i' x' + C_i x_i') (eq. 19), with J_i' x' = w x (w x b_i) (derivative of 16)
        # and C_i x_i' = (2/l) m_co l' (E - s s^T) x_i' + (m2 c2 / l^2) |(E - s s^T) x_i'|^2 s (eq. 14).
        ce0, ce1, ce2 = w1 * wb2 - w2 * wb1, w2 * wb0 - w0 * wb2, w0 * wb1 - w1 * wb0
        along = mk * (s0 * ce0 + s1 * ce1 + s2 * ce2) + (m2 * c2 / l2) * (t0 * t0 + t1 * t1 + t2 * t2)
        across = (2.0 / l) * m_co * l_dot
        _add_leg_wrench(
            coriolis,
            b0,
            b1,
            b2,
            k * ce0 + along * s0 + across * t0,
            k * ce1 + along * s1 + across * t1,
            k * ce2 + along * s2 + across * t2,
        )

        if rubbing:
            # Friction in the prismatic joint, against the leg's rate: b l' + F_c tanh(l' / v_c) (a smooth
            # Coulomb law), a force along s_i that the actuator must overcome; on the left of eq. (20).
            rub = viscous * l_dot + coulomb * np.tanh(l_dot / coulomb_velocity)
            _add_leg_wrench(coriolis, b0, b1, b2, rub * s0, rub * s1, rub * s2)

        # G_li = J_i^T G_i, G_i = (m_ge [s]x^2 - m2 s s^T) g (eq. 14).
        s_g = s0 * g0 + s1 * g1 + s2 * g2
        along_g = m_ge * s_g - m2 * s_g
        _add_leg_wrench(
            grav, b0, b1, b2, -m_ge * g0 + along_g * s0, -m_ge * g1 + along_g * s1, -m_ge * g2 + along_g * s2
        )


@njit
def solve_in_place(A, x):
    """x <- A^-1 x for a small square A, by Gaussian elimination with partial pivoting (A is
    overwritten). An exactly zero pivot raises LinAlgError, as LAPACK's solver does."""
    n = A.shape[0]
    for col in range(n):
        pivot, largest = col, abs(A[col, col])
        for r in range(col + 1, n):
            if abs(A[r, col]) > largest:
                pivot, largest = r, abs(A[r, col])
        if largest == 0.0:
            raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
        if pivot != col:
            for c in range(col, n):
                A[col, c], A[pivot, c] = A[pivot, c], A[col, c]
            x[col], x[pivot] = x[pivot], x[col]
        inverse = 1.0 / A[col, col]
        for r in range(col + 1, n):
            factor = A[r, col] * inverse
            if factor != 0.0:
                for c in range(col + 1, n):
                    A[r, c] -= factor * A[col, c]
                x[r] -= factor * x[col]
    for r in range(n - 1, -1, -1):
        total = x[r]
        for c in range(r + 1, n):
            total -= A[r, c] * x[c]
        x[r] = total / A[r, r]


@njit
def _dynamics_terms_batch(constants, loads, P, R, V, W, M, C, G, J):
    for n in range(P.shape[0]):
        _dynamics_terms_kernel(constants, loads, P[n], R[n], V[n], W[n], M[n], C[n], G[n], J[n])


@njit
def inverse_dynamics_into(constants, loads, p, R, v, w, acc, M, C, G, J, tau):
    """tau <- J^-T [M x'' + C x' + G] (eq. 22) for one state, acc = x'' = [a; w'], with M, C, G, J as
    scratch space (J is left transposed)."""
    _dynamics_terms_kernel(constants, loads, p, R, v, w, M, C, G, J)
    for a in range(6):
        total = C[a] + G[a]
        for c in range(6):
            total += M[a, c] * acc[c]
        tau[a] = total
    for a in range(6):
        for c in range(a + 1, 6):
            J[a, c], J[c, a] = J[c, a], J[a, c]
    solve_in_place(J, tau)


@njit
def _inverse_dynamics_batch(constants, loads, P, R, V, W, A, tau):
    M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
    for n in range(P.shape[0]):
        inverse_dynamics_into(constants, loads, P[n], R[n], V[n], W[n], A[n], M, C, G, J, tau[n])


@njit
def acceleration_into(constants, loads, p, R, v, w, tau, M, C, G, J, acc):
    """acc <- [a; w'] = M^-1 [J^T tau - C x' - G] (eq. 24), with M, C, G, J as scratch space."""
    _dynamics_terms_kernel(constants, loads, p, R, v, w, M, C, G, J)
    for a in range(6):
        total = -C[a] - G[a]
        for i in range(6):
            total += J[i, a] * tau[i]
        acc[a] = total
    solve_in_place(M, acc)


@njit
def _forward_acceleration_batch(constants, loads, P, R, V, W, tau, A):
    M, C, G, J = np.empty((6, 6)), np.empty(6), np.empty(6), np.empty((6, 6))
    for n in range(P.shape[0]):
        acceleration_into(constants, loads, P[n], R[n], V[n], W[n], tau[n], M, C, G, J, A[n])


# -- the public, batch-aware functions ----------------------------------------------------------


@functools.lru_cache(maxsize=32)
def packed_constants(platform: Platform) -> np.ndarray:
    """The platform as the compiled kernels take it, one array in the layout of layout.PLATFORM: hinge
    points, inertia, gravity, masses, first moment of mass, stroke limits and force limit. With a
    payload, the mass, the inertia (about {B}'s origin) and the first moment of mass are those of
    platform and payload together (zero moment without one). One array, because numba's cost of a
    call grows with the number of arguments (~0.3 us each). Read-only: the cache shares it."""
    packed = np.empty(PLATFORM_SIZE)
    packed[PLATFORM.base_points] = np.ravel(platform.base_points)
    packed[PLATFORM.platform_points] = np.ravel(platform.platform_points)
    packed[PLATFORM.inertia] = np.ravel(platform.rigid_inertia)
    packed[PLATFORM.gravity] = platform.gravity
    packed[PLATFORM.mass] = platform.rigid_mass
    packed[PLATFORM.cylinder_mass] = platform.cylinder_mass
    packed[PLATFORM.piston_mass] = platform.piston_mass
    packed[PLATFORM.cylinder_com_distance] = platform.cylinder_com_distance
    packed[PLATFORM.piston_com_distance] = platform.piston_com_distance
    packed[PLATFORM.leg_transverse_inertia] = platform.leg_transverse_inertia
    packed[PLATFORM.mass_moment] = platform.rigid_mass_moment
    packed[PLATFORM.min_leg_length] = platform.min_leg_length
    packed[PLATFORM.max_leg_length] = platform.max_leg_length
    packed[PLATFORM.max_force] = platform.max_force
    packed.setflags(write=False)  # numba types a read-only array apart: one compiled kernel for all platforms
    return packed


# The loads of the functions below without a wrench: never written (the kernels only read their loads).
_NO_LOADS = no_loads()


def _loads(wrench) -> np.ndarray:
    return _NO_LOADS if wrench is None else pack_loads(base_wrench=wrench)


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
    leading, (P, R, V, W) = _flatten((position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,)))
    n = P.shape[0]
    M, C, G, J = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6, 6))
    _dynamics_terms_batch(packed_constants(platform), _NO_LOADS, P, R, V, W, M, C, G, J)
    return DynamicsTerms(
        M.reshape(leading + (6, 6)), C.reshape(leading + (6,)), G.reshape(leading + (6,)), J.reshape(leading + (6, 6))
    )


def inverse_dynamics(
    platform: Platform,
    position,
    rotation,
    velocity,
    angular_velocity,
    acceleration,
    angular_acceleration,
    wrench=None,
) -> np.ndarray:
    """Leg forces tau (..., 6), N, + = extension, that produce the given motion (eq. 22):
    tau = J^-T [M x'' + C x' + G - w]. Accelerations in m/s^2 and rad/s^2, base frame; ``wrench`` w
    (6,): [f; n] (N, N*m) applied at {B}'s origin, in {A}, or None."""
    if np.ndim(position) == 1 and np.ndim(rotation) == 2:  # one state: skip the batch handling (~25 us)
        P, R, V, W = (np.ascontiguousarray(x, dtype=float) for x in (position, rotation, velocity, angular_velocity))
        A = np.concatenate([acceleration, angular_acceleration]).astype(float)
        tau = np.empty((1, 6))
        _inverse_dynamics_batch(
            packed_constants(platform), _loads(wrench), P[None], R[None], V[None], W[None], A[None], tau
        )
        return tau[0]
    accelerations = np.concatenate(np.broadcast_arrays(acceleration, angular_acceleration), axis=-1)
    leading, (P, R, V, W, A) = _flatten(
        (position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,)), (accelerations, (6,))
    )
    tau = np.empty((P.shape[0], 6))
    _inverse_dynamics_batch(packed_constants(platform), _loads(wrench), P, R, V, W, A, tau)
    return tau.reshape(leading + (6,))


def forward_acceleration(
    platform: Platform, position, rotation, velocity, angular_velocity, leg_forces, wrench=None, loads=None
) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular acceleration (m/s^2, rad/s^2, base frame) under leg forces tau (N), eq. (24):
    x'' = M^-1 [J^T tau + w - C x' - G], ``wrench`` w as for inverse_dynamics; or, instead of it,
    ``loads`` (layout.LOADS: wrenches in either frame and joint friction, as a simulation has them)."""
    if loads is not None and wrench is not None:
        raise ValueError("give a wrench or loads, not both")
    loads = _loads(wrench) if loads is None else np.array(loads, dtype=float)  # writable: the kernels compiled for it
    if np.ndim(position) == 1 and np.ndim(rotation) == 2:  # one state: skip the batch handling
        P, R, V, W, T = (
            np.ascontiguousarray(x, dtype=float)[None]
            for x in (position, rotation, velocity, angular_velocity, leg_forces)
        )
        acc = np.empty((1, 6))
        _forward_acceleration_batch(packed_constants(platform), loads, P, R, V, W, T, acc)
        return acc[0, :3], acc[0, 3:]
    leading, (P, R, V, W, T) = _flatten(
        (position, (3,)), (rotation, (3, 3)), (velocity, (3,)), (angular_velocity, (3,)), (leg_forces, (6,))
    )
    A = np.empty((P.shape[0], 6))
    _forward_acceleration_batch(packed_constants(platform), loads, P, R, V, W, T, A)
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
    moment = np.asarray(rotation, dtype=float) @ platform.rigid_mass_moment  # h = m c in the base frame
    return -(
        platform.rigid_mass * np.asarray(position, dtype=float) @ g
        + moment @ g
        + np.sum(platform.cylinder_mass * cylinders @ g + platform.piston_mass * pistons @ g, axis=-1)
    )


def leg_centres_of_mass(platform: Platform, legs: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Centres of mass (..., 6, 3), m in the base frame, of the cylinders (c_i1 from A_i along the
    leg) and the pistons (c_i2 from B_i back along the leg)."""
    s, l = legs.directions, legs.lengths[..., None]
    cylinders = platform.base_points + platform.cylinder_com_distance * s
    pistons = platform.base_points + (l - platform.piston_com_distance) * s
    return cylinders, pistons
