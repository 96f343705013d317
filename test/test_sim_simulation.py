"""The simulation core (stewart_ros.sim.simulation) without ROS: command timeout and its policies,
clamp and reject, the hold before the first command, stroke limits as end stops, faults and reset.

Oracles: the holding forces come from first principles (test/reference.py: virtual work, J^T tau
equals the gradient of the potential energy, on the platform file read as YAML); end stops from the stroke limits themselves; the
policies from msg_docs. One check (named so) compares the loop with the model's integrator: plumbing.
"""

from __future__ import annotations

import numpy as np
import pytest

from stewart_ros.model.integrators import rk4_step
from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.rotations import exp_so3
from stewart_ros.model.state import PlatformState
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.simulation import CommandRejected, Simulation, SimulationConfig

import reference
from support.statics import holding_forces

PLATFORM = paper_platform()
HOME = PLATFORM.home_position
MS = 1_000_000


def simulation(**config) -> Simulation:
    logged = []
    sim = Simulation(PLATFORM, SimulationConfig(**config), log=lambda level, message: logged.append((level, message)))
    sim.logged = logged
    return sim


def test_holding_forces_keep_the_platform_at_rest():
    sim = simulation(commands_expire=False)
    sim.set_command(holding_forces(PLATFORM, HOME))
    sim.advance(200 * MS)
    state = sim.state
    # Finite differences of V give the forces to ~1e-8 N; the platform is open-loop unstable (e-fold in
    # 0.11 s), so over 0.2 s that error moves it by well under a micrometre.
    assert np.abs(state.position - HOME).max() < 1e-6
    assert np.abs(state.velocity).max() < 1e-5
    assert sim.time_ns == 200 * MS and sim.counts["steps"] == 200


def test_advance_lands_on_the_end_with_a_shortened_last_step():
    sim = simulation(physics_step=1e-3, commands_expire=False)
    sim.set_command(holding_forces(PLATFORM, HOME))
    sim.advance(2_500_000)
    assert sim.time_ns == 2_500_000 and sim.counts["steps"] == 3


def test_one_step_is_the_models_rk4_step_plumbing():
    """Plumbing: the loop calls the model's integrator with the held forces (the model's own tests
    check the integrator against energy, power balance and MuJoCo)."""
    tau = holding_forces(PLATFORM, HOME) + np.array([0.3, -0.2, 0.1, 0.0, 0.2, -0.1])
    start = PlatformState(
        HOME + [0.001, 0.0, -0.002],
        exp_so3(np.array([0.01, 0.0, 0.02])),
        np.array([0.01, 0, 0]),
        np.array([0.0, 0.05, 0.0]),
    )
    sim = Simulation(PLATFORM, SimulationConfig(commands_expire=False), start)
    sim.set_command(tau)
    sim.advance(MS)
    expected = rk4_step(PLATFORM, start, 0.0, 1e-3, lambda t: tau)
    for got, want in zip(sim.state, expected):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_a_command_goes_stale_after_the_timeout_and_forces_drop_to_zero():
    sim = simulation(command_timeout=0.05, timeout_policy="zero")
    tau = holding_forces(PLATFORM, HOME)
    sim.set_command(tau)
    applied = []
    for _ in range(80):
        sim.advance(MS)
        applied.append(sim.applied.copy())
    # Fresh while no older than 50 ms at the end of the step: the steps from 0..49 ms apply it.
    assert all(np.array_equal(a, tau) for a in applied[:50])
    assert all(np.array_equal(a, np.zeros(6)) for a in applied[50:])
    assert sim.stale and any("stale" in m for _, m in sim.logged)
    sim.set_command(tau)
    sim.advance(MS)
    assert not sim.stale and np.array_equal(sim.applied, tau) and any("fresh again" in m for _, m in sim.logged)


