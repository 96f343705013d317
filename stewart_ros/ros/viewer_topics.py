"""What RViz and Foxglove draw of the simulated platform, published by the simulator beside its state.

* ``robot_description`` (``std_msgs/msg/String``, reliable, transient local, depth 1): the URDF of
  the platform file (stewart_ros.description.urdf), once at start-up; a viewer that joins later
  still receives it.
* ``description/joint_states`` (``sensor_msgs/msg/JointState``): every joint of that URDF's tree (the
  leg lengths first, then the universal joints and the platform chain), stamped with the simulation
  time, for robot_state_publisher (remap its ``joint_states`` to this topic) to make ``/tf``.
* ``platform/markers`` (``visualization_msgs/msg/MarkerArray``, frame ``base_frame``): the plates,
  the legs coloured by force, the force arrows and the desired pose (stewart_ros.ros.markers), which
  need no ``/tf``.

Both streams go out at ``viewer_rate`` Hz of wall time, and only while somebody subscribes. They are
not in ``joint_states``: that is a controller's state at 1 kHz, and the tree's 24 joints cost
about 0.3 ms of numpy (seven RK4 steps) and four times the bytes per message, which a viewer at
20 Hz does not need. An array of markers costs about 3 ms of Python.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from stewart_ros.description.urdf import joint_state, robot_description
from stewart_ros.model.layout import STATE, fields
from stewart_ros.model.platform import Platform
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.markers import platform_markers
from stewart_ros.ros.topics import ListenedPublisher, contract_publisher, contract_subscription
from stewart_ros.sim.simulator_core import Snapshot


class ViewerTopics:
    """The topics of the module docstring for one node. ``snapshot`` returns the current Snapshot (a
    copy, taken under the node's lock); ``desired`` the desired pose (position (3,), rotation (3, 3))
    or None, where the node knows it itself. Without ``desired``, the desired pose is taken from
    ``platform/desired_pose`` (the external controller's), subscribed only while markers are."""

    def __init__(
        self,
        node: Node,
        platform: Platform,
        base_frame: str,
        platform_frame: str,
        rate: float,
        snapshot: Callable[[], Snapshot],
        desired: Callable[[], tuple | None] | None = None,
    ):
        self.node, self.platform, self.base_frame = node, platform, base_frame
        self.snapshot, self.desired = snapshot, desired
        self.description = robot_description(platform, base_frame=base_frame, platform_frame=platform_frame)
        self._description_publisher = contract_publisher(node, String, "robot_description")
        self._description_publisher.publish(String(data=self.description))
        self.joint_publisher = ListenedPublisher(node, JointState, "description/joint_states")
        self.marker_publisher = ListenedPublisher(node, MarkerArray, "platform/markers")
        self._desired_pose = None
        self._desired_subscription = None
        self._timer = node.create_timer(1.0 / rate, self.publish) if rate > 0 else None

    def publish(self) -> None:
        want_markers = self.marker_publisher.subscribers > 0
        if self.desired is None:
            self._follow_desired_pose(want_markers)
        if not (want_markers or self.joint_publisher.subscribers):
            return
        now = self.snapshot()
        position, rotation, velocity, angular_velocity = fields(now.state, STATE)
        if self.joint_publisher.subscribers:
            names, positions, velocities = joint_state(self.platform, position, rotation, velocity, angular_velocity)
            message = JointState(
                name=list(names),
                position=positions.tolist(),
                velocity=velocities.tolist(),
                effort=np.concatenate([now.forces, np.zeros(len(names) - 6)]).tolist(),
            )
            message.header.stamp = conversions.ns_to_stamp(now.stamp_ns, Time)
            self.joint_publisher.publish(message)
        if want_markers:
            desired = self.desired() if self.desired is not None else self._desired_pose
            desired_position, desired_rotation = desired if desired is not None else (None, None)
            self.marker_publisher.publish(
                platform_markers(
                    self.platform,
                    position,
                    rotation,
                    now.forces,
                    desired_position,
                    desired_rotation,
                    now.stamp_ns,
                    self.base_frame,
                    now.at_limit,
                )
            )

    def _follow_desired_pose(self, wanted: bool) -> None:
        if wanted and self._desired_subscription is None:
            self._desired_subscription = contract_subscription(
                self.node, PoseStamped, "platform/desired_pose", self._on_desired_pose, "controller: external", raw=True
            )
        elif not wanted and self._desired_subscription is not None:
            self.node.destroy_subscription(self._desired_subscription)
            self._desired_subscription, self._desired_pose = None, None

    def _on_desired_pose(self, data: bytes) -> None:
        try:
            _, position, rotation = cdr.pose_stamped_from_cdr(data, "desired pose")
        except conversions.MessageError:
            return  # the controller's own output: the markers show what was last valid
        self._desired_pose = (position, rotation)
