"""``ros2 run stewart_ros simulator``: forward-integrates the platform under the leg forces it receives
and publishes its state (topics and parameters: msg_docs/README.md).

The simulation itself is stewart_ros.sim.simulation.Simulation. With ``controller: computed_torque``
the simulator also runs the inverse-dynamics node's controller itself (stewart_ros.sim.closed_loop),
by a function call every control period, as gz_ros2_control runs controllers inside Gazebo."""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from stewart_ros.model.layout import SAMPLE
from stewart_ros.model.state import PlatformState
from stewart_ros.node_parameters import CONTROLLER_PARAMETERS, SIMULATOR, NodeParameters, plant_config
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.diagnostics import Diagnostics, StepTimes, matched_publishers
from stewart_ros.ros.motion_input import MotionInput, apply_controller_parameters, make_controller
from stewart_ros.ros.node_logging import node_logger
from stewart_ros.ros.node_main import run
from stewart_ros.ros.parameters import (
    ConfigError,
    declare_parameters,
    describe_payload,
    load_platform_parameter,
    watch_parameters,
    with_payload,
)
from stewart_ros.ros.state_output import StateOutput
from stewart_ros.ros.topics import contract_subscription
from stewart_ros.ros.viewer_topics import Snapshot, ViewerTopics
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.driver import Driver, Pacing
from stewart_ros.sim.simulation import Simulation, SimulationConfig

# The interface is written in stewart_ros.node_parameters.SIMULATOR, with no ROS (the sweeps read it).
PARAMETERS = SIMULATOR.parameters
LIVE_PARAMETERS = SIMULATOR.live
SUMMARY = SIMULATOR.summary
_CONTROLLER_NAMES = frozenset(p.name for p in CONTROLLER_PARAMETERS)


