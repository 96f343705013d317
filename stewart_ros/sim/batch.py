"""Many platforms at once, without ROS: ``rollout`` (open loop, modelled on ``mujoco.rollout``) and
``simulate_batch`` (the closed loop of ``stewart_ros.simulate`` for B runs).

    import numpy as np
    import stewart_ros
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = stewart_ros.load_platform()
    heavier = [platform.replace(payload_mass=m) for m in (0.0, 0.5, 1.0)]
    start = PlatformState.at_rest(platform.home_position)
    out = stewart_ros.rollout(heavier, start, np.full((1, 200, 6), 3.0))   # (3, 201, 3) positions
    runs = stewart_ros.simulate_batch(PaperSectionIV(platform.home_position), platform=heavier, kp=[900, 2500, 4000])

Run i of a batch is, bit for bit, its single run: ``rollout`` a Simulation stepped by hand with run i's
forces, ``simulate_batch`` stewart_ros.simulate with run i's inputs (``BatchRun.run(i)`` is that Run).
The compiled loops are stewart_ros.sim.batch_kernels; here the inputs are checked and packed, one row per
run, and the outputs unpacked. An argument of either function is one value for every run or a
sequence of B (arrays: a leading axis of B, or of 1 to broadcast); B is the longest, and the others
must be 1 or B.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.kinematics import legs_into
from stewart_ros.model.layout import (
    ACTUATOR,
    ACTUATOR_SIZE,
    CONTROL,
    CONTROL_SIZE,
    LOADS_SIZE,
    PLATFORM,
    SAMPLE_SIZE,
    SENSOR,
    STATE,
    STATE_SIZE,
    fields,
    pack_loads,
)
from stewart_ros.model.platform import Platform, default_platform_path, load_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import SampledTrajectory, _sample_points_many, stationary, unpack_samples
from stewart_ros.sim.actuators import ActuatorConfig, line_capacity, pack_actuators
from stewart_ros.sim.api import Run, _check_motion, _duration_of, _SampledCallable
from stewart_ros.sim.batch_kernels import (
    CONTACTS,
    FAILED_AT,
    FAULT,
    FAULT_TIME_NS,
    LINE_FULL,
    ROWS,
    STATUS_SIZE,
    accelerations_batch,
    closed_loop_batch,
    rollout_batch,
)
from stewart_ros.sim.controller import ControllerConfig
from stewart_ros.sim.sensors import MEASUREMENT_SIZE, SensorConfig, noise_count, pack_sensors
from stewart_ros.sim.simulation import _METHODS, SimulationConfig, fault_message

# What a rollout can record, and a closed-loop batch.
ROLLOUT_ARRAYS = ("position", "rotation", "velocity", "angular_velocity", "leg_lengths")
BATCH_ARRAYS = (
    "position",
    "rotation",
    "velocity",
    "angular_velocity",
    "acceleration",
    "angular_acceleration",
    "forces",
    "applied",
    "leg_lengths",
    "leg_rates",
    "desired",
)
_STATE_ARRAYS = ("position", "rotation", "velocity", "angular_velocity")
_SENSOR_FIELDS = tuple(f.name for f in dataclasses.fields(SensorConfig) if f.name != "seed")


def run_seed(root: int | np.random.SeedSequence, index: int) -> np.random.SeedSequence:
    """The seed of run ``index`` of a batch seeded with ``root``: np.random.SeedSequence(root).spawn(n)[index]
    (of a SeedSequence root, root.spawn(n)[index]), without spawning the others: to replay one run alone,
    give it to simulate as ``seed``."""
    if isinstance(root, np.random.SeedSequence):
        return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, index), pool_size=root.pool_size)
    return np.random.SeedSequence(root, spawn_key=(index,))


class Rollout(NamedTuple):
    """The states of an open-loop batch at every ``every``-th step (rows j at j * every steps; a run
    that failed has NaN from its failure on). Base frame, SI units; None where not recorded."""

    times: np.ndarray  # (N,) s
    position: np.ndarray | None  # (B, N, 3) m
    rotation: np.ndarray | None  # (B, N, 3, 3)
    velocity: np.ndarray | None  # (B, N, 3) m/s
    angular_velocity: np.ndarray | None  # (B, N, 3) rad/s
    leg_lengths: np.ndarray | None  # (B, N, 6) m
    ok: np.ndarray  # (B,) bool: the run went to its end
    failed_step: np.ndarray  # (B,) int: the step (from 0) that failed, -1 for none
    reason: np.ndarray  # (B,) str: why it stopped (Simulation.fault's message), "" for none
    end_stop_contacts: np.ndarray  # (B,) int: times a leg reached a stroke limit


class BatchRun(NamedTuple):
    """The rows of B closed-loop runs, as stewart_ros.simulate's Run has them, at every ``every``-th control
    period (row j is period j * every); a run's rows beyond ``rows[i]`` (it ended, or a shorter run) are
    NaN, but the desired motion's, which goes on to the run's end. Base frame, SI units; None where not
    recorded."""

    times: np.ndarray  # (B, N) s
    rows: np.ndarray  # (B,) int, the rows each run recorded
    position: np.ndarray | None  # (B, N, 3) m
    rotation: np.ndarray | None  # (B, N, 3, 3)
    velocity: np.ndarray | None  # (B, N, 3) m/s
    angular_velocity: np.ndarray | None  # (B, N, 3) rad/s
    acceleration: np.ndarray | None  # (B, N, 3) m/s^2, eq. (24) under the command held and the plant's loads
    angular_acceleration: np.ndarray | None  # (B, N, 3) rad/s^2
    forces: np.ndarray | None  # (B, N, 6) N, commanded (before the clamp to max_force)
    applied: np.ndarray | None  # (B, N, 6) N, the command held over the period (clamped)
    leg_lengths: np.ndarray | None  # (B, N, 6) m
    leg_rates: np.ndarray | None  # (B, N, 6) m/s
    desired: Any  # TrajectorySample (B, N, ...), the desired motion at the rows' times (read-only), or None
    ok: np.ndarray  # (B,) bool: the run went to its end
    failed_step: np.ndarray  # (B,) int: the control period (from 0) whose step faulted, -1 for none
    reason: np.ndarray  # (B,) str: Run.fault of the run, "" for none
    end_stop_contacts: np.ndarray  # (B,) int

    def run(self, i: int) -> Run:
        """Run i as stewart_ros.simulate returns it (what was recorded; None for the rest)."""
        n = int(self.rows[i])

        def rows_of(array):
            return None if array is None else array[i, :n]

        desired = None if self.desired is None else type(self.desired)(*(x[i, :n] for x in self.desired))
        arrays: dict[str, Any] = {
            name: rows_of(getattr(self, name))
            for name in (
                "position",
                "rotation",
                "velocity",
                "angular_velocity",
                "acceleration",
                "angular_acceleration",
                "forces",
                "applied",
                "leg_lengths",
            )
        }
        return Run(
            times=self.times[i, :n],
            **arrays,
            desired=desired,
            fault=self.reason[i] or None,
            end_stop_contacts=int(self.end_stop_contacts[i]),
        )


# -- arguments, one or B ------------------------------------------------------------------------------


def _runs(name: str, value, single) -> list | None:
    """A per-run argument as a list of its values (None: one value for all); ``single(value)`` says
    whether the value is one run's."""
    if single(value):
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name}: expected one value or a sequence of one per run, got {type(value).__name__}")
    values = list(value)
    if not values:
        raise ValueError(f"{name}: an empty sequence (no runs)")
    return values


