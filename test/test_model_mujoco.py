"""Our closed-form dynamics against MuJoCo: the same 13-body mechanism built from joints and a loop
closure, whose dynamics MuJoCo computes by its own algorithms (support.mujoco_model).

* Inverse dynamics: MuJoCo's M, qfrc_bias and constraint Jacobian, solved as a hard closed loop,
  give the same leg forces as ``inverse_dynamics`` to <= 1e-6 N, on both paper trajectories and on
  random states with full 6-DOF twists (the paper's motions turn about x only).
* Forward dynamics: MuJoCo driven by OUR forces follows the prescribed Section IV motion within
  1e-3 mm over 0.5 s. The mechanism is open-loop unstable under force control, so any force error
  grows: this is a sharp test.

* A payload, a body welded to the platform in MuJoCo, off the platform's centre of mass: the same
  forces to <= 1e-6 N on random states and on a rest-to-rest move in all six directions.

* An external wrench at the platform frame's origin, in MuJoCo's xfrc_applied, and viscous friction
  in the legs' joints, as MuJoCo's damping of the slide joints: the same forces to <= 1e-6 N on
  random states.

Each check is shown to be able to fail: a 1 % error in any one parameter of our model, or forces
from a platform with 1 % heavier pistons, misses the tolerance by a wide margin.
"""

import mujoco  # a test dependency (requirements.txt): without it these checks fail, not skip
import numpy as np
import pytest

from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.rotations import exp_so3
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid, QuinticMove, TrajectorySample

from support.mujoco_model import (
    addresses,
    build_model,
    leg_layout,
    mechanism_state,
    mujoco_inverse_dynamics,
    mujoco_inverse_dynamics_full,
    simulate_forward,
)

FORCE_TOLERANCE = 1e-6  # N
POSITION_TOLERANCE = 1e-6  # m (1e-3 mm)
ORIENTATION_TOLERANCE = 1e-6  # rad
TIMES = np.linspace(0.0, 1.0, 101)
TRAJECTORIES = {"section-III-sinusoid": PaperSinusoid, "section-IV": PaperSectionIV}


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


@pytest.fixture(scope="module")
def model(platform):
    return build_model(platform)


def _scaled(platform, name, factor):
    """A copy of the platform with one parameter scaled (the platform inertia's x and y moments
    together, or its z moment alone, keeping the inertia physical)."""
    if name.startswith("platform_inertia"):
        inertia = np.array(platform.platform_inertia)
        diagonal = (0, 1) if name.endswith("xy") else (2,)
        for k in diagonal:
            inertia[k, k] *= factor
        return platform.replace(platform_inertia=inertia)
    return platform.replace(**{name: getattr(platform, name) * factor})


def _random_states(platform, n=40, seed=7):
    """States around home with full 6-DOF twists and accelerations, well beyond the paper's."""
    rng = np.random.default_rng(seed)
    return TrajectorySample(
        platform.home_position + rng.uniform(-0.03, 0.03, (n, 3)),
        exp_so3(rng.uniform(-0.3, 0.3, (n, 3))),
        rng.normal(0.0, 0.3, (n, 3)),
        rng.normal(0.0, 2.0, (n, 3)),
        rng.normal(0.0, 3.0, (n, 3)),
        rng.normal(0.0, 20.0, (n, 3)),
    )


def test_mujoco_mechanism_has_the_platform_geometry_and_masses(platform, model):
    """The model places every body where the platform says, at home and at a displaced pose: piston
    ends on B_i, the cylinder's centre of mass c1 from A_i, the piston's l - c2 from A_i."""
    data = mujoco.MjData(model)
    adr = addresses(model)
    assert (model.nq, model.nv, model.neq, model.nu) == (25, 24, 6, 6)
    expected_mass = platform.platform_mass + 6 * (platform.cylinder_mass + platform.piston_mass)
    assert np.sum(model.body_mass) == pytest.approx(expected_mass, rel=1e-12)

    pose = PaperSectionIV(platform.home_position)(0.7)  # risen 23 mm, turned 7.8 deg
    qpos, _, _ = mechanism_state(leg_layout(platform), adr, model.nq, model.nv, platform.platform_points, *pose)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    A = platform.base_points
    B = pose.position + platform.platform_points @ pose.rotation.T
    lengths = np.linalg.norm(B - A, axis=1)
    directions = (B - A) / lengths[:, None]
    np.testing.assert_allclose(data.site_xpos[adr.piston_sites], B, atol=1e-13)
    np.testing.assert_allclose(data.site_xpos[adr.platform_sites], B, atol=1e-13)
    cylinders = [model.body(f"cylinder{n}").id for n in range(1, 7)]
    np.testing.assert_allclose(data.xipos[cylinders], A + platform.cylinder_com_distance * directions, atol=1e-13)
    pistons = A + (lengths - platform.piston_com_distance)[:, None] * directions
    np.testing.assert_allclose(data.xipos[adr.piston_bodies], pistons, atol=1e-13)
    np.testing.assert_allclose(data.xipos[adr.platform_body], pose.position, atol=1e-15)


