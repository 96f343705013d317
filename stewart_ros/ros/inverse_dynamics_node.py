"""``ros2 run stewart_ros inverse_dynamics``: leg forces for a desired motion by the paper's inverse
dynamics (eq. 22), with computed-torque feedback (topics and parameters: msg_docs/README.md).

The controller itself is stewart_ros.sim.controller.Controller; this node feeds it the motion
(motion_input) and the measured state, and publishes what it answers."""

from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from stewart_ros.model.state import PlatformState
from stewart_ros.node_parameters import INVERSE_DYNAMICS, NodeParameters
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.diagnostics import Diagnostics, matched_publishers
from stewart_ros.ros.motion_input import MotionInput, apply_controller_parameters, make_controller
from stewart_ros.ros.node_logging import node_logger
from stewart_ros.ros.node_main import run
from stewart_ros.ros.parameters import (
    declare_parameters,
    describe_payload,
    load_platform_parameter,
    watch_parameters,
    with_payload,
)
from stewart_ros.ros.stamps import stamp_to_ns
from stewart_ros.ros.topics import ListenedPublisher, contract_subscription, refresh_subscriber_counts
from stewart_ros.ros.viewer_stream import DesiredStream
from stewart_ros.sim.controller import CommandRate, Rejected
from stewart_ros.sim.simulator_core import StepTimes

# The interface is written in stewart_ros.node_parameters.INVERSE_DYNAMICS, with no ROS.
PARAMETERS = INVERSE_DYNAMICS.parameters
LIVE_PARAMETERS = INVERSE_DYNAMICS.live
SUMMARY = INVERSE_DYNAMICS.summary


