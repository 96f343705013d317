"""``ros2 run stewart_ros inverse_dynamics``: leg forces for a desired motion by the paper's inverse
dynamics (eq. 22), with computed-torque feedback (topics and parameters: msg_docs/README.md)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros.model.control import computed_torque, pose_error
from stewart_ros.model.integrators import PlatformState
from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition
from stewart_ros.model.trajectories import SampledTrajectory, SetpointEstimator, hold
from stewart_ros.ros import conversions
from stewart_ros.ros.common import (
    COMMAND_QOS,
    LATEST_STATE_QOS,
    NEWEST_QOS,
    STATE_QOS,
    TRAJECTORY_QOS,
    ConfigError,
    Diagnostics,
    Param,
    declare_parameters,
    load_platform_parameter,
    watch_parameters,
    run,
    stamp_to_ns,
)

PARAMETERS = [
    Param("platform_file", "", "platform YAML file; empty = the installed config/paper_platform.yaml"),
    Param("trigger", "timer", "timer: publish at rate; state: once per new state stamp (lockstep)",
          choices=("timer", "state")),
    Param("rate", 1000.0, "Hz, command rate for trigger timer (node clock, sim time aware)", minimum=0.0),
    Param("kp", 2500.0, "1/s^2, proportional gain of the computed-torque law (0 with kd 0: feed-forward only)"),
    Param("kd", 100.0, "1/s, derivative gain"),
    Param("hold_position", [], "m, pose held before the first trajectory; empty = home", length=3),
    Param("hold_orientation", [0.0, 0.0, 0.0, 1.0], "quaternion x, y, z, w of the held pose", length=4),
    Param("setpoint_window", 5, "pose_setpoint samples fitted to estimate velocity and acceleration", minimum=0),
    Param("state_timeout", 0.1, "s: an older measured state is not used (feed-forward fallback)", minimum=0.0),
    Param("wait_for_trajectory", False, "trigger state: answer no state until a trajectory or setpoint has arrived "
          "(a lockstep simulation then starts with the motion, deterministically)"),
    Param("max_jacobian_condition", 500.0, "trajectories through poses with cond(J) above this are rejected "
          "(the paper's motions: 35-39; singular at a 90 deg turn about z)", minimum=1.0),
    Param("base_frame", "base", "frame id of the published desired pose and twist"),
]  # fmt: skip

LIVE_PARAMETERS = {"kp", "kd", "state_timeout", "max_jacobian_condition"}
# A trajectory's path is checked at least this finely (s of trajectory time): the finest control
# period in use here; at most PATH_CHECK_MAX_SAMPLES poses (about 120 ms of checking, for a
# trajectory of 20 s or more given by sparse points).
PATH_CHECK_STEP = 1e-3
PATH_CHECK_MAX_SAMPLES = 20_000

SUMMARY = "Leg forces by inverse dynamics (paper eq. 22) with computed-torque feedback: subscribes " \
          "platform/trajectory, platform/pose_setpoint, platform/pose and platform/twist; publishes leg_forces."


class InverseDynamicsNode(Node):
    def __init__(self, **kwargs):
        super().__init__("inverse_dynamics", **kwargs)
        p = self.params = declare_parameters(self, PARAMETERS)
        if p["kp"] < 0 or p["kd"] < 0:
            raise ConfigError(f"parameters kp, kd: must not be negative, got {p['kp']}, {p['kd']}")
        self.platform = load_platform_parameter(p["platform_file"])
        self.feedback = p["kp"] > 0 or p["kd"] > 0
        position = p["hold_position"] if p["hold_position"].size else self.platform.home_position
        try:
            rotation = conversions.quaternion_xyzw_to_matrix(p["hold_orientation"], "hold_orientation")
        except conversions.MessageError as error:
            raise ConfigError(f"parameter {error}") from None
        self.hold_pose = (np.asarray(position, dtype=float), rotation)
        self.motion, self.motion_start_ns, self.mode = hold(*self.hold_pose), 0, "hold"
        self.pending: tuple[SampledTrajectory, int] | None = None
        self.setpoints = SetpointEstimator(window=p["setpoint_window"])
        self.pose: tuple[int, np.ndarray, np.ndarray] | None = None
        self.twist: tuple[int, np.ndarray, np.ndarray] | None = None
        self.last_answered_ns = -1
        self.last_time_ns = None
        self.counts = dict(commands_published=0, trajectories_received=0, trajectories_rejected=0,
                           setpoints_received=0, setpoints_rejected=0, states_rejected=0,
                           commands_withheld=0)  # fmt: skip
        self.last_error = ""
        self.errors = (0.0, 0.0)
        self._rejected_before = self._recent_rejected = 0

        self.force_publisher = self.create_publisher(Float64MultiArray, "leg_forces", COMMAND_QOS)
        self.desired_pose_publisher = self.create_publisher(PoseStamped, "platform/desired_pose", STATE_QOS)
        self.desired_twist_publisher = self.create_publisher(TwistStamped, "platform/desired_twist", STATE_QOS)
        # Serialized (raw) delivery, decoded by hand: rclpy's message objects for a 1000-point
        # trajectory take ~30 ms of the 1 kHz loop and leave a ~2 MB high-water mark.
        self.create_subscription(MultiDOFJointTrajectory, "platform/trajectory", self.on_trajectory, TRAJECTORY_QOS,
                                 raw=True)  # fmt: skip
        self.create_subscription(PoseStamped, "platform/pose_setpoint", self.on_setpoint, STATE_QOS)
        self.measuring = self.feedback or p["trigger"] == "state"
        if self.measuring:
            # Depth 1: a controller acts on the newest state; a backlog of older ones (a loaded machine)
            # would only make it answer late. trigger state answers each state (lockstep): reliable.
            state_qos = NEWEST_QOS if p["trigger"] == "state" else LATEST_STATE_QOS
            self.create_subscription(PoseStamped, "platform/pose", self.on_pose, state_qos)
            self.create_subscription(TwistStamped, "platform/twist", self.on_twist, state_qos)
        watch_parameters(self, PARAMETERS, LIVE_PARAMETERS, self._apply_parameters)
        if p["trigger"] == "timer":
            self.create_timer(1.0 / p["rate"], self.on_timer)
        self.diagnostics = Diagnostics(self, "controller", self.diagnostic_status)
        self.get_logger().info(
            f"trigger {p['trigger']}, " + (f"computed torque kp {p['kp']:g}, kd {p['kd']:g}" if self.feedback
                                           else "feed-forward only (kp = kd = 0)")  # fmt: skip
        )

    def _apply_parameters(self, changes: dict) -> None:
        kp, kd = changes.get("kp", self.params["kp"]), changes.get("kd", self.params["kd"])
        if kp < 0 or kd < 0:
            raise ConfigError(f"parameters kp, kd: must not be negative, got {kp}, {kd}")
        if (kp > 0 or kd > 0) and not self.measuring:
            raise ConfigError("parameters kp, kd: feedback was off at start-up (no state subscriptions); restart the node")
        self.params.update(changes)
        self.feedback = kp > 0 or kd > 0

    def _now_ns(self) -> int:
        """The node's time: with trigger state, the newest state stamp (the simulation's time, also
        without use_sim_time); otherwise the node clock (sim time with use_sim_time)."""
        if self.params["trigger"] == "state":
            return self.pose[0] if self.pose is not None else 0
        return self.get_clock().now().nanoseconds

    # -- desired motion ----------------------------------------------------------------------

    def on_trajectory(self, message: bytes) -> None:
        try:
            parsed = conversions.trajectory_from_cdr(message)
            trajectory = SampledTrajectory(parsed.times, parsed.positions, parsed.rotations, parsed.velocities,
                                           parsed.angular_velocities, parsed.accelerations,
                                           parsed.angular_accelerations)  # fmt: skip
            self._check_workspace(parsed, trajectory)
        except (conversions.MessageError, ValueError) as error:
            self.counts["trajectories_rejected"] += 1
            self.last_error = f"trajectory rejected: {error}"
            self.get_logger().warning(self.last_error, throttle_duration_sec=1.0)
            self.diagnostics.update()  # a change of level is published at once
            return
        start_ns = parsed.stamp_ns or self._now_ns()
        self.pending = (trajectory, start_ns)
        self.counts["trajectories_received"] += 1
        self.get_logger().info(f"trajectory of {len(parsed.times_ns)} points, {parsed.times[-1]:.3f} s, "
                               f"starting at t = {start_ns * 1e-9:.3f} s")
        self._answer_state()  # a lockstep simulation waiting on us (wait_for_trajectory) goes on now

    def _check_workspace(self, parsed, trajectory: SampledTrajectory) -> None:
        """The whole path within the stroke limits and away from singularities, or ValueError naming
        where. The interpolant between two acceptable points can pass a singular pose (a turn from 80
        to 100 deg about z passes 90 deg), so the path is also checked on a grid of PATH_CHECK_STEP
        where its points are sparser than that."""
        legs = inverse_kinematics(self.platform, parsed.positions, parsed.rotations)
        self._check_legs(legs, lambda k: f"point {k}")
        duration = parsed.times[-1] - parsed.times[0]
        count = min(PATH_CHECK_MAX_SAMPLES, int(np.ceil(duration / PATH_CHECK_STEP)))
        # Points already as dense as the grid (a sampled motion) are the check: a trajectory arrives
        # while the loop runs, and a 1000-point path costs ~6 ms more to check.
        if count >= len(parsed.times):
            times = np.linspace(parsed.times[0], parsed.times[-1], count + 1)
            sample = trajectory(times)
            path_legs = inverse_kinematics(self.platform, sample.position, sample.rotation)
            self._check_legs(path_legs, lambda k: f"the path at t = {times[k]:.4f} s")

    def _check_legs(self, legs, where) -> None:
        low = legs.lengths < self.platform.min_leg_length
        high = legs.lengths > self.platform.max_leg_length
        if np.any(low | high):
            k, leg = np.argwhere(low | high)[0]
            raise ValueError(f"{where(k)}: leg_{leg + 1} length {legs.lengths[k, leg]:.5f} m is outside the stroke "
                             f"limits [{self.platform.min_leg_length}, {self.platform.max_leg_length}]")
        condition = jacobian_condition(jacobian(legs))
        worst = int(np.argmax(condition))
        if not condition[worst] <= self.params["max_jacobian_condition"]:
            raise ValueError(f"{where(worst)}: near a singularity, cond(J) = {condition[worst]:.4g} > "
                             f"{self.params['max_jacobian_condition']:g}")

    def on_setpoint(self, message: PoseStamped) -> None:
        try:
            position, rotation = conversions.pose_to_arrays(message.pose, "pose_setpoint")
            legs = inverse_kinematics(self.platform, position, rotation)
            if np.any(legs.lengths < self.platform.min_leg_length) or np.any(legs.lengths > self.platform.max_leg_length):
                raise conversions.MessageError("the pose leaves the stroke limits")
            if not jacobian_condition(jacobian(legs)) <= self.params["max_jacobian_condition"]:
                raise conversions.MessageError("the pose is near a singularity")
            stamp = stamp_to_ns(message.header.stamp) or self._now_ns()
            self.setpoints.add(stamp * 1e-9, position, rotation)
        except (conversions.MessageError, ValueError) as error:
            self.counts["setpoints_rejected"] += 1
            self.last_error = f"pose_setpoint rejected: {error}"
            self.get_logger().warning(self.last_error, throttle_duration_sec=1.0)
            self.diagnostics.update()  # a change of level is published at once
            return
        self.counts["setpoints_received"] += 1
        self.mode, self.pending = "setpoint", None

    # -- measured state ----------------------------------------------------------------------

    def on_pose(self, message: PoseStamped) -> None:
        try:
            self.pose = (stamp_to_ns(message.header.stamp), *conversions.pose_to_arrays(message.pose))
        except conversions.MessageError as error:
            self._reject_state(error)
            return
        self._answer_state()

    def on_twist(self, message: TwistStamped) -> None:
        try:
            self.twist = (stamp_to_ns(message.header.stamp), *conversions.twist_to_arrays(message.twist))
        except conversions.MessageError as error:
            self._reject_state(error)
            return
        self._answer_state()

    def _reject_state(self, error) -> None:
        self.counts["states_rejected"] += 1
        self.last_error = f"state rejected: {error}"
        self.get_logger().warning(self.last_error, throttle_duration_sec=1.0)
        self.diagnostics.update()  # a change of level is published at once

    def _answer_state(self) -> None:
        """trigger state: one command per state stamp, once both its pose and its twist are here."""
        if self.params["trigger"] != "state" or self.pose is None or self.twist is None:
            return
        stamp = self.pose[0]
        # One answer per stamp: lockstep stays deterministic even when the simulator re-sends a state.
        if self.twist[0] != stamp or stamp == self.last_answered_ns:
            return
        # Reliable delivery holds once matched: before that, an answer could be lost and the loop stall.
        if self.force_publisher.get_subscription_count() == 0:
            return
        if self.params["wait_for_trajectory"] and self.pending is None and self.mode == "hold":
            return
        self.last_answered_ns = stamp
        self.publish_command(stamp)

    def on_timer(self) -> None:
        self.publish_command(self._now_ns())

    # -- the command -------------------------------------------------------------------------

    def _measured_state(self, t_ns: int) -> PlatformState | None:
        if self.pose is None or self.twist is None or self.pose[0] != self.twist[0]:
            return None
        if t_ns - self.pose[0] > self.params["state_timeout"] * 1e9:
            return None
        return PlatformState(self.pose[1], self.pose[2], self.twist[1], self.twist[2])

    def _time_jumped_back(self, t_ns: int) -> None:
        self.get_logger().warning(f"time jumped back to {t_ns * 1e-9:.3f} s: holding the current desired pose, "
                                  "forgetting setpoints and measurements")  # fmt: skip
        sample = self.motion((self.last_time_ns - self.motion_start_ns) * 1e-9) if self.mode != "setpoint" else None
        pose = (sample.position, sample.rotation) if sample is not None else self.hold_pose
        self.motion, self.motion_start_ns, self.mode, self.pending = hold(*pose), 0, "hold", None
        self.setpoints.clear()
        self.pose = self.twist = None
        self.last_answered_ns = -1

    def desired_at(self, t_ns: int):
        if self.pending is not None and t_ns >= self.pending[1]:
            (self.motion, self.motion_start_ns), self.pending, self.mode = self.pending, None, "trajectory"
        if self.mode == "setpoint" and len(self.setpoints):
            return self.setpoints(t_ns * 1e-9)
        return self.motion((t_ns - self.motion_start_ns) * 1e-9)

    def publish_command(self, t_ns: int) -> None:
        if self.last_time_ns is not None and t_ns < self.last_time_ns:
            self._time_jumped_back(t_ns)
        self.last_time_ns = t_ns
        desired = self.desired_at(t_ns)
        measured = self._measured_state(t_ns) if self.feedback else None
        try:
            if self.feedback and measured is not None:
                forces = computed_torque(self.platform, desired, measured, self.params["kp"], self.params["kd"])
                error = pose_error(desired.position, desired.rotation, measured.position, measured.rotation)
                self.errors = (float(np.linalg.norm(error[:3]) * 1e3), float(np.degrees(np.linalg.norm(error[3:]))))
            else:
                forces = computed_torque(self.platform, desired, None, 0.0, 0.0)
        except np.linalg.LinAlgError:
            # A finite state can still overflow the dynamics (a twist of 1e160 m/s) or make J singular.
            forces = np.full(6, np.nan)
        if not np.all(np.isfinite(forces)):
            self.counts["commands_withheld"] += 1
            self.last_error = (f"no finite forces at t = {t_ns * 1e-9:.6f} s (a singular or absurd measured state?); "
                               "nothing published")  # fmt: skip
            self.get_logger().error(self.last_error, throttle_duration_sec=1.0)
            self.diagnostics.update()
            return
        # Serialized here (conversions: ~3 us against ~25 us through an rclpy message).
        self.force_publisher.publish(conversions.leg_forces_cdr(forces))
        base = self.params["base_frame"]
        # Monitoring topics only when someone listens.
        if self.desired_pose_publisher.get_subscription_count():
            self.desired_pose_publisher.publish(conversions.pose_stamped_cdr(desired.position, desired.rotation, t_ns,
                                                                             base))  # fmt: skip
        if self.desired_twist_publisher.get_subscription_count():
            self.desired_twist_publisher.publish(
                conversions.twist_stamped_cdr(desired.velocity, desired.angular_velocity, t_ns, base))
        self.counts["commands_published"] += 1

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        values = dict(self.counts, mode=self.mode, feedback=self.feedback, last_error=self.last_error,
                      position_error_mm=f"{self.errors[0]:.6f}", orientation_error_deg=f"{self.errors[1]:.6f}")
        fallback = self.feedback and self.mode != "hold" and self._measured_state(self._now_ns()) is None
        if fallback:
            return "WARN", "no recent measured state: feed-forward only", values
        rejected = sum(self.counts[k] for k in ("trajectories_rejected", "setpoints_rejected", "states_rejected",
                                                "commands_withheld"))  # fmt: skip
        if full_period:
            self._recent_rejected, self._rejected_before = rejected - self._rejected_before, rejected
        if rejected > self._rejected_before or self._recent_rejected:
            return "WARN", self.last_error, values
        return "OK", self.mode, values


def main(args=None) -> int:
    return run(InverseDynamicsNode, "inverse_dynamics", SUMMARY, PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
