"""The closed-form dynamics (stewart_ros.model.dynamics) against first principles.

Every reference is written out here and in test/support/thirteen_bodies.py from the model
interpretation, not taken from the code under test: the kinetic and potential energy of the 13 bodies (platform, six cylinders, six
pistons), and from them the mass matrix (the Hessian of the kinetic energy in the twist), the gravity
term (the gradient of the potential energy) and the Coriolis term (the Boltzmann-Hamel equations in
twist coordinates). Along the paper's trajectories the actuator power must equal the rate of change
of the total energy.

Twist coordinates: x' = [v; w], the velocity of the platform origin (its centre of mass) and the
angular velocity, both in the base frame; a virtual displacement [dp; dphi] moves the pose to
(p + dp, exp([dphi]x) R).

Each check runs on the paper's platform and on it with a payload off its centre of mass (a 14th
body, PAYLOADED), whose energy is written out here from its own mass, centre of mass and inertia.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from stewart_ros.model.dynamics import (
    dynamics_terms,
    forward_acceleration,
    inverse_dynamics,
    kinetic_energy,
    potential_energy,
)
from stewart_ros.model.integrators import integrate
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid

from support.thirteen_bodies import body_velocities, kinetic_energy_13, legs, potential_energy_13

PLATFORM = paper_platform()
HOME = PLATFORM.home_position
# 2.5 times the platform's mass, off-centre in all three axes, with an inertia of no symmetry.
PAYLOADED = PLATFORM.replace(
    payload_mass=2.0,
    payload_com=np.array([0.03, -0.02, 0.06]),
    payload_inertia=np.array([[3e-3, 4e-4, -2e-4], [4e-4, 2e-3, 1e-4], [-2e-4, 1e-4, 4e-3]]),
)
PLATFORMS = pytest.mark.parametrize("platform", [PLATFORM, PAYLOADED], ids=["paper", "payload"])


# -- first-principles references (independent of stewart_ros.model.dynamics) ---------------------


def rotvec(phi) -> np.ndarray:
    """exp([phi]x) from scipy, not from the model's rotations module."""
    return Rotation.from_rotvec(np.asarray(phi, dtype=float)).as_matrix()


def perturb(p, R, delta):
    """The pose moved by the twist-coordinate displacement delta = [dp; dphi]."""
    return p + delta[:3], rotvec(delta[3:]) @ R


def energy_along(platform, trajectory, times):
    """dt -> total energy (kinetic and potential, 13 bodies and a payload), J, along ``trajectory`` at
    ``times`` + dt: what the power balances differentiate."""

    def energy(dt):
        s = trajectory(times + dt)
        return kinetic_energy_13(
            platform, s.position, s.rotation, s.velocity, s.angular_velocity
        ) + potential_energy_13(platform, s.position, s.rotation)

    return energy


def virtual_work(platform, p, R):
    """(grad V (6,), J (6, 6)) at a pose, by central differences along the twist coordinates: at rest
    the leg forces satisfy J^T tau = grad V (less any external wrench)."""
    gradient = np.array(
        [derivative(lambda h: potential_energy_13(platform, *perturb(p, R, h * e)), 1e-3) for e in np.eye(6)]
    )
    J = np.array([derivative(lambda h: legs(platform, *perturb(p, R, h * e))[1], 1e-4) for e in np.eye(6)]).T
    return gradient, J


def leg_rates_13(platform, p, R, v, w):
    return body_velocities(platform, p, R, v, w)[3]


def hessian_of_quadratic(energy) -> np.ndarray:
    """H with energy(x) = x^T H x / 2 by polarisation on the basis vectors: exact for a quadratic
    form up to rounding (no finite-difference step)."""
    e = np.eye(6)
    diagonal = np.array([energy(e[j]) for j in range(6)])
    H = np.empty((6, 6))
    for j in range(6):
        for k in range(6):
            H[j, k] = 2 * diagonal[j] if j == k else energy(e[j] + e[k]) - diagonal[j] - diagonal[k]
    return H


def mass_matrix_13(platform, p, R) -> np.ndarray:
    return hessian_of_quadratic(lambda x: kinetic_energy_13(platform, p, R, x[:3], x[3:]))


# Fourth-order central difference (Richardson of two central differences); error h^4 f^(5) / 30.
def derivative(f, h):
    return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)