def test_a_stale_command_is_held_under_the_hold_policy():
    sim = simulation(command_timeout=0.01, timeout_policy="hold")
    tau = holding_forces(PLATFORM, HOME)
    sim.set_command(tau)
    sim.advance(30 * MS)
    assert sim.stale and np.array_equal(sim.applied, tau)


def test_without_expiry_a_command_never_goes_stale():
    sim = simulation(command_timeout=0.01, commands_expire=False)
    sim.set_command(holding_forces(PLATFORM, HOME))
    sim.advance(50 * MS)
    assert not sim.stale


def test_before_the_first_command_the_platform_is_held_and_time_runs():
    sim = simulation(hold_until_first_command=True)
    sim.advance(20 * MS)
    np.testing.assert_array_equal(sim.state.position, HOME)
    assert sim.time_ns == 20 * MS and sim.holding and np.array_equal(sim.applied, np.zeros(6))
    sim.set_command(np.zeros(6))  # no force at all: it falls
    sim.advance(20 * MS)
    assert not sim.holding and sim.state.position[2] < HOME[2] - 1e-4


def test_forces_beyond_max_force_are_clamped_or_refused():
    limit = PLATFORM.max_force
    over = np.array([limit * 2, -limit * 3, 1.0, 2.0, 3.0, 4.0])
    sim = simulation()
    assert sim.set_command(over) is True
    np.testing.assert_array_equal(sim.command, np.clip(over, -limit, limit))
    assert sim.counts["commands_clamped"] == 1 and sim.counts["commands_received"] == 1
    strict = simulation(force_limit_policy="reject")
    strict.set_command(np.ones(6))
    with pytest.raises(CommandRejected, match="max_force"):
        strict.set_command(over)
    np.testing.assert_array_equal(strict.command, np.ones(6))  # the last good command holds
    assert strict.counts["commands_rejected"] == 1 and strict.counts["commands_received"] == 1


def test_each_step_says_which_command_it_applied_as_it_came():
    """step_command: the command the last step applied, before clamping; None where it applied none
    (held before the first command, a stale command replaced by zero forces); step_start_ns: when
    that step began."""
    limit = PLATFORM.max_force
    sim = simulation(command_timeout=0.005, timeout_policy="zero")
    sim.advance(2 * MS)
    assert sim.step_command is None and sim.step_start_ns == MS  # held: no command yet
    over = np.array([limit * 2, 1.0, 2.0, 3.0, 4.0, 5.0])
    sim.set_command(over)
    sim.advance(MS)
    np.testing.assert_array_equal(sim.step_command, over)  # as it came; applied clamped
    np.testing.assert_array_equal(sim.applied, np.clip(over, -limit, limit))
    assert sim.step_start_ns == 2 * MS and sim.time_ns == 3 * MS
    sim.advance(10 * MS)  # older than command_timeout: zero forces, no command applied
    assert sim.stale and sim.step_command is None and np.array_equal(sim.applied, np.zeros(6))
    held = simulation(command_timeout=0.005, timeout_policy="hold")
    held.set_command(np.ones(6))
    held.advance(10 * MS)  # stale but held: still applied
    assert held.stale and np.array_equal(held.step_command, np.ones(6))
    held.reset()
    assert held.step_command is None and held.step_start_ns is None


@pytest.mark.parametrize("bad", [[1.0] * 5, [1.0] * 7, [np.nan] + [1.0] * 5, [np.inf] * 6])
def test_commands_that_are_not_six_finite_forces_are_refused(bad):
    sim = simulation()
    with pytest.raises(CommandRejected):
        sim.set_command(bad)
    assert sim.counts["commands_rejected"] == 1 and sim.command_time_ns is None


def test_the_command_is_copied():
    """The held command is the simulation's own: a caller reusing its buffer changes nothing."""
    sim = simulation()
    buffer = np.ones(6)
    sim.set_command(buffer)
    buffer[:] = np.nan
    assert np.all(sim.command == 1.0)