class InverseDynamicsNode(Node):
    def __init__(self, start: bool = True, **kwargs):
        super().__init__("inverse_dynamics", **kwargs)
        p = self.params = declare_parameters(self, INVERSE_DYNAMICS)
        self.file_platform = load_platform_parameter(p.platform_file)
        self.platform = with_payload(self.file_platform, p.payload)
        self.controller = make_controller(self.platform, p, node_logger(self))
        self.lock = threading.Lock()  # the controller: the trajectory check's thread uses it too
        self._answering = threading.Lock()  # one answer per state stamp, from either thread
        self.pose: tuple[int, np.ndarray, np.ndarray] | None = None  # state_topic pose_twist
        self.twist: tuple[int, np.ndarray, np.ndarray] | None = None
        self.state: tuple[int, np.ndarray] | None = None  # state_topic odom: stamp and packed state
        self.last_answered_ns = -1
        self.newest_stamp_ns = 0  # of the newest measured pose taken: the time with trigger state
        self._state_period_ns = 0  # the smallest step between the stamps of consecutive states seen
        self.command_rate = CommandRate()  # the diagnostics period's commands against those due
        self.clock_problem, self._clock_problem_wall, self._clock_reported = "", 0.0, False
        self.falling_behind, self._behind_reported = None, False
        self.step_times = StepTimes("decode", "compute", "encode", "publish")
        self._step_report = self.step_times.report()
        self._rejected_before = self._recent_rejected = 0

        self.state_messages = cdr.StateMessages(p.base_frame, "platform")
        self.force_publisher = ListenedPublisher(self, Float64MultiArray, "leg_forces")
        self.desired_pose_publisher = ListenedPublisher(self, PoseStamped, "platform/desired_pose")
        self.desired_twist_publisher = ListenedPublisher(self, TwistStamped, "platform/desired_twist")
        self.desired_stream = DesiredStream(self, p.viewer_stream_rate)
        self.motion_input = None
        self.measuring = self.controller.config.feedback or p.trigger == "state"
        watch_parameters(self, lambda: self.params, self._apply_parameters)
        if start:
            self.start()

    def start(self) -> None:
        """Subscribe and start the timer (once the kernels are ready)."""
        p = self.params
        self.motion_input = MotionInput(
            self, self.controller, self.lock, self._now_ns, self._answer_state, p.base_frame
        )
        if self.measuring:
            # The newest state, reliable with trigger state (each is answered), else best effort.
            case = f"trigger: {p.trigger}"
            if p.state_topic == "odom":
                # Raw, decoded here: rclpy's Odometry object with its two covariances costs ~40 us.
                contract_subscription(self, Odometry, "platform/odom", self.on_odometry, case, raw=True)
            else:
                contract_subscription(self, PoseStamped, "platform/pose", self.on_pose, case)
                contract_subscription(self, TwistStamped, "platform/twist", self.on_twist, case)
        if p.trigger == "timer":
            self.create_timer(1.0 / p.rate, self.on_timer)
        self.diagnostics = Diagnostics(self, "controller", self.diagnostic_status)
        feedback = self.controller.config
        self.get_logger().info(
            f"trigger {p.trigger}, "
            + (
                f"computed torque kp {feedback.kp:g}, kd {feedback.kd:g}"
                if feedback.feedback
                else "feed-forward only (kp = kd = 0)"
            )
        )

    def _apply_parameters(self, new: NodeParameters, changed: frozenset[str]) -> None:
        platform = with_payload(self.file_platform, new.payload) if "payload" in changed else None
        with self.lock:
            apply_controller_parameters(self.controller, new, changed, self.measuring)
            self.params = new
            if platform is not None:
                self.platform = platform
                self.controller.set_platform(platform)
        if platform is not None:
            self.get_logger().info(f"the inverse dynamics now with {describe_payload(platform)}")

    def _now_ns(self) -> int:
        """The node's time: with trigger state, the newest state stamp (the simulation's time, also
        without use_sim_time); otherwise the node clock (sim time with use_sim_time)."""
        if self.params.trigger == "state":
            return self.newest_stamp_ns
        return self.get_clock().now().nanoseconds

    # -- measured state ----------------------------------------------------------------------

    def on_pose(self, message: PoseStamped) -> None:
        try:
            position, rotation = conversions.pose_to_arrays(message.pose)
            with self.lock:
                self.controller.check_pose(position, rotation)
        except conversions.MessageError as error:
            self._reject_state(str(error))
            return
        except Rejected:  # counted and logged by the controller
            self.pose = None  # acting on the measurement before it would be acting on a stale one
            self.diagnostics.update()
            return
        self.pose = (stamp_to_ns(message.header.stamp), position, rotation)
        self._took_state(self.pose[0])
        self._answer_state()

    def on_twist(self, message: TwistStamped) -> None:
        try:
            linear, angular = conversions.twist_to_arrays(message.twist)
            with self.lock:
                self.controller.check_twist(linear, angular)
        except conversions.MessageError as error:
            self._reject_state(str(error))
            return
        except Rejected:
            self.twist = None
            self.diagnostics.update()
            return
        self.twist = (stamp_to_ns(message.header.stamp), linear, angular)
        self._answer_state()

    def on_odometry(self, data: bytes) -> None:
        started = time.perf_counter()
        try:
            stamp, frame_id, state = cdr.odometry_state_from_cdr(data)
            if frame_id not in ("", self.params.base_frame):
                raise conversions.MessageError(
                    f"odometry frame_id {frame_id!r}: the state is given in {self.params.base_frame!r}"
                )
            with self.lock:
                self.controller.check_state(state)
        except conversions.MessageError as error:
            self._reject_state(str(error))
            return
        except Rejected:
            self.state = None
            self.diagnostics.update()
            return
        self.state = (stamp, state)
        self._took_state(stamp)
        self.step_times.add("decode", time.perf_counter() - started)
        self._answer_state()

    def _took_state(self, stamp_ns: int) -> None:
        step = stamp_ns - self.newest_stamp_ns
        if step > 0 and (not self._state_period_ns or step < self._state_period_ns):
            self._state_period_ns = step
        self.newest_stamp_ns = stamp_ns

    def _reject_state(self, reason: str) -> None:
        self.pose = self.twist = self.state = None
        with self.lock:
            self.controller.refuse("state", reason)
        self.diagnostics.update()  # a change of level is published at once

    def _measured(self) -> tuple[np.ndarray, int] | None:
        """The packed measured state and its stamp: the newest odometry, or a pose and a twist of one
        stamp."""
        if self.state is not None:
            return self.state[1], self.state[0]
        pose, twist = self.pose, self.twist
        if pose is None or twist is None or pose[0] != twist[0]:
            return None
        return PlatformState(pose[1], pose[2], twist[1], twist[2]).packed(), pose[0]

    def _newest_stamp(self) -> int | None:
        """The stamp of the newest complete measured state, or None."""
        if self.state is not None:
            return self.state[0]
        if self.pose is None or self.twist is None or self.pose[0] != self.twist[0]:
            return None
        return self.pose[0]

    def _answer_state(self) -> None:
        """trigger state: one command per state stamp, once both its pose and its twist are here
        (also when a motion has just been accepted: a lockstep simulation may be waiting for it)."""
        if self.params.trigger != "state":
            return
        with self._answering:
            self._answer_newest_state()

    def _answer_newest_state(self) -> None:
        stamp = self._newest_stamp()
        # One answer per stamp: lockstep stays deterministic even when the simulator re-sends a state.
        if stamp is None or stamp == self.last_answered_ns:
            return
        # Reliable delivery holds once matched: before that, an answer could be lost and the loop stall.
        if not self.force_publisher.subscribers:
            return
        if self.params.wait_for_trajectory and not self.controller.has_motion:
            return
        self.last_answered_ns = stamp
        self.publish_command(stamp)

    def on_timer(self) -> None:
        self.publish_command(self._now_ns())

    # -- the command -------------------------------------------------------------------------

    def publish_command(self, t_ns: int) -> None:
        measured = self._measured() if self.controller.config.feedback else None
        if measured is not None:
            self._check_clock(t_ns, measured[1])
        started = time.perf_counter()
        with self.lock:
            answered = self.controller.update(t_ns, *(measured or (None, None)))
            self.step_times.add("compute", time.perf_counter() - started)
            self.step_times.steps += 1
            if self.controller.time_jumped:  # the measurements belong to the old timeline
                self.pose = self.twist = self.state = None
                self.last_answered_ns = -1
                self.newest_stamp_ns = t_ns
            if not answered:
                self.diagnostics.update()
                return
            forces, desired = self.controller.forces.copy(), self.controller.desired.copy()
        # Serialized here (conversions: ~3 us against ~25 us through an rclpy message).
        encoding = time.perf_counter()
        outgoing = [(self.force_publisher, cdr.leg_forces_cdr(forces))]
        # Monitoring topics only when someone listens.
        if self.desired_pose_publisher.subscribers:
            outgoing.append((self.desired_pose_publisher, self.state_messages.pose(desired, t_ns)))
        if self.desired_twist_publisher.subscribers:
            outgoing.append((self.desired_twist_publisher, self.state_messages.twist(desired, t_ns)))
        self.desired_stream.pack(outgoing, self.state_messages, desired, t_ns)
        publishing = time.perf_counter()
        for publisher, message in outgoing:
            publisher.publish(message)
        self.step_times.add("encode", publishing - encoding)
        self.step_times.add("publish", time.perf_counter() - publishing)

    # -- saying what is wrong, once ----------------------------------------------------------------

    def _check_clock(self, t_ns: int, measured_ns: int) -> None:
        """The node's clock and the state's stamps far apart: it cannot use the measurement (older than
        state_timeout) and drives the platform by feed-forward, which does not hold it."""
        apart = (t_ns - measured_ns) * 1e-9
        if abs(apart) <= max(1.0, 10 * self.controller.config.state_timeout):
            return
        self.clock_problem = (
            f"the measured state is stamped {measured_ns * 1e-9:.3f} s, {apart:.1f} s from this node's "
            f"clock ({t_ns * 1e-9:.3f} s), so it is never used and the platform is not held: the "
            "simulator stamps with simulation time; start this node with use_sim_time:=true, or "
            "with trigger:=state"
        )
        self._clock_problem_wall = time.monotonic()
        if not self._clock_reported:
            self._clock_reported = True
            self.get_logger().error(self.clock_problem)
            self.diagnostics.update()

    def _falling_behind(self, now_ns: int, commands: int) -> str | None:
        """Over the last period (node time): fewer than half the commands it should give, at the
        timer's rate or one per state (the states' own period)."""
        expected = (
            self.params.rate
            if self.params.trigger == "timer"
            else (1e9 / self._state_period_ns if self._state_period_ns else None)
        )
        given = self.command_rate.below_half(now_ns, commands, expected)
        if given is None:
            return None
        return (
            f"commands at {given:.0f} Hz of simulation time where {expected:.0f} Hz are due: this controller falls "
            "behind (a loaded machine, or a 1 kHz loop over DDS it cannot keep); lower the simulator's "
            "publish_rate, run the controller inside the simulator (controller:=computed_torque), or use "
            "mode:=lockstep"
        )

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        if full_period:
            refresh_subscriber_counts(self)
        with self.lock:
            controller = self.controller
            measured = self._measured()
            now_ns = self._now_ns()
            stale = measured is None or now_ns - measured[1] > controller.config.state_timeout * 1e9
            missing = controller.config.feedback and controller.mode != "hold" and stale
            rejected = controller.rejections()
            if full_period:
                self._recent_rejected, self._rejected_before = rejected - self._rejected_before, rejected
                behind = self._falling_behind(now_ns, controller.counts["commands_published"])
                if behind and not self._behind_reported:
                    self._behind_reported = True
                    self.get_logger().error(behind)
                self.falling_behind = behind
                self._step_report = self.step_times.report()
            recent = rejected > self._rejected_before or self._recent_rejected
            level, message, values = controller.status(missing, recent)
            values.update(self._step_report)
        # Matched on the publishing side (the graph shows a subscription before this has matched it).
        values.update(
            {
                f"subscribers {p.topic}": p.subscribers
                for p in (
                    self.force_publisher,
                    self.desired_pose_publisher,
                    self.desired_twist_publisher,
                    *self.desired_stream.publishers,
                )
            }
        )
        values.update(matched_publishers(self))
        if self.clock_problem and time.monotonic() - self._clock_problem_wall < 2.0:
            return "ERROR", self.clock_problem, values
        if self.falling_behind:
            return "ERROR", self.falling_behind, values
        return level, message, values

    def stop(self) -> None:
        if self.motion_input is not None:
            self.motion_input.stop()


def warm_up() -> float:
    from stewart_ros.sim.warmup import compile_kernels

    return compile_kernels(integrators=()) + cdr.warm_up_decoders()


def main(args=None) -> int:
    return run(
        InverseDynamicsNode, INVERSE_DYNAMICS.name, SUMMARY, PARAMETERS, args, warm_up=warm_up, executor="events"
    )


if __name__ == "__main__":
    raise SystemExit(main())