def derivative6(f, h):
    """Sixth-order central difference; error h^6 f^(7) / 140."""
    return (45 * (f(h) - f(-h)) - 9 * (f(2 * h) - f(-2 * h)) + (f(3 * h) - f(-3 * h))) / (60 * h)


def random_state(rng, twist_scale=1.0):
    p = HOME + rng.uniform(-0.02, 0.02, 3)
    R = rotvec(rng.uniform(-0.15, 0.15, 3))
    v = twist_scale * rng.uniform(-0.1, 0.1, 3)
    w = twist_scale * rng.uniform(-1.0, 1.0, 3)
    return p, R, v, w


# -- mass matrix -------------------------------------------------------------------------------


@PLATFORMS
@pytest.mark.parametrize("seed", range(8))
def test_mass_matrix_is_the_hessian_of_the_13_body_kinetic_energy(platform, seed):
    rng = np.random.default_rng(seed)
    p, R, _, _ = random_state(rng)
    reference = mass_matrix_13(platform, p, R)
    scale = np.abs(reference).max()
    for twist_scale in (0.0, 1.0, 10.0):  # M must not depend on the twist it is evaluated at
        _, _, v, w = random_state(rng, twist_scale)
        M = dynamics_terms(platform, p, R, v, w).mass_matrix
        assert_allclose(M, reference, rtol=0, atol=1e-12 * scale)
        assert_allclose(M, M.T, rtol=0, atol=1e-14 * scale)
        eigenvalues = np.linalg.eigvalsh(M)
        assert eigenvalues.min() > 0, eigenvalues
        # The model's own kinetic energy agrees with the 13 bodies' as well.
        assert_allclose(kinetic_energy(platform, p, R, v, w), kinetic_energy_13(platform, p, R, v, w), rtol=1e-12)


def test_mass_matrix_at_home_is_positive_definite_with_the_platform_mass_as_a_lower_bound():
    # The legs only add kinetic energy, so M - M_platform is positive semi-definite.
    M = dynamics_terms(PLATFORM, HOME, np.eye(3), np.zeros(3), np.zeros(3)).mass_matrix
    M_platform = np.zeros((6, 6))
    M_platform[:3, :3] = PLATFORM.platform_mass * np.eye(3)
    M_platform[3:, 3:] = PLATFORM.platform_inertia
    assert np.linalg.eigvalsh(M - M_platform).min() > -1e-15


# -- gravity -----------------------------------------------------------------------------------


@PLATFORMS
@pytest.mark.parametrize("seed", range(6))
def test_gravity_term_is_the_gradient_of_the_13_body_potential_energy(platform, seed):
    rng = np.random.default_rng(100 + seed)
    p, R, v, w = random_state(rng)
    G = dynamics_terms(platform, p, R, v, w).gravity
    # Step 1e-3 (m, rad): truncation ~ h^4 V^(5) / 30 with V^(5) ~ 25 J / (0.3 m)^5 gives ~3e-10 N;
    # rounding ~ eps * 25 J / h ~ 6e-12 N; |G| ~ 70 N, so 1e-9 relative has an order of margin.
    gradient = np.array(
        [derivative(lambda h: potential_energy_13(platform, *perturb(p, R, h * e)), 1e-3) for e in np.eye(6)]
    )
    error = np.abs(G - gradient).max() / np.abs(gradient).max()
    print(f"gravity vs grad V: relative error {error:.2e}")
    assert error < 1e-9
    assert_allclose(potential_energy(platform, p, R), potential_energy_13(platform, p, R), rtol=1e-13)


# -- Coriolis ----------------------------------------------------------------------------------


def coriolis_13(platform, p, R, v, w, h=1e-3):
    """C x' from the Boltzmann-Hamel equations in twist coordinates, for the Lagrangian T - V with
    x' = [v; w] (v = p', [w]x = R' R^T):

        d/dt (dT/dv) - dT/dp = f,    d/dt (dT/dw) + (dT/dw) x w - dT/dphi = n,

    where dT/dp and dT/dphi are derivatives at a fixed twist along [dp; dphi] (R -> exp(dphi) R).
    (The w-equation follows from delta w = eta' + eta x w for R -> exp(eta) R.) With
    d/dt (dT/dx') = M x'' + M' x', this gives C x' = M' x' - dT/dx + [0; (M x')_w x w].
    """
    twist = np.concatenate([v, w])
    M = mass_matrix_13(platform, p, R)
    # M' along the motion: M at the pose moved by t x' (which has the twist x' at t = 0).
    M_dot = derivative(lambda t: mass_matrix_13(platform, *perturb(p, R, t * twist)), h)
    dT_dx = np.array(
        [derivative(lambda t: kinetic_energy_13(platform, *perturb(p, R, t * e), v, w), h) for e in np.eye(6)]
    )
    momentum = M @ twist
    return M_dot @ twist - dT_dx + np.concatenate([np.zeros(3), np.cross(momentum[3:], w)]), M_dot


