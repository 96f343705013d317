"""Compile the numba kernels of the model and the simulation, or load them from their on-disk cache.

Every node calls ``compile_kernels`` before it subscribes to anything, so that no kernel is compiled
(tens of seconds on a slow machine) inside a callback of a running loop, and logs what
stewart_ros.model.jit.cache_report says: how many kernels were loaded and how many compiled, and why.
Each signature the package calls is exercised, by running the code that calls it. The command that
warms every kernel of the package (these, the environments' and the message decoders') is
``python -m stewart_ros.apps.warmup``.
"""

from __future__ import annotations

import time

import numpy as np


def compile_kernels(integrators=("rk4", "semi-implicit", "paper-euler"), platform_file=None) -> float:
    """Compile or load every kernel of the model and the simulation (of the simulation only for the
    given integrators); returns the seconds it took.
    ``platform_file``: the platform YAML to run them on (default: the installed paper platform; the
    build gives the source tree's, whose share directory is not installed yet)."""
    started = time.perf_counter()
    from stewart_ros.model.dynamics import dynamics_terms, forward_acceleration, inverse_dynamics, packed_constants
    from stewart_ros.model.integrators import PaperEulerState, paper_euler_step, rk4_step, semi_implicit_euler_step
    from stewart_ros.model.layout import STATE, STATE_SIZE
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.stroke_limits import enforce_stroke_limits, enforce_stroke_limits_into
    from stewart_ros.model.trajectories import SampledTrajectory, SetpointEstimator
    from stewart_ros.sim.actuators import ActuatorConfig
    from stewart_ros.sim.closed_loop import ClosedLoop
    from stewart_ros.sim.controller import Controller, check_poses
    from stewart_ros.sim.sensors import SensorConfig
    from stewart_ros.sim.simulation import Simulation, SimulationConfig

    if platform_file is None:
        platform = paper_platform()
    else:
        from stewart_ros.model.platform import load_platform

        platform = load_platform(platform_file)
    state = PlatformState.at_rest(platform.home_position)
    zero = np.zeros(3)
    tau = inverse_dynamics(platform, *state, zero, zero)
    inverse_dynamics(platform, *(np.array([x, x]) for x in (*state, zero, zero)))
    forward_acceleration(platform, *state, tau)
    forward_acceleration(platform, *(np.array([x, x]) for x in (*state, tau)))
    dynamics_terms(platform, *state)
    if integrators:
        forces = lambda t: tau  # noqa: E731
        rk4_step(platform, state, 0.0, 1e-3, forces)
        semi_implicit_euler_step(platform, state, 0.0, 1e-3, forces)
        paper_euler_step(platform, PaperEulerState.from_state(state), 0.0, 1e-3, forces)
        enforce_stroke_limits(platform, state)
    times = np.array([0.0, 0.01, 0.02])
    trajectory = SampledTrajectory(times, np.tile(platform.home_position, (3, 1)), np.tile(np.eye(3), (3, 1, 1)))
    trajectory(times)
    check_poses(platform, trajectory.positions, trajectory.rotations, 500.0, str)
    setpoints = SetpointEstimator()
    for t in times:
        setpoints.add(t, platform.home_position, np.eye(3))
    setpoints(0.025)
    controller = Controller(platform)
    controller.set_trajectory(trajectory, 0)
    controller.update(0, state.packed())
    controller.update(1_000_000, None)
    controller.check_state(state.packed())  # what the inverse-dynamics node does with each measured state
    # The plant models and the end stops, whose kernels the simulation calls only with them on.
    plant = SimulationConfig(
        commands_expire=False,
        actuators=ActuatorConfig(delay=1e-3, time_constant=1e-3, rate_limit=1e4),
        sensors=SensorConfig(position_noise=1e-6, orientation_noise=1e-6, length_quantum=1e-6, delay=1e-3),
    )
    simulation = Simulation(platform, plant)
    simulation.set_command(np.full(6, platform.max_force))
    simulation.advance(5_000_000)
    assert simulation.measured_state.shape == (STATE_SIZE,)
    at_limit = state.packed()
    at_limit[STATE.position] += [0.0, 0.0, 1.0]
    enforce_stroke_limits_into(
        packed_constants(platform), at_limit, np.empty(STATE_SIZE), np.empty(6, dtype=bool), np.empty(6, dtype=bool)
    )
    # The batch kernels (rollout and closed loop, with and without plant models: one signature each).
    from stewart_ros.sim.batch import rollout, simulate_batch

    rollout([platform, platform], state, np.full((2, 3, 6), 1.0), actuators=[ActuatorConfig(), plant.actuators])
    simulate_batch(
        trajectory,
        duration=0.003,
        platform=platform,
        sensors=[SensorConfig(), plant.sensors],
        actuators=plant.actuators,
    )
    # A sweep's figures of its rows, and the leg rates of a replayed run's states.
    from stewart_ros.model.kinematics import legs_of_states
    from stewart_ros.model.tracking import warm_tracking

    warm_tracking()
    legs_of_states(packed_constants(platform), state.packed()[None], np.empty((1, 6)), np.empty((1, 6)))
    for integrator in integrators:
        simulation = Simulation(platform, SimulationConfig(integrator=integrator, commands_expire=False))
        controller = Controller(platform)
        controller.set_trajectory(trajectory, 0)
        loop = ClosedLoop(simulation, controller, 1_000_000)
        for _ in range(3):
            loop.step()
    return time.perf_counter() - started
