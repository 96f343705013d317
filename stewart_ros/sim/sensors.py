"""What the platform's sensors measure of the true state: noise (Gaussian, from a seeded generator, so a
lockstep run is the same run again), bias, quantisation and a delay. No ROS; SI units; everything off
by default, and then the measurement is the state itself.

Two instruments, each with its own settings:

* the legs' length sensors (encoders): l_m = q(l + bias + n_l), l'_m = l' + n_l', with q rounding to
  a multiple of ``length_quantum``;
* a pose and twist sensor (a tracker): p_m = p + n_p, R_m = exp([n_R]x) R, v_m = v + n_v, w_m = w + n_w,
  the noise of the orientation a small rotation in the base frame.

The measurement published at t is that of the state at t - ``delay`` (whole steps; before that, the
first state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import SENSOR, SENSOR_SIZE, STATE, STATE_SIZE
from stewart_ros.model.rotations import exp_so3_into


@dataclass(frozen=True)
class SensorConfig:
    seed: int | np.random.SeedSequence = 0  # of the noise's generator, np.random.default_rng(seed)
    length_noise: float = 0.0  # m, standard deviation
    length_bias: tuple[float, ...] = ()  # m per leg (6); () = none
    length_quantum: float = 0.0  # m, resolution; 0 = none
    rate_noise: float = 0.0  # m/s
    position_noise: float = 0.0  # m, per axis
    orientation_noise: float = 0.0  # rad, per axis of the small rotation
    velocity_noise: float = 0.0  # m/s, per axis
    angular_velocity_noise: float = 0.0  # rad/s, per axis
    delay: float = 0.0  # s

    def __post_init__(self):
        for name in (
            "length_noise",
            "length_quantum",
            "rate_noise",
            "position_noise",
            "orientation_noise",
            "velocity_noise",
            "angular_velocity_noise",
            "delay",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and not negative, got {value!r}")
        if len(self.length_bias) not in (0, 6) or not all(math.isfinite(v) for v in self.length_bias):
            raise ValueError(
                f"length_bias must be empty or 6 finite lengths, got {[float(v) for v in self.length_bias]!r}"
            )

    @property
    def ideal(self) -> bool:
        """The measurement is the true state."""
        return not any(
            (
                self.length_noise,
                self.length_bias,
                self.length_quantum,
                self.rate_noise,
                self.position_noise,
                self.orientation_noise,
                self.velocity_noise,
                self.angular_velocity_noise,
                self.delay,
            )
        )


# A measurement, packed: the state as the pose and twist sensor reads it (layout.STATE), then the leg
# lengths and rates as the length sensors read them.
MEASUREMENT_SIZE = STATE_SIZE + 12
_LENGTHS = slice(STATE_SIZE, STATE_SIZE + 6)
_RATES = slice(STATE_SIZE + 6, STATE_SIZE + 12)


def pack_sensors(config: SensorConfig, out: np.ndarray | None = None) -> np.ndarray:
    """The sensor parameters (layout.SENSOR) as the kernels take them (no bias: zeros)."""
    out = np.empty(SENSOR_SIZE) if out is None else out
    out[SENSOR.delay_ns] = round(config.delay * 1e9)
    for name in (
        "position_noise",
        "orientation_noise",
        "velocity_noise",
        "angular_velocity_noise",
        "length_noise",
        "length_quantum",
        "rate_noise",
    ):
        out[getattr(SENSOR, name)] = getattr(config, name)
    out[SENSOR.length_bias] = config.length_bias if config.length_bias else 0.0
    return out


def noise_count(params: np.ndarray) -> int:
    """How many standard normal numbers one measurement draws (layout.SENSOR params), in the order
    measure_into takes them: 3 for each of position, orientation, velocity and angular velocity, 6
    for the lengths and 6 for the rates, each only where its noise is on."""
    return sum(
        size
        for name, size in (
            ("position_noise", 3),
            ("orientation_noise", 3),
            ("velocity_noise", 3),
            ("angular_velocity_noise", 3),
            ("length_noise", 6),
            ("rate_noise", 6),
        )
        if params[getattr(SENSOR, name)]
    )


@njit
def measure_into(params, noise, x, lengths, rates, out):
    """out (MEASUREMENT_SIZE) <- the measurement of the true packed state x (layout.STATE), leg lengths
    and rates, by sensors of ``params`` (layout.SENSOR), with ``noise`` the standard normal numbers of
    this measurement in noise_count's order (scaled here by the standard deviations). Before any delay."""
    out[:STATE_SIZE] = x
    k = 0
    position_noise, orientation_noise = params[SENSOR.position_noise], params[SENSOR.orientation_noise]
    velocity_noise, angular_velocity_noise = params[SENSOR.velocity_noise], params[SENSOR.angular_velocity_noise]
    if position_noise:
        for a in range(3):
            out[STATE.position.start + a] += position_noise * noise[k + a]
        k += 3
    if orientation_noise:
        # exp([n]x) R, the product by BLAS as the interpreter's ``@`` had it.
        turn = np.empty((3, 3))
        exp_so3_into(
            orientation_noise * noise[k], orientation_noise * noise[k + 1], orientation_noise * noise[k + 2], turn
        )
        out[STATE.rotation] = np.dot(turn, np.ascontiguousarray(x[STATE.rotation]).reshape((3, 3))).ravel()
        k += 3
    if velocity_noise:
        for a in range(3):
            out[STATE.velocity.start + a] += velocity_noise * noise[k + a]
        k += 3
    if angular_velocity_noise:
        for a in range(3):
            out[STATE.angular_velocity.start + a] += angular_velocity_noise * noise[k + a]
        k += 3
    bias, length_noise, quantum = params[SENSOR.length_bias], params[SENSOR.length_noise], params[SENSOR.length_quantum]
    biased = False
    for i in range(6):
        biased = biased or bias[i] != 0.0
    for i in range(6):
        value = lengths[i]
        if biased:
            value += bias[i]
        if length_noise:
            value += length_noise * noise[k + i]
        if quantum:
            value = np.rint(value / quantum) * quantum
        out[STATE_SIZE + i] = value
    if length_noise:
        k += 6
    rate_noise = params[SENSOR.rate_noise]
    for i in range(6):
        out[STATE_SIZE + 6 + i] = rates[i] + rate_noise * noise[k + i] if rate_noise else rates[i]