def test_legs_stop_at_the_stroke_limits():
    """Pushed up hard, the platform rises until legs reach max_leg_length, and no leg ever passes it;
    at the stop the legs do not move further out (an inelastic end stop)."""
    sim = simulation(commands_expire=False)
    sim.set_command(np.full(6, PLATFORM.max_force))
    longest = []
    for _ in range(400):
        sim.advance(MS)
        longest.append(sim.leg_lengths.max())
        assert sim.fault is None
    assert max(longest) <= PLATFORM.max_leg_length + 1e-9
    assert np.any(sim.at_max) and "stroke limit reached" in " ".join(m for _, m in sim.logged)
    lengths = inverse_kinematics(PLATFORM, sim.state.position, sim.state.rotation).lengths
    np.testing.assert_allclose(lengths[sim.at_max], PLATFORM.max_leg_length, atol=1e-9)
    assert np.all(sim.leg_rates[sim.at_max] <= 1e-9)


def test_a_non_finite_state_stops_the_simulation_until_reset():
    start = PlatformState(HOME.copy(), np.eye(3), np.array([1e200, 0.0, 0.0]), np.zeros(3))
    sim = Simulation(PLATFORM, SimulationConfig(commands_expire=False), start)
    sim.set_command(np.zeros(6))
    sim.advance(5 * MS)
    assert sim.fault is not None and "call ~/reset" in sim.fault
    level, message, values = sim.status(500.0)
    assert level == "ERROR" and message == sim.fault and values["last_error"] == sim.fault
    assert np.all(np.isfinite(sim.packed_state)) and sim.time_ns == 5 * MS  # time runs, the state is the last good one
    sim.reset()
    assert sim.fault is None and sim.command_time_ns is None and sim.status(500.0)[0] == "OK"
    np.testing.assert_array_equal(sim.state.velocity, start.velocity)  # the initial state, as given


def test_an_initial_pose_outside_the_stroke_limits_is_refused():
    with pytest.raises(ValueError, match="stroke limits"):
        Simulation(PLATFORM, initial_state=PlatformState.at_rest(HOME + [0.0, 0.0, 0.2]))


@pytest.mark.parametrize("integrator", ["semi-implicit", "paper-euler"])
def test_other_integrators_hold_the_platform_too(integrator):
    sim = simulation(integrator=integrator, commands_expire=False)
    sim.set_command(holding_forces(PLATFORM, HOME))
    sim.advance(50 * MS)
    assert np.abs(sim.state.position - HOME).max() < 1e-6 and sim.fault is None


def test_the_reference_holding_forces_are_the_models_static_inverse_dynamics():
    """The test reference (virtual work on the YAML) and the model's eq. (22) at rest agree: each
    vouches for the other, from different formulas."""
    from stewart_ros.model.dynamics import inverse_dynamics

    z = np.zeros(3)
    for position, rotation in ((HOME, np.eye(3)), (HOME + [0.01, -0.02, 0.03], exp_so3(np.array([0.1, -0.05, 0.2])))):
        model = inverse_dynamics(PLATFORM, position, rotation, z, z, z, z)
        np.testing.assert_allclose(holding_forces(PLATFORM, position, rotation), model, rtol=0, atol=1e-6)


def test_a_payload_set_at_run_time_is_carried_from_the_next_step():
    """Held at home by the forces that carry the payload (reference: virtual work with the payload's
    weight at its centre of mass); with the forces of the platform alone it sinks. Other geometry is
    refused."""
    mass, com = 2.0, [0.01, -0.02, 0.05]
    loaded = reference.CONTRACT.with_payload(mass, com)
    for forces, sinks in (
        (reference.holding_forces(HOME, np.eye(3), loaded), False),
        (holding_forces(PLATFORM, HOME), True),
    ):
        sim = simulation(commands_expire=False)
        sim.set_command(holding_forces(PLATFORM, HOME))
        sim.advance(10 * MS)
        sim.set_platform(PLATFORM.replace(**payload_fields(mass, com)))
        sim.set_command(forces)
        sim.advance(100 * MS)
        drop = HOME[2] - sim.state.position[2]
        assert (drop > 1e-3) if sinks else (np.abs(sim.state.position - HOME).max() < 1e-6), drop
    with pytest.raises(ValueError, match="max_force"):
        sim.set_platform(PLATFORM.replace(max_force=PLATFORM.max_force / 2))