class SimulatorNode(Node):
    """The simulation over ROS: converts messages, keeps time and runs the loop of
    stewart_ros.sim.driver (the pacing and the held-command semantics live there)."""

    def __init__(self, start: bool = True, **kwargs):
        super().__init__("simulator", **kwargs)
        p = self.params = declare_parameters(self, SIMULATOR)
        self.file_platform = load_platform_parameter(p.platform_file)
        self.platform = with_payload(self.file_platform, p.payload)
        position = np.array(p.initial_position) if p.initial_position else self.platform.home_position
        try:
            rotation = conversions.quaternion_xyzw_to_matrix(p.initial_orientation, "initial_orientation")
        except conversions.MessageError as error:
            raise ConfigError(f"parameter {error}") from None
        self.in_process = p.controller == "computed_torque"
        log = node_logger(self)
        try:
            config = self._simulation_config(p)
        except ValueError as error:
            raise ConfigError(f"parameters actuator_* / joint_* / sensor_*: {error}") from None
        try:
            self.simulation = Simulation(self.platform, config, PlatformState.at_rest(position, rotation), log=log)
        except ValueError as error:
            raise ConfigError(f"parameter initial_position/initial_orientation: {error}") from None
        control_ns = round(p.control_period * 1e9)
        self._recent = {"rejected": 0, "clamped": 0}
        self._rtf_window = (time.monotonic(), 0)
        self.measured_rtf = 0.0
        self.step_times = StepTimes("decode", "compute", "encode", "publish")
        self._step_report = self.step_times.report()
        self.controller = self.loop = self.motion_input = None
        if self.in_process:
            self.controller = make_controller(self.platform, p, log)
            self.loop = ClosedLoop(self.simulation, self.controller, control_ns)
        self.driver = Driver(
            self.simulation,
            realtime=p.mode == "realtime",
            control_ns=control_ns,
            physics_step_ns=round(p.physics_step * 1e9),
            loop=self.loop,
            resend_period=p.lockstep_resend_period,
            wait_for_motion=p.wait_for_trajectory,
            pacing=self._pacing(p),
            timer=self.step_times,
        )
        self.lock = self.driver.lock

        self.output = StateOutput(
            self,
            p.base_frame,
            p.platform_frame,
            p.viewer_stream_rate,
            p.publish_clock,
            controller_outputs=self.in_process,
        )
        self.viewer_topics = ViewerTopics(
            self,
            self.platform,
            p.base_frame,
            p.platform_frame,
            p.viewer_rate,
            self._snapshot,
            self._desired_pose if self.in_process else None,
        )
        watch_parameters(self, lambda: self.params, self._apply_parameters)
        if start:
            self.start()

    def start(self) -> None:
        """Subscribe, offer ~/reset and start the loop (once the kernels are ready)."""
        p = self.params
        if self.in_process:
            self.motion_input = MotionInput(
                self, self.controller, self.lock, lambda: self.simulation.time_ns, lambda: None, p.base_frame
            )
        else:
            # Serialized (raw) delivery, decoded by hand: a flood of commands then costs the physics
            # little. Realtime takes the newest command, lockstep every one (the contract's two cases).
            case = "mode: realtime" if self.driver.newest_command_only else "mode: lockstep"
            contract_subscription(self, Float64MultiArray, "leg_forces", self.on_leg_forces, case, raw=True)
        contract_subscription(self, WrenchStamped, "platform/wrench", self.on_wrench)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.diagnostics = Diagnostics(self, "state", self.diagnostic_status)
        self.driver.start(self)
        self.get_logger().info(
            f"{p.mode} simulation, {p.integrator} at {p.physics_step * 1e3:g} ms, "
            f"{'computed-torque controller in process' if self.in_process else 'external controller'}, "
            f"platform {p.platform_file or 'paper_platform.yaml'}, {describe_payload(self.platform)}"
        )

    @staticmethod
    def _simulation_config(p: NodeParameters) -> SimulationConfig:
        return SimulationConfig(
            physics_step=p.physics_step,
            integrator=p.integrator,
            command_timeout=p.command_timeout,
            timeout_policy=p.timeout_policy,
            commands_expire=p.mode == "realtime",
            force_limit_policy=p.force_limit_policy,
            hold_until_first_command=p.hold_until_first_command,
            wrench_timeout=p.wrench_timeout,
            **plant_config(p),
        )

    @staticmethod
    def _pacing(p: NodeParameters) -> Pacing:
        return Pacing(real_time_factor=p.real_time_factor, publish_rate=p.publish_rate)

    def _apply_parameters(self, new: NodeParameters, changed: frozenset[str]) -> None:
        """A live change: what it makes is made first (ConfigError or ValueError change nothing), then
        swapped in whole under the lock."""
        platform = with_payload(self.file_platform, new.payload) if "payload" in changed else None
        try:
            config, pacing = self._simulation_config(new), self._pacing(new)
        except ValueError as error:
            raise ConfigError(f"parameters {', '.join(sorted(changed))}: {error}") from None
        with self.lock:
            if self.in_process and changed & _CONTROLLER_NAMES:
                apply_controller_parameters(self.controller, new, changed, measuring=True)
            self.params = new
            self.simulation.config = config
            self.driver.pacing = pacing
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
            forces = cdr.leg_forces_from_cdr(message)
        except conversions.MessageError as error:
            self.driver.reject(f"leg_forces rejected: {error}")
            self._rejected(f"leg_forces rejected: {error}")
            return
        outcome = self.driver.command(forces, decode_s=time.perf_counter() - started)
        if outcome.rejected:
            self._rejected(outcome.rejected)
            return
        if outcome.clamped:
            with self.lock:
                self._recent["clamped"] += 1
            self.get_logger().warning(f"leg_forces clamped to +-{self.platform.max_force} N", throttle_duration_sec=1.0)
            self.diagnostics.update()
        if outcome.publish:
            self.publish_state()

    def on_wrench(self, message: WrenchStamped) -> None:
        """An external wrench at the platform frame's origin, in the frame its header names (the base
        frame, or empty for it; or the platform frame), from the next step on."""
        p = self.params
        frames = {"": "base", p.base_frame: "base", p.platform_frame: "platform"}
        f, n = message.wrench.force, message.wrench.torque
        frame_id = message.header.frame_id
        with self.lock:
            try:
                if frame_id not in frames:
                    reason = f"frame_id {frame_id!r}: expected {p.base_frame!r} or {p.platform_frame!r}"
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
        with self.lock:
            self._recent["rejected"] += 1
        self.get_logger().warning(reason, throttle_duration_sec=1.0)
        self.diagnostics.update()  # a change of level is published at once

    # -- what the driver asks of its host ------------------------------------------------------

    def sim_time_controller(self) -> bool:
        """A node that publishes leg_forces and listens to /clock (which this node publishes): a
        controller on simulation time."""
        if not self.output.clock_listened:
            return False
        commanders = {
            (i.node_namespace, i.node_name)
            for i in self.get_publishers_info_by_topic(self.resolve_topic_name("leg_forces"))
        }
        listeners = {(i.node_namespace, i.node_name) for i in self.get_subscriptions_info_by_topic("/clock")}
        return bool(commanders & listeners)

    def publish_state(self) -> bool:
        """The state's messages now; False once the context is shut down (on SIGINT/SIGTERM it may be
        before the node is told to stop, and the loop then just ends)."""
        try:
            self._publish_state()
        except Exception:
            if not self.context.ok():
                return False
            raise
        return True

    def _publish_state(self) -> None:
        started = time.perf_counter()
        with self.lock:
            outgoing = self.output.pack_state(self.simulation)
        packed = time.perf_counter()
        self.output.send(outgoing)
        with self.lock:
            self.step_times.add("encode", packed - started)
            self.step_times.add("publish", time.perf_counter() - packed)

    def _snapshot(self) -> Snapshot:
        with self.lock:
            simulation = self.simulation
            return Snapshot(
                simulation.time_ns,
                simulation.packed_state.copy(),
                np.array(simulation.applied, dtype=float),
                simulation.at_min | simulation.at_max,
            )

    def _desired_pose(self) -> tuple | None:
        """The in-process controller's desired pose of its last command, or None before the first."""
        with self.lock:
            if not self.loop.commanded:
                return None
            desired = self.controller.desired
            return desired[SAMPLE.position].copy(), desired[SAMPLE.rotation].reshape(3, 3).copy()

    def publish_command(self, t_ns: int) -> None:
        """The in-process controller's command and desired motion at t_ns; lock held."""
        self.output.publish_command(self.loop.forces, self.controller.desired, t_ns)

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        """Level, message and values; full_period: a second has passed since the last publication, so
        the real-time factor and the recent counts are taken over it and started anew."""
        now = time.monotonic()
        with self.lock:
            simulation = self.simulation
            recent = dict(self._recent)
            if full_period:
                wall0, sim0 = self._rtf_window
                self.measured_rtf = (simulation.time_ns - sim0) * 1e-9 / max(now - wall0, 1e-9)
                self._rtf_window = (now, simulation.time_ns)
                self._recent = {"rejected": 0, "clamped": 0}
                self._step_report = self.step_times.report()
            level, message, values = simulation.status(
                self.params.max_jacobian_condition, recent["rejected"], recent["clamped"]
            )
            if self.in_process:
                values.update(
                    {f"controller_{k}": v for k, v in self.controller.counts.items()},
                    controller_mode=self.controller.mode,
                    position_error_mm=f"{self.controller.errors[0]:.6f}",
                    orientation_error_deg=f"{self.controller.errors[1]:.6f}",
                )
        values = dict(
            mode=self.params.mode,
            controller=self.params.controller,
            real_time_factor=f"{self.measured_rtf:.4f}",
            **values,
            **self._step_report,
            **matched_publishers(self),
        )
        return level, message, values

    def on_reset(self, request, response):
        if self.driver.reset():
            self.publish_state()
        response.success, response.message = True, "reset to the initial pose at rest"
        return response

    def stop(self) -> None:
        self.driver.stop()
        if self.motion_input is not None:
            self.motion_input.stop()


def executor_for(node: SimulatorNode) -> str:
    """The executor the node's loop is served best by (stewart_ros.sim.driver.Driver.executor)."""
    return node.driver.executor


def warm_up() -> float:
    from stewart_ros.sim.warmup import compile_kernels

    return compile_kernels() + cdr.warm_up_decoders()


def main(args=None) -> int:
    return run(SimulatorNode, SIMULATOR.name, SUMMARY, PARAMETERS, args, warm_up=warm_up, executor=executor_for)


if __name__ == "__main__":
    raise SystemExit(main())