@njit
def delay_measurement(delay_ns, t_ns, measured, line_times, line_values, ring, current):
    """current (MEASUREMENT_SIZE) <- the measurement in effect at t_ns after ``measured`` (taken at t_ns)
    joins the delay line: the newest taken at or before t_ns - delay_ns (before any, the first). The
    ring of line_times (ns) and line_values (capacity, MEASUREMENT_SIZE) is [first, count, any yet];
    a full ring returns False and changes nothing (grow it and call again)."""
    if delay_ns == 0:
        current[:] = measured
        return True
    capacity = line_times.shape[0]
    if ring[1] == capacity:
        return False
    slot = (ring[0] + ring[1]) % capacity
    line_times[slot] = t_ns
    line_values[slot, :] = measured
    ring[1] += 1
    if ring[2] == 0:
        current[:] = measured
        ring[2] = 1
    while ring[1] > 0 and line_times[ring[0]] <= t_ns - delay_ns:
        current[:] = line_values[ring[0]]
        ring[0] = (ring[0] + 1) % capacity
        ring[1] -= 1
    return True


class Sensors:
    """Measures states, one per step, in order; its generator makes the noise of a run repeatable. The
    noise is drawn here, and applied by the compiled measure_into (as the batch kernels apply theirs)."""

    def __init__(self, config: SensorConfig):
        self.config = config
        self.params = pack_sensors(config)
        self._draws = noise_count(self.params)
        self._rng = np.random.default_rng(config.seed)
        self._measured = np.empty(MEASUREMENT_SIZE)
        self._current = np.empty(MEASUREMENT_SIZE)  # the measurement in effect (delay_measurement's)
        self._ring = np.zeros(3, dtype=np.int64)
        self._line_times, self._line_values = np.zeros(0, dtype=np.int64), np.zeros((0, MEASUREMENT_SIZE))
        self._grow(max(int(self.params[SENSOR.delay_ns]) // 1_000_000 + 3, 4))

    def _grow(self, capacity: int) -> None:
        """A delay line of ``capacity`` measurements with the pending ones in order from its start."""
        times, values = np.zeros(capacity, dtype=np.int64), np.zeros((capacity, MEASUREMENT_SIZE))
        if self._ring[1]:
            order = (self._ring[0] + np.arange(self._ring[1])) % len(self._line_times)
            times[: len(order)], values[: len(order)] = self._line_times[order], self._line_values[order]
        self._line_times, self._line_values = times, values
        self._ring[0] = 0

    def measure(
        self, t_ns: int, state: np.ndarray, lengths: np.ndarray, rates: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(packed state (layout.STATE), leg lengths (6,), leg rates (6,)) as measured at t_ns, of the true
        packed state, lengths and rates at t_ns. Call once per new state."""
        noise = self._rng.standard_normal(self._draws)  # one call: the numbers of separate calls, in order
        measure_into(self.params, noise, state, lengths, rates, self._measured)
        while not delay_measurement(
            int(self.params[SENSOR.delay_ns]),
            t_ns,
            self._measured,
            self._line_times,
            self._line_values,
            self._ring,
            self._current,
        ):
            self._grow(2 * len(self._line_times))
        current = self._current.copy()  # the caller keeps it; the buffer moves on with the next
        return current[:STATE_SIZE], current[_LENGTHS], current[_RATES]