def _batch_size(per_run: dict[str, list | None]) -> int:
    """B of the per-run arguments: each given as a sequence has 1 or B values; else ValueError naming them."""
    sizes = {name: len(values) for name, values in per_run.items() if values is not None}
    size = max(sizes.values(), default=1)
    wrong = {name: n for name, n in sizes.items() if n not in (1, size)}
    if wrong:
        given = ", ".join(f"{name} has {n}" for name, n in sorted(sizes.items()))
        raise ValueError(f"mismatched batch shapes: {', '.join(sorted(wrong))} ({given}; each must have 1 or {size})")
    return size


def _value(values: list | None, default, b: int):
    if values is None:
        return default
    return values[b if len(values) > 1 else 0]


def _vector_runs(name: str, value, size: int) -> np.ndarray | None:
    """A vector argument of ``size`` numbers per run: None, (size,) for all, or (B or 1, size)."""
    if value is None:
        return None
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        array = array[None]
    if array.ndim != 2 or array.shape[1] != size or not np.all(np.isfinite(array)):
        raise ValueError(
            f"{name}: expected {size} finite numbers, or one row of them per run, got shape {np.shape(value)}"
        )
    return array


def _readonly_rows(rows: list[np.ndarray]) -> np.ndarray:
    """(B, SIZE), C order, read-only: the type the kernels compiled for their constants."""
    array = np.ascontiguousarray(np.stack(rows), dtype=float)
    array.setflags(write=False)
    return array


