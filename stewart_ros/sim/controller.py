"""The computed-torque controller without ROS: the desired motion (a held pose, a trajectory, or a
stream of setpoints), the checks that keep bad input out of it, and one command per update.

Time is integer nanoseconds on the controller's clock (simulation time in a simulation). Motions and
measured states are in the base frame, SI units; the law is stewart_ros.model.control (paper eq. 22
at the measured state, with feedback). The inverse-dynamics node and the simulator's in-process
controller are thin adapters around one Controller; so is ``stewart_ros.sim.closed_loop``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from stewart_ros.model.control import computed_torque_into
from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.jit import njit
from stewart_ros.model.kinematics import first_pose_outside, inverse_kinematics, legs_into
from stewart_ros.model.layout import LOADS, SAMPLE, SAMPLE_SIZE, STATE, no_loads
from stewart_ros.model.platform import Platform, same_geometry
from stewart_ros.model.trajectories import Motion, SampledTrajectory, SetpointEstimator, stationary

# A trajectory's path is checked at least this finely (s of trajectory time) where its points are
# sparser: the finest control period in use here; at most PATH_CHECK_MAX_SAMPLES poses.
PATH_CHECK_STEP = 1e-3
PATH_CHECK_MAX_SAMPLES = 20_000
# A measured pose whose legs leave the stroke limits by more than this (m) cannot be the mechanism's:
# refused as a broken measurement rather than acted on.
STATE_LENGTH_MARGIN = 0.01


@dataclass
class ControllerConfig:
    """The inverse-dynamics node's parameters of the same names (msg_docs/README.md)."""

    kp: float = 2500.0  # 1/s^2
    kd: float = 100.0  # 1/s
    state_timeout: float = 0.1  # s: an older measured state is not used (feed-forward instead)
    max_jacobian_condition: float = 500.0  # desired poses beyond it are refused
    setpoint_window: int = 5
    max_state_speed: float = 100.0  # m/s: a measured state moving faster is refused
    max_state_angular_speed: float = 1000.0  # rad/s

    def __post_init__(self):
        if not (np.isfinite(self.kp) and np.isfinite(self.kd)) or self.kp < 0 or self.kd < 0:
            raise ValueError(f"kp, kd: must be finite and not negative, got {self.kp}, {self.kd}")

    @property
    def feedback(self) -> bool:
        return self.kp > 0 or self.kd > 0


class Rejected(ValueError):
    """Input the controller refuses; the message says why."""


def _no_log(level: str, message: str) -> None:
    pass


def check_poses(platform: Platform, positions, rotations, max_condition: float, where: Callable[[int], str]) -> None:
    """Every pose within the stroke limits and with cond(J) <= max_condition, or Rejected naming the
    first that is not (``where(k)`` names pose k)."""
    positions = np.ascontiguousarray(np.reshape(positions, (-1, 3)), dtype=float)
    rotations = np.ascontiguousarray(np.reshape(rotations, (-1, 3, 3)), dtype=float)
    info = np.empty(2)
    k = first_pose_outside(
        packed_constants(platform),
        positions,
        rotations,
        platform.min_leg_length,
        platform.max_leg_length,
        float(max_condition),
        info,
    )
    if k < 0:
        return
    if info[0] >= 0:
        raise Rejected(
            f"{where(k)}: leg_{int(info[0]) + 1} length {info[1]:.5f} m is outside the stroke limits "
            f"[{platform.min_leg_length}, {platform.max_leg_length}]"
        )
    raise Rejected(f"{where(k)}: near a singularity, cond(J) = {info[1]:.4g} > {max_condition:g}")


def prepare_trajectory(
    platform: Platform,
    times,
    positions,
    rotations,
    velocities=None,
    angular_velocities=None,
    accelerations=None,
    angular_accelerations=None,
    max_condition: float = 500.0,
) -> SampledTrajectory:
    """The SampledTrajectory of the given points (times in s from its start), or Rejected: a point,
    or the interpolated path between points, outside the stroke limits or near a singularity. The
    interpolant between two acceptable points can pass a singular pose (a turn from 80 to 100 deg about
    z passes 90 deg), so the path is also checked on a grid of PATH_CHECK_STEP where the points are
    sparser. Pure: safe to call beside a running control loop (it takes no lock and changes nothing)."""
    try:
        trajectory = SampledTrajectory(
            times, positions, rotations, velocities, angular_velocities, accelerations, angular_accelerations
        )
    except ValueError as error:
        raise Rejected(str(error)) from None
    check_poses(platform, trajectory.positions, trajectory.rotations, max_condition, lambda k: f"point {k}")
    times = trajectory.times
    duration = times[-1] - times[0]
    count = min(PATH_CHECK_MAX_SAMPLES, int(np.ceil(duration / PATH_CHECK_STEP)))
    if count >= len(times):  # points as dense as the grid are the check
        grid = np.linspace(times[0], times[-1], count + 1)
        sample = trajectory(grid)
        check_poses(
            platform, sample.position, sample.rotation, max_condition, lambda k: f"the path at t = {grid[k]:.4f} s"
        )
    return trajectory


