"""ROS 2 bags of stewart_ros runs: record, play, convert to Rerun and report (``stewart-ros bag``).

rosbag2 is not on PyPI, so this is a small recorder and player built on ``rosbags``. The bags are
rosbag2 bags: a directory with one MCAP file (profile ``ros2``, CDR messages, ``ros2msg`` schemas of
the ROS 2 Jazzy message set) and the ``metadata.yaml`` of rosbag2 version 9 (what rosbag2 Jazzy
writes: ``storage_identifier: mcap``, per topic the ``offered_qos_profiles`` of the publishers, as
rosbag2 serialises them, and the ``type_description_hash``), meant for ``ros2 bag play/info`` on a
full ROS install (not tried here: rosbag2 is not installable from PyPI). Unlike rosbag2, the MCAP
channels carry no ``topic_type_hash`` (rosbags does not write it; rosbag2 treats it as optional)
and ``ros_distro`` reads ``rosbags``.

* Recording subscribes to the serialized messages (``raw=True``: the CDR bytes are stored as they
  arrive, never converted) with QoS that matches the publishers (reliable; transient local for
  ``platform/trajectory``, so a trajectory published before the recorder started is still
  recorded) and ``keep all`` history (as rosbag2 does for publishers that do not report a depth).
  A message's bag time is its receive time on the node clock: the middleware's reception time of
  the system clock, or with ``use_sim_time`` the simulation clock (/clock) at the callback.
  SIGINT/SIGTERM stop it: the messages already delivered are taken and written, and the bag is
  closed. A failure before the first message removes the bag directory; a bag that cannot be
  closed is renamed ``OUT.incomplete`` (never a half-written bag under the requested name).
* Playing publishes the recorded bytes with the recorded timing and QoS, optionally /clock.
* ``to_rrd`` and ``report`` read the bag offline (no ROS): message stamps are simulation time.
"""

from __future__ import annotations

import importlib
import io
import math
import os
import shutil
import signal
import struct
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

# Topics of msg_docs/README.md: relative names (resolved against the node's namespace), their type
# and the QoS of their publishers (reliability, durability), as in stewart_ros.ros.common.
CONTRACT_TOPICS: dict[str, tuple[str, str]] = {
    "leg_forces": ("std_msgs/msg/Float64MultiArray", "volatile"),
    "joint_states": ("sensor_msgs/msg/JointState", "volatile"),
    "platform/pose": ("geometry_msgs/msg/PoseStamped", "volatile"),
    "platform/twist": ("geometry_msgs/msg/TwistStamped", "volatile"),
    "platform/trajectory": ("trajectory_msgs/msg/MultiDOFJointTrajectory", "transient_local"),
    "platform/pose_setpoint": ("geometry_msgs/msg/PoseStamped", "volatile"),
    "platform/desired_pose": ("geometry_msgs/msg/PoseStamped", "volatile"),
    "platform/desired_twist": ("geometry_msgs/msg/TwistStamped", "volatile"),
    "/clock": ("rosgraph_msgs/msg/Clock", "volatile"),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", "volatile"),
}
BAG_VERSION = 9  # rosbag2 Jazzy's metadata version
DISCOVERY_PERIOD = 0.5  # s between graph look-ups for topics outside the contract
MATCH_SETTLE = 0.5  # s played later once every topic has a subscriber (play --wait-for-subscribers)
DRAIN_IDLE = 0.1  # s without a delivered message that ends the drain after a stop signal
DRAIN_LIMIT = 5.0  # s at most spent draining


class BagError(ValueError):
    """A bag (or an output) that cannot be used; the message names the place and says why."""


class BagFailure(BagError):
    """Recording or playing failed while running (not bad input); the message says what happened
    to the bag."""


_TYPESTORE = None


