"""The simulated platform without ROS: its state, stepping under held leg forces, stroke limits as end
stops, the command timeout policy, faults and reset, and the counters its diagnostics report.

Time is integer nanoseconds of simulation time (as ROS stamps are); the state is the pose of the
platform frame in the base frame and its twist, SI units (stewart_ros.model.state.PlatformState).
A node feeds commands in and advances time; so do ``stewart_ros.sim.closed_loop`` and the Python API.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.integrators import PaperEulerState, paper_euler_step, rk4_into, semi_implicit_euler_into
from stewart_ros.model.jit import njit
from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition, legs_into
from stewart_ros.model.layout import LOADS_SIZE, PLATFORM, STATE, STATE_SIZE, pack_loads
from stewart_ros.model.platform import Platform, same_geometry
from stewart_ros.model.state import PlatformState
from stewart_ros.model.stroke_limits import LIMITS_FAILED, LIMITS_SINGULAR, enforce_stroke_limits_into
from stewart_ros.sim.actuators import ActuatorConfig, Actuators
from stewart_ros.sim.sensors import SensorConfig, Sensors

INTEGRATORS = ("rk4", "semi-implicit", "paper-euler")
TIMEOUT_POLICIES = ("zero", "hold")
FORCE_LIMIT_POLICIES = ("clamp", "reject")
# A leg within this of a stroke limit is at it (m): the end stop projects it onto the limit exactly.
LIMIT_TOLERANCE = 1e-12

_OK, _NONFINITE, _AT_LIMIT = 0, 1, 2
_METHODS = {"rk4": 0, "semi-implicit": 1}


@njit
def _physics_step(constants, loads, method, x, tau0, tau1, tau2, h, out, lengths, rates):
    """out <- one step of h s from the packed state x (layout.STATE) of the platform of ``constants``
    (layout.PLATFORM) under ``loads`` (layout.LOADS) and the leg forces tau0, tau1, tau2 at its start,
    middle and end (semi-implicit Euler takes tau0); lengths and rates of the legs at out. Returns
    _NONFINITE, _AT_LIMIT (a leg within LIMIT_TOLERANCE of a stroke limit or past it: the caller applies
    the end stop) or _OK."""
    if method == 0:
        rk4_into(constants, loads, x, tau0, tau1, tau2, h, out)
    else:
        semi_implicit_euler_into(constants, loads, x, tau0, h, out)
    for a in range(STATE_SIZE):
        if not np.isfinite(out[a]):
            return _NONFINITE
    legs_into(constants, out, lengths, rates)
    min_length, max_length = constants[PLATFORM.min_leg_length], constants[PLATFORM.max_leg_length]
    for i in range(6):
        if not (np.isfinite(lengths[i]) and np.isfinite(rates[i])):
            return _NONFINITE
        if lengths[i] < min_length + LIMIT_TOLERANCE or lengths[i] > max_length - LIMIT_TOLERANCE:
            return _AT_LIMIT
    return _OK


_BEYOND = 3


@njit
def _check_forces(forces, limit):
    """_NONFINITE, _BEYOND (some |force| > limit) or _OK, for six forces."""
    beyond = False
    for value in forces:
        if not np.isfinite(value):
            return _NONFINITE
        beyond = beyond or abs(value) > limit
    return _BEYOND if beyond else _OK


_SINGULAR, _END_STOP_FAILED = 4, 5
# Why a simulation stops, by the status that stopped it (also the batch kernels' fault codes).
FAULT_REASONS = {
    _NONFINITE: "the state became non-finite",
    _SINGULAR: "the dynamics became singular",
    _END_STOP_FAILED: "forward kinematics failed at the stroke limits (pose outside the workspace)",
}


def fault_message(status: int, time_ns: int) -> str:
    """Simulation.fault for a stop by ``status`` (FAULT_REASONS) with the clock at time_ns."""
    return f"{FAULT_REASONS[status]} at t = {time_ns * 1e-9:.6f} s; stopped, call ~/reset"


@njit
def _physics_step_or_singular(constants, loads, method, x, tau0, tau1, tau2, h, out, lengths, rates):
    """_physics_step, or _SINGULAR where a mass matrix is singular (the state left the geometry)."""
    try:
        return _physics_step(constants, loads, method, x, tau0, tau1, tau2, h, out, lengths, rates)
    except Exception:  # numba catches no narrower class; solve_in_place raises only LinAlgError
        return _SINGULAR


@njit
def _end_stop_into(constants, stepped, x, lengths, rates, at_min, at_max):
    """x <- the stepped state with the stroke limits enforced (enforce_stroke_limits_into), lengths and
    rates <- its legs', at_min, at_max <- the legs at their limits: _OK; or _END_STOP_FAILED (the
    projection failed or is not finite) or _SINGULAR, x unchanged."""
    projected = np.empty(STATE_SIZE)
    status = enforce_stroke_limits_into(constants, stepped, projected, at_min, at_max)
    if status == LIMITS_SINGULAR:
        return _SINGULAR
    if status == LIMITS_FAILED:
        return _END_STOP_FAILED
    for a in range(STATE_SIZE):
        if not np.isfinite(projected[a]):
            return _END_STOP_FAILED
    x[:] = projected
    legs_into(constants, x, lengths, rates)
    return _OK


class CommandRejected(ValueError):
    """A leg force command that the simulation refuses; the message says why."""


@dataclass
class SimulationConfig:
    """How the simulation steps and treats its commands (the simulator node's parameters of the same
    names, msg_docs/README.md)."""

    physics_step: float = 1e-3  # s, the integrator's fixed step
    integrator: str = "rk4"
    command_timeout: float = 0.1  # s of simulation time after which a command is stale
    timeout_policy: str = "zero"  # stale: zero forces, or hold the last ones
    commands_expire: bool = True  # False (lockstep): time only advances with commands, none goes stale
    force_limit_policy: str = "clamp"  # beyond max_force: clamp, or reject the whole command
    hold_until_first_command: bool = False  # the platform is locked at its initial pose until then
    wrench_timeout: float = 0.0  # s of simulation time an external wrench is held; 0 = until replaced
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)  # between command and leg; ideal
    viscous_friction: float = 0.0  # N*s/m, in each leg's prismatic joint
    coulomb_friction: float = 0.0  # N, smooth: F_c tanh(l' / coulomb_velocity)
    coulomb_velocity: float = 1e-3  # m/s
    sensors: SensorConfig = field(default_factory=SensorConfig)  # what is measured of the state; ideal

    def __post_init__(self):
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if self.timeout_policy not in TIMEOUT_POLICIES:
            raise ValueError(
                f"timeout_policy must be one of {', '.join(TIMEOUT_POLICIES)}, got {self.timeout_policy!r}"
            )
        if self.force_limit_policy not in FORCE_LIMIT_POLICIES:
            raise ValueError(
                f"force_limit_policy must be one of {', '.join(FORCE_LIMIT_POLICIES)}, got {self.force_limit_policy!r}"
            )
        if not self.physics_step > 0 or not self.command_timeout > 0:
            raise ValueError("physics_step and command_timeout must be positive")
        if not self.wrench_timeout >= 0:
            raise ValueError(f"wrench_timeout must not be negative, got {self.wrench_timeout!r}")
        if not (self.viscous_friction >= 0 and self.coulomb_friction >= 0 and self.coulomb_velocity > 0):
            raise ValueError(
                "viscous_friction and coulomb_friction must not be negative, coulomb_velocity must be "
                f"positive; got {self.viscous_friction!r}, {self.coulomb_friction!r}, {self.coulomb_velocity!r}"
            )
        rubbing = self.viscous_friction or self.coulomb_friction
        if self.integrator == "paper-euler" and (rubbing or not self.actuators.ideal):
            raise ValueError("the paper's Euler scheme (integrator paper-euler) takes no actuator model or friction")


def _no_log(level: str, message: str) -> None:
    pass


class Simulation:
    """One simulated platform. ``log(level, message)`` hears what a node would log: level one of
    "info", "warning" (repeats, e.g. while a leg stays at a limit: throttle them) and "error"."""

    def __init__(
        self,
        platform: Platform,
        config: SimulationConfig | None = None,
        initial_state: PlatformState | None = None,
        log: Callable[[str, str], None] = _no_log,
    ):
        self.platform = platform
        self.config = config or SimulationConfig()
        self.log = log
        self.wrench = np.zeros(6)  # N, N*m: the external wrench at {B}'s origin, in wrench_frame
        self.wrench_frame = "base"  # "base" ({A}) or "platform" ({B}: it turns with the platform)
        self.wrench_time_ns: int | None = None  # when it was set
        self.actuators = Actuators(self.config.actuators)
        self.sensors = None if self.config.sensors.ideal else Sensors(self.config.sensors)
        self._measured_key: tuple[int, int, int] | None = None
        self._resets = 0
        self._constants = packed_constants(platform)
        # The loads on the plant (layout.LOADS): the external wrench and the joints' friction, written in
        # place when the wrench changes; the constants stay the platform's.
        self._loads = np.zeros(LOADS_SIZE)
        self._write_loads()
        state = initial_state or PlatformState.at_rest(platform.home_position)
        self.initial_state = PlatformState.from_packed(state.packed())
        self._x = state.packed()
        self._next = np.empty(STATE_SIZE)
        self._lengths, self._rates = np.empty(6), np.empty(6)
        self._next_lengths, self._next_rates = np.empty(6), np.empty(6)
        legs_into(self._constants, self._x, self._lengths, self._rates)
        if np.any(self._lengths < platform.min_leg_length) or np.any(self._lengths > platform.max_leg_length):
            raise ValueError(
                f"the initial pose has leg lengths {np.round(self._lengths, 5).tolist()} m outside the "
                f"stroke limits [{platform.min_leg_length}, {platform.max_leg_length}]"
            )
        self.time_ns = 0
        self.counts = {
            "steps": 0,
            "commands_received": 0,
            "commands_rejected": 0,
            "commands_clamped": 0,
            "wrenches_received": 0,
            "wrenches_rejected": 0,
        }
        self.last_rejection = ""
        self.end_stop_contacts = 0  # times a leg has reached a stroke limit (an end stop), over the run
        self._reset_motion()

    def set_platform(self, platform: Platform) -> None:
        """Go on with other mass properties (a payload grasped or let go) from the next step; the
        geometry must stay the same (ValueError otherwise)."""
        same_geometry(self.platform, platform)
        self.platform, self._constants = platform, packed_constants(platform)

    def _write_loads(self) -> None:
        """The kernels' loads of the simulated plant <- the current external wrench (in its frame) and the
        joints' friction."""
        on_base = self.wrench_frame == "base"
        config = self.config
        pack_loads(
            self.wrench if on_base else None,
            None if on_base else self.wrench,
            config.viscous_friction,
            config.coulomb_friction,
            config.coulomb_velocity,
            out=self._loads,
        )

    def set_wrench(self, wrench, frame: str = "base") -> None:
        """Apply an external wrench [fx, fy, fz, nx, ny, nz] (N, N*m) at {B}'s origin from the next step
        on, given in the base frame ("base") or in the platform frame ("platform", turning with it);
        held until replaced, or for wrench_timeout s of simulation time where that is set. ValueError
        (counted) for one that is not six finite numbers, an unknown frame, or under the paper's Euler
        scheme (which takes none)."""
        wrench = np.array(wrench, dtype=float)
        reason = None
        if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
            reason = f"expected 6 finite numbers, got {wrench.ravel().tolist()}"
        elif frame not in ("base", "platform"):
            reason = f"frame {frame!r}: expected base or platform"
        elif self.config.integrator == "paper-euler" and np.any(wrench):
            reason = "the paper's Euler scheme (integrator paper-euler) takes no external wrench"
        if reason is not None:
            self.reject_wrench(reason)
            raise ValueError(reason)
        self.wrench, self.wrench_frame, self.wrench_time_ns = wrench, frame, self.time_ns
        self._write_loads()
        self.counts["wrenches_received"] += 1

    def reject_wrench(self, reason: str) -> None:
        """Count a wrench refused before it reached the simulation (e.g. a frame it does not know)."""
        self.counts["wrenches_rejected"] += 1
        self.last_rejection = f"wrench rejected: {reason}"

    def _expire_wrench(self) -> None:
        timeout = self.config.wrench_timeout
        if (
            timeout > 0
            and self.wrench_time_ns is not None
            and self.time_ns - self.wrench_time_ns > round(timeout * 1e9)
        ):
            self.log("info", f"external wrench older than wrench_timeout {timeout} s: removed")
            self.wrench, self.wrench_time_ns = np.zeros(6), None
            self._write_loads()

    def _reset_motion(self) -> None:
        self._x[:] = self.initial_state.packed()
        legs_into(self._constants, self._x, self._lengths, self._rates)
        self._last_good = self._x.copy()
        self.command = np.zeros(6)
        self.received_command = np.zeros(6)  # the held command as it came, before clamping (N)
        self.command_time_ns: int | None = None
        self.applied = np.zeros(6)
        # The last step: its start (ns) and the command it applied, as it came (N), or None where it
        # applied none (held, stopped on a fault, or a stale command replaced by zero forces).
        self.step_start_ns: int | None = None
        self.step_command: np.ndarray | None = None
        self.actuators.reset()
        self.fault: str | None = None
        self.at_min = self.at_max = np.zeros(6, dtype=bool)
        self._at_limit = False
        self.stale = False
        self.holding = self.config.hold_until_first_command

    # -- what it is now ------------------------------------------------------------------------

    @property
    def state(self) -> PlatformState:
        """The current state (a copy)."""
        return PlatformState.from_packed(self._x)

    @property
    def loads(self) -> np.ndarray:
        """The loads on the plant now (layout.LOADS: the external wrench, the joints' friction), a copy."""
        return self._loads.copy()

    @property
    def packed_state(self) -> np.ndarray:
        """The current state as the kernels take it (layout.STATE): read it, do not keep or change it."""
        return self._x

    def _measurement(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sensors' reading of the current state: taken once per state (a re-sent state is the
        same reading, so a lockstep run draws the same noise again)."""
        key = (self.time_ns, self.counts["steps"], self._resets)
        if self._measured_key != key:
            assert self.sensors is not None  # measured_state reads the state itself without sensors
            self._measured = self.sensors.measure(self.time_ns, self._x, self._lengths, self._rates)
            self._measured_key = key
        return self._measured

    @property
    def measured_state(self) -> np.ndarray:
        """The packed state (layout.STATE) as the pose and twist sensor reads it (the state itself without a
        sensor model): read it, do not keep or change it."""
        return self._x if self.sensors is None else self._measurement()[0]

    @property
    def measured_leg_lengths(self) -> np.ndarray:
        """l_i (6,), m, as the length sensors read them."""
        return self._lengths if self.sensors is None else self._measurement()[1]

    @property
    def measured_leg_rates(self) -> np.ndarray:
        """l_i' (6,), m/s, as measured."""
        return self._rates if self.sensors is None else self._measurement()[2]

    @property
    def leg_lengths(self) -> np.ndarray:
        """l_i (6,), m, of the current state (read only)."""
        return self._lengths

    @property
    def leg_rates(self) -> np.ndarray:
        """l_i' (6,), m/s, of the current state (read only)."""
        return self._rates

    def jacobian_condition(self) -> float:
        legs = inverse_kinematics(self.platform, self._x[STATE.position], self._x[STATE.rotation].reshape(3, 3))
        return float(jacobian_condition(jacobian(legs)))

    # -- commands ------------------------------------------------------------------------------

    def set_command(self, forces) -> bool:
        """Hold ``forces`` (6 leg forces, N, + = extension) from now on. Returns whether they were
        clamped to max_force; raises CommandRejected (and counts it) for forces that are not six
        finite numbers, or beyond max_force under the reject policy."""
        forces = np.array(forces, dtype=float)  # a copy: the caller's buffer may change
        received = forces
        verdict = _check_forces(forces.reshape(-1), self.platform.max_force) if forces.shape == (6,) else _NONFINITE
        if verdict == _NONFINITE:
            self._reject(f"expected 6 finite forces, got {forces.ravel().tolist()}")
        limit = self.platform.max_force
        clamped = verdict == _BEYOND
        if clamped:
            if self.config.force_limit_policy == "reject":
                self._reject(f"|force| {np.abs(forces).max():.6g} N beyond max_force {limit} N")
            forces = np.clip(forces, -limit, limit)
            self.counts["commands_clamped"] += 1
        self.command, self.received_command = forces, received
        self.command_time_ns = self.time_ns
        self.counts["commands_received"] += 1
        self.holding = False
        return clamped

    def reject(self, reason: str) -> None:
        """Count a command refused before it reached the simulation (e.g. undecodable bytes)."""
        self.counts["commands_rejected"] += 1
        self.last_rejection = reason

    def _reject(self, reason: str):
        self.reject(reason)
        raise CommandRejected(reason)

    def forces_now(self) -> np.ndarray:
        """The forces the next step applies: the held command, or zero (or it, by the policy) once it
        is older than command_timeout where commands expire."""
        config = self.config
        fresh = self.command_time_ns is not None and self.time_ns - self.command_time_ns <= round(
            config.command_timeout * 1e9
        )
        stale = config.commands_expire and not fresh
        if stale and not self.stale:
            last = (
                "none yet" if self.command_time_ns is None else f"the last at t = {self.command_time_ns * 1e-9:.6f} s"
            )
            self.log(
                "warning",
                f"leg_forces stale (older than {config.command_timeout} s; {last}): "
                f"{'zero forces' if config.timeout_policy == 'zero' else 'holding forces'}",
            )
        elif self.stale and not stale:
            self.log("info", "leg_forces fresh again")
        self.stale = stale
        if stale and config.timeout_policy == "zero":
            return np.zeros(6)
        return self.command

    # -- stepping ------------------------------------------------------------------------------

    def advance(self, duration_ns: int) -> None:
        """Advance by duration_ns in physics steps, the last one shortened to land on the end."""
        end = self.time_ns + int(duration_ns)
        step_ns = round(self.config.physics_step * 1e9)
        while self.time_ns < end:
            self.step(min(step_ns, end - self.time_ns))

    def step(self, step_ns: int) -> None:
        """One physics step of step_ns under the forces of forces_now(). A stopped (faulted) or held
        simulation only advances its time."""
        t = self.time_ns
        self.time_ns += step_ns
        self.step_start_ns, self.step_command = t, None
        if self.fault is not None or self.holding:
            if self.holding:
                self.applied = np.zeros(6)
            return
        forces = self.forces_now()
        if forces is self.command:  # not a stale one replaced by zero forces
            self.step_command = self.received_command
        if self.config.actuators.ideal:
            stages = (forces, forces, forces)
        else:
            stages = self.actuators.step(t, step_ns, forces)
        self.applied = stages[2]
        self._expire_wrench()
        method = _METHODS.get(self.config.integrator)
        try:
            if method is None:  # the paper's scheme, for reproduction only
                status = self._paper_euler_step(t, step_ns, forces)
            else:
                status = _physics_step_or_singular(
                    self._constants,
                    self._loads,
                    method,
                    self._x,
                    *stages,
                    step_ns * 1e-9,
                    self._next,
                    self._next_lengths,
                    self._next_rates,
                )
        except np.linalg.LinAlgError:  # a singular mass matrix or Jacobian: the state left the geometry
            status = _SINGULAR
        if status in (_SINGULAR, _NONFINITE):
            self._set_fault(status)
            return
        if status == _AT_LIMIT:
            if not self._end_stop():
                return
        else:
            if self._at_limit:
                self.at_min = self.at_max = np.zeros(6, dtype=bool)
                self._at_limit = False
            self._x, self._next = self._next, self._x
            self._lengths, self._next_lengths = self._next_lengths, self._lengths
            self._rates, self._next_rates = self._next_rates, self._rates
        self._last_good[:] = self._x
        self.counts["steps"] += 1

    def _paper_euler_step(self, t_ns: int, step_ns: int, forces) -> int:
        state = paper_euler_step(
            self.platform, PaperEulerState.from_state(self.state), t_ns * 1e-9, step_ns * 1e-9, lambda _t: forces
        ).to_state()
        self._next[:] = state.packed()
        if not np.all(np.isfinite(self._next)):
            return _NONFINITE
        legs_into(self._constants, self._next, self._next_lengths, self._next_rates)
        platform = self.platform
        at_limit = (self._next_lengths < platform.min_leg_length + LIMIT_TOLERANCE) | (
            self._next_lengths > platform.max_leg_length - LIMIT_TOLERANCE
        )
        return _AT_LIMIT if np.any(at_limit) else _OK

    def _end_stop(self) -> bool:
        """Apply the stroke limits to the stepped state in self._next (stroke_limits: the pose
        projected onto the limit, the velocity into it removed). False on a fault."""
        at_min, at_max = np.empty(6, dtype=bool), np.empty(6, dtype=bool)
        status = _end_stop_into(self._constants, self._next, self._x, self._lengths, self._rates, at_min, at_max)
        if status != _OK:
            self._set_fault(status)
            return False
        at_limit = at_min | at_max
        if np.any(at_limit & ~(self.at_min | self.at_max)):
            legs = ", ".join(f"leg_{i + 1} ({'min' if at_min[i] else 'max'})" for i in np.flatnonzero(at_limit))
            self.log("warning", f"stroke limit reached: {legs}")
            self.end_stop_contacts += int(np.count_nonzero(at_limit & ~(self.at_min | self.at_max)))
        self.at_min, self.at_max = at_min, at_max
        self._at_limit = bool(np.any(at_limit))
        return True

    def _set_fault(self, status: int) -> None:
        self.fault = fault_message(status, self.time_ns)
        self._x[:] = self._last_good
        legs_into(self._constants, self._x, self._lengths, self._rates)
        self.log("error", self.fault)

    def reset(self) -> None:
        """Back to the initial state at rest with no command (forces zero until the next one) and no
        fault; the clock runs on."""
        self._reset_motion()
        self._resets += 1
        self.log("info", "reset to the initial pose at rest")

    # -- what the diagnostics report -----------------------------------------------------------

    def status(
        self, max_jacobian_condition: float, recent_rejected: int = 0, recent_clamped: int = 0
    ) -> tuple[str, str, dict]:
        """(level, message, values) as msg_docs lists them for the simulator; recent_*: commands
        rejected and clamped over the caller's last reporting period."""
        at_limit = [f"leg_{i + 1}" for i in np.flatnonzero(self.at_min | self.at_max)]
        condition = self.jacobian_condition()
        values: dict[str, Any] = dict(self.counts)
        values.update(
            sim_time=f"{self.time_ns * 1e-9:.6f}",
            stale_commands=self.stale,
            last_command_time="none" if self.command_time_ns is None else f"{self.command_time_ns * 1e-9:.9f}",
            legs_at_limit=" ".join(at_limit) or "none",
            jacobian_condition=f"{condition:.3f}",
            holding=self.holding,
            last_error=self.fault or self.last_rejection,
            wrench=f"{np.round(self.wrench, 6).tolist()} in {self.wrench_frame}" if np.any(self.wrench) else "none",
        )
        singular = condition > max_jacobian_condition
        if self.fault:
            return "ERROR", self.fault, values
        reasons = [
            r
            for r, on in (
                ("command stale", self.stale),
                (f"at stroke limit: {' '.join(at_limit)}", at_limit),
                (f"near a singularity, cond(J) = {condition:.4g}", singular),
                (f"{recent_rejected} commands rejected", recent_rejected),
                (f"{recent_clamped} commands clamped", recent_clamped),
            )
            if on
        ]
        if reasons:
            return "WARN", "; ".join(reasons), values
        return "OK", "running", values
