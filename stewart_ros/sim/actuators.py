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

import math
from dataclasses import dataclass

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import ACTUATOR, ACTUATOR_SIZE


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
            raise ValueError(
                f"min_force {[float(v) for v in self.min_force]} above max_force {[float(v) for v in self.max_force]} "
                "for some leg"
            )

    @property
    def ideal(self) -> bool:
        """The command acts unchanged."""
        return not (self.delay or self.time_constant or self.rate_limit or self.min_force or self.max_force)


def pack_actuators(config: ActuatorConfig, out: np.ndarray | None = None) -> np.ndarray:
    """The actuator parameters (layout.ACTUATOR) as the kernels take them: no force limit is -inf / +inf."""
    out = np.empty(ACTUATOR_SIZE) if out is None else out
    out[ACTUATOR.delay_ns] = round(config.delay * 1e9)
    out[ACTUATOR.time_constant] = config.time_constant
    out[ACTUATOR.rate_limit] = config.rate_limit
    out[ACTUATOR.min_force] = config.min_force if config.min_force else -np.inf
    out[ACTUATOR.max_force] = config.max_force if config.max_force else np.inf
    return out


def line_capacity(delay_ns: int, shortest_step_ns: int) -> int:
    """Commands a delay line holds at most when steps are never shorter than shortest_step_ns (ns):
    those of the last delay_ns, the one that takes effect, and the one pushed."""
    return 0 if delay_ns == 0 else delay_ns // max(int(shortest_step_ns), 1) + 3


@njit
def actuator_stages_into(params, state, line_times, line_commands, ring, t_ns, h_ns, command, stages):
    """stages (3, 6) <- the forces (N) at t, t + h/2 and t + h of the step of h_ns from t_ns under
    ``command`` (6, N, in effect from t_ns on), for actuators of ``params`` (layout.ACTUATOR) in
    ``state`` (12: the force each exerts, then the delayed command in effect); the state then holds
    the force at t + h. The delay line is a ring of line_times (ns) and line_commands (capacity, 6),
    ``ring`` = [first, count]; a full ring returns False and changes nothing (grow it and call again)."""
    delay_ns = int(params[ACTUATOR.delay_ns])
    if delay_ns == 0:
        target = command
    else:
        capacity = line_times.shape[0]
        if ring[1] == capacity:
            return False
        slot = (ring[0] + ring[1]) % capacity
        line_times[slot] = t_ns
        line_commands[slot, :] = command
        ring[1] += 1
        while ring[1] > 0 and line_times[ring[0]] <= t_ns - delay_ns:
            state[6:12] = line_commands[ring[0]]
            ring[0] = (ring[0] + 1) % capacity
            ring[1] -= 1
        target = state[6:12]
    time_constant, rate_limit = params[ACTUATOR.time_constant], params[ACTUATOR.rate_limit]
    low, high = params[ACTUATOR.min_force], params[ACTUATOR.max_force]
    h = h_ns * 1e-9
    for k in range(3):
        tau = 0.0 if k == 0 else (0.5 * h if k == 1 else h)
        decay = math.exp(-tau / time_constant) if time_constant > 0 else 0.0
        for i in range(6):
            f0 = state[i]
            f = target[i] + (f0 - target[i]) * decay if time_constant > 0 else target[i]
            if rate_limit > 0:
                # np.clip's order, as the interpreter had it: max with the low bound, then min with
                # the high one (a NaN passes through).
                change, lowest, highest = f - f0, -rate_limit * tau, rate_limit * tau
                if change < lowest:
                    change = lowest
                if change > highest:
                    change = highest
                f = f0 + change
            if f < low[i]:
                f = low[i]
            if f > high[i]:
                f = high[i]
            stages[k, i] = f
    state[0:6] = stages[2]
    return True


class Actuators:
    """The six actuators' state: the force each one exerts, and the delay line of the commands; stepped
    by the compiled actuator_stages_into, as the batch kernels step theirs."""

    def __init__(self, config: ActuatorConfig):
        self.config = config
        self.params = pack_actuators(config)
        self._state = np.zeros(12)  # the force each exerts now, then the delayed command in effect
        self._stages = np.empty((3, 6))
        self._ring = np.zeros(2, dtype=np.int64)
        self._line_times: np.ndarray  # (capacity,) ns, the delay line's command times
        self._line_commands: np.ndarray  # (capacity, 6) N, its commands
        self._grow(line_capacity(int(self.params[ACTUATOR.delay_ns]), 1_000_000))

    @property
    def force(self) -> np.ndarray:
        """N, what each actuator exerts now (a copy)."""
        return self._state[:6].copy()

    def _grow(self, capacity: int) -> None:
        """A delay line of ``capacity`` commands with the pending ones in order from its start."""
        times, commands = np.zeros(capacity, dtype=np.int64), np.zeros((capacity, 6))
        if self._ring[1]:
            order = (self._ring[0] + np.arange(self._ring[1])) % len(self._line_times)
            times[: len(order)], commands[: len(order)] = self._line_times[order], self._line_commands[order]
        self._line_times, self._line_commands = times, commands
        self._ring[0] = 0

    def reset(self) -> None:
        self._state[:] = 0.0
        self._ring[:] = 0

    def step(self, t_ns: int, h_ns: int, command: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The forces (N) at t, t + h/2 and t + h of the step from t_ns under ``command`` (in effect
        from t_ns on); afterwards ``force`` is the one at t + h."""
        command = np.asarray(command, dtype=float)
        while not actuator_stages_into(
            self.params,
            self._state,
            self._line_times,
            self._line_commands,
            self._ring,
            t_ns,
            h_ns,
            command,
            self._stages,
        ):
            self._grow(2 * len(self._line_times))  # steps shorter than the line was made for
        stages = self._stages.copy()
        return stages[0], stages[1], stages[2]
