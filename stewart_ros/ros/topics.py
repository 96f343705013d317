"""The publishers and subscriptions of the contract's topics (stewart_ros.contract), with the QoS it
gives them."""

from __future__ import annotations

import dataclasses
import weakref

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from stewart_ros import contract


def qos_profile(qos: contract.Qos) -> QoSProfile:
    """The rclpy profile of a QoS of the contract."""
    return QoSProfile(
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL
        if qos.durability == "transient_local"
        else DurabilityPolicy.VOLATILE,
    )


def publisher_qos(topic: str) -> QoSProfile:
    """What this package's publishers of a topic offer (stewart_ros.contract)."""
    return qos_profile(contract.topic(topic).qos)


# Profiles of the contract's QoS, for code that subscribes outside the nodes (the demo, the tests,
# the benchmarks): what the state and command publishers offer (stewart_ros.contract.STREAM), for
# subscribers that take every message, and those of the nodes' subscriptions (contract.SUBSCRIPTIONS).
STATE_QOS = qos_profile(contract.STREAM)
COMMAND_QOS = qos_profile(contract.STREAM)
TRAJECTORY_QOS = qos_profile(contract.LATCHED)
CLOCK_QOS = qos_profile(contract.CLOCK)
RELIABLE_NEWEST_QOS = qos_profile(contract.RELIABLE_NEWEST)
BEST_EFFORT_COMMAND_QOS = qos_profile(contract.BEST_EFFORT_COMMANDS)
BEST_EFFORT_NEWEST_QOS = qos_profile(contract.BEST_EFFORT_NEWEST)


def type_name(message_type) -> str:
    """package/msg/Name of an rclpy message class."""
    return f"{message_type.__module__.split('.')[0]}/msg/{message_type.__name__}"


def contract_publisher(node: Node, message_type, topic: str, **kwargs):
    """A publisher of a topic of the contract, with the contract's QoS; its type is checked against
    the contract's, so code and contract cannot drift apart."""
    entry = contract.topic(topic)
    if type_name(message_type) != entry.type:
        raise TypeError(f"{topic}: the contract says {entry.type}, the code publishes {type_name(message_type)}")
    return node.create_publisher(message_type, topic, qos_profile(entry.qos), **kwargs)


def contract_subscription(
    node: Node, message_type, topic: str, callback, case: str = "", depth: int | None = None, **kwargs
):
    """A subscription of the contract (stewart_ros.contract.SUBSCRIPTIONS: ``case`` names which of a
    topic's), with its QoS; ``depth`` for one whose depth is a parameter (its depth_parameter). The
    type is checked against the contract's."""
    entry = contract.subscription(topic, case)
    if type_name(message_type) != entry.type:
        raise TypeError(f"{topic}: the contract says {entry.type}, the code subscribes {type_name(message_type)}")
    if depth is not None and not entry.depth_parameter:
        raise ValueError(f"{topic} ({case!r}): its depth is the contract's, not a parameter")
    qos = entry.qos if depth is None else dataclasses.replace(entry.qos, depth=depth)
    return node.create_subscription(message_type, topic, callback, qos_profile(qos), **kwargs)


# The ListenedPublishers of each node, for refresh_subscriber_counts.
_LISTENED: weakref.WeakKeyDictionary[Node, list[ListenedPublisher]] = weakref.WeakKeyDictionary()


class ListenedPublisher:
    """A publisher of a topic of the contract (contract_publisher) that knows how many subscriptions
    it has, from its matched events: asking rclpy (get_subscription_count) costs ~4 us a call, and
    the loops ask for every topic every step to skip the ones nobody listens to.

    ``qos_warnings=False``: without rclpy's default handlers that log a subscription of incompatible
    QoS or type (the subscriber's side still says so). Every handler is an entity that a
    SingleThreadedExecutor looks at on each of its turns."""

    def __init__(self, node: Node, message_type, topic: str, qos_warnings: bool = True):
        self.subscribers = 0
        self.topic = topic
        callbacks = PublisherEventCallbacks(matched=self._on_matched, use_default_callbacks=qos_warnings)
        self.publisher = contract_publisher(node, message_type, topic, event_callbacks=callbacks)
        self.subscribers = self.publisher.get_subscription_count()
        _LISTENED.setdefault(node, []).append(self)

    def _on_matched(self, info) -> None:
        self.subscribers = info.current_count

    def refresh(self) -> None:
        """The count from rclpy (~4 us), mending one that a matched event did not bring up to date
        (refresh_subscriber_counts does it for every one of a node)."""
        self.subscribers = self.publisher.get_subscription_count()

    def publish(self, message) -> None:
        self.publisher.publish(message)

    def get_subscription_count(self) -> int:
        return self.subscribers


def refresh_subscriber_counts(node: Node) -> None:
    """Every ListenedPublisher of the node takes its count from rclpy (~4 us each). A node calls this
    now and then (its diagnostics, once a second), so that a count a matched event left wrong (a
    reader of a killed process replaced by a new one) is mended within a second."""
    for publisher in _LISTENED.get(node, ()):
        publisher.refresh()
