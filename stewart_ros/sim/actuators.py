"""The legs' actuators, between the command and the leg: a transport delay, a first-order force
response with a rate limit, and force limits per leg. No ROS; SI units; everything off by default,
and then the command acts unchanged. (Friction in the legs' joints is the dynamics' own:
the loads of stewart_ros.model.layout.LOADS.)

Per leg i, with c(t) the command in effect (after the simulator's timeout policy):

    delayed:        c_d(t) = c(t - delay), sampled at the physics steps (zero before the first)
    first order:    time_constant * f' = c_d - f        (f = c_d when time_constant is 0)
    rate limit:     |f'| <= rate_limit                  (none when 0)
    limits:         min_force_i <= f <= max_force_i

Over a physics step of h from t the integrator takes f at t, t + h/2 and t + h. The first-order
response is exact there (c_d held over the step). The rate limit bounds the change from f(t): exact
without a time constant; with one, it caps the exponential response (which is steepest at t).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ActuatorConfig:
    delay: float = 0.0  # s, transport delay of the command
    time_constant: float = 0.0  # s, of the first-order force response; 0 = at once
    rate_limit: float = 0.0  # N/s, fastest change of a leg's force; 0 = none
    min_force: tuple[float, ...] = ()  # N per leg (6), the least (most negative) force; () = none
    max_force: tuple[float, ...] = ()  # N per leg (6), the greatest force; () = none

    def __post_init__(self):
        for name in ("delay", "time_constant", "rate_limit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and not negative, got {value!r}")
        for name in ("min_force", "max_force"):
            value = getattr(self, name)
            if len(value) not in (0, 6) or not all(math.isfinite(v) for v in value):
                raise ValueError(f"{name} must be empty or 6 finite forces, got {[float(v) for v in value]!r}")
        if self.min_force and self.max_force and any(lo > hi for lo, hi in zip(self.min_force, self.max_force)):
            raise ValueError(f"min_force {[float(v) for v in self.min_force]} above max_force {[float(v) for v in self.max_force]} "
                             "for some leg")

    @property
    def ideal(self) -> bool:
        """The command acts unchanged."""
        return not (self.delay or self.time_constant or self.rate_limit or self.min_force or self.max_force)


class Actuators:
    """The six actuators' state: the force each one exerts, and the delay line of the commands."""

    def __init__(self, config: ActuatorConfig):
        self.config = config
        self.force = np.zeros(6)  # N, what each actuator exerts now
        self._line: collections.deque[tuple[int, np.ndarray]] = collections.deque()  # (t ns, command in effect)
        self._delayed = np.zeros(6)
        self._low = np.asarray(config.min_force, dtype=float) if config.min_force else np.full(6, -np.inf)
        self._high = np.asarray(config.max_force, dtype=float) if config.max_force else np.full(6, np.inf)

    def reset(self) -> None:
        self.force = np.zeros(6)
        self._line.clear()
        self._delayed = np.zeros(6)

    def step(self, t_ns: int, h_ns: int, command: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The forces (N) at t, t + h/2 and t + h of the step from t_ns under ``command`` (in effect
        from t_ns on); afterwards ``force`` is the one at t + h."""
        config = self.config
        target = self._delay(t_ns, command)
        f0, h = self.force, h_ns * 1e-9
        stages = []
        for tau in (0.0, 0.5 * h, h):
            if config.time_constant > 0:
                f = target + (f0 - target) * math.exp(-tau / config.time_constant)
            else:
                f = target
            if config.rate_limit > 0:
                f = f0 + np.clip(f - f0, -config.rate_limit * tau, config.rate_limit * tau)
            stages.append(np.clip(f, self._low, self._high))
        self.force = stages[2].copy()
        return stages[0], stages[1], stages[2]

    def _delay(self, t_ns: int, command: np.ndarray) -> np.ndarray:
        """The command in effect delay s before t_ns (zero before the first)."""
        delay_ns = round(self.config.delay * 1e9)
        if delay_ns == 0:
            return command
        self._line.append((t_ns, np.array(command, dtype=float)))
        while self._line and self._line[0][0] <= t_ns - delay_ns:
            self._delayed = self._line.popleft()[1]
        return self._delayed