@contextlib.contextmanager
def _threads(threads: int | None):
    """numba's thread count for the kernels called within (None: numba's default, every core)."""
    if threads is None:
        yield
        return
    import numba

    most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set at numba's import
    if not (isinstance(threads, int) and 1 <= threads <= most):
        raise ValueError(f"threads: expected 1 to {most}, got {threads!r}")
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _record(record, allowed: tuple[str, ...]) -> set[str]:
    if record is None:
        return set(allowed)
    names = {record} if isinstance(record, str) else set(record)
    unknown = sorted(names - set(allowed))
    if unknown:
        raise ValueError(f"record: unknown {', '.join(unknown)}; expected some of {', '.join(allowed)}")
    return names


def _every(every) -> int:
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every: expected a whole number >= 1, got {every!r}")
    return int(every)


def _packed_state(name: str, state) -> np.ndarray:
    packed = np.asarray(state.packed() if isinstance(state, PlatformState) else state, dtype=float)
    if packed.shape != (STATE_SIZE,) or not np.all(np.isfinite(packed)):
        raise ValueError(f"{name}: expected a finite PlatformState, got {state!r}")
    return packed


def _check_stroke(name: str, constants: np.ndarray, state: np.ndarray, platform: Platform) -> None:
    """Simulation's refusal of an initial pose outside the stroke limits."""
    lengths, rates = np.empty(6), np.empty(6)
    legs_into(constants, state, lengths, rates)
    if np.any(lengths < platform.min_leg_length) or np.any(lengths > platform.max_leg_length):
        raise ValueError(
            f"{name}: the initial pose has leg lengths {np.round(lengths, 5).tolist()} m outside the stroke "
            f"limits [{platform.min_leg_length}, {platform.max_leg_length}]"
        )


def _actuator_rows(configs: list[ActuatorConfig], shortest_step_ns: list[int]) -> tuple[np.ndarray, ...]:
    """(parameters (B, ACTUATOR_SIZE), on (B,), line times (B, capacity), line commands (B, capacity, 6))."""
    params = np.stack([pack_actuators(c) for c in configs]) if configs else np.zeros((0, ACTUATOR_SIZE))
    on = np.array([not c.ideal for c in configs], dtype=bool)
    capacity = max((line_capacity(int(p[ACTUATOR.delay_ns]), h) for p, h in zip(params, shortest_step_ns)), default=0)
    return params, on, np.zeros((len(configs), capacity), dtype=np.int64), np.zeros((len(configs), capacity, 6))


def _fault_texts(status: np.ndarray) -> np.ndarray:
    if np.any(status[:, FAULT] == LINE_FULL):
        raise RuntimeError("a delay line was sized too small for the steps (a bug)")
    return np.array(
        [fault_message(int(s[FAULT]), int(s[FAULT_TIME_NS])) if s[FAULT] else "" for s in status], dtype=object
    )


# -- open loop ---------------------------------------------------------------------------------------


