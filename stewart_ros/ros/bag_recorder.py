"""``stewart-ros bag record``: a small rosbag2 recorder built on ``rosbags`` (rosbag2 is not on
PyPI). The bag format, and reading bags, are in stewart_ros.bags.

Recording subscribes to the serialized messages (``raw=True``: the CDR bytes are stored as they
arrive, never converted) with QoS that matches the publishers (reliable; transient local for
``platform/trajectory``, so a trajectory published before the recorder started is still recorded)
and ``keep all`` history (as rosbag2 does for publishers that do not report a depth). A message's
bag time is its receive time on the node clock: the middleware's reception time of the system
clock, or with ``use_sim_time`` the simulation clock (/clock) at the callback. SIGINT/SIGTERM stop
it: the messages already delivered are taken and written, and the bag is closed. A failure before
the first message removes the bag directory; a bag that cannot be closed is renamed
``OUT.incomplete`` (never a half-written bag under the requested name).
"""

from __future__ import annotations

import signal
import struct
import time
from pathlib import Path
from typing import Callable, Iterable

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from stewart_ros import contract
from stewart_ros.bags.store import BagError, BagFailure, typestore
from stewart_ros.bags.writer import close_bag, open_bag
from stewart_ros.ros.bag_common import StopSignals, init_ros, message_class
from stewart_ros.ros.bag_qos import qos_from_rclpy, subscription_qos
from stewart_ros.ros.topics import qos_profile

# Recorded when no topic is named: the contract's (stewart_ros.contract) recorded topics.
DEFAULT_TOPICS = [t.name for t in contract.TOPICS if t.recorded]
DISCOVERY_PERIOD = 0.5  # s between graph look-ups for topics outside the contract
DRAIN_IDLE = 0.1  # s without a delivered message that ends the drain after a stop signal
DRAIN_LIMIT = 5.0  # s at most spent draining


