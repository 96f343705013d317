#!/usr/bin/env python3
"""A leg-space PD controller for the stewart_ros simulator, written from the topic contract alone
(msg_docs/README.md) with rclpy and the standard messages: no stewart_ros import.

It reads the leg lengths and rates from ``joint_states`` and answers each state with six leg forces
on ``leg_forces`` (N, + = extension, in the order leg_1..leg_6):

    tau_i = f_hold_i + kp (l_ref_i - l_i) - kd l'_i

f_hold are the forces that hold the platform at rest at the reference pose (gravity compensation):
at the paper platform's home pose, 3.010725 N on every leg, with every leg 0.3308606 m long
(`stewart-ros platform` prints them for any platform file and pose). The platform is unstable by
itself (msg_docs: e-fold in 0.11 s), so the feedback must be stiff enough: kp = 3000 N/m per leg
holds it to well under 0.1 mm. The damping is high (kd = 300 N*s/m) because a push along x also
tilts the platform, a motion the legs' rates see only in part: with kd = 75 a push still rang
after a second.

Run it against the simulator, in lockstep (deterministic: one step per command) or in realtime:

    .venv/bin/simulator --ros-args -p mode:=lockstep &
    .venv/bin/python examples/leg_space_pd.py

and push the platform for 0.1 s of simulated time (the simulator's wrench_timeout):

    .venv/bin/stewart-ros param set simulator wrench_timeout 0.1
    .venv/bin/stewart-ros topic pub --once platform/wrench geometry_msgs/msg/WrenchStamped \
        "{header: {frame_id: base}, wrench: {force: {x: 5.0}}}"

Parameters (``--ros-args -p name:=value``): ``leg_lengths`` (m, six, the reference), ``holding_forces``
(N, six), ``kp`` (N/m), ``kd`` (N*s/m). Ctrl-C ends it.
"""

from __future__ import annotations

import signal
import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

# The paper platform at home (msg_docs/README.md, "The paper's platform at home").
HOME_LEG_LENGTH = 0.3308606  # m
HOME_HOLDING_FORCE = 3.010725  # N
LEG_NAMES = [f"leg_{i}" for i in range(1, 7)]


class LegSpacePD(Node):
    def __init__(self):
        super().__init__("leg_space_pd")
        self.reference = self.declare_parameter("leg_lengths", [HOME_LEG_LENGTH] * 6).value
        self.holding = self.declare_parameter("holding_forces", [HOME_HOLDING_FORCE] * 6).value
        self.kp = self.declare_parameter("kp", 3000.0).value
        self.kd = self.declare_parameter("kd", 300.0).value
        if len(self.reference) != 6 or len(self.holding) != 6:
            raise ValueError("leg_lengths and holding_forces take six numbers, in the order leg_1..leg_6")
        # The contract's QoS: reliable. Depth 1: act on the newest state; an older one is of no use.
        self.publisher = self.create_publisher(Float64MultiArray, "leg_forces", QoSProfile(depth=10))
        self.create_subscription(
            JointState, "joint_states", self.on_state, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.answered = None  # the stamp of the last state answered
        self.get_logger().info(
            f"leg-space PD, kp {self.kp:g} N/m, kd {self.kd:g} N*s/m: holding legs at "
            f"{[round(length, 6) for length in self.reference]} m"
        )

    def on_state(self, state: JointState) -> None:
        stamp = (state.header.stamp.sec, state.header.stamp.nanosec)
        # In lockstep the simulator re-sends a state while it waits for the command: answer each once.
        if stamp == self.answered:
            return
        # Until the simulator's subscription has matched ours, a command would be lost, and a lockstep
        # simulator would wait for it for ever: answer once somebody listens (the state comes again).
        if self.publisher.get_subscription_count() == 0:
            return
        if list(state.name) != LEG_NAMES:
            self.get_logger().error(f"joint_states names {list(state.name)}, expected {LEG_NAMES}")
            return
        forces = [
            f + self.kp * (l_ref - l) - self.kd * rate
            for f, l_ref, l, rate in zip(self.holding, self.reference, state.position, state.velocity)
        ]
        self.publisher.publish(Float64MultiArray(data=forces))
        self.answered = stamp


def main() -> None:
    # Ctrl-C and SIGTERM end the loop between two callbacks. rclpy's own handlers would shut the
    # context down at once, under a callback that is still running: it fails (RCLError), exit 1.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = LegSpacePD()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