def rollout(
    platform,
    initial_state,
    forces,
    dt: float = 1e-3,
    *,
    integrator: str = "rk4",
    threads: int | None = None,
    record=None,
    every: int = 1,
    actuators=None,
    loads=None,
) -> Rollout:
    """Roll B platforms out open loop from their initial states under leg forces held over each step.

    platform: one Platform or B of them (geometry, inertias, payload may all differ). initial_state: one
    PlatformState (or packed state, layout.STATE) or B of them. forces: (B or 1, T, 6) N (+ = extension),
    force k held over step k, clamped to max_force; they must be finite. dt: s per step (whole ns).
    integrator: "rk4" or "semi-implicit". threads: the kernels' threads (default every core); the result
    does not depend on it. record: the arrays kept (some of ROLLOUT_ARRAYS; default all); every: keep
    the states at steps 0, every, 2 every, ... (at most T). actuators: one ActuatorConfig or B (default
    ideal). loads: the wrench and the joints' friction (layout.LOADS, stewart_ros.model.layout.pack_loads),
    (LOADS_SIZE,), (B or 1, LOADS_SIZE) held over the run, or (B or 1, T, LOADS_SIZE) per step.

    Run i is a Simulation (stewart_ros.sim.simulation) stepped by hand, bit for bit: set_command(forces[i, k])
    and step(dt) for each k. A run that faults (diverges, leaves its workspace) stops there alone."""
    platforms = _runs("platform", platform, lambda v: isinstance(v, Platform))
    initial = _runs(
        "initial_state",
        initial_state,
        lambda v: isinstance(v, PlatformState) or (isinstance(v, np.ndarray) and v.ndim == 1),
    )
    actuator_list = _runs("actuators", actuators, lambda v: v is None or isinstance(v, ActuatorConfig))
    forces = np.asarray(forces, dtype=float)
    if forces.ndim == 2:
        forces = forces[None]
    if forces.ndim != 3 or forces.shape[2] != 6 or forces.shape[1] < 1:
        raise ValueError(f"forces: expected shape (B or 1, T, 6) with T >= 1, got {forces.shape}")
    loads = pack_loads()[None, None] if loads is None else np.asarray(loads, dtype=float)
    if loads.ndim == 1:
        loads = loads[None, None]
    elif loads.ndim == 2:
        loads = loads[:, None]
    if loads.ndim != 3 or loads.shape[2] != LOADS_SIZE or loads.shape[1] not in (1, forces.shape[1]):
        raise ValueError(
            f"loads: expected shape ({LOADS_SIZE},), (B or 1, {LOADS_SIZE}) or (B or 1, T, {LOADS_SIZE}) "
            f"with T = {forces.shape[1]}, got {loads.shape}"
        )
    size = _batch_size(
        {
            "platform": platforms,
            "initial_state": initial,
            "actuators": actuator_list,
            "forces": [None] * forces.shape[0],
            "loads": [None] * loads.shape[0],
        }
    )
    bad = np.argwhere(~np.isfinite(forces).all(axis=2))
    if len(bad):
        raise ValueError(f"forces: not finite at run {bad[0][0]}, step {bad[0][1]}")
    if not np.all(np.isfinite(loads)) or np.any(loads[..., -1] <= 0):
        raise ValueError("loads: must be finite, with a positive coulomb_velocity (layout.LOADS)")
    if integrator not in _METHODS:
        raise ValueError(
            f"integrator: expected one of {', '.join(_METHODS)} (the paper's Euler scheme is not batched), "
            f"got {integrator!r}"
        )
    step_ns = round(dt * 1e9) if np.isfinite(dt) else 0
    if step_ns <= 0:
        raise ValueError(f"dt: expected a positive number of seconds (whole ns), got {dt!r}")
    names = _record(record, ROLLOUT_ARRAYS)
    every = _every(every)
    default_platform = None if platforms is not None else platform
    run_platforms = [_value(platforms, default_platform, b) for b in range(size)]
    constants = _readonly_rows([packed_constants(p) for p in run_platforms])
    states = np.stack([_packed_state("initial_state", _value(initial, initial_state, b)) for b in range(size)])
    for b, p in enumerate(run_platforms):
        _check_stroke(f"initial_state of run {b}", constants[b], states[b], p)
    configs = [_value(actuator_list, actuators, b) or ActuatorConfig() for b in range(size)]
    actuator_params, actuator_on, actuator_times, actuator_commands = _actuator_rows(configs, [step_ns] * size)
    steps = forces.shape[1]
    n = steps // every + 1
    states_out = np.full((size, n if names & set(_STATE_ARRAYS) else 0, STATE_SIZE), np.nan)
    lengths_out = np.full((size, n if "leg_lengths" in names else 0, 6), np.nan)
    status = np.zeros((size, STATUS_SIZE), dtype=np.int64)
    methods = np.full(size, _METHODS[integrator], dtype=np.int64)
    with _threads(threads):
        rollout_batch(
            constants,
            np.ascontiguousarray(loads),
            np.ascontiguousarray(forces),
            states,
            methods,
            step_ns,
            actuator_params,
            actuator_on,
            actuator_times,
            actuator_commands,
            every,
            states_out,
            lengths_out,
            status,
        )
    ok = status[:, FAULT] == 0
    state_fields = dict(zip(STATE._fields, fields(states_out, STATE))) if states_out.shape[1] else {}
    state_arrays: dict[str, Any] = {k: state_fields.get(k) if k in names else None for k in _STATE_ARRAYS}
    return Rollout(
        times=np.arange(n) * every * (step_ns * 1e-9),
        **state_arrays,
        leg_lengths=lengths_out if "leg_lengths" in names else None,
        ok=ok,
        failed_step=np.where(ok, -1, status[:, FAILED_AT]),
        reason=_fault_texts(status),
        end_stop_contacts=status[:, CONTACTS].copy(),
    )


# -- closed loop ----------------------------------------------------------------------------------------


