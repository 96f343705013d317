"""``ros2 run stewart_ros simulator``: forward-integrates the platform under the leg forces it receives
and publishes its state (topics and parameters: msg_docs/README.md).

The simulation itself is stewart_ros.sim.simulation.Simulation. With ``controller: computed_torque``
the simulator also runs the inverse-dynamics node's controller itself (stewart_ros.sim.closed_loop),
by a function call every control period, as gz_ros2_control runs controllers inside Gazebo."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from stewart_ros.model.integrators import PlatformState
from stewart_ros.model.layout import SAMPLE
from stewart_ros.node_parameters import (
    CONTROLLER_LIVE_PARAMETERS,
    SIMULATOR_LIVE_PARAMETERS,
    SIMULATOR_PARAMETERS,
    plant_config,
)
from stewart_ros.ros import conversions
from stewart_ros.ros.diagnostics import Diagnostics, StepTimes, matched_publishers
from stewart_ros.ros.inverse_dynamics_node import node_logger
from stewart_ros.ros.motion_input import MotionInput, apply_controller_parameters, make_controller
from stewart_ros.ros.node_main import join_quietly, run
from stewart_ros.ros.parameters import (
    ConfigError,
    declare_parameters,
    describe_payload,
    load_platform_parameter,
    watch_parameters,
    with_payload,
)
from stewart_ros.ros.topics import BEST_EFFORT_COMMAND_QOS, COMMAND_QOS, ListenedPublisher
from stewart_ros.ros.viewer_stream import DesiredStream, StateStream
from stewart_ros.ros.viewer_topics import Snapshot, ViewerTopics
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.simulation import CommandRejected, Simulation, SimulationConfig

PARAMETERS = SIMULATOR_PARAMETERS  # written in stewart_ros.node_parameters, with no ROS (the sweeps read it)
LIVE_PARAMETERS = SIMULATOR_LIVE_PARAMETERS

# s of wall time a lockstep batch of in-process control steps runs before the executor's other work.
LOCKSTEP_BATCH_S = 0.005

SUMMARY = "Simulates the Stewart platform: subscribes leg_forces (or runs the computed-torque controller itself), " \
          "publishes joint_states, platform/odom, platform/pose, platform/twist and /clock."


class SimulatorNode(Node):
    def __init__(self, start: bool = True, **kwargs):
        super().__init__("simulator", **kwargs)
        p = self.params = declare_parameters(self, PARAMETERS, LIVE_PARAMETERS)
        self.file_platform = load_platform_parameter(p["platform_file"])
        self.platform = with_payload(self.file_platform, p["payload"])
        position = p["initial_position"] if p["initial_position"].size else self.platform.home_position
        try:
            rotation = conversions.quaternion_xyzw_to_matrix(p["initial_orientation"], "initial_orientation")
        except conversions.MessageError as error:
            raise ConfigError(f"parameter {error}") from None
        self.realtime, self.in_process = p["mode"] == "realtime", p["controller"] == "computed_torque"
        log = node_logger(self)
        try:
            config = self._simulation_config(p)
        except ValueError as error:
            raise ConfigError(f"parameters actuator_* / joint_* / sensor_*: {error}") from None
        try:
            self.simulation = Simulation(self.platform, config, PlatformState.at_rest(position, rotation), log=log)
        except ValueError as error:
            raise ConfigError(f"parameter initial_position/initial_orientation: {error}") from None
        self.control_ns = round(p["control_period"] * 1e9)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._recent = {"rejected": 0, "clamped": 0}
        self._last_command_wall = time.monotonic()
        self._rtf_window = (time.monotonic(), 0)
        self.measured_rtf = 0.0
        self.step_times = StepTimes("decode", "compute", "encode", "publish")
        self._step_report = self.step_times.report()

        self.state_messages = conversions.StateMessages(p["base_frame"], p["platform_frame"])
        self.odometry_publisher = ListenedPublisher(self, Odometry, "platform/odom")
        self.joint_state_publisher = ListenedPublisher(self, JointState, "joint_states")
        self.pose_publisher = ListenedPublisher(self, PoseStamped, "platform/pose")
        self.twist_publisher = ListenedPublisher(self, TwistStamped, "platform/twist")
        self.clock_publisher = ListenedPublisher(self, Clock, "/clock") if p["publish_clock"] else None
        # The true state beside the measured one (published with a sensor model only).
        self.truth_publishers = (ListenedPublisher(self, JointState, "ground_truth/joint_states"),
                                 ListenedPublisher(self, Odometry, "ground_truth/platform/odom"),
                                 ListenedPublisher(self, PoseStamped, "ground_truth/platform/pose"),
                                 ListenedPublisher(self, TwistStamped, "ground_truth/platform/twist"))  # fmt: skip
        self.viewer_stream = StateStream(self, p["viewer_stream_rate"])
        self.loop = self.motion_input = None
        if self.in_process:
            self.controller = make_controller(self.platform, p, log)
            self.loop = ClosedLoop(self.simulation, self.controller, self.control_ns)
            self.force_publisher = ListenedPublisher(self, Float64MultiArray, "leg_forces")
            self.desired_pose_publisher = ListenedPublisher(self, PoseStamped, "platform/desired_pose")
            self.desired_twist_publisher = ListenedPublisher(self, TwistStamped, "platform/desired_twist")
            self.desired_stream = DesiredStream(self, p["viewer_stream_rate"])
        self.viewer_topics = ViewerTopics(self, self.platform, p["base_frame"], p["platform_frame"], p["viewer_rate"],
                                          self._snapshot, self._desired_pose if self.in_process else None)  # fmt: skip
        self._thread = None
        self._switch_interval = None
        watch_parameters(self, PARAMETERS, LIVE_PARAMETERS, self._apply_parameters)
        if start:
            self.start()

    def start(self) -> None:
        """Subscribe, offer ~/reset and start the loop (once the kernels are ready)."""
        p = self.params
        if self.in_process:
            self.motion_input = MotionInput(self, self.controller, self._lock, lambda: self.simulation.time_ns,
                                            lambda: None, p["base_frame"])  # fmt: skip
        else:
            # Serialized (raw) delivery, decoded by hand: a flood of commands then costs the physics
            # little. Lockstep needs every command (each advances the simulation); realtime the newest.
            command_qos = BEST_EFFORT_COMMAND_QOS if self.realtime else COMMAND_QOS
            self.create_subscription(Float64MultiArray, "leg_forces", self.on_leg_forces, command_qos, raw=True)
        # Default QoS (reliable, depth 10): what `ros2 topic pub` and a user's node offer.
        self.create_subscription(WrenchStamped, "platform/wrench", self.on_wrench, 10)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.diagnostics = Diagnostics(self, "state", self.diagnostic_status)
        if self.realtime:
            # The loop thread shares the interpreter with the executor thread. Python's default switch
            # interval (5 ms) lets a busy executor (a flood of commands) hold it for whole steps.
            # Set for the process while the loop runs, and given back by stop().
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(1e-4)
            self._thread = threading.Thread(target=self._realtime_loop, name="physics", daemon=True)
            self._thread.start()
        elif self.in_process:
            # Stepped in the executor, a batch at a time (a timer that is always due): between batches
            # it serves the trajectory, the setpoints, ~/reset and the diagnostics, which a loop thread
            # of its own would starve. While the loop waits (for a first motion, or a reset after a
            # fault) the batch timer is off and a slow one looks whether to go on.
            self.publish_state()
            self._batch = self.create_timer(0.0, self._lockstep_batch)
            self._resume = self.create_timer(0.01, self._lockstep_resume)
        else:
            self.create_timer(p["lockstep_resend_period"], self._lockstep_resend)
            self.publish_state()
        self.get_logger().info(
            f"{p['mode']} simulation, {p['integrator']} at {p['physics_step'] * 1e3:g} ms, "
            f"{'computed-torque controller in process' if self.in_process else 'external controller'}, "
            f"platform {p['platform_file'] or 'paper_platform.yaml'}, {describe_payload(self.platform)}"
        )

    def _simulation_config(self, p: dict) -> SimulationConfig:
        return SimulationConfig(physics_step=p["physics_step"], integrator=p["integrator"],
                                command_timeout=p["command_timeout"], timeout_policy=p["timeout_policy"],
                                commands_expire=p["mode"] == "realtime", force_limit_policy=p["force_limit_policy"],
                                hold_until_first_command=p["hold_until_first_command"],
                                wrench_timeout=p["wrench_timeout"], **plant_config(p))  # fmt: skip

    def _apply_parameters(self, changes: dict) -> None:
        platform = with_payload(self.file_platform, changes["payload"]) if "payload" in changes else None
        with self._lock:
            controller_changes = {k: v for k, v in changes.items() if k in CONTROLLER_LIVE_PARAMETERS}
            if self.in_process and controller_changes:
                apply_controller_parameters(self.controller, self.params, controller_changes, measuring=True)
            self.params.update(changes)
            self.simulation.config = self._simulation_config(self.params)
            if platform is not None:
                self.platform = platform
                self.simulation.set_platform(platform)
                if self.in_process:
                    self.controller.set_platform(platform)
        if platform is not None:
            self.get_logger().info(f"from t = {self.simulation.time_ns * 1e-9:.3f} s: {describe_payload(platform)}")

    # -- commands ----------------------------------------------------------------------------

    def on_leg_forces(self, message: bytes) -> None:
        started = time.perf_counter()
        try:
            forces = conversions.leg_forces_from_cdr(message)
        except conversions.MessageError as error:
            with self._lock:
                self.simulation.reject(f"leg_forces rejected: {error}")
            self._rejected(f"leg_forces rejected: {error}")
            return
        decoded = time.perf_counter()
        with self._lock:
            try:
                clamped = self.simulation.set_command(forces)
            except CommandRejected as error:
                rejected = self.simulation.last_rejection = f"leg_forces rejected: {error}"
            else:
                rejected = None
                self._last_command_wall = time.monotonic()
                if not self.realtime:
                    self.simulation.advance(self.control_ns)
            self.step_times.add("decode", decoded - started)
            self.step_times.add("compute", time.perf_counter() - decoded)
            self.step_times.steps += 1
        if rejected:
            self._rejected(rejected)
            return
        if clamped:
            with self._lock:
                self._recent["clamped"] += 1
            self.get_logger().warning(f"leg_forces clamped to +-{self.platform.max_force} N", throttle_duration_sec=1.0)
            self.diagnostics.update()
        if not self.realtime:
            self.publish_state()

    def on_wrench(self, message: WrenchStamped) -> None:
        """An external wrench at the platform frame's origin, in the frame its header names (the base
        frame, or empty for it; or the platform frame), from the next step on."""
        frames = {"": "base", self.params["base_frame"]: "base", self.params["platform_frame"]: "platform"}
        f, n = message.wrench.force, message.wrench.torque
        frame_id = message.header.frame_id
        with self._lock:
            try:
                if frame_id not in frames:
                    reason = (f"frame_id {frame_id!r}: expected {self.params['base_frame']!r} or "
                              f"{self.params['platform_frame']!r}")  # fmt: skip
                    self.simulation.reject_wrench(reason)
                    raise ValueError(reason)
                self.simulation.set_wrench([f.x, f.y, f.z, n.x, n.y, n.z], frames[frame_id])
            except ValueError as error:
                rejected = f"platform/wrench rejected: {error}"
            else:
                rejected = None
        if rejected:  # counted in wrenches_rejected; the last one stays
            self.get_logger().warning(rejected, throttle_duration_sec=1.0)

    def _rejected(self, reason: str) -> None:
        with self._lock:
            self._recent["rejected"] += 1
        self.get_logger().warning(reason, throttle_duration_sec=1.0)
        self.diagnostics.update()  # a change of level is published at once

    # -- the loops ---------------------------------------------------------------------------

    def _control_step(self) -> None:
        """One control period of the in-process loop: command, publish it, advance; lock held."""
        loop = self.loop
        t_ns = self.simulation.time_ns
        started = time.perf_counter()
        loop.command()
        self.simulation.advance(self.control_ns)
        self.step_times.add("compute", time.perf_counter() - started)
        self.step_times.steps += 1
        if loop.commanded:
            self._publish_command(t_ns)

    def _realtime_loop(self) -> None:
        deadline = time.monotonic()
        steps = 0
        while not self._stop.is_set():
            # Read each step: real_time_factor and publish_rate may change at run time.
            step_ns = self.control_ns if self.in_process else round(self.params["physics_step"] * 1e9)
            period = step_ns * 1e-9 / self.params["real_time_factor"]
            publish_every = max(1, round(1.0 / (self.params["publish_rate"] * step_ns * 1e-9)))
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0.01:
                self._stop.wait(delay)
            elif delay > 0:
                # Wakes ~15 us of CPU cheaper than Event.wait, 1000 times a second; stop() is
                # still seen within the step.
                time.sleep(delay)
            elif delay < -0.05:
                deadline = time.monotonic()  # more than 50 ms behind: drop the debt instead of racing
            with self._lock:
                if self.in_process:
                    self._control_step()
                else:
                    self.simulation.step(step_ns)
            steps += 1
            if steps % publish_every == 0 and not self._publish_from_loop():
                return

    def _lockstep_ready(self) -> bool:
        waiting = self.params["wait_for_trajectory"] and not self.controller.has_motion
        return not waiting and self.simulation.fault is None

    def _lockstep_batch(self) -> None:
        """controller computed_torque in lockstep: steps as fast as they go, every state published,
        for LOCKSTEP_BATCH_S of wall time; then the executor's other work, then the next batch."""
        end = time.monotonic() + LOCKSTEP_BATCH_S
        while not self._stop.is_set():
            with self._lock:
                ready = self._lockstep_ready()
                if ready:
                    self._control_step()
            if not ready:  # waiting for the first motion, or stopped on a fault until ~/reset
                self._batch.cancel()
                self._last_command_wall = 0.0  # re-send the state at once
                return
            if not self._publish_from_loop() or time.monotonic() > end:
                return

    def _lockstep_resume(self) -> None:
        """While the batches wait: go on once ready, and meanwhile re-send the state every
        lockstep_resend_period (a subscriber that joins now still sees where the platform is)."""
        if not self._batch.is_canceled():
            return
        with self._lock:
            ready = self._lockstep_ready()
        if ready:
            self._batch.reset()
        elif time.monotonic() - self._last_command_wall >= self.params["lockstep_resend_period"]:
            self._last_command_wall = time.monotonic()
            self.publish_state()

    def _publish_from_loop(self) -> bool:
        try:
            self.publish_state()
        except Exception:
            # On SIGINT/SIGTERM the context may be shut down before the node is told to stop: a
            # publish may then fail, and the loop just ends.
            if not self.context.ok():
                return False
            raise
        return True

    def _lockstep_resend(self) -> None:
        """While no command comes: re-send the state. Before the first command, with the platform held
        and a controller present that listens to /clock, also advance one control period: a
        controller driven by a timer on simulation time has its first tick one period after its
        clock's start, and would otherwise wait for a /clock that never comes."""
        if time.monotonic() - self._last_command_wall < self.params["lockstep_resend_period"]:
            return
        with self._lock:
            waiting = self.simulation.holding and self.simulation.command_time_ns is None
        if waiting and self.clock_publisher is not None and self.clock_publisher.subscribers and self._sim_time_controller():
            with self._lock:
                self.simulation.advance(self.control_ns)
        self._last_command_wall = time.monotonic()
        self.publish_state()

    def _sim_time_controller(self) -> bool:
        """A node that publishes leg_forces and listens to /clock: a controller on simulation time."""
        commanders = {(i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(
            self.resolve_topic_name("leg_forces"))}  # fmt: skip
        listeners = {(i.node_namespace, i.node_name) for i in self.get_subscriptions_info_by_topic("/clock")}
        return bool(commanders & listeners)

    # -- output ------------------------------------------------------------------------------

    def publish_state(self) -> None:
        # Topics nobody listens to are skipped, and the rest go out as bytes packed here (~3 us each,
        # against ~25 us to build a message and have rclpy serialize it): lockstep loops and the
        # realtime physics thread are dominated by such costs. Packed under the lock, published
        # after it: a publish takes 15-35 us.
        outgoing = []
        started = time.perf_counter()
        with self._lock:
            simulation = self.simulation
            x, stamp = simulation.measured_state, simulation.time_ns
            messages = self.state_messages
            if self.odometry_publisher.subscribers:  # the controllers' state: pose and twist in one message
                outgoing.append((self.odometry_publisher, messages.odometry(x, stamp)))
            # Pose before twist: a controller that waits for both of one stamp may act on the twist.
            if self.pose_publisher.subscribers:
                outgoing.append((self.pose_publisher, messages.pose(x, stamp)))
            if self.twist_publisher.subscribers:
                outgoing.append((self.twist_publisher, messages.twist(x, stamp)))
            if self.joint_state_publisher.subscribers:
                outgoing.append((self.joint_state_publisher, conversions.joint_state_cdr(
                    simulation.measured_leg_lengths, simulation.measured_leg_rates, simulation.applied, stamp)))
            if simulation.sensors is not None:
                self._truth(outgoing, stamp)
            self.viewer_stream.pack(outgoing, messages, x, stamp, simulation.measured_leg_lengths,
                                    simulation.measured_leg_rates, simulation.applied, simulation.step_start_ns,
                                    simulation.step_command)
            # The state of a step before its time: a timer-driven controller on sim time that wakes
            # at the tick finds the state of that tick (in lockstep the command then advances it).
            if self.clock_publisher is not None and self.clock_publisher.subscribers:
                outgoing.append((self.clock_publisher, conversions.clock_cdr(stamp)))
        packed = time.perf_counter()
        for publisher, data in outgoing:
            publisher.publish(data)
        with self._lock:
            self.step_times.add("encode", packed - started)
            self.step_times.add("publish", time.perf_counter() - packed)

    def _truth(self, outgoing: list, stamp: int) -> None:
        """The true state's messages, for the ground_truth/ topics that have subscribers; lock held."""
        simulation, messages = self.simulation, self.state_messages
        x = simulation.packed_state
        joints, odometry, pose, twist = self.truth_publishers
        if joints.subscribers:
            outgoing.append((joints, conversions.joint_state_cdr(simulation.leg_lengths, simulation.leg_rates,
                                                                 simulation.applied, stamp)))  # fmt: skip
        for publisher, encode in ((odometry, messages.odometry), (pose, messages.pose), (twist, messages.twist)):
            if publisher.subscribers:
                outgoing.append((publisher, encode(x, stamp)))

    def _snapshot(self) -> Snapshot:
        with self._lock:
            simulation = self.simulation
            return Snapshot(simulation.time_ns, simulation.packed_state.copy(), np.array(simulation.applied, dtype=float),
                            simulation.at_min | simulation.at_max)  # fmt: skip

    def _desired_pose(self) -> tuple | None:
        """The in-process controller's desired pose of its last command, or None before the first."""
        with self._lock:
            if not self.loop.commanded:
                return None
            desired = self.controller.desired
            return desired[SAMPLE.position].copy(), desired[SAMPLE.rotation].reshape(3, 3).copy()

    def _publish_command(self, t_ns: int) -> None:
        """The in-process controller's command and desired motion at t_ns, as the inverse-dynamics
        node publishes them; lock held."""
        if self.force_publisher.subscribers:
            self.force_publisher.publish(conversions.leg_forces_cdr(self.loop.forces))
        desired = self.controller.desired
        if self.desired_pose_publisher.subscribers:
            self.desired_pose_publisher.publish(self.state_messages.pose(desired, t_ns))
        if self.desired_twist_publisher.subscribers:
            self.desired_twist_publisher.publish(self.state_messages.twist(desired, t_ns))
        outgoing = []
        self.desired_stream.pack(outgoing, self.state_messages, desired, t_ns)
        for publisher, data in outgoing:
            publisher.publish(data)

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        """Level, message and values; full_period: a second has passed since the last publication, so
        the real-time factor and the recent counts are taken over it and started anew."""
        now = time.monotonic()
        with self._lock:
            simulation = self.simulation
            recent = dict(self._recent)
            if full_period:
                wall0, sim0 = self._rtf_window
                self.measured_rtf = (simulation.time_ns - sim0) * 1e-9 / max(now - wall0, 1e-9)
                self._rtf_window = (now, simulation.time_ns)
                self._recent = {"rejected": 0, "clamped": 0}
                self._step_report = self.step_times.report()
            level, message, values = simulation.status(self.params["max_jacobian_condition"], recent["rejected"],
                                                       recent["clamped"])  # fmt: skip
            if self.in_process:
                values.update({f"controller_{k}": v for k, v in self.controller.counts.items()},
                              controller_mode=self.controller.mode,
                              position_error_mm=f"{self.controller.errors[0]:.6f}",
                              orientation_error_deg=f"{self.controller.errors[1]:.6f}")  # fmt: skip
        values = dict(mode=self.params["mode"], controller=self.params["controller"],
                      real_time_factor=f"{self.measured_rtf:.4f}", **values, **self._step_report,
                      **matched_publishers(self))  # fmt: skip
        return level, message, values

    def on_reset(self, request, response):
        with self._lock:
            self.simulation.reset()
        if not self.realtime and not self.in_process:
            self.publish_state()
        response.success, response.message = True, "reset to the initial pose at rest"
        return response

    def stop(self) -> None:
        self._stop.set()
        join_quietly(self._thread)
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        if self.motion_input is not None:
            self.motion_input.stop()


def executor_for(node: SimulatorNode) -> str:
    """The EventsExecutor costs several times less per callback, which the per-step callbacks of the
    two-node loop and the realtime loop's setpoints need. The in-process lockstep loop has one callback
    per batch of steps, a timer that is always due, with which the EventsExecutor runs no other timer
    (diagnostics, viewer topics) for seconds; the SingleThreadedExecutor takes turns."""
    return "single" if node.in_process and not node.realtime else "events"


def warm_up() -> float:
    from stewart_ros.sim.warmup import compile_kernels

    return compile_kernels() + conversions.warm_up_decoders()


def main(args=None) -> int:
    return run(SimulatorNode, "simulator", SUMMARY, PARAMETERS, args, warm_up=warm_up, executor=executor_for,
               live=LIVE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