@PLATFORMS
@pytest.mark.parametrize("seed", range(6))
def test_coriolis_term_matches_the_boltzmann_hamel_equations(platform, seed):
    rng = np.random.default_rng(200 + seed)
    p, R, v, w = random_state(rng)
    C = dynamics_terms(platform, p, R, v, w).coriolis
    reference, M_dot = coriolis_13(platform, p, R, v, w)
    twist = np.concatenate([v, w])
    # Finite differences of M (entries <= ~7 kg) with h = 1e-3: rounding ~1e-12, truncation ~1e-10
    # relative to |C|; 1e-8 leaves margin.
    error = np.abs(C - reference).max() / np.abs(reference).max()
    print(f"C x' vs Boltzmann-Hamel: relative error {error:.2e}")
    assert error < 1e-8
    # The power identity x'^T C x' = x'^T M' x' / 2 (a necessary condition, no Hamel terms needed).
    assert_allclose(twist @ C, 0.5 * twist @ M_dot @ twist, rtol=1e-8, atol=1e-12 * np.abs(reference).max())


@PLATFORMS
def test_coriolis_term_is_quadratic_in_the_twist(platform):
    rng = np.random.default_rng(7)
    p, R, v, w = random_state(rng)
    C1 = dynamics_terms(platform, p, R, v, w).coriolis
    C3 = dynamics_terms(platform, p, R, 3 * v, 3 * w).coriolis
    assert_allclose(C3, 9 * C1, rtol=1e-12, atol=1e-14)
    assert_allclose(dynamics_terms(platform, p, R, 0 * v, 0 * w).coriolis, 0, atol=0)


# -- power balance along the paper's motions ---------------------------------------------------


@PLATFORMS
@pytest.mark.parametrize(
    "trajectory", [PaperSectionIV(HOME), PaperSinusoid(HOME)], ids=["section-IV", "section-III-sinusoid"]
)
def test_actuator_power_equals_the_rate_of_change_of_the_total_energy(platform, trajectory):
    times = np.linspace(0.02, 0.98, 97)  # interior: the stencil stays inside the smooth part
    sample = trajectory(times)
    tau = inverse_dynamics(platform, *sample)
    power = np.sum(
        tau * leg_rates_13(platform, sample.position, sample.rotation, sample.velocity, sample.angular_velocity),
        axis=-1,
    )

    energy = energy_along(platform, trajectory, times)

    # E ~ 27 J: rounding of the sixth-order stencil ~ 1.8 eps E / h ~ 1e-12 W at h = 5 ms; the motions
    # vary on a 1 s scale, so truncation h^6 E^(7) / 140 is smaller still. The power RMS is ~1 W.
    h = 5e-3
    energy_rate = derivative6(energy, h)
    rms = np.sqrt(np.mean(power**2))
    error = np.abs(power - energy_rate).max() / rms
    print(f"power balance ({type(trajectory).__name__}): max |P - dE/dt| / RMS(P) = {error:.2e}, RMS(P) = {rms:.3f} W")
    assert rms > 0.1
    assert error <= 1e-9


# -- energy conservation under the RK4 integrator ----------------------------------------------