@pytest.mark.parametrize("name", TRAJECTORIES)
def test_inverse_dynamics_agrees_with_mujoco_on_paper_trajectories(platform, model, name):
    sample = TRAJECTORIES[name](platform.home_position)(TIMES)
    result = mujoco_inverse_dynamics_full(platform, model, sample)
    # The motion fed to MuJoCo is a consistent motion of the closed mechanism.
    assert result.closure_residual.max() < 1e-12
    assert result.velocity_residual.max() < 1e-12
    assert result.acceleration_residual.max() < 1e-11
    assert result.efc_jacobian_mismatch.max() < 1e-12  # MuJoCo's own connect rows are our Jc

    ours = inverse_dynamics(platform, *sample)
    error = np.max(np.abs(ours - result.tau))
    print(f"\n{name}: max |tau_ours - tau_mujoco| = {error:.2e} N (forces {ours.min():.3f} .. {ours.max():.3f} N)")
    assert error <= FORCE_TOLERANCE

    # The comparison can fail: 1 % off in one parameter of our model is seen at > 10x the tolerance.
    # (The sinusoid does not turn the platform, and Section IV turns it about x only, so the
    # platform inertia is checked on the random states below.)
    parameters = ["platform_mass", "cylinder_mass", "piston_mass", "cylinder_com_distance", "piston_com_distance"]
    if name == "section-IV":
        parameters += ["leg_transverse_inertia", "platform_inertia_xy"]
    for parameter in parameters:
        wrong = inverse_dynamics(_scaled(platform, parameter, 1.01), *sample)
        assert np.max(np.abs(wrong - result.tau)) > 10 * FORCE_TOLERANCE, parameter


def test_inverse_dynamics_agrees_with_mujoco_on_general_states(platform, model):
    """Random poses, twists and accelerations in all six directions: every Coriolis, centrifugal and
    gyroscopic term of both models is exercised (forces up to ~25 N)."""
    states = _random_states(platform)
    result = mujoco_inverse_dynamics_full(platform, model, states)
    assert result.velocity_residual.max() < 1e-12
    assert result.acceleration_residual.max() < 1e-11
    ours = inverse_dynamics(platform, *states)
    error = np.max(np.abs(ours - result.tau))
    print(f"\nrandom states: max |tau_ours - tau_mujoco| = {error:.2e} N (max |tau| {np.abs(ours).max():.1f} N)")
    assert error <= FORCE_TOLERANCE

    # MuJoCo needs a tiny axial moment (and piston moment): its effect is linear in it and, at the
    # default 1e-12 kg m^2, far below the tolerance (the remaining difference is this effect).
    heavier = mujoco_inverse_dynamics(platform, build_model(platform, minimal_inertia=1e-8), states)
    effect_at_default = np.max(np.abs(heavier - result.tau)) * 1e-12 / (1e-8 - 1e-12)
    print(f"  axial inertia effect at 1e-12 kg m^2: {effect_at_default:.1e} N")
    assert effect_at_default < 1e-9

    for parameter in [
        "platform_mass",
        "cylinder_mass",
        "piston_mass",
        "cylinder_com_distance",
        "piston_com_distance",
        "leg_transverse_inertia",
        "platform_inertia_xy",
        "platform_inertia_z",
    ]:
        factor = 0.99 if parameter == "platform_inertia_z" else 1.01  # I_z = I_x + I_y: a flat disc
        wrong = inverse_dynamics(_scaled(platform, parameter, factor), *states)
        assert np.max(np.abs(wrong - result.tau)) > 100 * FORCE_TOLERANCE, parameter