@njit
def _state_outside(constants, x, low, high, max_speed, max_turn):
    """0 for a measured state the mechanism can have; 1 a leg outside [low, high]; 2 too fast."""
    lengths, rates = np.empty(6), np.empty(6)
    legs_into(constants, x, lengths, rates)
    for i in range(6):
        if not (lengths[i] >= low and lengths[i] <= high):
            return 1
    v, w = x[STATE.velocity], x[STATE.angular_velocity]
    speed = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    turn = np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    if not (speed <= max_speed and turn <= max_turn):
        return 2
    return 0


class Controller:
    """Leg forces for the desired motion at a time, from the measured state (computed torque) or
    without it (feed-forward).

    Before its first trajectory or setpoint, and after a trajectory ends, it holds a pose (the hold
    pose, then the trajectory's last), so the platform never falls for lack of a motion. A new
    trajectory replaces the motion at its start time; a setpoint switches to the setpoint stream.
    When time goes back (a restarted simulation, a looped bag) it holds the pose it was tracking and
    forgets setpoints. ``log(level, message)`` hears what a node would log."""

    def __init__(
        self,
        platform: Platform,
        config: ControllerConfig | None = None,
        hold_position=None,
        hold_rotation=None,
        log: Callable[[str, str], None] = _no_log,
    ):
        self.platform = platform
        self.config = config or ControllerConfig()
        self.log = log
        self.wrench = np.zeros(6)  # known external wrench, feed-forward (set_wrench)
        self._constants = packed_constants(platform)
        self._loads = no_loads()  # layout.LOADS: the known wrench, written in place by set_wrench
        position = platform.home_position if hold_position is None else hold_position
        rotation = np.eye(3) if hold_rotation is None else hold_rotation
        self.hold_pose = (np.array(position, dtype=float), np.array(rotation, dtype=float))
        self.motion: Motion = stationary(*self.hold_pose)
        self.motion_start_ns, self.mode = 0, "hold"
        self.pending: tuple[Motion, int] | None = None
        # ns on the controller's clock when the active trajectory reaches its last point, until that
        # is said (once: a user watching a run learns from it that the motion is over).
        self._completion_ns: int | None = None
        self.setpoints = SetpointEstimator(window=self.config.setpoint_window)
        self.last_time_ns: int | None = None
        self.time_jumped = False  # the last update found time gone back (the caller forgets its measurements)
        self.desired = np.empty(SAMPLE_SIZE)  # packed desired sample of the last update
        self.forces = np.zeros(6)  # N, of the last update that gave a command
        self.used_feedback = False  # whether the last command used a measured state
        self.errors = (0.0, 0.0)  # mm, deg: tracking error at the last update with a measured state
        self.counts = dict(
            commands_published=0,
            trajectories_received=0,
            trajectories_rejected=0,
            setpoints_received=0,
            setpoints_rejected=0,
            states_rejected=0,
            commands_withheld=0,
        )
        self.last_error = ""
        self._error = np.zeros(6)  # x_d (-) x of the last command with feedback, m and rad

    def set_platform(self, platform: Platform) -> None:
        """Go on with other mass properties (a payload grasped or let go) from the next step; the
        geometry must stay the same (ValueError otherwise)."""
        same_geometry(self.platform, platform)
        self.platform, self._constants = platform, packed_constants(platform)

    def set_wrench(self, wrench) -> None:
        """A known external wrench [fx, fy, fz, nx, ny, nz] (N, N*m) at {B}'s origin, base frame, that
        the feed-forward forces leave to it (tau = J^-T (M x'' + C x' + G - w)); ValueError unless six
        finite numbers."""
        wrench = np.array(wrench, dtype=float)
        if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
            raise ValueError(f"wrench: expected 6 finite numbers, got {wrench.ravel().tolist()}")
        self.wrench = wrench
        self._loads[LOADS.base_wrench] = wrench

    # -- desired motion ------------------------------------------------------------------------

    def prepare(
        self,
        times,
        positions,
        rotations,
        velocities=None,
        angular_velocities=None,
        accelerations=None,
        angular_accelerations=None,
    ) -> SampledTrajectory:
        """prepare_trajectory with this controller's platform and limits (may run in another thread)."""
        return prepare_trajectory(
            self.platform,
            times,
            positions,
            rotations,
            velocities,
            angular_velocities,
            accelerations,
            angular_accelerations,
            max_condition=self.config.max_jacobian_condition,
        )

    def set_trajectory(self, trajectory: SampledTrajectory, start_ns: int) -> None:
        """Follow a prepared trajectory from start_ns on (its time 0 there)."""
        self.pending = (trajectory, int(start_ns))
        self.counts["trajectories_received"] += 1

    def refuse(self, kind: str, reason: str) -> None:
        """Count refused input of a kind ("trajectory", "setpoint", "state") and keep the reason."""
        self.counts[
            {"trajectory": "trajectories_rejected", "setpoint": "setpoints_rejected", "state": "states_rejected"}[kind]
        ] += 1
        self.last_error = f"{kind} rejected: {reason}"
        self.log("warning", self.last_error)

    def add_setpoint(self, t_ns: int, position, rotation) -> None:
        """A desired pose at t_ns of a setpoint stream; Rejected (and counted) outside the workspace,
        near a singularity, or not later than the last setpoint."""
        try:
            check_poses(
                self.platform,
                np.asarray(position)[None],
                np.asarray(rotation)[None],
                self.config.max_jacobian_condition,
                lambda k: "the pose",
            )
            self.setpoints.add(t_ns * 1e-9, position, rotation)
        except ValueError as error:
            self.refuse("setpoint", str(error))
            raise Rejected(str(error)) from None
        self.counts["setpoints_received"] += 1
        self.mode, self.pending = "setpoint", None

    @property
    def has_motion(self) -> bool:
        """A trajectory or setpoint has been given (pending or active)."""
        return self.pending is not None or self.mode != "hold"

    # -- measured state ------------------------------------------------------------------------

    def check_state(self, x: np.ndarray) -> None:
        """check_pose and check_twist at once for a packed state (layout.STATE), compiled: what a 1 kHz
        controller does for every state."""
        code = _state_outside(
            self._constants,
            x,
            self.platform.min_leg_length - STATE_LENGTH_MARGIN,
            self.platform.max_leg_length + STATE_LENGTH_MARGIN,
            self.config.max_state_speed,
            self.config.max_state_angular_speed,
        )
        if code == 1:
            self.check_pose(x[STATE.position], x[STATE.rotation].reshape(3, 3))  # refuses with the reason
        elif code == 2:
            self.check_twist(x[STATE.velocity], x[STATE.angular_velocity])

    def check_pose(self, position, rotation) -> None:
        """A measured pose the mechanism can be in: legs within the stroke limits (+-
        STATE_LENGTH_MARGIN); else Rejected (and counted)."""
        legs = inverse_kinematics(self.platform, position, rotation)
        low, high = (
            self.platform.min_leg_length - STATE_LENGTH_MARGIN,
            self.platform.max_leg_length + STATE_LENGTH_MARGIN,
        )
        if not (np.all(legs.lengths >= low) and np.all(legs.lengths <= high)):
            reason = (
                f"measured pose with leg lengths {np.round(legs.lengths, 4).tolist()} m, beyond the stroke limits "
                f"by more than {STATE_LENGTH_MARGIN} m"
            )
            self.refuse("state", reason)
            raise Rejected(reason)

    def check_twist(self, velocity, angular_velocity) -> None:
        """A measured twist no faster than max_state_speed and max_state_angular_speed; else Rejected
        (and counted)."""
        speed, turn = float(np.linalg.norm(velocity)), float(np.linalg.norm(angular_velocity))
        if not (speed <= self.config.max_state_speed and turn <= self.config.max_state_angular_speed):
            reason = (
                f"measured twist of {speed:.4g} m/s, {turn:.4g} rad/s, beyond max_state_speed "
                f"{self.config.max_state_speed:g} m/s or max_state_angular_speed {self.config.max_state_angular_speed:g} rad/s"
            )
            self.refuse("state", reason)
            raise Rejected(reason)

    # -- the command ---------------------------------------------------------------------------

    def _time_jumped_back(self, t_ns: int) -> None:
        self.log(
            "warning",
            f"time jumped back to {t_ns * 1e-9:.3f} s: holding the current desired pose, "
            "forgetting setpoints and measurements",
        )
        assert self.last_time_ns is not None  # a jump back is from the last update's time
        if self.mode != "setpoint":
            self.motion.sample_into((self.last_time_ns - self.motion_start_ns) * 1e-9, self.desired)
            pose = (self.desired[SAMPLE.position].copy(), self.desired[SAMPLE.rotation].reshape(3, 3).copy())
        else:
            pose = self.hold_pose
        self.motion, self.motion_start_ns, self.mode, self.pending = stationary(*pose), 0, "hold", None
        self._completion_ns = None
        self.setpoints.clear()

    def desired_at(self, t_ns: int) -> np.ndarray:
        """The packed desired sample (24,) at t_ns; a pending trajectory whose start has come takes
        over first."""
        if self.pending is not None and t_ns >= self.pending[1]:
            (self.motion, self.motion_start_ns), self.pending, self.mode = self.pending, None, "trajectory"
            end = getattr(self.motion, "end_time", math.inf)  # a motion given as a function may have none
            self._completion_ns = self.motion_start_ns + round(end * 1e9) if math.isfinite(end) else None
        if self._completion_ns is not None and t_ns >= self._completion_ns and self.mode == "trajectory":
            self._completion_ns = None
            self.log("info", f"trajectory complete at t = {t_ns * 1e-9:.3f} s: holding its final pose")
        if self.mode == "setpoint" and len(self.setpoints):
            self.setpoints.sample_into(t_ns * 1e-9, self.desired)
        else:
            self.motion.sample_into((t_ns - self.motion_start_ns) * 1e-9, self.desired)
        return self.desired

    def update(self, t_ns: int, measured: np.ndarray | None = None, measured_ns: int | None = None) -> bool:
        """The command at t_ns into ``forces`` (and the desired sample into ``desired``): True, or
        False when there are no finite forces (counted as commands_withheld; nothing to send).

        ``measured``: the packed state (layout.STATE) measured at measured_ns (default t_ns); used with
        feedback on when not older than state_timeout, else the command is feed-forward."""
        self.time_jumped = self.last_time_ns is not None and t_ns < self.last_time_ns
        if self.time_jumped:
            self._time_jumped_back(t_ns)
            measured = None
        self.last_time_ns = t_ns
        desired = self.desired_at(t_ns)
        config = self.config
        if measured is not None and t_ns - (t_ns if measured_ns is None else measured_ns) > config.state_timeout * 1e9:
            measured = None
        self.used_feedback = config.feedback and measured is not None
        try:
            if self.used_feedback:
                finite = computed_torque_into(
                    self._constants, self._loads, desired, measured, config.kp, config.kd, self.forces, self._error
                )
                e = self._error
                self.errors = (
                    math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) * 1e3,
                    math.degrees(math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])),
                )
            else:
                finite = computed_torque_into(
                    self._constants, self._loads, desired, desired, 0.0, 0.0, self.forces, self._error
                )
        except np.linalg.LinAlgError:  # J singular at the measured state
            finite = False
        if not finite:
            self.counts["commands_withheld"] += 1
            self.last_error = (
                f"no finite forces at t = {t_ns * 1e-9:.6f} s (a singular measured state?); nothing published"
            )
            self.log("error", self.last_error)
            return False
        self.counts["commands_published"] += 1
        return True

    # -- what the diagnostics report -----------------------------------------------------------

    def status(self, feedback_missing: bool, recent_rejections: int) -> tuple[str, str, dict]:
        """(level, message, values) as msg_docs lists them for the inverse-dynamics node."""
        values = dict(
            self.counts,
            mode=self.mode,
            feedback=self.config.feedback,
            last_error=self.last_error,
            position_error_mm=f"{self.errors[0]:.6f}",
            orientation_error_deg=f"{self.errors[1]:.6f}",
        )
        if feedback_missing:
            return "WARN", "no recent measured state: feed-forward only", values
        if recent_rejections:
            return "WARN", self.last_error, values
        return "OK", self.mode, values

    def rejections(self) -> int:
        """Everything refused or withheld so far (the node reports recent ones as WARN)."""
        return sum(
            self.counts[k]
            for k in ("trajectories_rejected", "setpoints_rejected", "states_rejected", "commands_withheld")
        )


class CommandRate:
    """Whether a controller gives the commands due, period by period of its own time (ns): fewer than
    half of them is falling behind. The first period starts with the first command (before it the
    controller waits for its first state or clock, which is not falling behind); time going back
    starts over."""

    def __init__(self) -> None:
        self._start: tuple[int, int] | None = None  # node time (ns) and commands given at the period's start

    def below_half(self, now_ns: int, commands: int, expected_hz: float | None) -> float | None:
        """Close the period at now_ns with ``commands`` given so far: the rate given over it (Hz of the
        controller's time) when below half of ``expected_hz``, else None (also for a period shorter than
        0.5 s, which is dropped)."""
        if commands == 0:
            return None
        start, self._start = self._start, (now_ns, commands)
        if start is None or now_ns < start[0] or not expected_hz:
            return None
        span = (now_ns - start[0]) * 1e-9
        if span < 0.5:
            return None
        given = (commands - start[1]) / span
        return given if given < 0.5 * expected_hz else None