@PLATFORMS
def test_free_motion_without_gravity_conserves_kinetic_energy(platform):
    weightless = platform.replace(gravity=np.zeros(3))
    # Legs stay within 0.323-0.392 m over the 2 s coast (there are no stroke limits in the model).
    start = PlatformState(HOME.copy(), np.eye(3), np.array([0.02, -0.01, 0.015]), np.array([0.12, -0.1, 0.3]))
    times = np.linspace(0.0, 2.0, 41)
    solution = integrate(weightless, start, lambda t: np.zeros(6), times, dt=1e-3, method="rk4")
    energy = kinetic_energy_13(
        weightless, solution.position, solution.rotation, solution.velocity, solution.angular_velocity
    )
    drift = np.abs(energy / energy[0] - 1).max()
    lengths = legs(weightless, solution.position, solution.rotation)[1]
    print(
        f"free motion, 2 s RK4 at 1 ms: relative kinetic-energy drift {drift:.2e}; legs {lengths.min():.4f}-{lengths.max():.4f} m"
    )
    assert weightless.min_leg_length < lengths.min() and lengths.max() < weightless.max_leg_length
    assert np.linalg.norm(solution.position[-1] - HOME) > 5e-3  # it really moved
    # Energy really flows between the bodies (the Coriolis terms matter): the legs' share changes by
    # more than a percent of the total.
    legless = weightless.replace(cylinder_mass=1e-12, piston_mass=1e-12, leg_transverse_inertia=0.0)
    rigid = kinetic_energy_13(
        legless, solution.position, solution.rotation, solution.velocity, solution.angular_velocity
    )
    assert np.ptp(energy - rigid) > 0.01 * energy[0]
    assert drift <= 1e-9


# -- inverse and forward dynamics ----------------------------------------------------------------


@PLATFORMS
def test_inverse_dynamics_and_forward_acceleration_are_inverses(platform):
    rng = np.random.default_rng(11)
    states = [random_state(rng) for _ in range(20)]
    P, R, V, W = (np.array(x) for x in zip(*states))
    A = rng.uniform(-2, 2, (20, 3))
    Alpha = rng.uniform(-10, 10, (20, 3))
    tau = inverse_dynamics(platform, P, R, V, W, A, Alpha)
    a, alpha = forward_acceleration(platform, P, R, V, W, tau)
    assert_allclose(a, A, rtol=0, atol=1e-10 * np.abs(A).max())
    assert_allclose(alpha, Alpha, rtol=0, atol=1e-10 * np.abs(Alpha).max())
    # Batch evaluation equals one state at a time.
    assert_allclose(inverse_dynamics(platform, P[3], R[3], V[3], W[3], A[3], Alpha[3]), tau[3], rtol=1e-14, atol=1e-14)
    # And the forces reproduce the equation of motion M x'' + C x' + G = J^T tau term by term.
    terms = dynamics_terms(platform, P, R, V, W)
    lhs = (
        np.einsum("nij,nj->ni", terms.mass_matrix, np.concatenate([A, Alpha], axis=1)) + terms.coriolis + terms.gravity
    )
    assert_allclose(np.einsum("nji,nj->ni", terms.jacobian, tau), lhs, rtol=1e-12, atol=1e-12)


# -- statics and symmetry --------------------------------------------------------------------------