def test_inverse_dynamics_with_a_payload_agrees_with_mujoco(platform):
    payload = dict(
        payload_mass=2.0,
        payload_com=np.array([0.03, -0.02, 0.06]),
        payload_inertia=np.array([[3e-3, 4e-4, -2e-4], [4e-4, 2e-3, 1e-4], [-2e-4, 1e-4, 4e-3]]),
    )
    loaded = platform.replace(**payload)
    model = build_model(loaded)
    assert np.sum(model.body_mass) == pytest.approx(
        platform.platform_mass + 2.0 + 6 * (platform.cylinder_mass + platform.piston_mass)
    )
    home = platform.home_position
    move = QuinticMove(home, np.eye(3), home + [0.02, -0.015, 0.03], exp_so3(np.array([0.15, -0.1, 0.2])), 1.0)
    for name, states in (("random states", _random_states(platform)), ("6-DOF move", move(TIMES))):
        result = mujoco_inverse_dynamics_full(loaded, model, states)
        assert result.acceleration_residual.max() < 1e-11
        ours = inverse_dynamics(loaded, *states)
        error = np.max(np.abs(ours - result.tau))
        print(f"\npayload, {name}: max |tau_ours - tau_mujoco| = {error:.2e} N (max |tau| {np.abs(ours).max():.1f} N)")
        assert error <= FORCE_TOLERANCE
        # It can fail: without the payload, or with its centre of mass or inertia 1 % off.
        inertia = payload["payload_inertia"] * np.array([[1.01, 1, 1], [1, 1, 1], [1, 1, 1]])
        for wrong in (
            platform,
            loaded.replace(payload_com=payload["payload_com"] * 1.01),
            loaded.replace(payload_inertia=inertia),
        ):
            assert np.max(np.abs(inverse_dynamics(wrong, *states) - result.tau)) > 100 * FORCE_TOLERANCE


def test_inverse_dynamics_under_an_external_wrench_agrees_with_mujoco(platform, model):
    wrench = np.array([3.0, -2.0, 5.0, 0.4, 0.3, -0.2])  # N, N m, world frame, at the platform's origin
    states = _random_states(platform)
    result = mujoco_inverse_dynamics_full(platform, model, states, wrench=wrench)
    ours = inverse_dynamics(platform, *states, wrench=wrench)
    error = np.max(np.abs(ours - result.tau))
    print(f"\nwrench, random states: max |tau_ours - tau_mujoco| = {error:.2e} N")
    assert error <= FORCE_TOLERANCE
    # It can fail: the wrench ignored, or its moment taken with the wrong sign.
    for wrong in (None, wrench * [1, 1, 1, -1, -1, -1]):
        assert np.max(np.abs(inverse_dynamics(platform, *states, wrench=wrong) - result.tau)) > 100 * FORCE_TOLERANCE


def test_inverse_dynamics_with_viscous_joint_friction_agrees_with_mujoco_damping(platform):
    from stewart_ros.model.dynamics import _inverse_dynamics_batch, packed_constants
    from stewart_ros.model.layout import pack_loads

    viscous = 30.0  # N s/m
    states = _random_states(platform)
    result = mujoco_inverse_dynamics_full(platform, build_model(platform, slide_damping=viscous), states)
    ours = np.empty((len(states.position), 6))
    _inverse_dynamics_batch(
        packed_constants(platform),
        pack_loads(viscous_friction=viscous),
        states.position,
        states.rotation,
        states.velocity,
        states.angular_velocity,
        np.concatenate([states.acceleration, states.angular_acceleration], axis=1),
        ours,
    )
    error = np.max(np.abs(ours - result.tau))
    print(f"\nviscous joint friction, random states: max |tau_ours - tau_mujoco| = {error:.2e} N")
    assert error <= FORCE_TOLERANCE
    assert np.max(np.abs(inverse_dynamics(platform, *states) - result.tau)) > 100 * FORCE_TOLERANCE  # it matters


def test_forward_mujoco_run_driven_by_our_forces_follows_section_iv(platform):
    """MuJoCo (RK4, dt = 0.1 ms, constraints as stiff as refsafe allows) driven by our forces stays
    on the prescribed motion. MuJoCo holds ctrl over a step; the forces are taken at each step's
    midpoint (a dt/2 lag at the step start would cost ~4e-3 mm here, shown below)."""
    trajectory = PaperSectionIV(platform.home_position)
    run = simulate_forward(platform, trajectory, duration=0.5, timestep=1e-4)
    position, orientation = run.position_error.max(), run.orientation_error.max()
    print(
        f"\nforward run, 0.5 s at 0.1 ms: position error {position * 1e3:.2e} mm, orientation error "
        f"{np.degrees(orientation):.2e} deg, loop closure {run.closure_violation.max() * 1e3:.2e} mm"
    )
    assert position <= POSITION_TOLERANCE
    assert orientation <= ORIENTATION_TOLERANCE
    assert run.closure_violation.max() < 1e-9

    # It can fail: forces for 1 % heavier pistons drive the platform off by far more.
    wrong = simulate_forward(
        platform,
        trajectory,
        duration=0.5,
        timestep=1e-4,
        force_platform=platform.replace(piston_mass=platform.piston_mass * 1.01),
    )
    assert wrong.position_error.max() > 100 * POSITION_TOLERANCE

    # The zero-order hold matters at this tolerance: forces at the step starts lag by dt/2.
    lagging = simulate_forward(platform, trajectory, duration=0.5, timestep=1e-4, hold="start")
    assert lagging.position_error.max() > POSITION_TOLERANCE
