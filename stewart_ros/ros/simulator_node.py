"""``ros2 run stewart_ros simulator``: forward-integrates the platform under the leg forces it receives
and publishes its state (topics and parameters: msg_docs/README.md).

The simulation itself is stewart_ros.sim.simulation.Simulation. With ``controller: computed_torque``
the simulator also runs the inverse-dynamics node's controller itself (stewart_ros.sim.closed_loop),
by a function call every control period, as gz_ros2_control runs controllers inside Gazebo."""

from __future__ import annotations

import time
from operator import attrgetter

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from stewart_ros.model.state import PlatformState
from stewart_ros.node_parameters import CONTROLLER_PARAMETERS, SIMULATOR, NodeParameters, pacing, simulation_config
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.diagnostics import Diagnostics, matched_publishers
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
from stewart_ros.ros.topics import contract_subscription, refresh_subscriber_counts
from stewart_ros.ros.viewer_topics import ViewerTopics
from stewart_ros.sim.simulator_core import SimulatorCore

# The interface is written in stewart_ros.node_parameters.SIMULATOR, with no ROS (the sweeps read it).
PARAMETERS = SIMULATOR.parameters
LIVE_PARAMETERS = SIMULATOR.live
SUMMARY = SIMULATOR.summary
_CONTROLLER_NAMES = frozenset(p.name for p in CONTROLLER_PARAMETERS)


class SimulatorNode(Node):
    """The simulation over ROS: converts messages, keeps time and calls its core,
    stewart_ros.sim.simulator_core (the loop, its pacing and its held-command semantics live there)."""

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
            config = simulation_config(p)
        except ValueError as error:
            raise ConfigError(f"parameters actuator_* / joint_* / sensor_*: {error}") from None
        self.controller = make_controller(self.platform, p, log) if self.in_process else None
        try:
            self.core = SimulatorCore(
                self.platform,
                config,
                PlatformState.at_rest(position, rotation),
                self.controller,
                realtime=p.mode == "realtime",
                control_ns=round(p.control_period * 1e9),
                physics_step_ns=round(p.physics_step * 1e9),
                resend_period=p.lockstep_resend_period,
                wait_for_motion=p.wait_for_trajectory,
                pacing=pacing(p),
                log=log,
            )
        except ValueError as error:
            raise ConfigError(f"parameter initial_position/initial_orientation: {error}") from None
        self.simulation, self.driver, self.lock = self.core.simulation, self.core.driver, self.core.lock
        self.motion_input = None
        self.output = StateOutput(
            self,
            p.base_frame,
            p.platform_frame,
            p.viewer_stream_rate,
            p.publish_clock,
            controller_outputs=self.in_process,
        )
        desired = self.core.desired_pose if self.in_process else None
        frames = (p.base_frame, p.platform_frame)
        self.viewer_topics = ViewerTopics(self, self.platform, *frames, p.viewer_rate, self.core.snapshot, desired)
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

    def _apply_parameters(self, new: NodeParameters, changed: frozenset[str]) -> None:
        """A live change: what it makes is made first (ConfigError or ValueError change nothing), then
        swapped in whole under the lock."""
        platform = with_payload(self.file_platform, new.payload) if "payload" in changed else None
        try:
            config = simulation_config(new)
        except ValueError as error:
            raise ConfigError(f"parameters {', '.join(sorted(changed))}: {error}") from None
        with self.lock:
            if self.controller is not None and changed & _CONTROLLER_NAMES:
                apply_controller_parameters(self.controller, new, changed, measuring=True)
            self.params = new
            self.core.reconfigure(config, pacing(new), platform)
        if platform is not None:
            self.platform = platform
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
            self.core.count("clamped")
            self.get_logger().warning(f"leg_forces clamped to +-{self.platform.max_force} N", throttle_duration_sec=1.0)
            self.diagnostics.update()
        if outcome.publish:
            self.publish_state()

    def on_wrench(self, message: WrenchStamped) -> None:
        """An external wrench at the platform frame's origin, in the frame its header names (the base
        frame, or empty for it; or the platform frame), from the next step on."""
        p = self.params
        f, n = message.wrench.force, message.wrench.torque
        frames = {"": "base", p.base_frame: "base", p.platform_frame: "platform"}
        rejected = self.core.set_wrench(np.array([f.x, f.y, f.z, n.x, n.y, n.z]), message.header.frame_id, frames)
        if rejected:  # counted in wrenches_rejected; the last one stays
            self.get_logger().warning(rejected, throttle_duration_sec=1.0)

    def _rejected(self, reason: str) -> None:
        self.core.count("rejected")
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
        started = time.perf_counter()
        try:
            with self.lock:
                outgoing = self.output.pack_state(self.simulation)
            packed = time.perf_counter()
            self.output.send(outgoing)
        except Exception:
            if not self.context.ok():
                return False
            raise
        with self.lock:
            self.core.step_times.add("encode", packed - started)
            self.core.step_times.add("publish", time.perf_counter() - packed)
        return True

    def publish_command(self, t_ns: int) -> None:
        """The in-process controller's command and desired motion at t_ns; lock held."""
        loop, controller = self.core.loop, self.controller
        assert loop is not None and controller is not None
        self.output.publish_command(loop.forces, controller.desired, t_ns)

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        """Level, message and values (SimulatorCore.status, with the node's matched publishers)."""
        p = self.params
        if full_period:
            refresh_subscriber_counts(self)
        level, message, values = self.core.status(p.max_jacobian_condition, full_period)
        return level, message, dict(mode=p.mode, controller=p.controller, **values, **matched_publishers(self))

    def on_reset(self, request, response):
        if self.driver.reset():
            self.publish_state()
        response.success, response.message = True, "reset to the initial pose at rest"
        return response

    def stop(self) -> None:
        self.driver.stop()
        if self.motion_input is not None:
            self.motion_input.stop()


# The executor the node's loop is served best by (stewart_ros.sim.driver.Driver.executor).
executor_for = attrgetter("driver.executor")


def warm_up() -> float:
    from stewart_ros.sim.warmup import compile_kernels

    return compile_kernels() + cdr.warm_up_decoders()


def main(args=None) -> int:
    return run(SimulatorNode, SIMULATOR.name, SUMMARY, PARAMETERS, args, warm_up=warm_up, executor=executor_for)


if __name__ == "__main__":
    raise SystemExit(main())
