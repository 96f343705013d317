"""N platforms stepped together for the environments: the per-environment rows the compiled step
(stewart_ros.sim.env_kernels.step_envs) reads and writes, their reset from an episode's draw, and one
kernel call per step of all of them. The single environment is an engine of one; the vector
environment an engine of N.
"""

from __future__ import annotations

import numpy as np

from stewart_ros.envs.options import EnvOptions, Episode
from stewart_ros.envs.references import check_table, sample_table
from stewart_ros.envs.spaces import BOUNDS, OBSERVATION_SIZE
from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.kinematics import legs_into
from stewart_ros.model.layout import (
    ACTUATOR_SIZE,
    CONTROL,
    CONTROL_SIZE,
    PLATFORM_SIZE,
    SAMPLE,
    SAMPLE_SIZE,
    SENSOR,
    SENSOR_SIZE,
    STATE_SIZE,
    no_loads,
)
from stewart_ros.sim.actuators import pack_actuators
from stewart_ros.sim.batch_kernels import CONTACTS, FAULT, FAULT_TIME_NS, LINE_FULL, STATUS_SIZE
from stewart_ros.sim.env_kernels import OBSERVE, SKIP, TERMS_SIZE, step_envs, step_envs_serial
from stewart_ros.sim.sensors import MEASUREMENT_SIZE, noise_count, pack_sensors
from stewart_ros.sim.simulation import _METHODS, fault_message


def _readonly(array: np.ndarray) -> np.ndarray:
    """A read-only view (the type the kernels compile constants for); the array itself stays writable."""
    view = array.view()
    view.setflags(write=False)
    return view


