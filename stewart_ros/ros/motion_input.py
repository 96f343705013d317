"""The desired motion of a Controller over topics: ``platform/trajectory`` and
``platform/pose_setpoint``, and the Controller of a node's parameters (CONTROLLER_PARAMETERS). The inverse-dynamics node and the
simulator's in-process controller both take their motion through this.

A trajectory is decoded and checked in a worker thread (its compiled kernels release the
interpreter): a 100,000-point trajectory takes seconds to check, and the control loop goes on with
the current motion (or the hold) meanwhile, switching once the new one is accepted.
"""

from __future__ import annotations

import collections
import queue
import threading
from typing import Callable

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros.model.platform import Platform
from stewart_ros.node_parameters import ConfigError, NodeParameters, controller_config
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.stamps import stamp_to_ns
from stewart_ros.ros.topics import contract_subscription
from stewart_ros.sim.controller import Controller, Rejected


def make_controller(platform: Platform, p: NodeParameters, log: Callable[[str, str], None]) -> Controller:
    """The Controller of a node's parameters (CONTROLLER_PARAMETERS); ConfigError names a bad one."""
    position = np.array(p.hold_position) if p.hold_position else platform.home_position
    try:
        rotation = conversions.quaternion_xyzw_to_matrix(p.hold_orientation, "hold_orientation")
    except conversions.MessageError as error:
        raise ConfigError(f"parameter {error}") from None
    if p.setpoint_window < 1:
        raise ConfigError(f"parameter setpoint_window: must be at least 1, got {p.setpoint_window}")
    controller = Controller(platform, controller_config(p), position, rotation, log=log)
    _set_wrench(controller, p.feedforward_wrench)
    return controller


def _set_wrench(controller: Controller, wrench: tuple[float, ...]) -> None:
    try:
        controller.set_wrench(np.array(wrench) if len(wrench) else np.zeros(6))
    except ValueError as error:
        raise ConfigError(f"parameter feedforward_wrench: {error}") from None


def apply_controller_parameters(
    controller: Controller, new: NodeParameters, changed: frozenset[str], measuring: bool
) -> None:
    """A run-time change of the controller's live parameters, validated as at start-up (ConfigError,
    and the controller as it was)."""
    config = controller_config(new)
    if config.feedback and not measuring:
        raise ConfigError("parameters kp, kd: feedback was off at start-up (no state subscriptions); restart the node")
    if "feedforward_wrench" in changed:
        _set_wrench(controller, new.feedforward_wrench)
    controller.config = config


class _Duplicates:
    """Which messages are second copies: a transient-local writer's message arrives once through each
    of the two subscriptions, a volatile writer's through the volatile one only. Per content, a copy
    is new when its subscription has now seen it more often than the other one has; so each message
    of either kind of writer is taken once, and a message published again is taken again. (rclpy's
    executors that deliver a sample's writer and sequence number are not the fast one.)"""

    def __init__(self, remember: int = 32):
        self.counts: collections.OrderedDict = collections.OrderedDict()  # content key -> [count by subscription]
        self.remember = remember

    def first_copy(self, data: bytes, subscription: int) -> bool:
        key = (len(data), hash(data))
        counts = self.counts.pop(key, [0, 0])
        counts[subscription] += 1
        self.counts[key] = counts
        while len(self.counts) > self.remember:
            self.counts.popitem(last=False)
        return counts[subscription] > counts[1 - subscription]


class MotionInput:
    """The subscriptions that give ``controller`` its motion. ``lock`` guards the controller (the node's
    loop uses it from another thread); ``now_ns()`` is the controller's time, for trajectories that
    start on receipt (a zero stamp: they start when accepted); ``on_change()`` runs after each
    accepted or refused input, outside the lock (a lockstep node answers a waiting state)."""

    def __init__(
        self,
        node: Node,
        controller: Controller,
        lock: threading.Lock,
        now_ns: Callable[[], int],
        on_change: Callable[[], None],
        base_frame: str,
    ):
        self.node, self.controller, self.lock = node, controller, lock
        self.now_ns, self.on_change, self.base_frame = now_ns, on_change, base_frame
        self._duplicates = _Duplicates()
        self._queue: queue.Queue = queue.Queue()
        self._pending, self._count_lock = 0, threading.Lock()
        self._worker = threading.Thread(target=self._work, name="trajectory check", daemon=True)
        self._worker.start()
        # Two subscriptions (the contract's "transient local" and "volatile"), each message taken once.
        for index, case in enumerate(("transient local", "volatile")):
            contract_subscription(
                node,
                MultiDOFJointTrajectory,
                "platform/trajectory",
                lambda data, index=index: self._on_trajectory(data, index),
                case,
                raw=True,
            )
        contract_subscription(node, PoseStamped, "platform/pose_setpoint", self._on_setpoint)

    def _on_trajectory(self, data: bytes, subscription: int) -> None:
        """Queued for the worker (which hashes it, decodes and checks it): no long work here."""
        with self._count_lock:
            self._pending += 1
        self._queue.put((data, subscription))

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                data, subscription = item
                if self._duplicates.first_copy(data, subscription):
                    self._take(data)
            finally:
                with self._count_lock:
                    self._pending -= 1

    def _take(self, data: bytes) -> None:
        try:
            parsed = cdr.trajectory_from_cdr(data)
            if parsed.frame_id not in ("", self.base_frame):
                raise Rejected(f"frame_id {parsed.frame_id!r}: trajectories are given in {self.base_frame!r}")
            trajectory = self.controller.prepare(
                parsed.times,
                parsed.positions,
                parsed.rotations,
                parsed.velocities,
                parsed.angular_velocities,
                parsed.accelerations,
                parsed.angular_accelerations,
            )
        except (conversions.MessageError, Rejected) as error:
            with self.lock:
                self.controller.refuse("trajectory", str(error))
            self.on_change()
            return
        with self.lock:
            start_ns = parsed.stamp_ns or self.now_ns()
            self.controller.set_trajectory(trajectory, start_ns)
        self.node.get_logger().info(
            f"trajectory of {len(parsed.times_ns)} points, {parsed.times[-1]:.3f} s, "
            f"starting at t = {start_ns * 1e-9:.3f} s"
        )
        self.on_change()

    def _on_setpoint(self, message: PoseStamped) -> None:
        try:
            if message.header.frame_id not in ("", self.base_frame):
                raise Rejected(f"frame_id {message.header.frame_id!r}: setpoints are given in {self.base_frame!r}")
            position, rotation = conversions.pose_to_arrays(message.pose, "pose_setpoint")
        except (conversions.MessageError, Rejected) as error:
            with self.lock:
                self.controller.refuse("setpoint", str(error))
            self.on_change()
            return
        with self.lock:
            try:
                self.controller.add_setpoint(stamp_to_ns(message.header.stamp) or self.now_ns(), position, rotation)
            except Rejected:
                pass  # counted and logged by the controller
        self.on_change()

    def busy(self) -> bool:
        """A trajectory is waiting or being checked."""
        return self._pending > 0

    def stop(self) -> None:
        self._queue.put(None)
        self._worker.join(2.0)