class _Desired:
    """The desired samples of the distinct motions at their control periods (the runs of a sweep share
    one): each motion sampled once, at Controller.desired_at's times (t_ns - 0) * 1e-9."""

    def __init__(self):
        self.table: list[np.ndarray] = []
        self.keys: dict = {}
        self.checked: set = set()
        self.alive: list = []  # the motions keyed by id(): kept, so that no id is reused while keyed

    def index(self, key, motion, control_ns: int, count: int) -> int:
        """The row of ``motion`` (keyed by ``key``) sampled every control_ns for ``count`` periods."""
        key = (key, control_ns, count)
        if key not in self.keys:
            samples = np.empty((count, SAMPLE_SIZE))
            times = np.arange(count, dtype=np.int64) * control_ns * 1e-9
            if isinstance(motion, SampledTrajectory):
                _sample_points_many(motion.points, times, samples)  # the compiled sample_points_into, per time
            else:
                for k, t in enumerate(times.tolist()):
                    motion.sample_into(t, samples[k])
            self.keys[key] = len(self.table)
            self.table.append(samples)
            self.alive.append(motion)
        return self.keys[key]

    def configs(
        self,
        physics_step,
        integrator,
        force_limit_policy,
        actuators,
        viscous,
        coulomb,
        coulomb_velocity,
        sensors,
        kp,
        kd,
    ) -> tuple:
        """(SimulationConfig, ControllerConfig, packed sensor parameters) of these values, checked as simulate
        checks them (ValueError). The two configs are made once per distinct set of the values but the
        sensors (the runs of a sweep share a few), and hold the default sensors: SimulationConfig checks
        nothing of them (SensorConfig checks itself), and a Monte Carlo draws them anew for each run, so
        they are packed for each run (a key of their fields would cost as much as packing them)."""
        key = (
            "configs",
            physics_step,
            integrator,
            force_limit_policy,
            actuators,
            viscous,
            coulomb,
            coulomb_velocity,
            kp,
            kd,
        )
        if key not in self.keys:
            config = SimulationConfig(
                physics_step=physics_step,
                integrator=integrator,
                commands_expire=False,
                force_limit_policy=force_limit_policy,
                actuators=actuators,
                viscous_friction=viscous,
                coulomb_friction=coulomb,
                coulomb_velocity=coulomb_velocity,
            )
            self.keys[key] = (config, ControllerConfig(kp=kp, kd=kd))
        config, controller = self.keys[key]
        return config, controller, pack_sensors(sensors)

    def check_stroke(self, constants: np.ndarray, state: np.ndarray, platform: Platform) -> None:
        """_check_stroke of the initial state, once per geometry and state (a payload changes neither)."""
        key = (
            "stroke",
            constants[PLATFORM.base_points].tobytes(),
            constants[PLATFORM.platform_points].tobytes(),
            platform.min_leg_length,
            platform.max_leg_length,
            state[STATE.position].tobytes(),
            state[STATE.rotation].tobytes(),
        )
        if key not in self.checked:
            _check_stroke("initial_state", constants, state, platform)
            self.checked.add(key)

    def start(self, key, motion) -> np.ndarray:
        """The packed state where the motion starts (simulate's initial state without one given)."""
        if ("start", key) not in self.keys:
            start = np.empty(SAMPLE_SIZE)
            motion.sample_into(0.0, start)
            self.keys[("start", key)] = start[:STATE_SIZE].copy()  # a sample begins with a state
            self.alive.append(motion)
        return self.keys[("start", key)]

    def check(self, key, motion, platform: Platform, duration: float, max_condition: float) -> None:
        """simulate's check of the motion against the controller's platform's workspace, once per geometry."""
        geometry = (
            key,
            duration,
            max_condition,
            platform.base_points.tobytes(),
            platform.platform_points.tobytes(),
            platform.min_leg_length,
            platform.max_leg_length,
        )
        if geometry not in self.checked:
            _check_motion(platform, motion, duration, max_condition)
            self.checked.add(geometry)
            self.alive.append(motion)

    def packed(self, rows: int) -> np.ndarray:
        """(D, rows, SAMPLE_SIZE), NaN past a motion's own count."""
        table = np.full((len(self.table), rows, SAMPLE_SIZE), np.nan)
        for d, samples in enumerate(self.table):
            table[d, : len(samples)] = samples
        return table


