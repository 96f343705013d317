"""``ros2 run stewart_ros simulator``: forward-integrates the platform under the leg forces it receives
and publishes its state (topics and parameters: msg_docs/README.md)."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node

from stewart_ros.model.integrators import (
    INTEGRATORS,
    PaperEulerState,
    PlatformState,
    paper_euler_step,
    rk4_step,
    semi_implicit_euler_step,
)
from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition, leg_rates
from stewart_ros.model.stroke_limits import enforce_stroke_limits
from stewart_ros.ros import conversions
from stewart_ros.ros.common import (
    CLOCK_QOS,
    COMMAND_QOS,
    LATEST_COMMAND_QOS,
    STATE_QOS,
    ConfigError,
    Diagnostics,
    Param,
    declare_parameters,
    join_quietly,
    watch_parameters,
    load_platform_parameter,
    run,
)

PARAMETERS = [
    Param("platform_file", "", "platform YAML file; empty = the installed config/paper_platform.yaml"),
    Param("initial_position", [], "m, platform origin in the base frame; empty = the platform's home", length=3),
    Param("initial_orientation", [0.0, 0.0, 0.0, 1.0], "quaternion x, y, z, w", length=4),
    Param("mode", "realtime", "realtime: paced by the wall clock; lockstep: one control_period per leg_forces message",
          choices=("realtime", "lockstep")),
    Param("physics_step", 0.001, "s, fixed integration step", minimum=0.0),
    Param("integrator", "rk4", "integration scheme", choices=INTEGRATORS),
    Param("control_period", 0.001, "s, simulated time advanced per command in lockstep", minimum=0.0),
    Param("publish_rate", 1000.0, "Hz, state publishing in realtime mode", minimum=0.0),
    Param("real_time_factor", 1.0, "simulated seconds per wall-clock second (realtime mode)", minimum=0.0),
    Param("command_timeout", 0.1, "s of simulated time after which a command is stale (realtime mode)", minimum=0.0),
    Param("timeout_policy", "zero", "forces when the command is stale", choices=("zero", "hold")),
    Param("force_limit_policy", "clamp", "a force beyond the platform's max_force", choices=("clamp", "reject")),
    Param("hold_until_first_command", True, "realtime: keep the platform locked at its initial pose until the "
          "first valid command (simulated time runs)"),
    Param("publish_clock", True, "publish /clock with the simulation time"),
    Param("lockstep_resend_period", 0.2, "s of wall time: lockstep re-sends the state while no command arrives",
          minimum=0.0),
    Param("max_jacobian_condition", 500.0, "cond(J) above this is reported as near a singularity (WARN)",
          minimum=1.0),
    Param("base_frame", "base", "frame id of the base"),
    Param("platform_frame", "platform", "frame id of the platform"),
]  # fmt: skip

# What can change while the simulation runs; the rest needs a restart.
LIVE_PARAMETERS = {"command_timeout", "timeout_policy", "force_limit_policy", "real_time_factor", "publish_rate",
                   "max_jacobian_condition"}

SUMMARY = "Simulates the Stewart platform: subscribes leg_forces, publishes joint_states, platform/pose, " \
          "platform/twist and /clock."


class SimulatorNode(Node):
    def __init__(self, **kwargs):
        super().__init__("simulator", **kwargs)
        p = self.params = declare_parameters(self, PARAMETERS)
        self.platform = load_platform_parameter(p["platform_file"])
        position = p["initial_position"] if p["initial_position"].size else self.platform.home_position
        try:
            rotation = conversions.quaternion_xyzw_to_matrix(p["initial_orientation"], "initial_orientation")
        except conversions.MessageError as error:
            raise ConfigError(f"parameter {error}") from None
        self.initial_state = PlatformState.at_rest(position, rotation)
        lengths = inverse_kinematics(self.platform, position, rotation).lengths
        if np.any(lengths < self.platform.min_leg_length) or np.any(lengths > self.platform.max_leg_length):
            raise ConfigError(f"parameter initial_position/initial_orientation: leg lengths {np.round(lengths, 5).tolist()} m "
                              f"leave the stroke limits [{self.platform.min_leg_length}, {self.platform.max_leg_length}]")
        self.step_ns = round(p["physics_step"] * 1e9)
        self.control_ns = round(p["control_period"] * 1e9)
        self.timeout_ns = round(p["command_timeout"] * 1e9)
        self.step_function = {"rk4": rk4_step, "semi-implicit": semi_implicit_euler_step,
                              "paper-euler": self._paper_euler_step}[p["integrator"]]  # fmt: skip

        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.time_ns = 0
        self.state = self.initial_state
        self.command = np.zeros(6)
        self.command_time_ns: int | None = None
        self.applied = np.zeros(6)
        self.holding = p["mode"] == "realtime" and p["hold_until_first_command"]
        self.fault: str | None = None
        self.last_good_state = self.initial_state
        self.at_min = self.at_max = np.zeros(6, dtype=bool)
        self.stale = False
        self.counts = {"steps": 0, "commands_received": 0, "commands_rejected": 0, "commands_clamped": 0}
        self._recent = {"rejected": 0, "clamped": 0}
        self._last_command_wall = time.monotonic()
        self._last_publish_wall = 0.0
        self._rtf_window = (time.monotonic(), 0)
        self.measured_rtf = 0.0

        self.joint_state_publisher = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self.pose_publisher = self.create_publisher(PoseStamped, "platform/pose", STATE_QOS)
        self.twist_publisher = self.create_publisher(TwistStamped, "platform/twist", STATE_QOS)
        self.clock_publisher = self.create_publisher(Clock, "/clock", CLOCK_QOS) if p["publish_clock"] else None
        # Serialized (raw) delivery, decoded by hand: a flood of commands then costs the physics little.
        # Lockstep needs every command (each advances the simulation); realtime only the newest.
        command_qos = COMMAND_QOS if p["mode"] == "lockstep" else LATEST_COMMAND_QOS
        self.create_subscription(Float64MultiArray, "leg_forces", self.on_leg_forces, command_qos, raw=True)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.diagnostics = Diagnostics(self, "state", self.diagnostic_status)
        watch_parameters(self, PARAMETERS, LIVE_PARAMETERS, self._apply_parameters)

        self._thread = None
        if p["mode"] == "realtime":
            # The physics thread shares the GIL with the executor thread. Python's default switch
            # interval (5 ms) lets a busy executor (a flood of commands) hold it for whole physics steps.
            sys.setswitchinterval(1e-4)
            self._thread = threading.Thread(target=self._realtime_loop, name="physics", daemon=True)
            self._thread.start()
        else:
            self.create_timer(p["lockstep_resend_period"], self._lockstep_resend)
            self.publish_state()
        self.get_logger().info(
            f"{p['mode']} simulation, {p['integrator']} at {p['physics_step'] * 1e3:g} ms, platform "
            f"{p['platform_file'] or 'paper_platform.yaml'}"
        )

    def _apply_parameters(self, changes: dict) -> None:
        with self._lock:
            self.params.update(changes)
            self.timeout_ns = round(self.params["command_timeout"] * 1e9)

    # -- commands ----------------------------------------------------------------------------

    def on_leg_forces(self, message: bytes) -> None:
        try:
            forces = conversions.leg_forces_from_cdr(message)
        except conversions.MessageError as error:
            self._reject(f"leg_forces rejected: {error}")
            return
        limit = self.platform.max_force
        if np.any(np.abs(forces) > limit):
            if self.params["force_limit_policy"] == "reject":
                self._reject(f"leg_forces rejected: |force| {np.abs(forces).max():.6g} N beyond max_force {limit} N")
                return
            forces = np.clip(forces, -limit, limit)
            with self._lock:
                self.counts["commands_clamped"] += 1
                self._recent["clamped"] += 1
            self.get_logger().warning(f"leg_forces clamped to +-{limit} N", throttle_duration_sec=1.0)
            self.diagnostics.update()
        with self._lock:
            self.command = forces
            self.command_time_ns = self.time_ns
            self.counts["commands_received"] += 1
            self.holding = False
            self._last_command_wall = time.monotonic()
            if self.params["mode"] == "lockstep":
                self._advance(self.control_ns)
        if self.params["mode"] == "lockstep":
            self.publish_state()

    def _reject(self, reason: str) -> None:
        with self._lock:
            self.counts["commands_rejected"] += 1
            self._recent["rejected"] += 1
            self.last_rejection = reason
        self.get_logger().warning(reason, throttle_duration_sec=1.0)
        self.diagnostics.update()  # a change of level is published at once

    def _forces_now(self) -> np.ndarray:
        fresh = self.command_time_ns is not None and self.time_ns - self.command_time_ns <= self.timeout_ns
        stale = self.params["mode"] == "realtime" and not fresh
        if stale and not self.stale:
            last = "none yet" if self.command_time_ns is None else f"the last at t = {self.command_time_ns * 1e-9:.6f} s"
            self.get_logger().warning(f"leg_forces stale (older than {self.params['command_timeout']} s; {last}): "
                                      f"{'zero forces' if self.params['timeout_policy'] == 'zero' else 'holding forces'}")
        elif self.stale and not stale:
            self.get_logger().info("leg_forces fresh again")
        self.stale = stale
        if stale and self.params["timeout_policy"] == "zero":
            return np.zeros(6)
        return self.command

    # -- stepping ----------------------------------------------------------------------------

    def _paper_euler_step(self, platform, state, t, dt, forces):
        return paper_euler_step(platform, PaperEulerState.from_state(state), t, dt, forces).to_state()

    def _advance(self, duration_ns: int) -> None:
        """Advance the simulation by duration_ns in physics steps (the last one shortened); lock held."""
        end = self.time_ns + duration_ns
        while self.time_ns < end:
            self._step(min(self.step_ns, end - self.time_ns))

    def _step(self, step_ns: int) -> None:
        t = self.time_ns * 1e-9
        self.time_ns += step_ns
        if self.fault is not None or self.holding:
            self.applied = np.zeros(6) if self.holding else self.applied
            return
        forces = self._forces_now()
        self.applied = forces
        try:
            new_state = self.step_function(self.platform, self.state, t, step_ns * 1e-9, lambda _t: forces)
        except np.linalg.LinAlgError:  # a singular mass matrix or Jacobian: the state left the geometry
            self._set_fault("the dynamics became singular")
            return
        if not new_state.is_finite():
            self._set_fault("the state became non-finite")
            return
        limited = enforce_stroke_limits(self.platform, new_state)
        if not limited.ok or not limited.state.is_finite():
            self._set_fault("forward kinematics failed at the stroke limits (pose outside the workspace)")
            return
        at_limit = limited.at_min | limited.at_max
        if np.any(at_limit & ~(self.at_min | self.at_max)):
            legs = ", ".join(f"leg_{i + 1} ({'min' if limited.at_min[i] else 'max'})" for i in np.flatnonzero(at_limit))
            self.get_logger().warning(f"stroke limit reached: {legs}", throttle_duration_sec=1.0)
        self.at_min, self.at_max = limited.at_min, limited.at_max
        self.state = limited.state
        self.last_good_state = self.state
        self.counts["steps"] += 1

    def _set_fault(self, reason: str) -> None:
        self.fault = f"{reason} at t = {self.time_ns * 1e-9:.6f} s; stopped, call ~/reset"
        self.state = self.last_good_state
        self.get_logger().error(self.fault)

    def _realtime_loop(self) -> None:
        deadline = time.monotonic()
        steps = 0
        while not self._stop.is_set():
            # Read each step: real_time_factor and publish_rate may change at run time.
            period = self.step_ns * 1e-9 / self.params["real_time_factor"]
            publish_every = max(1, round(1.0 / (self.params["publish_rate"] * self.step_ns * 1e-9)))
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            elif delay < -0.05:
                deadline = time.monotonic()  # more than 50 ms behind: drop the debt instead of racing
            with self._lock:
                self._step(self.step_ns)
            steps += 1
            if steps % publish_every == 0:
                try:
                    self.publish_state()
                except Exception:
                    # On SIGINT/SIGTERM rclpy's handler shuts the context down before the node is told
                    # to stop: a publish may then fail, and the loop just ends.
                    if not self.context.ok():
                        return
                    raise

    def _lockstep_resend(self) -> None:
        if time.monotonic() - self._last_command_wall >= self.params["lockstep_resend_period"]:
            self.publish_state()

    # -- output ------------------------------------------------------------------------------

    def publish_state(self) -> None:
        with self._lock:
            state, stamp, applied = self.state, self.time_ns, self.applied.copy()
        base = self.params["base_frame"]
        # Topics nobody listens to are skipped, and the rest go out as bytes packed here (~3 us each,
        # against ~25 us to build a message and have rclpy serialize it): lockstep loops and the
        # realtime physics thread are dominated by such costs.
        if self.clock_publisher is not None and self.clock_publisher.get_subscription_count():
            self.clock_publisher.publish(conversions.clock_cdr(stamp))
        # Pose before twist: a controller that waits for both of one stamp may act on the twist.
        if self.pose_publisher.get_subscription_count():
            self.pose_publisher.publish(conversions.pose_stamped_cdr(state.position, state.rotation, stamp, base))
        if self.twist_publisher.get_subscription_count():
            self.twist_publisher.publish(conversions.twist_stamped_cdr(state.velocity, state.angular_velocity, stamp,
                                                                       base))  # fmt: skip
        if self.joint_state_publisher.get_subscription_count():
            legs = inverse_kinematics(self.platform, state.position, state.rotation)
            rates = leg_rates(legs, state.velocity, state.angular_velocity)
            self.joint_state_publisher.publish(conversions.joint_state_cdr(legs.lengths, rates, applied, stamp))

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        """Level, message and values; full_period: a second has passed since the last publication, so
        the real-time factor and the recent counts are taken over it and started anew."""
        now = time.monotonic()
        with self._lock:
            recent = dict(self._recent)
            if full_period:
                wall0, sim0 = self._rtf_window
                self.measured_rtf = (self.time_ns - sim0) * 1e-9 / max(now - wall0, 1e-9)
                self._rtf_window = (now, self.time_ns)
                self._recent = {"rejected": 0, "clamped": 0}
            state, fault, stale, command_ns = self.state, self.fault, self.stale, self.command_time_ns
            at_limit = [f"leg_{i + 1}" for i in np.flatnonzero(self.at_min | self.at_max)]
            values = dict(self.counts)
        legs = inverse_kinematics(self.platform, state.position, state.rotation)
        condition = float(jacobian_condition(jacobian(legs)))
        values.update(mode=self.params["mode"], sim_time=f"{self.time_ns * 1e-9:.6f}",
                      real_time_factor=f"{self.measured_rtf:.4f}", stale_commands=stale,
                      last_command_time="none" if command_ns is None else f"{command_ns * 1e-9:.9f}",
                      legs_at_limit=" ".join(at_limit) or "none", jacobian_condition=f"{condition:.3f}",
                      holding=self.holding, last_error=fault or getattr(self, "last_rejection", ""))  # fmt: skip
        singular = condition > self.params["max_jacobian_condition"]
        if fault:
            level, message = "ERROR", fault
        elif stale or at_limit or singular or recent["rejected"] or recent["clamped"]:
            reasons = [r for r, on in (("command stale", stale), (f"at stroke limit: {' '.join(at_limit)}", at_limit),
                       (f"near a singularity, cond(J) = {condition:.4g}", singular),
                       (f"{recent['rejected']} commands rejected", recent["rejected"]),
                       (f"{recent['clamped']} commands clamped", recent["clamped"])) if on]  # fmt: skip
            level, message = "WARN", "; ".join(reasons)
        else:
            level, message = "OK", "running"
        return level, message, values

    def on_reset(self, request, response):
        with self._lock:
            self.state = self.last_good_state = self.initial_state
            self.command = np.zeros(6)
            self.command_time_ns = None
            self.fault = None
            self.at_min = self.at_max = np.zeros(6, dtype=bool)
            self.holding = self.params["mode"] == "realtime" and self.params["hold_until_first_command"]
        self.get_logger().info("reset to the initial pose at rest")
        if self.params["mode"] == "lockstep":
            self.publish_state()
        response.success, response.message = True, "reset to the initial pose at rest"
        return response

    def stop(self) -> None:
        self._stop.set()
        join_quietly(self._thread)


def main(args=None) -> int:
    return run(SimulatorNode, "simulator", SUMMARY, PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