@PLATFORMS
def test_with_massless_legs_the_static_forces_carry_the_platform_weight(platform):
    # Masses must be positive: 1e-12 kg legs add at most ~12 * 1e-12 * 9.8 ~ 1e-10 N, ~1e-11 of the weight.
    light = platform.replace(cylinder_mass=1e-12, piston_mass=1e-12, leg_transverse_inertia=0.0)
    rng = np.random.default_rng(3)
    for p, R in [(HOME, np.eye(3))] + [random_state(rng)[:2] for _ in range(4)]:
        tau = inverse_dynamics(light, p, R, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        _, _, s = legs(light, p, R)
        b = legs(light, p, R)[0]
        wrench = np.concatenate([np.sum(tau[:, None] * s, axis=0), np.sum(tau[:, None] * np.cross(b, s), axis=0)])
        # The payload's weight acts at its centre of mass, R c from the origin.
        payload_weight = light.payload_mass * light.gravity
        weight = np.concatenate(
            [-light.platform_mass * light.gravity - payload_weight, -np.cross(R @ light.payload_com, payload_weight)]
        )
        assert_allclose(wrench, weight, rtol=0, atol=1e-9 * np.linalg.norm(weight))


@PLATFORMS
def test_static_forces_with_the_legs_follow_from_virtual_work(platform):
    # At rest, tau . dl = dV for every virtual displacement: tau = J^-T grad V.
    rng = np.random.default_rng(4)
    p, R, _, _ = random_state(rng)
    gradient, J = virtual_work(platform, p, R)
    tau = inverse_dynamics(platform, p, R, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert_allclose(tau, np.linalg.solve(J.T, gradient), rtol=1e-8)


def rotation_permutation(platform, Q, tolerance=1e-9):
    """The leg permutation pi with Q A_i = A_pi(i) and Q B_i = B_pi(i), found from the geometry."""
    pi = []
    for i in range(6):
        a = np.linalg.norm(platform.base_points - Q @ platform.base_points[i], axis=1)
        b = np.linalg.norm(platform.platform_points - Q @ platform.platform_points[i], axis=1)
        j = int(np.argmin(a))
        assert a[j] < tolerance and b[j] < tolerance, f"hinge {i + 1} has no image under the symmetry"
        pi.append(j)
    assert sorted(pi) == list(range(6))
    return np.array(pi)


THIRD_TURN = rotvec([0, 0, 2 * np.pi / 3])


def symmetrised(platform):
    """The platform with each hinge point averaged over its three-fold orbit,
    X'_i = mean_k Q^-k X_pi^k(i): symmetric up to rounding."""
    pi = rotation_permutation(platform, THIRD_TURN, tolerance=1e-9)
    points = {}
    for name in ("base_points", "platform_points"):
        X = getattr(platform, name)
        symmetric = np.zeros_like(X)
        for i in range(6):
            j, Q_inverse_k = i, np.eye(3)
            for _ in range(3):
                symmetric[i] += Q_inverse_k @ X[j] / 3
                j, Q_inverse_k = pi[j], Q_inverse_k @ THIRD_TURN.T
        points[name] = symmetric
    return platform.replace(**points)


def test_static_leg_forces_at_home_are_equal():
    # The YAML's hinge coordinates have 11 decimals (m): they are three-fold symmetric to ~6e-12 m,
    # ~6e-11 relative, so the paper platform's forces agree to ~1e-10; a symmetrised copy to rounding.
    for platform, rtol in [(PLATFORM, 1e-9), (symmetrised(PLATFORM), 1e-13)]:
        tau = inverse_dynamics(platform, HOME, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        assert_allclose(tau, tau[0], rtol=rtol)
        assert tau[0] > 0  # the legs push the platform up


@pytest.mark.parametrize("turns", [1, 2])
@pytest.mark.parametrize("which", ["paper", "symmetrised"])
def test_forces_permute_under_the_three_fold_symmetry(turns, which):
    # Paper platform: symmetric to ~6e-11 relative (see above), so forces agree to ~1e-10.
    platform, rtol = (PLATFORM, 1e-9) if which == "paper" else (symmetrised(PLATFORM), 1e-12)
    Q = rotvec([0, 0, turns * 2 * np.pi / 3])
    pi = rotation_permutation(platform, Q)
    assert list(pi) != list(range(6))
    # The inertia and gravity are invariant too (otherwise the symmetry would not hold).
    assert_allclose(Q @ platform.platform_inertia @ Q.T, platform.platform_inertia, atol=1e-15)
    assert_allclose(Q @ platform.gravity, platform.gravity, atol=1e-15)
    rng = np.random.default_rng(turns)
    p, R, v, w = random_state(rng)
    a, alpha = rng.uniform(-2, 2, 3), rng.uniform(-10, 10, 3)
    tau = inverse_dynamics(platform, p, R, v, w, a, alpha)
    # The rotated motion: pose (Q p, Q R Q^T), all vectors rotated. Leg pi(i) of it is leg i rotated.
    rotated = inverse_dynamics(platform, Q @ p, Q @ R @ Q.T, Q @ v, Q @ w, Q @ a, Q @ alpha)
    assert_allclose(rotated[pi], tau, rtol=rtol)
    assert np.ptp(tau) > 0.1  # a generic state: the check is not trivially satisfied


# -- the paper's printed coefficients are wrong ------------------------------------------------------


def leg_mass_matrix_13(platform, A, B):
    """The 3x3 M_i with (1/2) x_i'^T M_i x_i' the kinetic energy of one leg (cylinder, piston, their
    transverse inertia) whose platform hinge at B moves at x_i': polarisation of the first-principles
    energy."""
    d = B - A
    length = np.linalg.norm(d)
    s = d / length

    def energy(hinge):
        rate = s @ hinge
        s_dot = (hinge - rate * s) / length
        v_cylinder = platform.cylinder_com_distance * s_dot
        v_piston = rate * s + (length - platform.piston_com_distance) * s_dot
        leg_w = np.cross(s, s_dot)
        return 0.5 * (
            platform.cylinder_mass * v_cylinder @ v_cylinder
            + platform.piston_mass * v_piston @ v_piston
            + platform.leg_transverse_inertia * leg_w @ leg_w
        )

    e = np.eye(3)
    return np.array(
        [
            [energy(e[j] + e[k]) - energy(e[j]) - energy(e[k]) if j != k else 2 * energy(e[j]) for k in range(3)]
            for j in range(3)
        ]
    )


def test_printed_appendix_m_ce_does_not_give_the_leg_kinetic_energy():
    """The appendix prints m_ce = 2/l^2 (m1 c1^2 + m2 c2^2) for M_i = m2 s s^T - (I_xx/l^2 + m_ce)[s]x^2
    (eq. 14). That M_i is not the Hessian of one leg's kinetic energy written from first principles
    (its transverse part is ~18 % too large at the paper's leg lengths); the corrected m_ce = (m1 c1^2 + m2 (l - c2)^2) / l^2
    is. The model uses the corrected form (the mass-matrix test above proves it for the whole
    mechanism); this documents the deviation from the paper."""
    m1, m2 = PLATFORM.cylinder_mass, PLATFORM.piston_mass
    c1, c2, ixx = PLATFORM.cylinder_com_distance, PLATFORM.piston_com_distance, PLATFORM.leg_transverse_inertia
    p, R = HOME + np.array([0.004, -0.003, 0.01]), rotvec([0.05, -0.02, 0.03])
    b, length, s = legs(PLATFORM, p, R)
    for i in range(6):
        reference = leg_mass_matrix_13(PLATFORM, PLATFORM.base_points[i], p + b[i])
        S = np.array([[0, -s[i, 2], s[i, 1]], [s[i, 2], 0, -s[i, 0]], [-s[i, 1], s[i, 0], 0]])  # [s]x
        l = length[i]

        def paper_form(m_ce):
            return m2 * np.outer(s[i], s[i]) - (ixx / l**2 + m_ce) * S @ S

        printed = paper_form(2 / l**2 * (m1 * c1**2 + m2 * c2**2))
        corrected = paper_form((m1 * c1**2 + m2 * (l - c2) ** 2) / l**2)
        assert_allclose(corrected, reference, rtol=0, atol=1e-14)
        # The transverse coefficient: kinetic energy of a unit hinge velocity perpendicular to the leg.
        perpendicular = np.cross(s[i], [1.0, 0.0, 0.0])
        perpendicular /= np.linalg.norm(perpendicular)
        ratio = (perpendicular @ printed @ perpendicular) / (perpendicular @ reference @ perpendicular)
        if i == 0:
            print(f"printed m_ce: transverse leg kinetic energy x{ratio:.3f} of the first-principles value")
        assert abs(ratio - 1) > 0.1


def test_a_payload_of_zero_mass_changes_nothing_bit_for_bit():
    """Plumbing: the payload's terms are skipped, not added as zeros."""
    from stewart_ros.model.integrators import rk4_step

    empty = PLATFORM.replace(payload_mass=0.0, payload_com=np.zeros(3), payload_inertia=np.zeros((3, 3)))
    rng = np.random.default_rng(5)
    p, R, v, w = random_state(rng)
    a, alpha = rng.uniform(-2, 2, 3), rng.uniform(-10, 10, 3)
    tau = inverse_dynamics(PLATFORM, p, R, v, w, a, alpha)
    assert np.array_equal(inverse_dynamics(empty, p, R, v, w, a, alpha), tau)
    state = PlatformState(p, R, v, w)
    ours, theirs = rk4_step(PLATFORM, state, 0.0, 1e-3, lambda t: tau), rk4_step(empty, state, 0.0, 1e-3, lambda t: tau)
    assert all(np.array_equal(x, y) for x, y in zip(ours, theirs))


# -- an external wrench ----------------------------------------------------------------------------

WRENCH = np.array([3.0, -2.0, 5.0, 0.4, 0.3, -0.2])  # N and N*m at {B}'s origin, base frame


@PLATFORMS
def test_held_at_rest_under_a_wrench_the_legs_balance_it_and_gravity(platform):
    """Statics by virtual work: J^T tau = grad V - w, with J and V from first principles."""
    rng = np.random.default_rng(21)
    p, R, _, _ = random_state(rng)
    gradient, J = virtual_work(platform, p, R)
    z = np.zeros(3)
    tau = inverse_dynamics(platform, p, R, z, z, z, z, wrench=WRENCH)
    assert_allclose(tau, np.linalg.solve(J.T, gradient - WRENCH), rtol=1e-8, atol=1e-9)
    # Forward: those forces and the wrench leave it at rest.
    a, alpha = forward_acceleration(platform, p, R, z, z, tau, wrench=WRENCH)
    assert np.abs(np.concatenate([a, alpha])).max() < 1e-9


@PLATFORMS
def test_actuator_and_wrench_power_equal_the_rate_of_change_of_the_total_energy(platform):
    trajectory = PaperSectionIV(HOME)
    times = np.linspace(0.02, 0.98, 97)
    sample = trajectory(times)
    tau = inverse_dynamics(platform, *sample, wrench=WRENCH)
    rates = leg_rates_13(platform, sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    power = np.sum(tau * rates, axis=-1) + sample.velocity @ WRENCH[:3] + sample.angular_velocity @ WRENCH[3:]

    energy = energy_along(platform, trajectory, times)

    error = np.abs(power - derivative6(energy, 5e-3)).max() / np.sqrt(np.mean(power**2))
    assert error <= 1e-9, error
    # Without the wrench's own power the balance fails by far.
    assert np.abs(np.sum(tau * rates, axis=-1) - derivative6(energy, 5e-3)).max() > 1e-3


def test_a_wrench_given_in_the_platform_frame_turns_with_it():
    from stewart_ros.model.dynamics import _inverse_dynamics_batch, packed_constants
    from stewart_ros.model.layout import pack_loads

    rng = np.random.default_rng(22)
    p, R, v, w = random_state(rng)
    a, alpha = rng.uniform(-2, 2, 3), rng.uniform(-10, 10, 3)
    body = np.concatenate([R.T @ WRENCH[:3], R.T @ WRENCH[3:]])  # the same wrench, in {B}
    tau = np.empty((1, 6))
    _inverse_dynamics_batch(
        packed_constants(PLATFORM),
        pack_loads(body_wrench=body),
        p[None],
        R[None],
        v[None],
        w[None],
        np.concatenate([a, alpha])[None],
        tau,
    )
    assert_allclose(tau[0], inverse_dynamics(PLATFORM, p, R, v, w, a, alpha, wrench=WRENCH), rtol=1e-12, atol=1e-12)


# -- friction in the legs' joints --------------------------------------------------------------------


def _inverse_with(loads, sample) -> np.ndarray:
    from stewart_ros.model.dynamics import _inverse_dynamics_batch, packed_constants

    n = np.shape(sample.position)[0]
    tau = np.empty((n, 6))
    accelerations = np.concatenate([sample.acceleration, sample.angular_acceleration], axis=-1)
    _inverse_dynamics_batch(
        packed_constants(PLATFORM),
        loads,
        *(
            np.ascontiguousarray(x, dtype=float)
            for x in (sample.position, sample.rotation, sample.velocity, sample.angular_velocity, accelerations)
        ),
        tau,
    )
    return tau


def test_joint_friction_dissipates_what_the_power_balance_says():
    """P_actuators - sum_i f_i l_i' = dE/dt, with f_i = b l_i' + F_c tanh(l_i' / v_c) from the rates of
    first principles: the legs' friction takes exactly its own power."""
    from stewart_ros.model.layout import pack_loads

    viscous, coulomb, velocity = 30.0, 2.0, 0.01
    trajectory = PaperSectionIV(HOME)
    times = np.linspace(0.02, 0.98, 97)
    sample = trajectory(times)
    tau = _inverse_with(
        pack_loads(viscous_friction=viscous, coulomb_friction=coulomb, coulomb_velocity=velocity), sample
    )
    rates = leg_rates_13(PLATFORM, sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    friction = viscous * rates + coulomb * np.tanh(rates / velocity)

    energy = energy_along(PLATFORM, trajectory, times)

    rate = derivative6(energy, 5e-3)
    power = np.sum(tau * rates, axis=-1)
    assert np.abs(power - np.sum(friction * rates, axis=-1) - rate).max() <= 1e-9 * np.sqrt(np.mean(power**2))
    assert np.abs(power - rate).max() > 1e-2  # the friction is not negligible here
    # Off, nothing changes bit for bit.
    assert np.array_equal(_inverse_with(pack_loads(), sample), inverse_dynamics(PLATFORM, *sample))