class _Recorder:
    """Subscriptions (raw) to the requested topics; each message goes to ``writer`` (set before
    spinning), a topic's connection is added to the bag at its first message, with the QoS its
    publishers offer."""

    def __init__(self, node, requested: list[str], use_sim_time: bool, say: Callable, every_topic: bool = False):
        self.node = node
        self.every_topic = every_topic
        self.say = say
        self.use_sim_time = use_sim_time
        self.writer = None
        self.connections = {}
        self.counts: dict[str, int] = {}
        self.total = 0
        self.subscriptions = {}
        self.skipped: set[str] = set()
        self.sim_time_ns = 0  # the newest /clock taken, in order with the recorded messages
        if use_sim_time:
            # Its own deep /clock queue rather than the node clock: rclpy's time source keeps only the
            # newest /clock, so a recorder working off a backlog (a lockstep run faster than real time)
            # would stamp old states with the newest time. Best effort takes any publisher's clock.
            clock_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
            node.create_subscription(Clock, "/clock", self._on_clock, clock_qos, raw=True)
        # The contract's topics are subscribed at once, with the type and the QoS it gives them.
        known = {node.resolve_topic_name(t.name): t for t in contract.TOPICS}
        self.pending = []  # resolved topics outside the contract: subscribed once a publisher appears
        self.fallback_qos = {}
        for name in requested:
            try:
                resolved = node.resolve_topic_name(name)
            except Exception as error:
                raise BagError(f"topic {name!r}: not a valid topic name: {error}") from None
            if resolved in self.subscriptions or resolved in self.pending:
                continue
            if resolved in known:
                publisher_qos = qos_profile(known[resolved].qos)
                self.fallback_qos[resolved] = publisher_qos
                self._subscribe(resolved, known[resolved].type, subscription_qos([publisher_qos]))
            else:
                self.pending.append(resolved)
        if self.pending or every_topic:
            self.discover()
            node.create_timer(DISCOVERY_PERIOD, self.discover)

    def _subscribe(self, topic: str, msgtype: str, qos) -> None:
        if msgtype not in typestore().types:
            self.say(f"warning: {topic}: type {msgtype} is not in the ROS 2 Jazzy message set; not recorded")
            self.skipped.add(topic)
            return
        try:
            cls = message_class(msgtype)
        except BagError as error:
            self.say(f"warning: {topic}: {error}; not recorded")
            self.skipped.add(topic)
            return
        self.subscriptions[topic] = self.node.create_subscription(
            cls, topic, self._callback(topic, msgtype), qos, raw=True)  # fmt: skip

    def discover(self) -> None:
        if self.every_topic:
            self._discover_every_topic()
        if not self.pending:
            return
        types = dict(self.node.get_topic_names_and_types())
        for topic in list(self.pending):
            if not types.get(topic):
                continue
            offers = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not offers:
                continue
            self.pending.remove(topic)
            self._subscribe(topic, types[topic][0], subscription_qos(offers))
            if topic in self.subscriptions:
                self.say(f"recording {topic} ({types[topic][0]})")

    def _discover_every_topic(self) -> None:
        """rosbag2's --all: every topic that has a publisher, as it appears; hidden topics (a name
        part starting with _) are left out, as rosbag2 does without --include-hidden-topics."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self.skipped or topic in self.pending or not types:
                continue
            if any(part.startswith("_") for part in topic.split("/")):
                continue
            offers = [info.qos_profile for info in self.node.get_publishers_info_by_topic(topic)]
            if not offers:
                continue
            self._subscribe(topic, types[0], subscription_qos(offers))
            if topic in self.subscriptions:
                self.say(f"recording {topic} ({types[0]})")

    def _on_clock(self, data: bytes) -> None:
        if len(data) >= 12 and data[1] == 1:  # little-endian CDR: int32 sec, uint32 nanosec
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            self.sim_time_ns = sec * 1_000_000_000 + nanosec

    def _callback(self, topic: str, msgtype: str):
        def on_message(data: bytes, info) -> None:
            if self.use_sim_time:
                stamp = self.sim_time_ns
            else:  # the middleware's reception time, on the system clock = ROS time without sim time
                stamp = int(info.get("received_timestamp") or 0) or time.time_ns()
            connection = self.connections.get(topic)
            if connection is None:
                connection = self._add_connection(topic, msgtype)
                # What a supervisor waits for before it stops the recorder (stewart_ros.demo).
                self.say(f"first message on {topic}")
            self.writer.write(connection, stamp, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.total += 1

        return on_message

    def _add_connection(self, topic: str, msgtype: str):
        offers = [qos_from_rclpy(info.qos_profile) for info in self.node.get_publishers_info_by_topic(topic)]
        if not offers:  # the publisher has already left the graph
            offers = [qos_from_rclpy(self.fallback_qos.get(topic) or qos_profile(contract.SHALLOW))]
        connection = self.writer.add_connection(topic, msgtype, typestore=typestore(), offered_qos_profiles=offers)
        self.connections[topic] = connection
        return connection


def default_bag_name(now: float | None = None) -> str:
    """rosbag2's name for a bag recorded without -o: rosbag2_YYYY_MM_DD-HH_MM_SS, local time."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def record(out, topics: Iterable[str] = (), use_sim_time: bool = False, ros_args=(), say: Callable = print,
           every_topic: bool = False) -> int:  # fmt: skip
    """Record topics (default: every topic of the contract; ``every_topic``: every topic with a
    publisher, as rosbag2's --all) into a new bag directory ``out`` until SIGINT/SIGTERM. Returns 0
    after a clean stop; raises BagError for a bad output or topic."""
    out = Path(out)
    if out.exists() or out.is_symlink():
        raise BagError(f"{out}: exists already; a bag is never overwritten, choose a new directory")
    if not out.name:
        raise BagError(f"{out}: not a valid bag directory name")
    topics = list(topics)
    if every_topic and topics:
        raise BagError("give topics or --all, not both")
    requested = [] if every_topic else topics or list(DEFAULT_TOPICS)
    writer = None
    custom_data = {"stewart_ros.recorder": "stewart-ros bag record",
                   "stewart_ros.time": "sim_time (/clock)" if use_sim_time else "ros_time (system clock)"}  # fmt: skip

    with StopSignals() as stop:
        context = init_ros(ros_args, "stewart-ros-bag-record")
        node = executor = recorder = None
        failure: BaseException | None = None
        try:
            overrides = [Parameter("use_sim_time", value=True)] if use_sim_time else []
            node = Node("stewart_bag_recorder", context=context, parameter_overrides=overrides)
            recorder = _Recorder(node, requested, use_sim_time, say, every_topic)  # checks the topics before the bag exists
            recorder.writer = writer = open_bag(out, custom_data)  # an empty, valid bag if nothing arrives
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            listed = sorted(recorder.subscriptions) + [f"{t} (once published)" for t in recorder.pending]
            if every_topic:
                listed.append("every other topic once published")
            say(f"recording to {out}: {', '.join(listed)}")
            while not stop.event.is_set():
                executor.spin_once(timeout_sec=0.1)
            # Take what the middleware has already delivered, until it has been quiet for DRAIN_IDLE.
            deadline, quiet_since, before = time.monotonic() + DRAIN_LIMIT, time.monotonic(), recorder.total
            while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_IDLE:
                executor.spin_once(timeout_sec=0.02)
                if recorder.total != before:
                    before, quiet_since = recorder.total, time.monotonic()
        except BaseException as error:  # noqa: B036 - the bag must be closed whatever stops us
            failure = error
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
            context.try_shutdown()
            result = close_bag(out, writer, recorder.total if recorder else 0, failure)
        if failure is not None and not isinstance(failure, (BagError, KeyboardInterrupt)):
            state = "the bag holds what was received before" if result else "no bag was kept"
            raise BagFailure(f"{out}: recording failed: {type(failure).__name__}: {failure}; {state}") from failure
        if isinstance(failure, BagError):
            raise failure
        if recorder is not None and result:
            for topic in sorted(recorder.counts):
                say(f"  {topic}: {recorder.counts[topic]} messages")
            say(f"wrote {recorder.total} messages on {len(recorder.counts)} topics to {out}"
                + (f" (stopped by {signal.Signals(stop.received).name})" if stop.received else ""))  # fmt: skip
            if recorder.total == 0:
                say("warning: no message was received; the bag is empty")
        return 0
