"""The viewers' stream: the ``viewer/`` topics of the contract, which carry the state, the commands the
simulator applied and the desired motion at ``viewer_stream_rate`` Hz of simulation time, for
rerun_viz (msg_docs/README.md).

A viewer that logs a hundred states per simulated second has no use for the thousand the 1 kHz
topics carry, and receiving them is most of what it would pay: measured here, per message, ~8 us of
the middleware's receiving thread and ~7 us to take it in rclpy (~120 us through rclpy's
SingleThreadedExecutor), six topics at 1 kHz. So the publishers thin their streams themselves, and
the viewer takes these.

Which stamps: the first at or after each multiple of the period 1/rate (``Slots``), so that every
publisher of one run (the simulator's state, the controller's desired motion, stamped with the state
it answers) keeps the same stamps without talking to each other. A stamp sent again (lockstep
re-sends its state while it waits for a command) goes out again, so a viewer that joins late still
gets it; a stamp that goes back (a reset clock, a looped bag) starts the slots over.

* ``viewer/platform/pose``, ``viewer/platform/twist``, ``viewer/joint_states``: those messages of
  the simulator's ``platform/pose``, ``platform/twist`` and ``joint_states``.
* ``viewer/leg_force_commands`` (``sensor_msgs/msg/JointState``, names ``leg_1``..``leg_6``, effort
  only): the ``leg_forces`` command the simulator applied over the physics step that starts at the
  stamp, as it came (before clamping), sent with the state at the step's end. None while no command
  is applied (held at start-up, stopped on a fault, a stale command replaced by zero forces).
* ``viewer/platform/desired_pose``, ``viewer/platform/desired_twist``: those messages of the
  controller's ``platform/desired_pose`` and ``platform/desired_twist``.

Each topic goes out only while it has a subscriber; with a rate of 0 the node offers none of them.
Their publishers leave incompatible QoS to the viewer's side to report (ListenedPublisher's
``qos_warnings``): six topics of three handlers each made a SingleThreadedExecutor's turn a fifth
dearer for the simulator.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from stewart_ros.ros import cdr
from stewart_ros.ros.topics import ListenedPublisher
from stewart_ros.sim.simulation import Simulation


class Slots:
    """Which stamps a stream of ``rate`` Hz of simulation time carries (0 = none): a stamp whose slot
    (stamp // period) is not that of the last stamp taken, or the last stamp taken again."""

    def __init__(self, rate: float):
        self.period_ns = round(1e9 / rate) if rate > 0 else None
        # The last slot taken as [start, end) ns (empty before the first), and the stamp taken in it:
        # two comparisons a step instead of a division (the loops ask every step).
        self._start = self._end = 0
        self._last_stamp: int | None = None

    def take(self, stamp_ns: int) -> bool:
        """Whether the stream carries the message of this stamp (ns); it is remembered as taken."""
        if self._start <= stamp_ns < self._end and stamp_ns != self._last_stamp:
            return False
        if self.period_ns is None:
            return False
        self._start = stamp_ns // self.period_ns * self.period_ns
        self._end = self._start + self.period_ns
        self._last_stamp = stamp_ns
        return True


class _Stream:
    """A part of the viewers' stream: its publishers (none at a rate of 0) and their slots."""

    publishers: tuple[ListenedPublisher, ...] = ()

    def __init__(self, rate: float):
        self.slots = Slots(rate)

    def listened(self) -> bool:
        """Whether any of the stream's topics has a subscriber."""
        for publisher in self.publishers:
            if publisher.subscribers:
                return True
        return False


class StateStream(_Stream):
    """The simulator's part: viewer/platform/pose, viewer/platform/twist, viewer/joint_states and
    viewer/leg_force_commands."""

    def __init__(self, node: Node, rate: float):
        super().__init__(rate)
        if rate > 0:  # else no publishers: a viewer then takes the 1 kHz topics (rerun_viz source auto)
            self.pose = ListenedPublisher(node, PoseStamped, "viewer/platform/pose", qos_warnings=False)
            self.twist = ListenedPublisher(node, TwistStamped, "viewer/platform/twist", qos_warnings=False)
            self.joints = ListenedPublisher(node, JointState, "viewer/joint_states", qos_warnings=False)
            self.commands = ListenedPublisher(node, JointState, "viewer/leg_force_commands", qos_warnings=False)
            self.publishers = (self.pose, self.twist, self.joints, self.commands)

    def pack(self, outgoing: list, messages: cdr.StateMessages, simulation: Simulation) -> None:
        """Append (publisher, bytes) to outgoing for the simulation's state now if the stream carries
        it: the measured state (base frame), leg lengths (m) and rates (m/s), the forces applied over
        the step that ends now (N), and that step's start (ns) and command as it came (N)."""
        stamp_ns = simulation.time_ns
        # Every stamp goes through the slots, listened to or not: a subscriber that comes mid-period
        # gets the next period's first, not a stamp of its middle. What the messages need is read only
        # for a stamp the stream sends (the loop calls this every step).
        if not self.slots.take(stamp_ns) or not self.listened():
            return
        state, applied = simulation.measured_state, simulation.applied
        lengths, rates = simulation.measured_leg_lengths, simulation.measured_leg_rates
        step_start_ns, step_command = simulation.step_start_ns, simulation.step_command
        if self.pose.subscribers:
            outgoing.append((self.pose, messages.pose(state, stamp_ns)))
        if self.twist.subscribers:
            outgoing.append((self.twist, messages.twist(state, stamp_ns)))
        if self.joints.subscribers:
            outgoing.append((self.joints, cdr.joint_state_cdr(lengths, rates, applied, stamp_ns)))
        if self.commands.subscribers and step_command is not None and step_start_ns is not None:
            outgoing.append((self.commands, cdr.leg_efforts_cdr(step_command, step_start_ns)))


class DesiredStream(_Stream):
    """A controller's part: viewer/platform/desired_pose and viewer/platform/desired_twist."""

    def __init__(self, node: Node, rate: float):
        super().__init__(rate)
        if rate > 0:
            self.pose = ListenedPublisher(node, PoseStamped, "viewer/platform/desired_pose", qos_warnings=False)
            self.twist = ListenedPublisher(node, TwistStamped, "viewer/platform/desired_twist", qos_warnings=False)
            self.publishers = (self.pose, self.twist)

    def pack(self, outgoing: list, messages: cdr.StateMessages, desired: np.ndarray, stamp_ns: int) -> None:
        """Append (publisher, bytes) to outgoing for a desired motion the stream carries: desired
        packed as a state (18,), in the base frame, at stamp_ns (the state the command answers)."""
        if not self.slots.take(stamp_ns) or not self.listened():
            return
        if self.pose.subscribers:
            outgoing.append((self.pose, messages.pose(desired, stamp_ns)))
        if self.twist.subscribers:
            outgoing.append((self.twist, messages.twist(desired, stamp_ns)))
