"""What the simulator node publishes of its simulation: the measured state (platform/odom, pose,
twist, joint_states), the true state beside it under a sensor model (ground_truth/...), /clock, the
viewers' stream, and with the controller in process its command and desired motion.

Topics nobody listens to are skipped, and the rest go out as bytes packed here (~3 us each, against
~25 us to build a message and have rclpy serialize it): lockstep loops and the realtime physics
thread are dominated by such costs. The state is packed under the node's lock and published after
it (a publish takes 15-35 us).
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from stewart_ros.ros import cdr
from stewart_ros.ros.topics import ListenedPublisher
from stewart_ros.ros.viewer_stream import DesiredStream, StateStream
from stewart_ros.sim.simulation import Simulation


class StateOutput:
    """The publishers of the simulator's outputs (each from the contract), and their packing."""

    def __init__(
        self,
        node: Node,
        base_frame: str,
        platform_frame: str,
        viewer_stream_rate: float,
        publish_clock: bool,
        controller_outputs: bool,
    ):
        self.messages = cdr.StateMessages(base_frame, platform_frame)
        self.odometry = ListenedPublisher(node, Odometry, "platform/odom")
        self.joint_states = ListenedPublisher(node, JointState, "joint_states")
        self.pose = ListenedPublisher(node, PoseStamped, "platform/pose")
        self.twist = ListenedPublisher(node, TwistStamped, "platform/twist")
        self.clock = ListenedPublisher(node, Clock, "/clock") if publish_clock else None
        # The true state beside the measured one (published with a sensor model only).
        self.truth = (
            ListenedPublisher(node, JointState, "ground_truth/joint_states"),
            ListenedPublisher(node, Odometry, "ground_truth/platform/odom"),
            ListenedPublisher(node, PoseStamped, "ground_truth/platform/pose"),
            ListenedPublisher(node, TwistStamped, "ground_truth/platform/twist"),
        )
        self.viewer_stream = StateStream(node, viewer_stream_rate)
        self.forces = self.desired_pose = self.desired_twist = self.desired_stream = None
        if controller_outputs:
            self.forces = ListenedPublisher(node, Float64MultiArray, "leg_forces")
            self.desired_pose = ListenedPublisher(node, PoseStamped, "platform/desired_pose")
            self.desired_twist = ListenedPublisher(node, TwistStamped, "platform/desired_twist")
            self.desired_stream = DesiredStream(node, viewer_stream_rate)

    @property
    def clock_listened(self) -> bool:
        """Whether /clock is published and somebody subscribes to it."""
        return self.clock is not None and bool(self.clock.subscribers)

    def pack_state(self, simulation: Simulation) -> list:
        """(publisher, bytes) of the simulation's state now, for the topics with subscribers; the
        caller holds the lock that guards the simulation."""
        outgoing = []
        x, stamp, messages = simulation.measured_state, simulation.time_ns, self.messages
        if self.odometry.subscribers:  # the controllers' state: pose and twist in one message
            outgoing.append((self.odometry, messages.odometry(x, stamp)))
        # Pose before twist: a controller that waits for both of one stamp may act on the twist.
        if self.pose.subscribers:
            outgoing.append((self.pose, messages.pose(x, stamp)))
        if self.twist.subscribers:
            outgoing.append((self.twist, messages.twist(x, stamp)))
        if self.joint_states.subscribers:
            outgoing.append(
                (
                    self.joint_states,
                    cdr.joint_state_cdr(
                        simulation.measured_leg_lengths, simulation.measured_leg_rates, simulation.applied, stamp
                    ),
                )
            )
        if simulation.sensors is not None:
            self._pack_truth(outgoing, simulation)
        self.viewer_stream.pack(outgoing, messages, simulation)
        # The state of a step before its time: a timer-driven controller on sim time that wakes at the
        # tick finds the state of that tick (in lockstep the command then advances it).
        if self.clock_listened:
            outgoing.append((self.clock, cdr.clock_cdr(stamp)))
        return outgoing

    def _pack_truth(self, outgoing: list, simulation: Simulation) -> None:
        x, stamp, messages = simulation.packed_state, simulation.time_ns, self.messages
        joints, odometry, pose, twist = self.truth
        if joints.subscribers:
            outgoing.append(
                (
                    joints,
                    cdr.joint_state_cdr(simulation.leg_lengths, simulation.leg_rates, simulation.applied, stamp),
                )
            )
        for publisher, encode in ((odometry, messages.odometry), (pose, messages.pose), (twist, messages.twist)):
            if publisher.subscribers:
                outgoing.append((publisher, encode(x, stamp)))

    @staticmethod
    def send(outgoing: list) -> None:
        for publisher, data in outgoing:
            publisher.publish(data)

    def publish_command(self, forces, desired, t_ns: int) -> None:
        """The in-process controller's command (N) and desired motion (a packed sample) of the period
        that starts at t_ns, as the inverse-dynamics node publishes them."""
        if self.forces.subscribers:
            self.forces.publish(cdr.leg_forces_cdr(forces))
        if self.desired_pose.subscribers:
            self.desired_pose.publish(self.messages.pose(desired, t_ns))
        if self.desired_twist.subscribers:
            self.desired_twist.publish(self.messages.twist(desired, t_ns))
        outgoing = []
        self.desired_stream.pack(outgoing, self.messages, desired, t_ns)
        self.send(outgoing)