def test_an_external_wrench_is_carried_until_replaced_or_its_timeout():
    """Held at home under a wrench by the forces of virtual work less the wrench (reference); after
    wrench_timeout the wrench is gone and the same forces move the platform."""
    wrench = np.array([4.0, -3.0, 6.0, 0.2, -0.1, 0.3])
    forces = reference.holding_forces(HOME, np.eye(3), wrench=wrench)
    sim = simulation(commands_expire=False, wrench_timeout=0.05)
    sim.set_wrench(wrench)
    sim.set_command(forces)
    sim.advance(50 * MS)
    assert np.abs(sim.state.position - HOME).max() < 1e-6 and sim.counts["wrenches_received"] == 1
    sim.advance(50 * MS)  # the wrench expired after 50 ms: the forces alone push the platform away
    assert np.abs(sim.state.position - HOME).max() > 1e-4
    assert any("wrench_timeout" in message for _, message in sim.logged)
    # Given in the platform frame, it turns with the platform: at home (R = I) it is the same wrench.
    held = simulation(commands_expire=False)
    held.set_wrench(wrench, "platform")
    held.set_command(forces)
    held.advance(50 * MS)
    assert np.abs(held.state.position - HOME).max() < 1e-6


@pytest.mark.parametrize("wrench, frame", [([1.0, 2.0], "base"), ([float("nan")] * 6, "base"), ([0.0] * 6, "world")])
def test_a_bad_wrench_is_refused_counted_and_the_last_one_stays(wrench, frame):
    sim = simulation(commands_expire=False)
    sim.set_wrench([1.0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError):
        sim.set_wrench(wrench, frame)
    assert sim.counts["wrenches_rejected"] == 1 and sim.wrench.tolist() == [1.0, 0, 0, 0, 0, 0]
    assert sim.status(500.0)[2]["last_error"].startswith("wrench rejected")


# -- the actuator model ------------------------------------------------------------------------------


def _applied_after_a_step(actuators: ActuatorConfig, steps: int, start=None, command=None) -> list[np.ndarray]:
    """The force acting (joint_states' effort) after each of ``steps`` 1 ms steps, holding forces
    commanded from t = 0 and a step of +5 N on every leg from then on."""
    sim = simulation(commands_expire=False, actuators=actuators)
    hold = holding_forces(PLATFORM, HOME) if start is None else start
    sim.set_command(hold + 5.0 if command is None else command)
    applied = []
    for _ in range(steps):
        sim.advance(MS)
        applied.append(sim.applied.copy())
    return applied


def test_first_order_actuators_follow_the_exponential_response():
    """f(t) = c (1 - exp(-t / T)) from rest at zero force: exact at every step (the command is held)."""
    T, c = 0.02, holding_forces(PLATFORM, HOME) + 5.0
    applied = _applied_after_a_step(ActuatorConfig(time_constant=T), 10)
    for k, force in enumerate(applied, start=1):
        np.testing.assert_allclose(force, c * (1 - np.exp(-k * 1e-3 / T)), rtol=1e-12)


def test_rate_limited_actuators_ramp_at_the_limit():
    c = holding_forces(PLATFORM, HOME) + 5.0
    applied = _applied_after_a_step(ActuatorConfig(rate_limit=1000.0), 30)  # 1 N per ms
    for k, force in enumerate(applied, start=1):
        np.testing.assert_allclose(force, np.minimum(k * 1.0, c), rtol=0, atol=1e-9)


def test_a_transport_delay_shifts_the_command_by_whole_steps():
    c = holding_forces(PLATFORM, HOME) + 5.0
    applied = _applied_after_a_step(ActuatorConfig(delay=3e-3), 6)
    assert all(not np.any(f) for f in applied[:3]) and all(np.array_equal(f, c) for f in applied[3:]), applied


def test_per_leg_force_limits_bound_what_acts():
    c = holding_forces(PLATFORM, HOME) + 5.0
    high = tuple(float(x) for x in c - 1.0)
    applied = _applied_after_a_step(ActuatorConfig(max_force=high, min_force=(-1.0,) * 6), 2)
    np.testing.assert_array_equal(applied[-1], np.array(high))


def test_refused_actuator_and_sensor_settings_are_said_in_plain_numbers():
    """The nodes give the cores numpy arrays (their array parameters): the messages show numbers."""
    from stewart_ros.sim.sensors import SensorConfig

    refusals = []
    for make in (
        lambda: ActuatorConfig(min_force=tuple(np.full(6, 5.0)), max_force=tuple(np.full(6, 1.0))),
        lambda: ActuatorConfig(max_force=tuple(np.full(5, 1.0))),
        lambda: SensorConfig(length_bias=tuple(np.full(4, 1e-3))),
    ):
        with pytest.raises(ValueError) as refused:
            make()
        refusals.append(str(refused.value))
    assert (
        refusals[0]
        == "min_force [5.0, 5.0, 5.0, 5.0, 5.0, 5.0] above max_force [1.0, 1.0, 1.0, 1.0, 1.0, 1.0] for some leg"
    )
    assert all("np." not in text for text in refusals), refusals


def test_ideal_actuators_and_no_friction_change_nothing_bit_for_bit():
    """Plumbing: the model switched off is skipped, not evaluated as the identity."""
    runs = []
    for config in ({}, {"actuators": ActuatorConfig(), "viscous_friction": 0.0, "coulomb_friction": 0.0}):
        sim = simulation(commands_expire=False, **config)
        sim.set_command(holding_forces(PLATFORM, HOME) + 0.3)
        sim.advance(20 * MS)
        runs.append(sim.packed_state.copy())
    assert np.array_equal(*runs)


def test_joint_friction_slows_a_free_fall_of_the_legs():
    """With no leg force, the platform falls; viscous friction in the joints makes it fall slower,
    and the friction's force is what the dynamics add (test_model_dynamics checks its power)."""
    drops = []
    for viscous in (0.0, 200.0):
        sim = simulation(commands_expire=False, viscous_friction=viscous)
        sim.set_command(np.zeros(6))
        sim.advance(30 * MS)
        drops.append(HOME[2] - sim.state.position[2])
    assert drops[0] > 1e-3 and 0 < drops[1] < 0.8 * drops[0], drops


def test_friction_alone_only_takes_energy():
    """No gravity, no leg force, the platform set moving: under joint friction its kinetic energy (of
    the 13 bodies, test_model_dynamics' first-principles sum) never rises, and falls."""
    from support.thirteen_bodies import kinetic_energy_13

    weightless = PLATFORM.replace(gravity=np.zeros(3))
    start = PlatformState(HOME.copy(), np.eye(3), np.array([0.02, -0.01, 0.015]), np.array([0.12, -0.1, 0.3]))
    sim = Simulation(
        weightless,
        SimulationConfig(commands_expire=False, viscous_friction=5.0, coulomb_friction=0.5, coulomb_velocity=1e-3),
        start,
    )
    sim.set_command(np.zeros(6))
    energy = []
    for _ in range(300):
        state = sim.state
        energy.append(
            kinetic_energy_13(weightless, state.position, state.rotation, state.velocity, state.angular_velocity)
        )
        sim.advance(MS)
    energy = np.array(energy)
    assert np.diff(energy).max() <= 1e-12 * energy[0], np.diff(energy).max()
    assert energy[-1] < 0.5 * energy[0]