def simulate_batch(
    trajectory=None,
    *,
    duration=None,
    platform=None,
    controller_platform=None,
    kp=2500.0,
    kd=100.0,
    control_period=1e-3,
    physics_step=1e-3,
    integrator="rk4",
    initial_state=None,
    force_limit_policy="clamp",
    actuators=None,
    sensors=None,
    viscous_friction=0.0,
    coulomb_friction=0.0,
    coulomb_velocity=1e-3,
    wrench=None,
    wrench_frame="base",
    feedforward_wrench=None,
    seed=None,
    threads: int | None = None,
    record=None,
    every: int = 1,
) -> BatchRun:
    """stewart_ros.simulate for B runs at once, on the batch kernels' threads: the computed-torque
    controller following ``trajectory`` on the simulated platform.

    Every argument is simulate's (see there), one value for every run or B of them: trajectory (a
    SampledTrajectory or a function t -> TrajectorySample with a duration; None holds the start pose),
    duration, platform, controller_platform, kp, kd, control_period, physics_step, integrator ("rk4" or
    "semi-implicit"), initial_state, force_limit_policy, actuators, sensors, the joints' friction, wrench
    and feedforward_wrench ((6,) or (B, 6)) and wrench_frame. seed: None (each run's sensors' own seed),
    an int root (run i drawn from run_seed(root, i), so any run can be replayed alone), or B seeds (ints
    or SeedSequences). threads: the kernels' threads (default every core); the result does not depend
    on it. record: the arrays kept (some of BATCH_ARRAYS; default all); every: keep control periods 0,
    every, 2 every, ...

    Run i equals stewart_ros.simulate with run i's inputs, bit for bit (BatchRun.run(i))."""
    scalar = lambda v: isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)  # noqa: E731
    per_run = {
        "trajectory": _runs("trajectory", trajectory, lambda v: v is None or callable(v)),
        "duration": _runs("duration", duration, lambda v: v is None or scalar(v)),
        "platform": _runs("platform", platform, lambda v: v is None or isinstance(v, Platform)),
        "controller_platform": _runs(
            "controller_platform", controller_platform, lambda v: v is None or isinstance(v, Platform)
        ),
        "kp": _runs("kp", kp, scalar),
        "kd": _runs("kd", kd, scalar),
        "control_period": _runs("control_period", control_period, scalar),
        "physics_step": _runs("physics_step", physics_step, scalar),
        "integrator": _runs("integrator", integrator, lambda v: isinstance(v, str)),
        "initial_state": _runs("initial_state", initial_state, lambda v: v is None or isinstance(v, PlatformState)),
        "force_limit_policy": _runs("force_limit_policy", force_limit_policy, lambda v: isinstance(v, str)),
        "actuators": _runs("actuators", actuators, lambda v: v is None or isinstance(v, ActuatorConfig)),
        "sensors": _runs("sensors", sensors, lambda v: v is None or isinstance(v, SensorConfig)),
        "viscous_friction": _runs("viscous_friction", viscous_friction, scalar),
        "coulomb_friction": _runs("coulomb_friction", coulomb_friction, scalar),
        "coulomb_velocity": _runs("coulomb_velocity", coulomb_velocity, scalar),
        "wrench_frame": _runs("wrench_frame", wrench_frame, lambda v: isinstance(v, str)),
        "seed": _runs("seed", seed, lambda v: v is None or scalar(v) or isinstance(v, np.random.SeedSequence)),
    }
    wrenches, known = _vector_runs("wrench", wrench, 6), _vector_runs("feedforward_wrench", feedforward_wrench, 6)
    sizes = dict(
        per_run,
        wrench=None if wrenches is None else [None] * len(wrenches),
        feedforward_wrench=None if known is None else [None] * len(known),
    )
    size = _batch_size(sizes)
    given = dict(
        trajectory=trajectory,
        duration=duration,
        platform=platform,
        controller_platform=controller_platform,
        kp=kp,
        kd=kd,
        control_period=control_period,
        physics_step=physics_step,
        integrator=integrator,
        initial_state=initial_state,
        force_limit_policy=force_limit_policy,
        actuators=actuators,
        sensors=sensors,
        viscous_friction=viscous_friction,
        coulomb_friction=coulomb_friction,
        coulomb_velocity=coulomb_velocity,
        wrench_frame=wrench_frame,
        seed=seed,
    )
    names = _record(record, BATCH_ARRAYS)
    every = _every(every)
    default_platform = None
    desired = _Desired()
    runs = []
    for b in range(size):
        value = {name: _value(values, given[name], b) for name, values in per_run.items()}
        plant = value["platform"]
        if plant is None:
            default_platform = default_platform or load_platform(default_platform_path())
            plant = default_platform
        runs.append(
            _closed_loop_inputs(
                b,
                value,
                plant,
                None if wrenches is None else wrenches[b if len(wrenches) > 1 else 0],
                None if known is None else known[b if len(known) > 1 else 0],
                seed,
                per_run["seed"] is not None,
                desired,
            )
        )
    counts = np.array([r["count"] for r in runs], dtype=np.int64)
    total = int(counts.max())
    n = -(-total // every)
    shortest = [min(r["physics_ns"], r["control_ns"] % r["physics_ns"] or r["physics_ns"]) for r in runs]
    actuator_params, actuator_on, actuator_times, actuator_commands = _actuator_rows(
        [r["actuators"] for r in runs], shortest
    )
    sensor_params = np.stack([r["sensor_params"] for r in runs])
    sensor_on = np.array([r["noise"] is not None for r in runs], dtype=bool)
    draws = max((r["noise"].shape[1] for r in runs if r["noise"] is not None), default=0)
    noise = np.zeros((size, total if sensor_on.any() else 0, draws))
    for b, r in enumerate(runs):
        if r["noise"] is not None:
            noise[b, : r["count"], : r["noise"].shape[1]] = r["noise"]
    capacity = max(
        (int(r["sensor_params"][SENSOR.delay_ns]) // r["control_ns"] + 3 for r in runs if r["noise"] is not None),
        default=0,
    )
    sensor_times, sensor_values = (
        np.zeros((size, capacity), dtype=np.int64),
        np.zeros((size, capacity, MEASUREMENT_SIZE)),
    )
    # Filled by the kernel up to each run's rows, and with NaN past them below.
    states_out = np.empty(
        (size, n if names & {*_STATE_ARRAYS, "acceleration", "angular_acceleration"} else 0, STATE_SIZE)
    )
    legs_out = np.empty((size, n if names & {"leg_lengths", "leg_rates"} else 0, 12))
    forces_out = np.empty((size, n if "forces" in names else 0, 6))
    applied_out = np.empty((size, n if names & {"applied", "acceleration", "angular_acceleration"} else 0, 6))
    status = np.zeros((size, STATUS_SIZE), dtype=np.int64)
    constants = _readonly_rows([r["constants"] for r in runs])
    controller_constants = _readonly_rows([r["controller_constants"] for r in runs])
    loads = np.stack([r["loads"] for r in runs])
    controller_loads = np.stack([r["controller_loads"] for r in runs])
    control = np.stack([r["control"] for r in runs])
    methods = np.array([r["method"] for r in runs], dtype=np.int64)
    initial = np.stack([r["initial"] for r in runs])
    desired_index = np.array([r["desired"] for r in runs], dtype=np.int64)
    table = desired.packed(total)
    with _threads(threads):
        closed_loop_batch(
            constants,
            loads,
            controller_constants,
            controller_loads,
            control,
            methods,
            counts,
            initial,
            actuator_params,
            actuator_on,
            actuator_times,
            actuator_commands,
            sensor_params,
            sensor_on,
            noise,
            sensor_times,
            sensor_values,
            table,
            desired_index,
            every,
            states_out,
            legs_out,
            forces_out,
            applied_out,
            status,
        )
        acceleration = None
        if names & {"acceleration", "angular_acceleration"}:
            acceleration = np.empty((size, n, 6))
            accelerations_batch(constants, loads, states_out, applied_out, status[:, ROWS].copy(), acceleration)
    rows = status[:, ROWS].copy()
    for short in np.flatnonzero(rows < n):  # a shorter run, or one that stopped
        for array in (states_out, legs_out, forces_out, applied_out, acceleration):
            if array is not None and array.shape[1]:
                array[short, rows[short] :] = np.nan
    times = np.full((size, n), np.nan)
    for b, r in enumerate(runs):
        times[b, : rows[b]] = np.arange(rows[b]) * every * (r["control_ns"] * 1e-9)
    state_fields = dict(zip(STATE._fields, fields(states_out, STATE))) if states_out.shape[1] else {}
    recorded_desired = None
    if "desired" in names:
        if len(table) == 1 and total == int(counts.min()):  # one motion: a view of it for every run
            picked = np.broadcast_to(table[0, ::every][:n], (size, n, SAMPLE_SIZE))
        else:
            picked = np.full((size, n, SAMPLE_SIZE), np.nan)
            for b in range(size):
                picked[b, : -(-counts[b] // every)] = table[desired_index[b], : counts[b] : every]
        recorded_desired = unpack_samples(picked)
    ok = status[:, FAULT] == 0
    state_arrays: dict[str, Any] = {k: state_fields.get(k) if k in names else None for k in _STATE_ARRAYS}
    return BatchRun(
        times=times,
        rows=rows,
        **state_arrays,
        acceleration=acceleration[..., :3] if acceleration is not None and "acceleration" in names else None,
        angular_acceleration=acceleration[..., 3:]
        if acceleration is not None and "angular_acceleration" in names
        else None,
        forces=forces_out if "forces" in names else None,
        applied=applied_out if "applied" in names else None,
        leg_lengths=legs_out[..., :6] if "leg_lengths" in names else None,
        leg_rates=legs_out[..., 6:] if "leg_rates" in names else None,
        desired=recorded_desired,
        ok=ok,
        failed_step=np.where(ok, -1, status[:, FAILED_AT]),
        reason=_fault_texts(status),
        end_stop_contacts=status[:, CONTACTS].copy(),
    )


def _closed_loop_inputs(
    b: int, value: dict, plant: Platform, wrench, known, seed, per_run_seed: bool, desired: _Desired
) -> dict:
    """Run b's inputs packed for closed_loop_batch, checked as simulate checks them (ValueError naming the run)."""
    where = f"run {b}"
    try:
        model = value["controller_platform"] or plant
        trajectory = value["trajectory"]
        duration = _duration_of(trajectory) if value["duration"] is None else value["duration"]
        if duration is None or not np.isfinite(duration) or duration < 0:
            raise ValueError(f"a duration (s) is needed, got {duration!r}")
        control_period, physics_step = value["control_period"], value["physics_step"]
        if not control_period > 0:
            raise ValueError(f"control_period must be positive, got {control_period!r}")
        if value["integrator"] not in _METHODS:
            raise ValueError(
                f"integrator: expected one of {', '.join(_METHODS)} (the paper's Euler scheme is not batched), "
                f"got {value['integrator']!r}"
            )
        sensors = value["sensors"] or SensorConfig()
        if per_run_seed or seed is None:
            seed_of_run = value["seed"]  # the run's own, or None: its sensors' seed
        else:
            seed_of_run = run_seed(seed, b)  # a root: one child per run
        if seed_of_run is None:
            seed_of_run = sensors.seed
        config, controller, sensor_params = desired.configs(
            physics_step,
            value["integrator"],
            value["force_limit_policy"],
            value["actuators"] or ActuatorConfig(),
            value["viscous_friction"],
            value["coulomb_friction"],
            value["coulomb_velocity"],
            sensors,
            value["kp"],
            value["kd"],
        )
        if value["wrench_frame"] not in ("base", "platform"):
            raise ValueError(f"wrench_frame {value['wrench_frame']!r}: expected base or platform")
        motion = None
        if trajectory is not None:
            motion = trajectory if isinstance(trajectory, SampledTrajectory) else _SampledCallable(trajectory)
            desired.check(id(trajectory), motion, model, duration, controller.max_jacobian_condition)
        initial = value["initial_state"]
        if initial is None and motion is not None:
            packed_initial = desired.start(id(trajectory), motion)
        else:
            initial = initial or PlatformState.at_rest(plant.home_position)
            packed_initial = _packed_state("initial_state", initial)
        constants = packed_constants(plant)
        desired.check_stroke(constants, packed_initial, plant)
        key: object  # what identifies the run's motion among the batch's
        if motion is None:  # the controller holds its hold pose, the start
            key, motion = (
                ("hold", packed_initial[STATE.position].tobytes() + packed_initial[STATE.rotation].tobytes()),
                stationary(packed_initial[STATE.position], packed_initial[STATE.rotation].reshape(3, 3)),
            )
        else:
            key = id(trajectory)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    control_ns = round(control_period * 1e9)
    count = int(np.floor(duration / control_period + 1e-9)) + 1
    on_base = value["wrench_frame"] == "base"
    control = np.empty(CONTROL_SIZE)
    control[CONTROL.control_period_ns], control[CONTROL.physics_step_ns] = control_ns, round(physics_step * 1e9)
    control[CONTROL.kp], control[CONTROL.kd] = controller.kp, controller.kd
    control[CONTROL.reject_beyond_limit] = config.force_limit_policy == "reject"
    noise = None
    if not sensors.ideal:
        noise = np.random.default_rng(seed_of_run).standard_normal((count, noise_count(sensor_params)))
    return {
        "count": count,
        "control_ns": control_ns,
        "physics_ns": round(physics_step * 1e9),
        "control": control,
        "method": _METHODS[config.integrator],
        "initial": packed_initial,
        "constants": constants,
        "controller_constants": packed_constants(model),
        "actuators": config.actuators,
        "sensor_params": sensor_params,
        "noise": noise,
        "desired": desired.index(key, motion, control_ns, count),
        "loads": pack_loads(
            wrench if on_base else None,
            None if on_base else wrench,
            config.viscous_friction,
            config.coulomb_friction,
            config.coulomb_velocity,
        ),
        "controller_loads": pack_loads(known),
    }
