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

import collections
import math
from dataclasses import dataclass

import numpy as np

from stewart_ros.model.layout import STATE
from stewart_ros.model.rotations import exp_so3


@dataclass(frozen=True)
class SensorConfig:
    seed: int = 0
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
        for name in ("length_noise", "length_quantum", "rate_noise", "position_noise", "orientation_noise",
                     "velocity_noise", "angular_velocity_noise", "delay"):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and not negative, got {value!r}")
        if len(self.length_bias) not in (0, 6) or not all(math.isfinite(v) for v in self.length_bias):
            raise ValueError(f"length_bias must be empty or 6 finite lengths, got {[float(v) for v in self.length_bias]!r}")

    @property
    def ideal(self) -> bool:
        """The measurement is the true state."""
        return not any((self.length_noise, self.length_bias, self.length_quantum, self.rate_noise, self.position_noise,
                        self.orientation_noise, self.velocity_noise, self.angular_velocity_noise, self.delay))  # fmt: skip


class Sensors:
    """Measures states, one per step, in order; its generator makes the noise of a run repeatable."""

    def __init__(self, config: SensorConfig):
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._line: collections.deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = collections.deque()
        self._current: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def measure(self, t_ns: int, state: np.ndarray, lengths: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(packed state (layout.STATE), leg lengths (6,), leg rates (6,)) as measured at t_ns, of the true
        packed state, lengths and rates at t_ns. Call once per new state."""
        c = self._rng.standard_normal
        config = self.config
        x = np.array(state, dtype=float)
        if config.position_noise:
            x[STATE.position] += config.position_noise * c(3)
        if config.orientation_noise:
            x[STATE.rotation] = (exp_so3(config.orientation_noise * c(3)) @ x[STATE.rotation].reshape(3, 3)).ravel()
        if config.velocity_noise:
            x[STATE.velocity] += config.velocity_noise * c(3)
        if config.angular_velocity_noise:
            x[STATE.angular_velocity] += config.angular_velocity_noise * c(3)
        measured_lengths = np.array(lengths, dtype=float)
        if config.length_bias:
            measured_lengths += np.asarray(config.length_bias)
        if config.length_noise:
            measured_lengths += config.length_noise * c(6)
        if config.length_quantum:
            measured_lengths = np.round(measured_lengths / config.length_quantum) * config.length_quantum
        measured_rates = np.array(rates, dtype=float)
        if config.rate_noise:
            measured_rates += config.rate_noise * c(6)
        return self._delayed(t_ns, (x, measured_lengths, measured_rates))

    def _delayed(self, t_ns: int, measured):
        delay_ns = round(self.config.delay * 1e9)
        if delay_ns == 0:
            return measured
        self._line.append((t_ns, *measured))
        if self._current is None:
            self._current = measured
        while self._line and self._line[0][0] <= t_ns - delay_ns:
            self._current = self._line.popleft()[1:]
        return self._current