def typestore():
    """The ROS 2 Jazzy message set of rosbags (definitions, type hashes, CDR (de)serialisation)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


# -- QoS ---------------------------------------------------------------------------------------


def qos_from_rclpy(profile):
    """An rclpy QoSProfile (e.g. a publisher's, from the graph) as a rosbags Qos; durations in
    whole sec + nsec, so rclpy's Infinite becomes rmw's RMW_DURATION_INFINITE (9223372036 s
    854775807 ns), as rosbag2 writes it."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    def duration(d):
        return QosTime(*divmod(int(d.nanoseconds), 1_000_000_000))

    def enum(kind, policy):
        try:
            return kind(int(policy))
        except ValueError:
            return kind.UNKNOWN

    return Qos(
        enum(QosHistory, profile.history), int(profile.depth), enum(QosReliability, profile.reliability),
        enum(QosDurability, profile.durability), duration(profile.deadline), duration(profile.lifespan),
        enum(QosLiveliness, profile.liveliness), duration(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )  # fmt: skip


def _contract_publisher_qos(durability: str):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1 if durability == "transient_local" else 10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)  # fmt: skip


def _subscription_qos(offers) -> object:
    """What the recorder requests, given the publishers' offers (rclpy QoSProfiles): reliable if
    all offer reliable, transient local if all offer it (rosbag2's adapt_request_to_offers); keep
    all, so a burst is never dropped on the recorder's side."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)  # fmt: skip


def _playback_qos(offers):
    """What the player offers, from the recorded offers (rosbags Qos): their reliability and
    durability when all agree (rosbag2's adapt_offer_to_recorded_offers), else reliable volatile.
    Depth 1 for transient local (a late subscriber gets the latest message, as from the original
    publisher), else 100."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.interfaces import QosDurability, QosReliability

    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    if offers and len({(o.reliability, o.durability) for o in offers}) == 1:
        if offers[0].reliability == QosReliability.BEST_EFFORT:
            reliability = ReliabilityPolicy.BEST_EFFORT
        if offers[0].durability == QosDurability.TRANSIENT_LOCAL:
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    depth = 1 if durability == DurabilityPolicy.TRANSIENT_LOCAL else 100
    return QoSProfile(depth=depth, reliability=reliability, durability=durability)


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``; BagError when its package is not installed."""
    package, kind, name = (msgtype.split("/") + ["", ""])[:3]
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type {msgtype}: its Python package is not installed") from None


# -- reading -----------------------------------------------------------------------------------


@dataclass
class BagTopic:
    name: str
    msgtype: str
    offered_qos: list  # rosbags Qos
    count: int


@dataclass
class Bag:
    """A bag read into memory: its topics and its messages (topic, bag time ns, CDR bytes), in
    bag-time order (equal times keep the recorded order)."""

    path: Path
    topics: dict[str, BagTopic]
    messages: list[tuple[str, int, bytes]]
    metadata: dict = field(default_factory=dict)

    def of(self, topic: str) -> list[tuple[int, bytes]]:
        return [(t, data) for name, t, data in self.messages if name == topic]


def read_bag(path, topics: Iterable[str] | None = None) -> Bag:
    """Read a bag (a rosbag2 directory or a single .mcap file); BagError names what is wrong."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (expected a rosbag2 bag directory)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 bag: it has no metadata.yaml")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags raises ReaderError, but corrupt files also give others
        raise BagError(f"{path}: not a readable rosbag2 bag: {error}") from None
    try:
        wanted = None if topics is None else set(topics)
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and (missing := wanted - {c.topic for c in reader.connections}):
            raise BagError(f"{path}: no topic(s) {', '.join(sorted(missing))} in the bag "
                           f"(it has {', '.join(sorted({c.topic for c in reader.connections})) or 'none'})")  # fmt: skip
        info: dict[str, BagTopic] = {}
        for c in connections:
            if c.topic in info and info[c.topic].msgtype != c.msgtype:
                raise BagError(f"{path}: topic {c.topic} has two types ({info[c.topic].msgtype}, {c.msgtype})")
            offers = list(getattr(c.ext, "offered_qos_profiles", []) or [])
            info.setdefault(c.topic, BagTopic(c.topic, c.msgtype, offers, 0))
        messages = []
        if connections:
            for connection, timestamp, data in reader.messages(connections=connections):
                messages.append((connection.topic, int(timestamp), bytes(data)))
                info[connection.topic].count += 1
        messages.sort(key=lambda m: m[1])  # the storage reader merges chunks; a stable sort keeps ties
        # rosbags skips what it cannot parse in a damaged chunk (and its MCAP chunks carry no CRC):
        # the counts of metadata.yaml (or the MCAP statistics) tell a damaged bag from a good one.
        expected: dict[str, int] = {}
        for c in connections:
            expected[c.topic] = expected.get(c.topic, 0) + int(c.msgcount)
        short = [f"{name}: {info[name].count} of {count}" for name, count in expected.items() if info[name].count != count]
        if short:
            raise BagError(f"{path}: corrupt bag, the messages read differ from its index ({'; '.join(short)})")
        metadata = {"duration": reader.duration, "start_time": reader.start_time, "message_count": reader.message_count,
                    "ros_distro": getattr(reader, "ros_distro", None)}  # fmt: skip
    except BagError:
        raise
    except Exception as error:
        raise BagError(f"{path}: corrupt bag, reading its messages failed: {error}") from None
    finally:
        try:
            reader.close()
        except Exception:
            pass
    return Bag(path, info, messages, metadata)


def _format_size(size: int) -> str:
    value, unit = float(size), 0
    while value >= 1024 and unit < 4:
        value, unit = value / 1024, unit + 1
    return f"{value:.{0 if unit == 0 else 1}f} {('B', 'KiB', 'MiB', 'GiB', 'TiB')[unit]}"


def _format_time(ns: int) -> str:
    seconds, fraction = divmod(int(ns), 1_000_000_000)
    return f"{time.strftime('%b %e %Y %H:%M:%S', time.localtime(seconds))}.{fraction:09d} ({seconds}.{fraction:09d})"


def _format_qos(offers: list) -> str:
    """The offered profiles as words (history and depth only where a publisher reported them)."""
    words = []
    for qos in offers:
        text = f"{qos.reliability.name.lower()}, {qos.durability.name.lower()}"
        if qos.history.name != "UNKNOWN":
            text += f", {qos.history.name.lower()} {qos.depth}"
        words.append(text)
    return "; ".join(words) or "unknown"


def info(bag_path) -> str:
    """What ``ros2 bag info`` prints of a bag (files, size, storage, duration, start and end, message
    counts, per topic its type, count and serialization format), and each topic's offered QoS. From
    the bag's metadata: the messages are not read."""
    from rosbags.rosbag2 import Reader

    path = Path(bag_path)
    if not path.exists():
        raise BagError(f"{path}: no such bag (expected a rosbag2 bag directory)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 bag: it has no metadata.yaml")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:
        raise BagError(f"{path}: not a readable rosbag2 bag: {error}") from None
    try:
        if path.is_dir():
            import yaml

            metadata = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            files, storage = list(metadata["relative_file_paths"]), metadata["storage_identifier"]
            start = int(metadata["starting_time"]["nanoseconds_since_epoch"])
            duration = int(metadata["duration"]["nanoseconds"])
        else:
            files, storage = [path.name], path.suffix.lstrip(".")
            start, duration = reader.start_time, reader.duration
        count = reader.message_count
        if count == 0:  # rosbags reports a sentinel start for an empty bag
            start = duration = 0
        size = sum((path / f if path.is_dir() else path).stat().st_size for f in files)
        topics: dict[str, list] = {}
        for c in reader.connections:
            entry = topics.setdefault(c.topic, [c.msgtype, 0, getattr(c.ext, "serialization_format", "cdr"), []])
            entry[1] += int(c.msgcount)
            entry[3] += list(getattr(c.ext, "offered_qos_profiles", []) or [])
        distro = reader.ros_distro or "unknown"
    except (KeyError, TypeError, ValueError, OSError) as error:
        raise BagError(f"{path}: not a readable rosbag2 bag: {error}") from None
    finally:
        reader.close()
    pad = " " * 19
    lines = ["", f"Files:             {files[0] if files else ''}"] + [pad + f for f in files[1:]]
    lines += [f"Bag size:          {_format_size(size)}", f"Storage id:        {storage}",
              f"ROS Distro:        {distro}",
              f"Duration:          {duration // 1_000_000_000}.{duration % 1_000_000_000:09d}s",
              f"Start:             {_format_time(start)}", f"End:               {_format_time(start + duration)}",
              f"Messages:          {count}"]  # fmt: skip
    rows = [f"Topic: {name} | Type: {msgtype} | Count: {n} | Serialization Format: {serialization} | "
            f"QoS: {_format_qos(offers)}" for name, (msgtype, n, serialization, offers) in topics.items()]  # fmt: skip
    lines.append("Topic information: " + (rows[0] if rows else ""))
    lines += [pad + row for row in rows[1:]]
    return "\n".join(lines)


def deserialize(bag: Bag, topic: str, index: int, timestamp: int, data: bytes):
    try:
        return typestore().deserialize_cdr(data, bag.topics[topic].msgtype)
    except Exception as error:
        raise BagError(f"{bag.path}: topic {topic}, message {index} (bag time {timestamp} ns): cannot decode "
                       f"{bag.topics[topic].msgtype}: {error}") from None  # fmt: skip


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def find_topic(bag: Bag, relative: str) -> str | None:
    """The bag topic that is the contract's ``relative`` topic, under whatever namespace."""
    exact = "/" + relative.lstrip("/")
    if exact in bag.topics:
        return exact
    matches = [name for name in bag.topics if name.endswith(exact)]
    if len(matches) > 1:
        raise BagError(f"{bag.path}: several {relative} topics ({', '.join(matches)}); keep one with --topics")
    return matches[0] if matches else None


@dataclass
class PoseSeries:
    stamps: np.ndarray  # (N,) int64 ns, strictly increasing (duplicates of a stamp dropped)
    positions: np.ndarray  # (N, 3) m
    rotations: np.ndarray  # (N, 3, 3)


@dataclass
class TwistSeries:
    stamps: np.ndarray  # (N,) int64 ns, strictly increasing (duplicates of a stamp dropped)
    linear: np.ndarray  # (N, 3) m/s, base frame
    angular: np.ndarray  # (N, 3) rad/s, base frame


@dataclass
class RunSeries:
    """What a bag holds about a run, by message stamp (simulation time)."""

    pose: PoseSeries | None
    desired: PoseSeries | None
    joint_stamps: np.ndarray | None = None  # (N,) int64 ns
    lengths: np.ndarray | None = None  # (N, 6) m
    efforts: np.ndarray | None = None  # (N, 6) N
    command_times: np.ndarray | None = None  # (M,) bag time ns (leg_forces has no stamp)
    commands: np.ndarray | None = None  # (M, 6) N
    twist: TwistSeries | None = None
    desired_twist: TwistSeries | None = None
    topics: dict = field(default_factory=dict)  # role -> bag topic name


def _twists(bag: Bag, topic: str) -> TwistSeries | None:
    stamps, linear, angular, seen = [], [], [], set()
    for index, (t, data) in enumerate(bag.of(topic)):
        message = deserialize(bag, topic, index, t, data)
        stamp = _stamp_ns(message.header)
        v, w = message.twist.linear, message.twist.angular
        values = (v.x, v.y, v.z, w.x, w.y, w.z)
        if stamp in seen or not all(map(math.isfinite, values)):
            continue
        seen.add(stamp)
        stamps.append(stamp)
        linear.append(values[:3])
        angular.append(values[3:])
    if not stamps:
        return None
    order = np.argsort(np.array(stamps), kind="stable")
    return TwistSeries(np.array(stamps, dtype=np.int64)[order], np.array(linear)[order], np.array(angular)[order])


def _poses(bag: Bag, topic: str) -> PoseSeries | None:
    from stewart_ros.model.rotations import quaternion_to_matrix

    stamps, positions, quaternions, seen = [], [], [], set()
    for index, (t, data) in enumerate(bag.of(topic)):
        message = deserialize(bag, topic, index, t, data)
        stamp = _stamp_ns(message.header)
        if stamp in seen:  # a lockstep simulator re-sends a state with its stamp
            continue
        seen.add(stamp)
        p, o = message.pose.position, message.pose.orientation
        q = np.array([o.w, o.x, o.y, o.z], dtype=float)
        norm = np.linalg.norm(q)
        if not (np.isfinite(norm) and norm > 0.5) or not all(map(math.isfinite, (p.x, p.y, p.z))):
            raise BagError(f"{bag.path}: topic {topic}, message {index}: not a valid pose (quaternion norm {norm:.3g})")
        stamps.append(stamp)
        positions.append((p.x, p.y, p.z))
        quaternions.append(q / norm)
    if not stamps:
        return None
    order = np.argsort(np.array(stamps), kind="stable")
    return PoseSeries(np.array(stamps, dtype=np.int64)[order], np.array(positions)[order],
                      quaternion_to_matrix(np.array(quaternions)[order]))  # fmt: skip


LEG_JOINTS = tuple(f"leg_{i}" for i in range(1, 7))


def _leg_joints(message) -> tuple[np.ndarray, np.ndarray] | None:
    """(lengths, efforts) of the six legs in a JointState: six unnamed joints, or the joints named
    leg_1..leg_6 among others (the whole URDF tree of stewart_ros.description.urdf); efforts NaN
    where the message has none. None when the legs are not all there."""
    names = list(message.name)
    if set(LEG_JOINTS) <= set(names) and len(names) == len(message.position):
        index = [names.index(leg) for leg in LEG_JOINTS]
    elif len(message.position) == 6:
        index = list(range(6))
    else:
        return None
    positions = np.asarray(message.position, dtype=float)[index]
    efforts = np.asarray(message.effort, dtype=float)[index] if len(message.effort) == len(message.position) \
        else np.full(6, np.nan)  # fmt: skip
    return positions, efforts


def run_series(bag: Bag) -> RunSeries:
    """Decode the poses, desired poses, joint states and leg force commands of a bag."""
    roles = {role: find_topic(bag, role) for role in ("platform/pose", "platform/desired_pose", "joint_states",
                                                       "leg_forces", "platform/twist", "platform/desired_twist")}  # fmt: skip
    series = RunSeries(pose=None, desired=None, topics={k: v for k, v in roles.items() if v})
    if roles["platform/pose"]:
        series.pose = _poses(bag, roles["platform/pose"])
    if roles["platform/desired_pose"]:
        series.desired = _poses(bag, roles["platform/desired_pose"])
    if roles["platform/twist"]:
        series.twist = _twists(bag, roles["platform/twist"])
    if roles["platform/desired_twist"]:
        series.desired_twist = _twists(bag, roles["platform/desired_twist"])
    if topic := roles["joint_states"]:
        stamps, lengths, efforts, seen = [], [], [], set()
        for index, (t, data) in enumerate(bag.of(topic)):
            message = deserialize(bag, topic, index, t, data)
            stamp = _stamp_ns(message.header)
            legs = _leg_joints(message)
            if stamp in seen or legs is None:
                continue
            seen.add(stamp)
            stamps.append(stamp)
            lengths.append(legs[0])
            efforts.append(legs[1])
        if stamps:
            order = np.argsort(np.array(stamps), kind="stable")
            series.joint_stamps = np.array(stamps, dtype=np.int64)[order]
            series.lengths, series.efforts = np.array(lengths)[order], np.array(efforts)[order]
    if topic := roles["leg_forces"]:
        times, commands = [], []
        for index, (t, data) in enumerate(bag.of(topic)):
            message = deserialize(bag, topic, index, t, data)
            if len(message.data) == 6:
                times.append(t)
                commands.append(np.asarray(message.data, dtype=float))
        if times:
            series.command_times, series.commands = np.array(times, dtype=np.int64), np.array(commands)
    return series


@dataclass
class TrackingError:
    stamps: np.ndarray  # ns, the stamps both the pose and the desired pose have
    position_mm: np.ndarray
    orientation_deg: np.ndarray


def tracking_error(series: RunSeries) -> TrackingError | None:
    """Actual platform/pose against platform/desired_pose, matched by stamp."""
    from stewart_ros.model.rotations import rotation_angle_between

    if series.pose is None or series.desired is None:
        return None
    common, i, j = np.intersect1d(series.pose.stamps, series.desired.stamps, return_indices=True)
    if not common.size:
        return None
    position = np.linalg.norm(series.pose.positions[i] - series.desired.positions[j], axis=1) * 1e3
    angle = np.degrees(rotation_angle_between(series.desired.rotations[j], series.pose.rotations[i]))
    return TrackingError(common, position, angle)


# -- atomic outputs ----------------------------------------------------------------------------


def _temporary_beside(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(descriptor)
    return Path(name)


def _publish_file(temporary: Path, path: Path) -> None:
    """Give the file the permissions any new file gets (mkstemp makes it 0600) and rename it."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)
    os.replace(temporary, path)


def _write_bytes_atomically(path: Path, data: bytes) -> None:
    temporary = _temporary_beside(path)
    try:
        temporary.write_bytes(data)
        _publish_file(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


# -- to-rrd ------------------------------------------------------------------------------------


def placed_commands(bag: Bag, series: RunSeries, max_force: float) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, forces) of the leg_forces commands, placed as rerun_viz places them live: where the
    joint states show them applied (rerun_logging.CommandPlacer), in bag order."""
    from stewart_ros.rerun_logging import CommandPlacer

    commands, joints = series.topics.get("leg_forces"), series.topics.get("joint_states")
    if commands is None or joints is None:
        return []
    placer, placed, counts = CommandPlacer(max_force), [], {commands: 0, joints: 0}
    for name, t, data in bag.messages:
        if name not in counts:
            continue
        message = deserialize(bag, name, counts[name], t, data)
        counts[name] += 1
        if name == commands and len(message.data) == 6 and np.all(np.isfinite(message.data)):
            hit = placer.command(message.data)
        elif name == joints and (legs := _leg_joints(message)) is not None and np.all(np.isfinite(legs[1])):
            hit = placer.joint_state(_stamp_ns(message.header), legs[1])
        else:
            continue
        if hit is not None:
            placed.append(hit)
    return placed


def _end_stamp_ns(series: RunSeries) -> int:
    """The last stamp of the run's poses, desired poses and joint states."""
    stamps = [s.stamps[-1] for s in (series.pose, series.desired) if s is not None]
    if series.joint_stamps is not None:
        stamps.append(series.joint_stamps[-1])
    return int(max(stamps))


TO_RRD_ROWS_PER_CHUNK = 2000  # rows held before they are sent: up to 200 path strips of up to 5000 points


def to_rrd(bag_path, out, platform, say: Callable = lambda line: None) -> str:
    """Convert a bag to a Rerun recording saved at ``out`` (logged to a temporary file, compacted
    into another and renamed). Returns a one-line summary. Timeline ``sim_time`` = message stamps.
    The forces are drawn to the scale of the largest in the bag; the plots span the run. say(line)
    reports each stage."""
    import rerun as rr

    from stewart_ros import rerun_logging as rl

    bag = read_bag(bag_path)
    say(f"read {len(bag.messages)} messages of {len(bag.topics)} topics")
    series = run_series(bag)
    if series.pose is None and series.joint_stamps is None and series.desired is None:
        raise BagError(f"{bag.path}: no platform/pose, joint_states or platform/desired_pose messages: "
                       "nothing to convert")  # fmt: skip
    out = Path(out)
    if out.is_dir():
        raise BagError(f"{out}: is a directory; expected the path of the .rrd file to write")
    finite = series.efforts[np.all(np.isfinite(series.efforts), axis=1)] if series.efforts is not None else None
    scale = rl.force_scale(np.abs(finite).max()) if finite is not None and finite.size else None
    blueprint = rl.default_blueprint(platform, end_time=_end_stamp_ns(series) * 1e-9)
    logged, temporary = _temporary_beside(out), _temporary_beside(out)
    try:
        recording = rr.RecordingStream("stewart_ros")
        recording.save(logged, default_blueprint=blueprint)
        rr.set_log_time_enabled(False, recording=recording)  # wall time of the conversion: meaningless
        rl.log_static_scene(platform, recording=recording)
        # Sent as a chunk of columns per entity every TO_RRD_ROWS_PER_CHUNK rows, not a rr.log per
        # entity and state; bounded, as the rows of the paths so far are long ones.
        batch = rl.StateBatch(platform, recording=recording, force_scale=scale, max_rows=TO_RRD_ROWS_PER_CHUNK)
        at = lambda ns: np.timedelta64(int(ns), "ns")  # noqa: E731  (exact stamps on the timeline)
        joints = {}
        if series.joint_stamps is not None:
            joints = {int(s): k for k, s in enumerate(series.joint_stamps)}
        posed = set()
        actual_path, desired_path = rl.trails()
        if series.pose is not None:
            for k, stamp in enumerate(series.pose.stamps):
                actual_path.add(at(stamp), series.pose.positions[k], batch)
                j = joints.get(int(stamp))
                lengths = series.lengths[j] if j is not None else None
                forces = series.efforts[j] if j is not None and np.all(np.isfinite(series.efforts[j])) else None
                batch.add_state(at(stamp), series.pose.positions[k], series.pose.rotations[k], lengths, forces)
                posed.add(int(stamp))
        for stamp, j in joints.items():
            if stamp not in posed:
                forces = series.efforts[j] if np.all(np.isfinite(series.efforts[j])) else None
                batch.add_leg_series(at(stamp), series.lengths[j], forces)
        if series.desired is not None:
            for k, stamp in enumerate(series.desired.stamps):
                batch.add_desired(at(stamp), series.desired.positions[k], series.desired.rotations[k])
                desired_path.add(at(stamp), series.desired.positions[k], batch)
        error = tracking_error(series)
        if error is not None:
            for stamp, mm, deg in zip(error.stamps, error.position_mm, error.orientation_deg):
                batch.add_tracking_error(at(stamp), mm, deg)
        for twists, desired in ((series.twist, False), (series.desired_twist, True)):
            if twists is not None:
                for k, stamp in enumerate(twists.stamps):
                    batch.add_twist(at(stamp), twists.linear[k], twists.angular[k], desired=desired)
        for stamp, forces in placed_commands(bag, series, platform.max_force):
            batch.add_leg_force_commands(at(stamp), forces)
        batch.flush()
        recording.flush()
        recording.disconnect()
        say(f"logged {logged.stat().st_size / 1e6:.1f} MB to Rerun")
        rl.optimize_rrd(logged, temporary)
        say(f"compacted to {temporary.stat().st_size / 1e6:.1f} MB")
        _publish_file(temporary, out)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    finally:
        logged.unlink(missing_ok=True)
    counts = [f"{len(series.pose.stamps) if series.pose else 0} poses",
              f"{len(series.joint_stamps) if series.joint_stamps is not None else 0} joint states",
              f"{len(series.desired.stamps) if series.desired else 0} desired poses"]  # fmt: skip
    return f"wrote {out}: {', '.join(counts)} on the sim_time timeline"


# -- report ------------------------------------------------------------------------------------


def _statistics(values: np.ndarray) -> tuple[float, float]:
    return float(np.max(values)), float(np.sqrt(np.mean(np.square(values))))


def report_text(bag: Bag, series: RunSeries, error: TrackingError | None) -> str:
    lines = [f"bag {bag.path}: {len(bag.messages)} messages, "
             f"{(bag.messages[-1][1] - bag.messages[0][1]) * 1e-9 if bag.messages else 0.0:.3f} s of bag time"]  # fmt: skip
    lines.append(f"  {'topic':34s} {'type':46s} {'messages':>8s}")
    for topic in sorted(bag.topics.values(), key=lambda t: t.name):
        lines.append(f"  {topic.name:34s} {topic.msgtype:46s} {topic.count:8d}")
    lines.append("")
    if error is None:
        lines.append("tracking error: no platform/pose and platform/desired_pose with common stamps")
    else:
        pmax, prms = _statistics(error.position_mm)
        omax, orms = _statistics(error.orientation_deg)
        lines += [f"tracking error ({series.topics['platform/pose']} vs {series.topics['platform/desired_pose']}, "
                  f"{error.stamps.size} stamps matched, t = {error.stamps[0] * 1e-9:.3f} .. {error.stamps[-1] * 1e-9:.3f} s):",
                  f"  {'':12s} {'max':>12s} {'RMS':>12s}",
                  f"  {'position':12s} {pmax:9.4g} mm {prms:9.4g} mm",
                  f"  {'orientation':12s} {omax:8.4g} deg {orms:8.4g} deg"]  # fmt: skip
    lines.append("")
    forces, source = None, None
    if series.efforts is not None and np.all(np.isfinite(series.efforts)):
        forces, source = series.efforts, f"{series.topics['joint_states']} effort"
    elif series.commands is not None:
        forces, source = series.commands, f"{series.topics['leg_forces']}"
    if forces is None:
        lines.append("leg forces: no joint_states effort or leg_forces in the bag")
    else:
        lines += [f"leg forces (N, from {source}, {len(forces)} samples):", f"  {'leg':>5s} {'min':>10s} {'max':>10s} {'mean':>10s}"]
        for leg in range(6):
            f = forces[:, leg]
            lines.append(f"  {leg + 1:5d} {f.min():10.4f} {f.max():10.4f} {f.mean():10.4f}")
    return "\n".join(lines)


AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")  # x, y, z and the Euler angles about them


def _draw_pose(ax_p, ax_o, series: RunSeries) -> None:
    """Position (mm, from the initial one) and Euler angles (deg): actual solid, desired dashed."""
    from stewart_ros.model.rotations import matrix_to_euler

    origin = series.pose.positions[0]  # mm-scale motion is invisible beside the 382.5 mm height
    for pose, style, width, what in ((series.desired, "--", 3.0, "desired"), (series.pose, "-", 1.4, "actual")):
        if pose is None:
            continue
        t = pose.stamps * 1e-9
        euler = np.degrees(matrix_to_euler(pose.rotations))
        alpha = 0.45 if what == "desired" else 1.0
        for k, axis in enumerate("xyz"):
            ax_p.plot(t, (pose.positions[:, k] - origin[k]) * 1e3, style, lw=width, alpha=alpha, color=AXIS_COLOURS[k],
                      label=f"{axis} {what}")  # fmt: skip
            ax_o.plot(t, euler[:, k], style, lw=width, alpha=alpha, color=AXIS_COLOURS[k],
                      label=f"{'αβγ'[k]} {what}")  # fmt: skip
    where = ", ".join(f"{v * 1e3:.1f}" for v in origin)
    ax_p.set(ylabel="position - initial (mm)", title=f"platform position in the base frame (initial {where} mm)")
    ax_o.set(xlabel="simulation time (s)", ylabel="Euler angles α, β, γ (deg)", title="platform orientation")


def _draw_error(ax_p, ax_o, error: TrackingError) -> None:
    t = error.stamps * 1e-9
    ax_p.plot(t, error.position_mm, color="tab:red", label="position (mm)")
    ax_o.plot(t, error.orientation_deg, color="tab:blue", label="orientation (deg)")
    ax_p.set(ylabel="position error (mm)", title="tracking error: platform/pose vs platform/desired_pose")
    ax_o.set(xlabel="simulation time (s)", ylabel="orientation error (deg)")
    for ax in (ax_p, ax_o):  # errors of 1e-4 mm: an exponent above the axis, not 0.00012 on each tick
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))