class Engine:
    """The rows of ``size`` environments of one EnvOptions, and their step on ``threads`` threads (1: the
    calling thread; None: numba's default, every core)."""

    def __init__(self, options: EnvOptions, size: int, threads: int | None = 1):
        import numba

        if threads is not None and not (isinstance(threads, int) and 1 <= threads <= numba.config.NUMBA_NUM_THREADS):
            raise ValueError(f"threads: expected 1 to {numba.config.NUMBA_NUM_THREADS} or None, got {threads!r}")
        self.options, self.size, self.threads = options, int(size), threads
        n = self.size
        self.rows_per_episode = options.horizon * options.frame_skip + 1
        self.nominal = options.platform
        self.nominal_constants = packed_constants(self.nominal)
        self.max_force = float(self.nominal.max_force)
        self.constants = np.zeros((n, PLATFORM_SIZE))
        self.controller_constants = np.tile(self.nominal_constants, (n, 1))
        self._constants_view, self._controller_view = _readonly(self.constants), _readonly(self.controller_constants)
        self.loads = np.tile(no_loads(), (n, 1))
        self.controller_loads = np.tile(no_loads(), (n, 1))
        self.control = np.zeros((n, CONTROL_SIZE))
        self.control[:, CONTROL.control_period_ns] = options.control_ns
        self.control[:, CONTROL.physics_step_ns] = round(options.physics_step * 1e9)
        self.control[:, CONTROL.kp], self.control[:, CONTROL.kd] = options.kp, options.kd
        self.methods = np.full(n, _METHODS[options.integrator], dtype=np.int64)
        self.actuator_params = np.zeros((n, ACTUATOR_SIZE))
        self.actuator_on = np.zeros(n, dtype=bool)
        self.actuator_state = np.zeros((n, 12))
        # No actuator delay is drawn: the delay line is never used (batch_kernels' capacity for none).
        self.actuator_times, self.actuator_commands = np.zeros((n, 0), dtype=np.int64), np.zeros((n, 0, 6))
        self.actuator_ring = np.zeros((n, 2), dtype=np.int64)
        self.sensor_params = np.zeros((n, SENSOR_SIZE))
        self.sensor_on = np.zeros(n, dtype=bool)
        longest = options.randomization.get("sensor_delay", (0.0, 0.0))[1]
        capacity = round(longest / options.control_period) + 3 if longest else 0
        self.sensor_times, self.sensor_values = (
            np.zeros((n, capacity), dtype=np.int64),
            np.zeros((n, capacity, MEASUREMENT_SIZE)),
        )
        self.sensor_ring = np.zeros((n, 3), dtype=np.int64)
        self.draws = np.zeros(n, dtype=np.int64)
        self.x = np.zeros((n, STATE_SIZE))
        self.legs = np.zeros((n, 12))
        self.limits = np.zeros((n, 12), dtype=bool)
        self.clock = np.zeros(n, dtype=np.int64)
        self.status = np.zeros((n, STATUS_SIZE), dtype=np.int64)
        self.measured = np.zeros((n, MEASUREMENT_SIZE))
        self.feedback = np.zeros((n, 6))
        self.command = np.zeros((n, 6))
        self.desired = np.zeros((n, self.rows_per_episode, SAMPLE_SIZE))
        self.rows = np.zeros(n, dtype=np.int64)
        self.residual = np.full(n, bool(options.residual))
        self.steps = np.zeros(n, dtype=np.int64)  # env steps since the reset
        self.observation = np.zeros((n, OBSERVATION_SIZE))
        self.terms = np.zeros((n, TERMS_SIZE))
        self._periods = np.full(n, SKIP, dtype=np.int64)
        self._checked: set[int] = set()
        self._platforms: dict[int, np.ndarray] = {}

    def load(self, b: int, episode: Episode) -> None:
        """Environment b at the start of ``episode``: its plant, reference, and the state at the
        reference's start (observed by the next call of ``run``)."""
        options = self.options
        table = sample_table(episode.reference, options.control_ns, self.rows_per_episode)
        key = id(episode.reference)
        if key not in self._checked:
            check_table(self.nominal, table, options.control_ns)
            if episode.reference is options.reference:  # checked once; a drawn one is checked each time
                self._checked.add(key)
        if (
            np.any(np.abs(table[:, SAMPLE.velocity]) > BOUNDS["reference_velocity"])
            or np.any(np.abs(table[:, SAMPLE.angular_velocity]) > BOUNDS["reference_angular_velocity"])
            or np.any(np.abs(table[:, SAMPLE.acceleration]) > BOUNDS["reference_acceleration"])
            or np.any(np.abs(table[:, SAMPLE.angular_acceleration]) > BOUNDS["reference_angular_acceleration"])
        ):
            raise ValueError("reference: faster than the observation's bounds (stewart_ros.envs.spaces.BOUNDS)")
        self.desired[b] = table
        plant = episode.plant
        self.constants[b] = self.nominal_constants if plant is self.nominal else packed_constants(plant)
        self.loads[b] = episode.loads
        self.actuator_params[b] = pack_actuators(episode.actuators)
        self.actuator_on[b] = not episode.actuators.ideal
        self.actuator_state[b] = 0.0
        self.actuator_ring[b] = 0
        self.sensor_params[b] = pack_sensors(episode.sensors)
        self.sensor_on[b] = not episode.sensors.ideal
        needed = int(self.sensor_params[b, SENSOR.delay_ns]) // options.control_ns + 3 if self.sensor_on[b] else 0
        if self.sensor_params[b, SENSOR.delay_ns] and needed > self.sensor_times.shape[1]:
            raise RuntimeError("the sensor delay line is sized too small (a bug)")
        self.draws[b] = noise_count(self.sensor_params[b])
        self.sensor_ring[b] = 0
        self.x[b] = table[0, :STATE_SIZE]  # a sample begins with a state: on the reference, moving with it
        lengths, rates = self.legs[b, :6], self.legs[b, 6:]
        legs_into(self.constants[b], self.x[b], lengths, rates)
        if np.any(lengths < plant.min_leg_length) or np.any(lengths > plant.max_leg_length):
            raise ValueError(
                f"reference: its start has leg lengths {np.round(lengths, 5).tolist()} m outside the stroke "
                f"limits [{plant.min_leg_length}, {plant.max_leg_length}]"
            )
        self.limits[b] = False
        self.clock[b] = 0
        self.status[b] = 0
        self.feedback[b] = 0.0
        self.command[b] = 0.0
        self.rows[b] = 0
        self.steps[b] = 0

    def run(self, forces: np.ndarray, stepped: np.ndarray, observed: np.ndarray, rngs) -> None:
        """One kernel call: the environments ``stepped`` (bools) one env step under ``forces`` (N, 6; N),
        those ``observed`` (just loaded) measured and observed; ``rngs[b]`` draws b's sensor noise."""
        periods = self._periods
        periods[:] = SKIP
        periods[stepped] = self.options.frame_skip
        periods[observed] = OBSERVE
        beyond = stepped & (self.steps >= self.options.horizon)
        if np.any(beyond):
            raise RuntimeError(
                f"environment {int(np.flatnonzero(beyond)[0])}: its episode is over (truncated); call reset()"
            )
        noisy = np.flatnonzero(self.sensor_on & (periods != SKIP))
        width = max(int(self.draws.max()), 1) if len(noisy) else 0
        noise = np.zeros((self.size, max(self.options.frame_skip, 1) if len(noisy) else 0, width))
        for b in noisy.tolist():
            count = max(int(periods[b]), 1)
            noise[b, :count, : self.draws[b]] = rngs[b].standard_normal((count, int(self.draws[b])))
        kernel = step_envs_serial if self.threads == 1 else step_envs
        arguments = (
            self._constants_view,
            self.loads,
            self._controller_view,
            self.controller_loads,
            self.control,
            self.methods,
            self.actuator_params,
            self.actuator_on,
            self.actuator_state,
            self.actuator_times,
            self.actuator_commands,
            self.actuator_ring,
            self.sensor_params,
            self.sensor_on,
            self.sensor_times,
            self.sensor_values,
            self.sensor_ring,
            self.x,
            self.legs,
            self.limits,
            self.clock,
            self.status,
            self.measured,
            self.feedback,
            self.command,
            self.desired,
            self.rows,
            forces,
            self.residual,
            periods,
            noise,
            self.observation,
            self.terms,
        )
        if self.threads in (None, 1):
            kernel(*arguments)
        else:  # numba's thread count is the process's: set for this call only
            import numba

            before = numba.get_num_threads()
            numba.set_num_threads(self.threads)
            try:
                kernel(*arguments)
            finally:
                numba.set_num_threads(before)
        if np.any(self.status[:, FAULT] == LINE_FULL):
            raise RuntimeError("a delay line was sized too small for the steps (a bug)")
        self.steps[stepped] += 1

    def fault(self, b: int) -> str:
        """Why environment b stopped (Simulation.fault's message), or ""."""
        status = self.status[b]
        return fault_message(int(status[FAULT]), int(status[FAULT_TIME_NS])) if status[FAULT] else ""

    def contacts(self, b: int) -> int:
        return int(self.status[b, CONTACTS])
