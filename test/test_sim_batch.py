"""Many runs at once (stewart_ros.sim.batch): each batched run is its single run bit for bit, at one
thread and at two; and a random subset follows references that share no code with the kernels.

Oracles:
* bit for bit: a Simulation stepped by hand (rollout) and stewart_ros.simulate (simulate_batch), the
  single-run code the batch must reproduce (payloads, actuators, sensors, friction and wrenches varied);
* independent: the MuJoCo twin of the mechanism (test/support/mujoco_model.py, its own dynamics) driven
  by the same held forces, and the energy balance of the 13 bodies with a payload
  (test_model_dynamics' kinetic and potential energies, written from the bodies for the tests): the
  work of a force held over a step is tau (l(t + h) - l(t)).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.layout import STATE, fields, pack_loads
from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, QuinticMove, SampledTrajectory
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.api import simulate
from stewart_ros.sim.batch import BATCH_ARRAYS, rollout, run_seed, simulate_batch
from stewart_ros.sim.sensors import SensorConfig
from stewart_ros.sim.simulation import Simulation, SimulationConfig

BASE = paper_platform()
HOME = BASE.home_position
MS = 1_000_000
INERTIA = np.array([[2e-3, 1e-4, -2e-4], [1e-4, 3e-3, 5e-5], [-2e-4, 5e-5, 4e-3]])


def loaded(mass: float, com=(0.01, -0.02, 0.03), inertia=INERTIA):
    return dataclasses.replace(BASE, **payload_fields(mass, com, inertia if mass else np.zeros((3, 3))))


# -- open loop: a Simulation stepped by hand -------------------------------------------------------

# Per run: platform, initial state, the plant's loads (wrench, its frame, viscous and Coulomb friction,
# Coulomb velocity), actuators, and how the forces differ from holding the platform still.
HOLD = inverse_dynamics(BASE, HOME, np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
OPEN_LOOP = [
    (BASE, PlatformState.at_rest(HOME), (None, "base", 0.0, 0.0, 1e-3), ActuatorConfig(), np.linspace(-0.5, 0.5, 6)),
    (
        loaded(0.5),
        PlatformState.at_rest(HOME + [0.0, 0.0, 0.01]),
        ([0.5, -0.3, -1.2, 0.02, 0.01, -0.015], "base", 0.0, 0.0, 1e-3),
        ActuatorConfig(time_constant=4e-3),
        np.full(6, 1.0),
    ),
    (
        loaded(1.2, (-0.015, 0.01, 0.04)),
        PlatformState(HOME, np.eye(3), np.array([0.0, 0.01, 0.0]), np.zeros(3)),
        ([-0.2, 0.4, 0.3, -0.01, 0.02, 0.005], "platform", 20.0, 0.3, 2e-3),
        ActuatorConfig(delay=2e-3, time_constant=2e-3, rate_limit=2e3),
        np.linspace(0.0, 3.0, 6),
    ),
    # Pushed out at beyond max_force (clamped) into the end stops.
    (
        BASE,
        PlatformState.at_rest(HOME),
        (None, "base", 5.0, 0.0, 1e-3),
        ActuatorConfig(max_force=(150.0,) * 6),
        np.full(6, 1e4),
    ),
    # Moving at 1e200 m/s: the state becomes non-finite, and the run stops alone.
    (
        BASE,
        PlatformState(HOME, np.eye(3), np.array([1e200, 0.0, 0.0]), np.zeros(3)),
        (None, "base", 0.0, 0.0, 1e-3),
        ActuatorConfig(),
        np.zeros(6),
    ),
]
STEPS = 150


def _loads(wrench, frame, viscous, coulomb, velocity):
    on_base = frame == "base"
    return pack_loads(wrench if on_base else None, None if on_base else wrench, viscous, coulomb, velocity)


def _open_loop_forces() -> np.ndarray:
    t = np.arange(STEPS)[:, None] * 1e-3
    return np.stack([HOLD + extra * np.sin(20 * t + 0.3 * b) for b, (*_, extra) in enumerate(OPEN_LOOP)])


def _stepped_by_hand(b: int, forces: np.ndarray):
    """Run b of OPEN_LOOP on a Simulation, set_command and step: (states, leg lengths, fault, contacts)."""
    platform, start, (wrench, frame, viscous, coulomb, velocity), actuators, _ = OPEN_LOOP[b]
    simulation = Simulation(
        platform,
        SimulationConfig(
            commands_expire=False,
            actuators=actuators,
            viscous_friction=viscous,
            coulomb_friction=coulomb,
            coulomb_velocity=velocity,
        ),
        start,
    )
    if wrench is not None:
        simulation.set_wrench(wrench, frame)
    states, lengths = [simulation.packed_state.copy()], [simulation.leg_lengths.copy()]
    for k in range(len(forces)):
        simulation.set_command(forces[k])
        simulation.step(MS)
        if simulation.fault:
            break
        states.append(simulation.packed_state.copy())
        lengths.append(simulation.leg_lengths.copy())
    return np.array(states), np.array(lengths), simulation.fault, simulation.end_stop_contacts


def _rollout(threads: int, **options):
    platforms, starts = [run[0] for run in OPEN_LOOP], [run[1] for run in OPEN_LOOP]
    loads = np.stack([_loads(*run[2]) for run in OPEN_LOOP])
    return rollout(
        platforms,
        starts,
        _open_loop_forces(),
        1e-3,
        threads=threads,
        actuators=[run[3] for run in OPEN_LOOP],
        loads=loads,
        **options,
    )


@pytest.fixture(scope="module")
def rollouts():
    return {threads: _rollout(threads) for threads in (1, 2)}


@pytest.mark.parametrize("threads", [1, 2])
def test_a_rollout_run_is_a_simulation_stepped_by_hand(rollouts, threads):
    result = rollouts[threads]
    forces = _open_loop_forces()
    for b in range(len(OPEN_LOOP)):
        states, lengths, fault, contacts = _stepped_by_hand(b, forces[b])
        n = len(states)
        for name, expected in zip(STATE._fields, fields(states, STATE)):
            assert np.array_equal(getattr(result, name)[b, :n], expected), (b, name)
        assert np.array_equal(result.leg_lengths[b, :n], lengths), b
        assert result.reason[b] == (fault or "") and result.ok[b] == (fault is None), b
        assert result.failed_step[b] == (-1 if fault is None else n - 1), b
        assert np.all(np.isnan(result.position[b, n:])), b  # nothing after a failure
        assert result.end_stop_contacts[b] == contacts, b
    # The cases are what they say: one at the end stops, one failing alone, the others apart.
    assert result.end_stop_contacts[3] >= 6 and not result.ok[4] and "non-finite" in result.reason[4]
    assert result.ok[:4].all() and len({result.position[b, -1].tobytes() for b in range(4)}) == 4


def test_a_rollout_does_not_depend_on_the_thread_count(rollouts):
    one, two = rollouts[1], rollouts[2]
    for name in (
        "position",
        "rotation",
        "velocity",
        "angular_velocity",
        "leg_lengths",
        "ok",
        "failed_step",
        "reason",
        "end_stop_contacts",
    ):
        assert np.array_equal(
            getattr(one, name),
            getattr(two, name),
            equal_nan=name not in ("ok", "failed_step", "reason", "end_stop_contacts"),
        ), name


def test_every_and_record_keep_what_was_asked(rollouts):
    thin = _rollout(2, every=7, record=("position", "leg_lengths"))
    full = rollouts[2]
    assert (
        thin.position.shape == (len(OPEN_LOOP), STEPS // 7 + 1, 3) and thin.rotation is None and thin.velocity is None
    )
    assert np.array_equal(thin.position, full.position[:, ::7], equal_nan=True)
    assert np.array_equal(thin.leg_lengths, full.leg_lengths[:, ::7], equal_nan=True)
    assert np.array_equal(thin.times, full.times[::7]) and thin.times[1] == 7e-3
    assert np.array_equal(thin.failed_step, full.failed_step)


def test_one_platform_and_one_state_broadcast_over_the_forces():
    forces = _open_loop_forces()[:3, :20]
    result = rollout(BASE, PlatformState.at_rest(HOME), forces)
    assert result.position.shape == (3, 21, 3)
    for b in range(3):
        single = rollout([BASE], [PlatformState.at_rest(HOME)], forces[b : b + 1])
        assert np.array_equal(result.position[b], single.position[0])


def test_bad_rollout_input_names_what_is_wrong():
    start = PlatformState.at_rest(HOME)
    with pytest.raises(
        ValueError, match=r"mismatched batch shapes: platform \(forces has 3, loads has 1, platform has 2"
    ):
        rollout([BASE] * 2, start, np.zeros((3, 5, 6)))
    with pytest.raises(ValueError, match=r"forces: expected shape \(B or 1, T, 6\)"):
        rollout(BASE, start, np.zeros((2, 5, 5)))
    with pytest.raises(ValueError, match="forces: not finite at run 1, step 3"):
        forces = np.zeros((2, 5, 6))
        forces[1, 3, 2] = np.nan
        rollout(BASE, start, forces)
    with pytest.raises(ValueError, match="record: unknown speed"):
        rollout(BASE, start, np.zeros((1, 5, 6)), record=("position", "speed"))
    with pytest.raises(ValueError, match="integrator"):
        rollout(BASE, start, np.zeros((1, 5, 6)), integrator="paper-euler")
    with pytest.raises(ValueError, match="dt"):
        rollout(BASE, start, np.zeros((1, 5, 6)), dt=0.0)
    with pytest.raises(ValueError, match="stroke limits"):
        rollout(BASE, PlatformState.at_rest(HOME + [0.0, 0.0, 0.2]), np.zeros((1, 5, 6)))
    with pytest.raises(ValueError, match="threads"):
        rollout(BASE, start, np.zeros((1, 5, 6)), threads=0)


# -- closed loop: stewart_ros.simulate ---------------------------------------------------------------

NOISY = SensorConfig(
    length_noise=1e-6,
    length_bias=(1e-6, 0.0, -1e-6, 2e-6, 0.0, 0.0),
    length_quantum=1e-6,
    rate_noise=1e-5,
    position_noise=2e-6,
    orientation_noise=1e-5,
    velocity_noise=1e-5,
    angular_velocity_noise=1e-4,
)
WRENCH = np.array([0.5, -0.3, -1.2, 0.02, 0.01, -0.015])
DURATION = 0.12
# Per run, simulate's keyword arguments beyond the trajectory (the batch takes each as one list).
CLOSED_LOOP = [
    dict(
        platform=BASE,
        controller_platform=BASE,
        kp=2500.0,
        kd=100.0,
        control_period=1e-3,
        physics_step=1e-3,
        integrator="rk4",
        force_limit_policy="clamp",
        actuators=ActuatorConfig(),
        sensors=SensorConfig(),
        viscous_friction=0.0,
        coulomb_friction=0.0,
        coulomb_velocity=1e-3,
        wrench_frame="base",
    ),
    # An uncertain payload (the controller models none), sensor noise of every kind, and a wrench the
    # controller knows.
    dict(
        platform=loaded(0.8),
        controller_platform=BASE,
        kp=900.0,
        kd=60.0,
        control_period=1e-3,
        physics_step=1e-3,
        integrator="rk4",
        force_limit_policy="clamp",
        actuators=ActuatorConfig(delay=2e-3, time_constant=4e-3, rate_limit=2e3),
        sensors=NOISY,
        viscous_friction=20.0,
        coulomb_friction=0.3,
        coulomb_velocity=2e-3,
        wrench_frame="base",
    ),
    # A 1.5 ms control period over 1 ms steps (a shortened last step), a delayed sensor, a wrench in {B}.
    dict(
        platform=loaded(0.4, (0.0, 0.01, 0.02)),
        controller_platform=loaded(0.4, (0.0, 0.01, 0.02)),
        kp=2500.0,
        kd=100.0,
        control_period=1.5e-3,
        physics_step=1e-3,
        integrator="rk4",
        force_limit_policy="clamp",
        actuators=ActuatorConfig(min_force=(-150.0,) * 6, max_force=(150.0,) * 6),
        sensors=SensorConfig(position_noise=1e-6, delay=2e-3),
        viscous_friction=0.0,
        coulomb_friction=0.0,
        coulomb_velocity=1e-3,
        wrench_frame="platform",
    ),
    # Feed-forward only, semi-implicit Euler, commands beyond max_force refused.
    dict(
        platform=loaded(1.5),
        controller_platform=loaded(1.5),
        kp=0.0,
        kd=0.0,
        control_period=2e-3,
        physics_step=5e-4,
        integrator="semi-implicit",
        force_limit_policy="reject",
        actuators=ActuatorConfig(),
        sensors=SensorConfig(),
        viscous_friction=5.0,
        coulomb_friction=0.0,
        coulomb_velocity=1e-3,
        wrench_frame="base",
    ),
]
WRENCHES = [np.zeros(6), WRENCH, -0.5 * WRENCH, np.zeros(6)]
KNOWN = [np.zeros(6), WRENCH, np.zeros(6), np.zeros(6)]
ROOT_SEED = 11


def _trajectories():
    times = np.linspace(0.0, 1.0, 1001)
    section = PaperSectionIV(HOME)
    sampled = SampledTrajectory(times, *section(times))
    quintic = QuinticMove(HOME, np.eye(3), HOME + [0.01, -0.008, 0.02], np.eye(3), duration=0.1)
    return [section, sampled, quintic, section]


def _simulate_batch(threads: int, **options):
    lists = {name: [run[name] for run in CLOSED_LOOP] for name in CLOSED_LOOP[0]}
    return simulate_batch(
        _trajectories(),
        duration=DURATION,
        wrench=WRENCHES,
        feedforward_wrench=KNOWN,
        seed=ROOT_SEED,
        threads=threads,
        **lists,
        **options,
    )


def _run(b: int):
    return simulate(
        _trajectories()[b],
        duration=DURATION,
        wrench=WRENCHES[b],
        feedforward_wrench=KNOWN[b],
        seed=run_seed(ROOT_SEED, b),
        **CLOSED_LOOP[b],
    )


@pytest.fixture(scope="module")
def batches():
    return {threads: _simulate_batch(threads) for threads in (1, 2)}


def _assert_same_run(actual, expected, where):
    for name in expected._fields:
        a, e = getattr(actual, name), getattr(expected, name)
        if name == "desired":
            assert all(np.array_equal(x, y) for x, y in zip(a, e)), (where, name)
        elif isinstance(e, np.ndarray):
            assert a.shape == e.shape and np.array_equal(a, e), (where, name)
        else:
            assert a == e, (where, name, a, e)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_batched_run_is_its_simulate_run(batches, threads):
    batch = batches[threads]
    for b in range(len(CLOSED_LOOP)):
        _assert_same_run(batch.run(b), _run(b), (threads, b))
    # The runs are what they say: the noisy one moves apart from the clean one, every run went on.
    assert batch.ok.all() and batch.rows.tolist() == [121, 121, 81, 61]
    assert not np.array_equal(batch.forces[0, 1:50], batch.forces[1, 1:50])


def test_a_batch_does_not_depend_on_the_thread_count(batches):
    for name in BATCH_ARRAYS:
        one, two = getattr(batches[1], name), getattr(batches[2], name)
        if name == "desired":
            assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(one, two))
        else:
            assert np.array_equal(one, two, equal_nan=True), name


def test_a_batched_run_is_replayed_alone_from_its_seed(batches):
    """Run 1 (noisy sensors) alone, seeded as the batch seeded it: the same rows."""
    alone = simulate_batch(
        _trajectories()[1],
        duration=DURATION,
        wrench=WRENCHES[1],
        feedforward_wrench=KNOWN[1],
        seed=[run_seed(ROOT_SEED, 1)],
        **CLOSED_LOOP[1],
    )
    _assert_same_run(alone.run(0), batches[2].run(1), "alone")


def test_bad_batch_input_names_what_is_wrong():
    with pytest.raises(ValueError, match="mismatched batch shapes: kp "):
        simulate_batch(duration=0.01, kp=[1.0, 2.0], kd=[1.0, 2.0, 3.0], platform=[BASE] * 3)
    with pytest.raises(ValueError, match="run 1: kp, kd: must be finite and not negative"):
        simulate_batch(duration=0.01, kp=[1.0, -2.0])
    with pytest.raises(ValueError, match="run 0: .*integrator"):
        simulate_batch(duration=0.01, integrator="paper-euler")
    with pytest.raises(ValueError, match="wrench: expected 6 finite numbers"):
        simulate_batch(duration=0.01, wrench=[1.0, 2.0])
    with pytest.raises(ValueError, match="run 0: the motion at t = .* outside the stroke limits"):
        simulate_batch(QuinticMove(HOME, np.eye(3), HOME + [0.0, 0.0, 0.3], np.eye(3), 0.5))


# -- independent references on a random subset ----------------------------------------------------------


def test_random_rollouts_follow_the_mujoco_twin():
    """Six payloads, each driven by the forces that track Section IV for it and a push of its own;
    two of them at random are run by MuJoCo (its own dynamics of 13 bodies and a closed loop; RK4 at
    0.1 ms, each 1 ms force held over ten of its steps, as ours is held over one step). Ours at 1 ms
    and MuJoCo agree to 1e-6 m, and the pushes move the runs apart by far more."""
    mujoco = pytest.importorskip("mujoco")
    from mujoco import rollout as mujoco_rollout

    from support import mujoco_model as mm

    rng = np.random.default_rng(4)
    platforms = [loaded(m, rng.normal(size=3) * 0.02) for m in rng.uniform(0.0, 1.0, 6)]
    trajectory = PaperSectionIV(HOME)
    steps = 200
    sample = trajectory((np.arange(steps) + 0.5) * 1e-3)
    pushes = rng.normal(size=(6, 1, 6)) * np.sin(np.arange(steps) * 0.03)[None, :, None]
    forces = np.stack([inverse_dynamics(platform, *sample) for platform in platforms]) + pushes
    start = trajectory(0.0)
    state = PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity)
    ours = rollout(platforms, state, forces, 1e-3)
    assert np.ptp(ours.position[:, -1], axis=0).max() > 1e-4 and not ours.end_stop_contacts.any()
    for b in rng.choice(6, 2, replace=False):
        platform = platforms[b]
        model = mm.build_model(platform, timestep=1e-4)
        data = mujoco.MjData(model)
        adr = mm.addresses(model)
        qpos, qvel, _ = mm.mechanism_state(
            mm.leg_layout(platform), adr, model.nq, model.nv, platform.platform_points, *start
        )
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        initial = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, initial, spec)
        controls = np.zeros((steps * 10, model.nu))
        controls[:, adr.actuators] = np.repeat(forces[b], 10, axis=0)
        states, _ = mujoco_rollout.rollout(model, data, initial[None], controls[None])
        position = states[
            0, 9::10, 1 + adr.platform_qpos : 1 + adr.platform_qpos + 3
        ]  # qpos follows the time in the state
        error = np.abs(position - ours.position[b, 1:]).max()
        assert error < 1e-6, (b, error)


def test_random_rollouts_keep_the_energy_balance_with_a_payload():
    """No friction: over each step the work of the held leg forces, tau (l(t + h) - l(t)), is the change
    of the 13 bodies' and the payload's kinetic and potential energy, to RK4's error."""
    from test_model_dynamics import kinetic_energy_13, potential_energy_13

    rng = np.random.default_rng(8)
    platforms = [loaded(m, rng.normal(size=3) * 0.02) for m in rng.uniform(0.1, 1.5, 4)]
    starts = [PlatformState(HOME, np.eye(3), rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.1) for _ in platforms]
    steps = 150
    holding = np.stack([inverse_dynamics(p, HOME, np.eye(3), *np.zeros((4, 3))) for p in platforms])
    forces = holding[:, None] + 2.0 * rng.normal(size=(4, 1, 6)) * np.sin(np.arange(steps) * 0.05)[None, :, None]
    result = rollout(platforms, starts, forces, 1e-3)
    assert not result.end_stop_contacts.any()  # an end stop's impulse takes energy: none here
    for b in rng.choice(4, 2, replace=False):
        platform = platforms[b]
        p, R, v, w = (getattr(result, name)[b] for name in ("position", "rotation", "velocity", "angular_velocity"))
        energy = kinetic_energy_13(platform, p, R, v, w) + potential_energy_13(platform, p, R)
        work = np.concatenate([[0.0], np.cumsum(np.sum(forces[b] * np.diff(result.leg_lengths[b], axis=0), axis=1))])
        scale = np.abs(np.diff(energy)).sum()
        assert scale > 1e-3  # the forces do work
        assert np.abs((energy - energy[0]) - work).max() < 1e-8 * scale, b