def _draw_forces(ax_f, series: RunSeries) -> None:
    from stewart_ros.plot_style import plot_legs

    if series.efforts is not None and np.all(np.isfinite(series.efforts)):
        t, f, title = series.joint_stamps * 1e-9, series.efforts, "leg forces applied (joint_states effort)"
        if len(f) > 1 and not np.any(f[0]):  # the first state: no step has ended at it, nothing applied
            t, f = t[1:], f[1:]
        ax_f.set_xlabel("simulation time (s)")
    else:
        t, f, title = (series.command_times - series.command_times[0]) * 1e-9, series.commands, "leg forces (leg_forces)"
        ax_f.set_xlabel("bag time from the first command (s)")
    ax_f.set(ylabel="leg force (N)", title=title)
    plot_legs(ax_f, t, f)


def _figures(series: RunSeries, error: TrackingError | None, title: str) -> dict[str, bytes]:
    """The report's PNG files, rendered in memory (name -> bytes): overview.png (pose, tracking error
    and leg forces in one figure, titled title), then one figure for each."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stewart_ros.plot_style import plot_legs

    files = {}

    def render(figure, name, axes):
        for ax in axes:
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="small", ncol=3 if len(ax.get_lines()) > 4 else 1)
        FigureCanvasAgg(figure)
        figure.suptitle(title, fontsize="medium")
        figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
        files[name] = buffer.getvalue()

    has_forces = series.joint_stamps is not None or series.commands is not None
    if series.pose is not None or error is not None or has_forces:
        figure = Figure(figsize=(13, 8.5))
        (ax_p, ax_o), (ax_e, ax_f) = figure.subplots(2, 2)
        used = [ax_p, ax_o, ax_e, ax_f]
        if series.pose is not None:
            _draw_pose(ax_p, ax_o, series)
        if error is not None:
            ax_e2 = ax_e.twinx()
            _draw_error(ax_e, ax_e2, error)
            ax_e.set_xlabel("simulation time (s)")
            ax_e2.set_title("")
            ax_e.tick_params(axis="y", colors="tab:red")
            ax_e2.tick_params(axis="y", colors="tab:blue")
            lines = ax_e.get_lines() + ax_e2.get_lines()
            ax_e.legend(lines, [line.get_label() for line in lines], fontsize="small", loc="upper left")
            used.remove(ax_e)
            ax_e.grid(True, alpha=0.3)
        if has_forces:
            _draw_forces(ax_f, series)
        for ax in (ax_p, ax_o, ax_e, ax_f):
            if not ax.has_data():
                ax.set_axis_off()
        render(figure, "overview.png", used)
    if series.pose is not None:
        figure = Figure(figsize=(10, 6.5))
        ax_p, ax_o = figure.subplots(2, 1, sharex=True)
        _draw_pose(ax_p, ax_o, series)
        render(figure, "pose.png", (ax_p, ax_o))
    if error is not None:
        figure = Figure(figsize=(10, 5.5))
        ax_p, ax_o = figure.subplots(2, 1, sharex=True)
        _draw_error(ax_p, ax_o, error)
        render(figure, "tracking_error.png", (ax_p, ax_o))
    if has_forces:
        with_lengths = series.lengths is not None
        figure = Figure(figsize=(10, 7 if with_lengths else 4))
        axes = figure.subplots(2 if with_lengths else 1, 1)
        ax_f, ax_l = (axes[0], axes[1]) if with_lengths else (axes, None)
        _draw_forces(ax_f, series)
        if with_lengths:
            ax_l.set(xlabel="simulation time (s)", ylabel="leg length (mm)", title="leg lengths (joint_states position)")
            plot_legs(ax_l, series.joint_stamps * 1e-9, series.lengths * 1e3)
        render(figure, "leg_forces.png", (ax_f, ax_l) if with_lengths else (ax_f,))
    return files


def overview(bag_path, out_png, title: str | None = None) -> Path:
    """The overview figure of a bag's run (desired vs actual pose, tracking error, leg forces) written
    to out_png; title defaults to one naming the bag."""
    bag = read_bag(bag_path)
    series = run_series(bag)
    files = _figures(series, tracking_error(series), title or _default_title(bag))
    if "overview.png" not in files:
        raise BagError(f"{bag.path}: no poses, joint states or leg forces to plot")
    _write_bytes_atomically(Path(out_png), files["overview.png"])
    return Path(out_png)


def _default_title(bag: Bag) -> str:
    return f"run recorded in the bag {Path(bag.path).name}"


def report(bag_path, out_dir) -> tuple[str, list[Path]]:
    """The tracking-error and leg-force table of a bag, and PNG plots written to out_dir (each file
    written atomically, after the whole bag was read and every plot rendered)."""
    bag = read_bag(bag_path)
    series = run_series(bag)
    error = tracking_error(series)
    text = report_text(bag, series, error)
    files = _figures(series, error, _default_title(bag))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise BagError(f"{out_dir}: exists and is not a directory")
    written = []
    for name, data in files.items():
        _write_bytes_atomically(out_dir / name, data)
        written.append(out_dir / name)
    return text, written


# -- ROS side: recording and playing -----------------------------------------------------------


class _StopSignals:
    """SIGINT/SIGTERM set a flag instead of raising (so a callback is never cut in half); the
    previous handlers come back on exit."""

    def __init__(self):
        self.event = threading.Event()
        self.received: int | None = None
        self._previous = {}

    def _handler(self, signum, _frame):
        self.received = signum
        self.event.set()

    def __enter__(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        return False


def _init_ros(ros_args, program: str):
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    args = [program, "--ros-args", *ros_args] if ros_args else [program]
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:
        raise BagError(f"--ros-args {' '.join(ros_args)}: {error}") from None
    return context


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
            from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
            from rosgraph_msgs.msg import Clock

            clock_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
            node.create_subscription(Clock, "/clock", self._on_clock, clock_qos, raw=True)
        contract = {node.resolve_topic_name(name): (msgtype, durability)
                    for name, (msgtype, durability) in CONTRACT_TOPICS.items()}  # fmt: skip
        self.pending = []  # resolved topics outside the contract: subscribed once a publisher appears
        self.fallback_qos = {}
        for name in requested:
            try:
                resolved = node.resolve_topic_name(name)
            except Exception as error:
                raise BagError(f"topic {name!r}: not a valid topic name: {error}") from None
            if resolved in self.subscriptions or resolved in self.pending:
                continue
            if resolved in contract:
                msgtype, durability = contract[resolved]
                publisher_qos = _contract_publisher_qos(durability)
                self.fallback_qos[resolved] = publisher_qos
                self._subscribe(resolved, msgtype, _subscription_qos([publisher_qos]))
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
            self._subscribe(topic, types[topic][0], _subscription_qos(offers))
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
            self._subscribe(topic, types[0], _subscription_qos(offers))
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
            self.writer.write(connection, stamp, data)
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self.total += 1

        return on_message

    def _add_connection(self, topic: str, msgtype: str):
        offers = [qos_from_rclpy(info.qos_profile) for info in self.node.get_publishers_info_by_topic(topic)]
        if not offers:  # the publisher has already left the graph
            offers = [qos_from_rclpy(self.fallback_qos.get(topic) or _contract_publisher_qos("volatile"))]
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
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosbags.rosbag2 import StoragePlugin, Writer

    out = Path(out)
    if out.exists() or out.is_symlink():
        raise BagError(f"{out}: exists already; a bag is never overwritten, choose a new directory")
    if not out.name:
        raise BagError(f"{out}: not a valid bag directory name")
    topics = list(topics)
    if every_topic and topics:
        raise BagError("give topics or --all, not both")
    requested = [] if every_topic else topics or list(CONTRACT_TOPICS)
    writer_state = {"writer": None}

    def open_writer():
        writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.set_custom_data("stewart_ros.recorder", "stewart-ros bag record")
        writer.set_custom_data("stewart_ros.time", "sim_time (/clock)" if use_sim_time else "ros_time (system clock)")
        try:
            writer.open()
        except Exception as error:
            raise BagError(f"{out}: cannot create the bag: {error}") from None
        writer_state["writer"] = writer
        return writer

    with _StopSignals() as stop:
        context = _init_ros(ros_args, "stewart-ros-bag-record")
        node = executor = recorder = None
        failure: BaseException | None = None
        try:
            overrides = [Parameter("use_sim_time", value=True)] if use_sim_time else []
            node = Node("stewart_bag_recorder", context=context, parameter_overrides=overrides)
            recorder = _Recorder(node, requested, use_sim_time, say, every_topic)  # checks the topics before the bag exists
            recorder.writer = open_writer()  # an empty, valid bag if nothing arrives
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
            result = _close_bag(out, writer_state["writer"], recorder.total if recorder else 0, failure)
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


def _close_bag(out: Path, writer, total: int, failure) -> bool:
    """Close the bag; True when it is complete and readable at ``out``."""
    if writer is None:
        if out.exists() and failure is not None:
            shutil.rmtree(out, ignore_errors=True)
        return False
    if failure is not None and not isinstance(failure, KeyboardInterrupt) and total == 0:
        writer.abort()
        shutil.rmtree(out, ignore_errors=True)  # a failure before the first message: no bag at all
        return False
    try:
        writer.close()
        for mcap in out.glob("*.mcap"):
            write_chunk_crcs(mcap)
        return True
    except Exception as error:
        writer.abort()
        incomplete = out.with_name(out.name + ".incomplete")
        try:
            os.replace(out, incomplete)
            where = f"the partial data is in {incomplete}"
        except OSError:
            where = f"the partial data is in {out}, which is not a complete bag"
        raise BagFailure(f"{out}: the bag could not be closed ({error}); {where}") from None


MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_CHUNK, MCAP_DATA_END = 0x06, 0x0F


def write_chunk_crcs(path: Path) -> int:
    """Fill in the CRC-32 of each uncompressed chunk of an MCAP file, in place; the number filled.

    rosbags writes 0 ("no checksum") in each chunk's uncompressed_crc. rosbag2's own writer (the
    mcap C++ library) writes the checksum, and readers (rosbags, mcap) check it when it is there:
    without it, bytes damaged inside a chunk can read back as plausible messages. Layout of a chunk
    record (MCAP spec): opcode u8, length u64, then start u64, end u64, uncompressed_size u64,
    uncompressed_crc u32, compression (u32 length + bytes), records (u64 length + bytes)."""
    filled = 0
    with open(path, "r+b") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError(f"{path}: not an MCAP file")
        while True:
            start = f.tell()
            header = f.read(9)
            if len(header) < 9:
                break
            opcode, length = header[0], int.from_bytes(header[1:], "little")
            if opcode == MCAP_DATA_END:
                break
            if opcode == MCAP_CHUNK:
                body = f.read(length)
                crc = int.from_bytes(body[24:28], "little")
                compression_length = int.from_bytes(body[28:32], "little")
                compression = body[32:32 + compression_length]
                at = 32 + compression_length
                records_length = int.from_bytes(body[at:at + 8], "little")
                if crc == 0 and compression == b"":
                    f.seek(start + 9 + 24)
                    f.write(zlib.crc32(body[at + 8:at + 8 + records_length]).to_bytes(4, "little"))
                    filled += 1
            f.seek(start + 9 + length)
    return filled


def play(bag_path, rate: float = 1.0, loop: bool = False, clock_hz: float | None = None,
         topics: Iterable[str] | None = None, delay: float = 0.0, wait_for_subscribers: float = 0.0,
         start_offset: float = 0.0, ros_args=(), say: Callable = print) -> int:  # fmt: skip
    """Publish a bag's messages (the recorded bytes) with the recorded timing scaled by 1/rate, until
    the end (or SIGINT/SIGTERM with ``loop``). ``clock_hz``: also publish /clock from the bag time at
    that rate and before each message (a recorded /clock is then not played). ``start_offset``:
    begin that many seconds of bag time after the bag's first message (each pass of a loop too)."""
    from builtin_interfaces.msg import Time
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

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
    classes = {name: message_class(topic.msgtype) for name, topic in bag.topics.items()
               if not (clock_hz is not None and name == "/clock")}  # fmt: skip
    if not messages:
        say(f"{bag.path}: no messages to play")
        return 0
    # As rosbag2: the offset counts from the bag's start, and the playback's time zero is there.
    t0 = bag.messages[0][1] + round(start_offset * 1e9)
    if t0 > bag.messages[-1][1]:
        raise BagError(f"{bag.path}: --start-offset {start_offset:g} s is past the end of the bag "
                       f"({(bag.messages[-1][1] - bag.messages[0][1]) * 1e-9:.9f} s)")  # fmt: skip
    messages = [m for m in messages if m[1] >= t0]
    if not messages:
        say(f"{bag.path}: no messages to play after --start-offset {start_offset:g} s")
        return 0

    with _StopSignals() as stop:
        context = _init_ros(ros_args, "stewart-ros-bag-play")
        node = None
        try:
            node = Node("stewart_bag_player", context=context)
            publishers = {name: node.create_publisher(cls, name, _playback_qos(bag.topics[name].offered_qos))
                          for name, cls in classes.items()}  # fmt: skip
            clock_publisher = None
            if clock_hz is not None:
                clock_publisher = node.create_publisher(Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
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
            say(f"playing {len(messages)} messages on {len(publishers)} topics from {bag.path}"
                f" (rate {rate:g}{', loop' if loop else ''}{f', /clock at {clock_hz:g} Hz' if clock_hz else ''})")  # fmt: skip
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
                if not loop:
                    break
            if not stop.event.is_set():  # reliable subscribers get the last messages before we leave
                for publisher in publishers.values():
                    publisher.wait_for_all_acked(Duration(seconds=2))
            say(f"played {passes} pass(es)" + (f", stopped by {signal.Signals(stop.received).name}" if stop.received else ""))
        finally:
            if node is not None:
                node.destroy_node()
            context.try_shutdown()
    return 0

