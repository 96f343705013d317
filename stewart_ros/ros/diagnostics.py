"""What a node reports of itself: its /diagnostics status and where its per-step time goes."""

from __future__ import annotations

import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from stewart_ros.ros.topics import contract_publisher

# Contract topics named from the root: they keep their name under a namespace.
GLOBAL_TOPICS = ("/clock", "/diagnostics")


def matched_publishers(node: Node) -> dict[str, int]:
    """'publishers TOPIC': the publishers each of the node's subscriptions has matched, counted on the
    subscribing side (the graph shows a publisher before this side has matched it, so a client that
    must be heard from its first message waits for these). TOPIC as the contract names it: relative
    to the node's namespace, the global topics from the root."""
    prefix = node.get_namespace().rstrip("/") + "/"
    counts = {}
    for subscription in node.subscriptions:
        name = subscription.topic_name
        if name not in GLOBAL_TOPICS and name.startswith(prefix):
            name = name[len(prefix) :]
        counts[f"publishers {name}"] = subscription.get_publisher_count()
    return counts


class Diagnostics:
    """One DiagnosticStatus of a node, published once a second and at once when its level changes.

    The node hands its status to ``update`` often (``CHECK_PERIOD``); a status is published when its
    level differs from the last one published or a second has passed."""

    LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
    CHECK_PERIOD = 0.05  # s of wall time: "at once" means within this

    def __init__(self, node: Node, name: str, status: Callable[[], tuple[str, str, dict]], timer: bool = True):
        """timer: check every CHECK_PERIOD on a timer of its own; without, the node calls update()
        (each timer of a node costs a turn of rclpy's executor, ~0.3-1 ms of Python)."""
        self.node = node
        self.name = f"{node.get_name()}: {name}"
        self.publisher = contract_publisher(node, DiagnosticArray, "/diagnostics")
        self.level = None
        self.last_publish = -1e9
        self.status = status
        # Steady time: diagnostics go on also while a simulation clock stands still.
        if timer:
            self.timer = node.create_timer(
                self.CHECK_PERIOD, self.update, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def update(self) -> None:
        now = time.monotonic()
        level, message, values = self.status(now - self.last_publish >= 1.0)
        if self.LEVELS[level] != self.level or now - self.last_publish >= 1.0:
            self.publish(level, message, values)
            self.last_publish = now

    def publish(self, level: str, message: str, values: dict[str, Any]) -> None:
        status = DiagnosticStatus(
            level=self.LEVELS[level], name=self.name, message=message, hardware_id=self.node.get_fully_qualified_name()
        )
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(array)
        self.level = status.level
