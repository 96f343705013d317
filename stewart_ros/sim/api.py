"""Run the platform in closed loop from Python, without ROS, and get arrays back.

    import stewart_ros
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = stewart_ros.load_platform()                      # the paper's platform
    run = stewart_ros.simulate(PaperSectionIV(platform.home_position), platform=platform)
    run.position[-1], run.forces.max()                           # m, N

    # or under a control law of your own: (t in s, PlatformState) -> six leg forces in N
    run = stewart_ros.simulate(controller=my_law, duration=2.0)

The loop is the simulator's (stroke limits as end stops, forces clamped to max_force, a zero-order
hold of each command over its control period) and the controller is the inverse-dynamics node's
computed torque, so a lockstep ROS run gives the same numbers.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import numpy as np

from stewart_ros.model.dynamics import forward_acceleration
from stewart_ros.model.layout import SAMPLE, SAMPLE_SIZE, STATE, STATE_SIZE, fields, pack_fields
from stewart_ros.model.platform import Platform, default_platform_path, load_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import SampledTrajectory, TrajectorySample, unpack_samples
from stewart_ros.sim.actuators import ActuatorConfig
from stewart_ros.sim.closed_loop import ClosedLoop, ControlLaw
from stewart_ros.sim.controller import PATH_CHECK_STEP, Controller, ControllerConfig, Rejected, check_poses
from stewart_ros.sim.driver import Driver
from stewart_ros.sim.sensors import SensorConfig
from stewart_ros.sim.simulation import Simulation, SimulationConfig


class Run(NamedTuple):
    """One row per control period: the state at ``times`` and the command that answered it (applied
    over the period that follows). Base frame, SI units."""

    times: np.ndarray  # (N,) s
    position: np.ndarray  # (N, 3) m
    rotation: np.ndarray  # (N, 3, 3)
    velocity: np.ndarray  # (N, 3) m/s
    angular_velocity: np.ndarray  # (N, 3) rad/s
    acceleration: np.ndarray  # (N, 3) m/s^2, eq. (24) under the applied forces
    angular_acceleration: np.ndarray  # (N, 3) rad/s^2
    forces: np.ndarray  # (N, 6) N, commanded (before the clamp to max_force)
    applied: np.ndarray  # (N, 6) N, what acts over the period (clamped)
    leg_lengths: np.ndarray  # (N, 6) m
    desired: TrajectorySample | None  # (N, ...) the desired motion, for the computed-torque controller
    fault: str | None  # why the simulation stopped early, or None
    end_stop_contacts: int = 0  # times a leg reached a stroke limit (an end stop)

    @property
    def sample(self) -> TrajectorySample:
        """The simulated motion as a TrajectorySample (for csv_io and the plots)."""
        return TrajectorySample(
            self.position,
            self.rotation,
            self.velocity,
            self.angular_velocity,
            self.acceleration,
            self.angular_acceleration,
        )


class _SampledCallable:
    """A motion given as a function t -> TrajectorySample (e.g. PaperSectionIV), as the controller
    samples motions."""

    def __init__(self, function: Callable[[float], TrajectorySample]):
        self.function = function
        self.end_time = float(getattr(function, "duration", np.inf))  # s: where the motion ends, if it says

    def sample_into(self, t: float, out: np.ndarray) -> None:
        pack_fields(out, SAMPLE, self.function(t))


def _duration_of(trajectory) -> float | None:
    if isinstance(trajectory, SampledTrajectory):
        return trajectory.end_time
    return getattr(trajectory, "duration", None)


def simulate(
    trajectory=None,
    *,
    controller: ControlLaw | None = None,
    duration: float | None = None,
    platform: Platform | None = None,
    kp: float = 2500.0,
    kd: float = 100.0,
    control_period: float = 1e-3,
    physics_step: float = 1e-3,
    integrator: str = "rk4",
    initial_state: PlatformState | None = None,
    force_limit_policy: str = "clamp",
    controller_platform: Platform | None = None,
    actuators: ActuatorConfig | None = None,
    sensors: SensorConfig | None = None,
    viscous_friction: float = 0.0,
    coulomb_friction: float = 0.0,
    coulomb_velocity: float = 1e-3,
    wrench=None,
    wrench_frame: str = "base",
    feedforward_wrench=None,
    seed: int | np.random.SeedSequence | None = None,
) -> Run:
    """Simulate ``duration`` s (default: the trajectory's end) in closed loop.

    trajectory: the desired motion for the computed-torque controller (gains kp 1/s^2, kd 1/s; 0, 0
    = the paper's feed-forward): a SampledTrajectory, or a function t -> TrajectorySample with a
    ``duration`` (the trajectories of stewart_ros.model.trajectories); checked against the stroke
    limits and singularities every PATH_CHECK_STEP s first (ValueError). None: hold the start pose.
    controller: instead, a law (t, PlatformState) -> 6 leg forces (N) of your own.
    The platform starts at initial_state (default: the trajectory's state at t = 0, or home at rest). Rows are 0, control_period, ...,
    up to duration; a fault (the platform driven out of its workspace) ends the run early, and
    ``Run.fault`` says why.

    The plant beyond the paper's ideal mechanism (all off by default; the simulator node's parameters
    of the same meaning, msg_docs/README.md): ``platform`` with its payload; ``actuators`` between
    command and leg; ``sensors``, what the controller measures of the state (its noise drawn from
    ``np.random.default_rng(seed)``, ``seed`` replacing the sensors' own: an int or a
    numpy.random.SeedSequence, e.g. run i of a batch, stewart_ros.sim.batch.run_seed); friction in the
    legs' prismatic joints, b l' + F_c tanh(l' / v_c) (N*s/m, N, m/s); an external ``wrench`` [f; n]
    (N, N*m) at {B}'s origin, in the base frame or (``wrench_frame`` "platform") turning with the
    platform, held over the run. The controller models the platform as ``controller_platform``
    (default: the platform itself; another payload is an uncertain one) and leaves
    ``feedforward_wrench`` (base frame), a wrench it knows of, to itself."""
    platform = platform or load_platform(default_platform_path())
    controller_platform = controller_platform or platform
    if controller is not None and trajectory is not None:
        raise ValueError("give a trajectory (for the computed-torque controller) or a controller, not both")
    duration = _duration_of(trajectory) if duration is None else duration
    if duration is None or not np.isfinite(duration) or duration < 0:
        raise ValueError(f"a duration (s) is needed, got {duration!r}")
    if not control_period > 0:
        raise ValueError(f"control_period must be positive, got {control_period!r}")
    motion = None
    if trajectory is not None:
        motion = trajectory if isinstance(trajectory, SampledTrajectory) else _SampledCallable(trajectory)
    if initial_state is None and motion is not None:  # where the motion starts, moving as it does
        start = np.empty(SAMPLE_SIZE)
        motion.sample_into(0.0, start)
        initial_state = PlatformState.from_packed(start[:STATE_SIZE])  # a sample begins with a state
    initial = initial_state or PlatformState.at_rest(platform.home_position)
    sensors = sensors or SensorConfig()
    if seed is not None:
        sensors = dataclasses.replace(sensors, seed=seed)
    config = SimulationConfig(
        physics_step=physics_step,
        integrator=integrator,
        commands_expire=False,
        force_limit_policy=force_limit_policy,
        actuators=actuators or ActuatorConfig(),
        viscous_friction=viscous_friction,
        coulomb_friction=coulomb_friction,
        coulomb_velocity=coulomb_velocity,
        sensors=sensors,
    )
    simulation = Simulation(platform, config, initial)
    if wrench is not None:
        simulation.set_wrench(wrench, wrench_frame)
    law: Controller | ControlLaw
    if controller is None:
        law = Controller(controller_platform, ControllerConfig(kp=kp, kd=kd), initial.position, initial.rotation)
        if feedforward_wrench is not None:
            law.set_wrench(feedforward_wrench)
        if motion is not None:
            _check_motion(controller_platform, motion, duration, law.config.max_jacobian_condition)
            law.pending = (motion, 0)
    else:
        law = controller
    loop = ClosedLoop(simulation, law, round(control_period * 1e9))
    count = int(np.floor(duration / control_period + 1e-9)) + 1
    states, forces, applied, lengths = (
        np.empty((count, STATE_SIZE)),
        np.empty((count, 6)),
        np.empty((count, 6)),
        np.empty((count, 6)),
    )
    # The desired motion is recorded for the computed-torque controller this function built.
    computed_torque = law if controller is None and isinstance(law, Controller) else None
    desired = np.empty((count, SAMPLE_SIZE)) if computed_torque is not None else None

    def observe(k: int) -> None:
        states[k] = simulation.packed_state
        lengths[k] = simulation.leg_lengths
        forces[k] = loop.forces
        applied[k] = simulation.command
        if desired is not None and computed_torque is not None:
            desired[k] = computed_torque.desired

    rows = Driver(
        simulation, realtime=False, control_ns=loop.control_ns, physics_step_ns=loop.control_ns, loop=loop
    ).run(count, observe)
    states, forces, applied, lengths = states[:rows], forces[:rows], applied[:rows], lengths[:rows]
    state = PlatformState(*fields(states, STATE))
    # Under the loads the plant had (its wrench and friction): none, unless given.
    acceleration, angular_acceleration = forward_acceleration(platform, *state, applied, loads=simulation.loads)
    return Run(
        np.arange(rows) * (round(control_period * 1e9) * 1e-9),
        *state,
        acceleration,
        angular_acceleration,
        forces,
        applied,
        lengths,
        unpack_samples(desired[:rows]) if desired is not None else None,
        simulation.fault,
        simulation.end_stop_contacts,
    )


def _check_motion(platform: Platform, motion, duration: float, max_condition: float) -> None:
    """The desired motion within the workspace every PATH_CHECK_STEP s, or ValueError naming where."""
    times = np.linspace(0.0, duration, int(np.ceil(duration / PATH_CHECK_STEP)) + 1)
    packed = np.empty((times.size, SAMPLE_SIZE))
    for k, t in enumerate(times):
        motion.sample_into(float(t), packed[k])
    sample = unpack_samples(packed)
    try:
        check_poses(
            platform, sample.position, sample.rotation, max_condition, lambda k: f"the motion at t = {times[k]:.4f} s"
        )
    except Rejected as error:
        raise ValueError(str(error)) from None
