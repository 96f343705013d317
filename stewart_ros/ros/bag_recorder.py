"""``stewart-ros bag record``: a small rosbag2 recorder built on ``rosbags`` (rosbag2 is not on
PyPI). The bag format, and reading bags, are in stewart_ros.bags.

Recording subscribes to the serialized messages (``raw=True``: the CDR bytes are stored as they
arrive, never converted) with QoS that matches the publishers (reliable; transient local for
``platform/trajectory``, so a trajectory published before the recorder started is still recorded)
and ``keep all`` history (as rosbag2 does for publishers that do not report a depth). A message's
bag time is its receive time on the system clock (the middleware's reception time), or with
``use_sim_time`` the simulated time at its publication: its source timestamp placed between those
of the /clock messages (stewart_ros.bags.sim_time), so that neither the order in which the callbacks
take messages nor the recorder's lag moves it. SIGINT/SIGTERM stop it: the messages already
delivered are taken and written, those held for a later /clock too, and the bag is closed. A failure before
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
from stewart_ros.bags.sim_time import SimTimeStamper
from stewart_ros.bags.store import BagError, BagFailure, typestore
from stewart_ros.bags.writer import close_bag, open_bag
from stewart_ros.ros.bag_common import StopSignals, init_ros, message_class
from stewart_ros.ros.bag_qos import qos_from_rclpy, subscription_qos
from stewart_ros.ros.topics import qos_profile

# Recorded when no topic is named: the contract's (stewart_ros.contract) recorded topics.
DEFAULT_TOPICS = [t.name for t in contract.TOPICS if t.recorded]
DISCOVERY_PERIOD = 0.5  # s between graph look-ups for topics outside the contract
DRAIN_IDLE = 0.1  # s without taking a message received before the stop signal that ends the drain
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
        self.received: set[str] = set()
        # After a stop signal (its time, ns of the system clock, the middleware's reception clock):
        # what was received before it is still taken, what was received after it is not recorded,
        # so that a publisher that goes on does not keep the drain going.
        self.stop_ns: int | None = None
        self.taken_before_stop = 0
        self.total = 0
        self.subscriptions = {}
        self.takers: list[tuple] = []  # (subscription, its callback): what take_all takes from
        self.skipped: set[str] = set()
        self.stamper = SimTimeStamper() if use_sim_time else None
        self._marks = progress_marks_ns()  # bag times (sim time) it says it has recorded up to
        self._next_mark = next(self._marks)
        self.started = False
        # The contract's topics are subscribed at the start, with the type and the QoS it gives them.
        known = {node.resolve_topic_name(t.name): t for t in contract.TOPICS}
        self.planned = {}  # resolved topic of the contract: (type, QoS)
        self.pending = []  # resolved topics outside the contract: subscribed once a publisher appears
        self.fallback_qos = {}
        for name in requested:
            try:
                resolved = node.resolve_topic_name(name)
            except Exception as error:
                raise BagError(f"topic {name!r}: not a valid topic name: {error}") from None
            if resolved in self.planned or resolved in self.pending:
                continue
            if resolved in known:
                publisher_qos = qos_profile(known[resolved].qos)
                self.fallback_qos[resolved] = publisher_qos
                self.planned[resolved] = (known[resolved].type, subscription_qos([publisher_qos]))
            else:
                self.pending.append(resolved)
        if use_sim_time:
            # Its own deep /clock queues rather than the node clock: rclpy's time source keeps only
            # the newest /clock. A reliable one gets every /clock of a reliable publisher (a lost one
            # would widen the interval a message is placed in), a best-effort one takes any
            # publisher's; the stamper drops the second copy. The recorded topics are subscribed once
            # the first /clock has come (rosbag2 waits for it too): a message taken before the
            # clock's subscription had matched its publisher could only be guessed at.
            for reliability in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
                clock_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=reliability)
                clock = node.create_subscription(Clock, "/clock", self._on_clock, clock_qos, raw=True)
                self.takers.append((clock, self._on_clock))
            node.create_timer(0.1, self._release_overdue)
        else:
            self.start()

    def start(self) -> None:
        """Subscribe to the recorded topics (and look for those outside the contract)."""
        self.started = True
        for topic, (msgtype, qos) in self.planned.items():
            self._subscribe(topic, msgtype, qos)
        if self.pending or self.every_topic:
            self.discover()
            self.node.create_timer(DISCOVERY_PERIOD, self.discover)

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
        callback = self._callback(topic, msgtype)
        self.subscriptions[topic] = self.node.create_subscription(cls, topic, callback, qos, raw=True)
        self.takers.append((self.subscriptions[topic], callback))

    def take_all(self, most: int = 200) -> int:
        """Take up to ``most`` queued messages of each subscription and handle them; how many.
        rclpy's executor builds a wait set and a task for each message: taking them here doubled the
        rate a recorder keeps up with (bench/bench_bags.py), which ten 1 kHz topics need."""
        taken = 0
        for subscription, callback in self.takers:
            with subscription.handle:
                for _ in range(most):
                    message = subscription.handle.take_message(subscription.msg_type, True)
                    if message is None:
                        break
                    callback(*message)
                    taken += 1
        return taken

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

    def _on_clock(self, data: bytes, info) -> None:
        if len(data) >= 12 and data[1] == 1:  # little-endian CDR: int32 sec, uint32 nanosec
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            source = int(info.get("source_timestamp") or 0) or time.time_ns()
            self._write(self.stamper.add_clock(source, sec * 1_000_000_000 + nanosec, time.time_ns()))
            if not self.started:
                self.say(f"first /clock ({sec}.{nanosec:09d} s): subscribing to the recorded topics")
                self.start()

    def _release_overdue(self) -> None:
        self._write(self.stamper.release_overdue(time.time_ns()))

    def flush(self) -> None:
        """Write every message still held for a later /clock (at a stop)."""
        if self.stamper is not None:
            self._write(self.stamper.flush(time.time_ns()))

    def _write(self, released) -> None:
        for stamp, (topic, msgtype, data) in released:
            connection = self.connections.get(topic)
            if connection is None:
                connection = self._add_connection(topic, msgtype)
            self.writer.write(connection, stamp, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.total += 1
            if self.stamper is not None and stamp >= self._next_mark:
                # What a supervisor waits for before it stops a recorder that lags behind the run
                # (stewart_ros.apps.demo): bag times are in order, so all before it is written.
                self.say(f"recorded {self._next_mark * 1e-9:g} s of simulation time")
                while stamp >= self._next_mark:
                    self._next_mark = next(self._marks)

    def _callback(self, topic: str, msgtype: str):
        def on_message(data: bytes, info) -> None:
            received = int(info.get("received_timestamp") or 0) or time.time_ns()
            if self.stop_ns is not None:
                if received > self.stop_ns:
                    return
                self.taken_before_stop += 1
            if topic not in self.received:
                self.received.add(topic)
                # What a supervisor waits for before it stops the recorder (stewart_ros.apps.demo).
                self.say(f"first message on {topic}")
            if self.stamper is not None:
                source = int(info.get("source_timestamp") or 0) or time.time_ns()
                self._write(self.stamper.add_message(source, (topic, msgtype, data), time.time_ns()))
            else:  # the middleware's reception time, on the system clock = ROS time without sim time
                self._write([(received, (topic, msgtype, data))])

        return on_message

    def _add_connection(self, topic: str, msgtype: str):
        offers = [qos_from_rclpy(info.qos_profile) for info in self.node.get_publishers_info_by_topic(topic)]
        if not offers:  # the publisher has already left the graph
            offers = [qos_from_rclpy(self.fallback_qos.get(topic) or qos_profile(contract.SHALLOW))]
        connection = self.writer.add_connection(topic, msgtype, typestore=typestore(), offered_qos_profiles=offers)
        self.connections[topic] = connection
        return connection


def progress_marks_ns():
    """1, 2, 5, 10, 20, 50, ... s (in ns): a few progress lines for a run of any length."""
    decade = 1
    while True:
        for step in (1, 2, 5):
            yield step * decade * 1_000_000_000
        decade *= 10


def default_bag_name(now: float | None = None) -> str:
    """rosbag2's name for a bag recorded without -o: rosbag2_YYYY_MM_DD-HH_MM_SS, local time."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def record(
    out,
    topics: Iterable[str] = (),
    use_sim_time: bool = False,
    ros_args=(),
    say: Callable = print,
    every_topic: bool = False,
) -> int:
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
    custom_data = {
        "stewart_ros.recorder": "stewart-ros bag record",
        "stewart_ros.time": "sim_time (/clock)" if use_sim_time else "ros_time (system clock)",
    }

    with StopSignals() as stop:
        context = init_ros(ros_args, "stewart-ros-bag-record")
        node = executor = recorder = None
        failure: BaseException | None = None
        try:
            overrides = [Parameter("use_sim_time", value=True)] if use_sim_time else []
            node = Node("stewart_bag_recorder", context=context, parameter_overrides=overrides)
            recorder = _Recorder(
                node, requested, use_sim_time, say, every_topic
            )  # checks the topics before the bag exists
            recorder.writer = writer = open_bag(out, custom_data)  # an empty, valid bag if nothing arrives
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            listed = sorted(recorder.planned) + [f"{t} (once published)" for t in recorder.pending]
            if every_topic:
                listed.append("every other topic once published")
            say(
                f"recording to {out}: {', '.join(listed)}"
                + (" (once the first /clock has come)" if use_sim_time else "")
            )
            spin_due = 0.0
            while not stop.event.is_set():
                if not recorder.take_all():
                    executor.spin_once(timeout_sec=0.1)  # until something comes (handled there too)
                elif time.monotonic() >= spin_due:  # the timers (discovery, held messages), now and then
                    executor.spin_once(timeout_sec=0.0)
                    spin_due = time.monotonic() + 0.01
            # Take what the middleware had received before the signal, until none of it has come for
            # DRAIN_IDLE; then write what is held for a later /clock.
            recorder.stop_ns = time.time_ns()
            deadline, quiet_since, before = time.monotonic() + DRAIN_LIMIT, time.monotonic(), 0
            while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_IDLE:
                if not recorder.take_all():
                    executor.spin_once(timeout_sec=0.02)
                if recorder.taken_before_stop != before:
                    before, quiet_since = recorder.taken_before_stop, time.monotonic()
            recorder.flush()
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
            say(
                f"wrote {recorder.total} messages on {len(recorder.counts)} topics to {out}"
                + (f" (stopped by {signal.Signals(stop.received).name})" if stop.received else "")
            )
            if recorder.total == 0:
                say("warning: no message was received; the bag is empty")
        return 0
