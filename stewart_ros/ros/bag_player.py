"""``stewart-ros bag play``: a small rosbag2 player built on ``rosbags`` (rosbag2 is not on PyPI). It
publishes a bag's recorded bytes with the recorded timing and QoS, optionally /clock from the bag
time, as ``ros2 bag play`` does."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import tempfile
import time
from typing import Callable, Iterable

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from stewart_ros.bags.store import BagError, read_bag
from stewart_ros.ros.bag_common import StopSignals, init_ros, message_class
from stewart_ros.ros.bag_qos import densest_second, playback_qos
from stewart_ros.ros.topics import CLOCK_QOS

MATCH_SETTLE = 0.5  # s played later once every topic has a subscriber (play --wait-for-subscribers)
ACK_WAIT = 10.0  # s at most, for all topics together, for the subscribers to acknowledge the last messages

# Fast DDS (the rmw of the ROS 2 wheels) sends a reliable writer's heartbeat every 3 s, and readers
# acknowledge what they got only in answer to one: waiting for the acknowledgements of the last
# messages took 0-3 s per topic. The player's writers beat every 50 ms instead.
_FAST_HEARTBEATS = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="stewart_ros_bag_player" is_default_profile="true">
    <times><heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
"""
_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


@contextlib.contextmanager
def fast_heartbeats():
    """While rclpy starts in this block: Fast DDS's default writer profile with 50 ms heartbeats,
    unless the user gives Fast DDS profiles of their own (or another rmw is used)."""
    if (
        any(os.environ.get(name) for name in _PROFILE_VARIABLES)
        or os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp"
    ):
        yield
        return
    with tempfile.NamedTemporaryFile("w", suffix=".xml", prefix="stewart_ros_bag_player_") as profile:
        profile.write(_FAST_HEARTBEATS)
        profile.flush()
        for name in _PROFILE_VARIABLES:
            os.environ[name] = profile.name
        try:
            yield
        finally:
            for name in _PROFILE_VARIABLES:
                os.environ.pop(name, None)


def play(
    bag_path,
    rate: float = 1.0,
    loop: bool = False,
    clock_hz: float | None = None,
    topics: Iterable[str] | None = None,
    delay: float = 0.0,
    wait_for_subscribers: float = 0.0,
    start_offset: float = 0.0,
    ros_args=(),
    say: Callable = print,
) -> int:
    """Publish a bag's messages (the recorded bytes) with the recorded timing scaled by 1/rate, until
    the end (or SIGINT/SIGTERM with ``loop``). ``clock_hz``: also publish /clock from the bag time at
    that rate and before each message (a recorded /clock is then not played). ``start_offset``:
    begin that many seconds of bag time after the bag's first message (each pass of a loop too)."""
    if not (rate > 0 and math.isfinite(rate)):
        raise BagError(f"--rate must be a positive number, got {rate}")
    if clock_hz is not None and not (clock_hz > 0 and math.isfinite(clock_hz)):
        raise BagError(f"--clock must be a positive rate in Hz, got {clock_hz}")
    if not (start_offset >= 0 and math.isfinite(start_offset)):
        raise BagError(f"--start-offset must be a number of seconds >= 0, got {start_offset}")
    # --topics names as the bag spells them: absolute, or relative to / (``platform/pose``).
    bag = read_bag(bag_path, None if topics is None else ["/" + name.lstrip("/") for name in topics])
    messages = bag.messages
    if clock_hz is not None and any(name == "/clock" for name, _, _ in messages):
        say("note: the bag's own /clock is not played (--clock publishes it from the bag time)")
        messages = [m for m in messages if m[0] != "/clock"]
    classes = {
        name: message_class(topic.msgtype)
        for name, topic in bag.topics.items()
        if not (clock_hz is not None and name == "/clock")
    }
    if not messages:
        say(f"{bag.path}: no messages to play")
        return 0
    # As rosbag2: the offset counts from the bag's start, and the playback's time zero is there.
    t0 = bag.messages[0][1] + round(start_offset * 1e9)
    if t0 > bag.messages[-1][1]:
        raise BagError(
            f"{bag.path}: --start-offset {start_offset:g} s is past the end of the bag "
            f"({(bag.messages[-1][1] - bag.messages[0][1]) * 1e-9:.9f} s)"
        )
    messages = [m for m in messages if m[1] >= t0]
    if not messages:
        say(f"{bag.path}: no messages to play after --start-offset {start_offset:g} s")
        return 0

    with StopSignals() as stop:
        with fast_heartbeats():
            context = init_ros(ros_args, "stewart-ros-bag-play")
            node = None
        try:
            with fast_heartbeats():  # the participant may be made with the first node
                node = Node("stewart_bag_player", context=context)
            stamps: dict[str, list[int]] = {name: [] for name in classes}
            for topic, stamp, _ in messages:
                stamps[topic].append(stamp)
            publishers = {
                name: node.create_publisher(
                    cls, name, playback_qos(bag.topics[name].offered_qos, densest_second(stamps[name], rate))
                )
                for name, cls in classes.items()
            }
            clock_publisher = None
            if clock_hz is not None:
                clock_publisher = node.create_publisher(Clock, "/clock", CLOCK_QOS)
            if wait_for_subscribers > 0:
                deadline = time.monotonic() + wait_for_subscribers
                while time.monotonic() < deadline and not stop.event.is_set():
                    if all(p.get_subscription_count() > 0 for p in publishers.values()):
                        # Discovery is not simultaneous on both sides: a sample sent before the
                        # subscriber has matched this publisher arrives later, in a burst of repairs.
                        stop.event.wait(MATCH_SETTLE)
                        break
                    stop.event.wait(0.02)
            if delay > 0:
                stop.event.wait(delay)

            def publish_clock(bag_ns: int) -> None:
                sec, nanosec = divmod(int(bag_ns), 1_000_000_000)
                clock_publisher.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))

            period = 1.0 / clock_hz if clock_hz else math.inf
            say(
                f"playing {len(messages)} messages on {len(publishers)} topics from {bag.path}"
                f" (rate {rate:g}{', loop' if loop else ''}{f', /clock at {clock_hz:g} Hz' if clock_hz else ''})"
            )
            passes = 0
            while not stop.event.is_set():
                start = time.monotonic()
                next_tick = start
                for topic, stamp, data in messages:
                    due = start + (stamp - t0) * 1e-9 / rate
                    while not stop.event.is_set():
                        now = time.monotonic()
                        if clock_publisher is not None and next_tick <= min(now, due):
                            publish_clock(t0 + round((next_tick - start) * rate * 1e9))
                            next_tick += period
                            continue
                        if now >= due:
                            break
                        stop.event.wait(min(due, next_tick) - now)
                    if stop.event.is_set():
                        break
                    if clock_publisher is not None:
                        publish_clock(stamp)
                    publishers[topic].publish(data)
                passes += 1
                played_s = time.monotonic() - start
                if not loop:
                    break
            if not stop.event.is_set():  # reliable subscribers get the last messages before we leave
                deadline = time.monotonic() + ACK_WAIT
                for publisher in publishers.values():
                    publisher.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
            span = (messages[-1][1] - t0) * 1e-9 / rate
            say(
                f"played {passes} pass(es)"
                + (f", stopped by {signal.Signals(stop.received).name}" if stop.received else "")
                + (f"; the last in {played_s:.3f} s for {span:.3f} s of bag time at rate {rate:g}" if passes else "")
            )
        finally:
            if node is not None:
                node.destroy_node()
            context.try_shutdown()
    return 0
