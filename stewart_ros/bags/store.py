"""The bags this package reads and writes, and reading them: a bag into memory, and its metadata as
``ros2 bag info`` prints it. No ROS import (rosbags reads the CDR).

The bags are rosbag2 bags: a directory with one MCAP file (profile ``ros2``, CDR messages,
``ros2msg`` schemas of the ROS 2 Jazzy message set) and the ``metadata.yaml`` of rosbag2 version 9
(what rosbag2 Jazzy writes: ``storage_identifier: mcap``, per topic the ``offered_qos_profiles`` of
the publishers, as rosbag2 serialises them, and the ``type_description_hash``), meant for ``ros2 bag
play/info`` on a full ROS install (not tried here: rosbag2 is not installable from PyPI). Unlike
rosbag2, the MCAP channels carry no ``topic_type_hash`` (rosbags does not write it; rosbag2 treats
it as optional) and the MCAP's own ``ros_distro`` record reads ``rosbags`` (metadata.yaml's reads
``jazzy``, the message set). stewart_ros.bags.writer writes them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable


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


def _open_reader(path: Path):
    """An open rosbags Reader of a bag (a rosbag2 directory or a single .mcap file); BagError names
    what is wrong."""
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise BagError(f"{path}: no such bag (expected a rosbag2 bag directory)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 bag: it has no metadata.yaml")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags raises ReaderError, but corrupt files also give others
        raise BagError(f"{path}: not a readable rosbag2 bag: {error}") from None
    return reader


def read_bag(path, topics: Iterable[str] | None = None) -> Bag:
    """Read a bag (a rosbag2 directory or a single .mcap file); BagError names what is wrong."""
    path = Path(path)
    reader = _open_reader(path)
    try:
        wanted = None if topics is None else set(topics)
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if wanted is not None and (missing := wanted - {c.topic for c in reader.connections}):
            raise BagError(
                f"{path}: no topic(s) {', '.join(sorted(missing))} in the bag "
                f"(it has {', '.join(sorted({c.topic for c in reader.connections})) or 'none'})"
            )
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
        short = [
            f"{name}: {info[name].count} of {count}" for name, count in expected.items() if info[name].count != count
        ]
        if short:
            raise BagError(f"{path}: corrupt bag, the messages read differ from its index ({'; '.join(short)})")
        metadata = {
            "duration": reader.duration,
            "start_time": reader.start_time,
            "message_count": reader.message_count,
            "ros_distro": getattr(reader, "ros_distro", None),
        }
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


# Bag times before this (s since the epoch: 2001-09-09) are not dates: a bag stamped on simulation
# time (`bag record --use-sim-time`) starts near 0, where a date would read January 1970.
DATE_THRESHOLD_S = 1_000_000_000


def _format_time(ns: int, simulation_time: bool = False) -> str:
    seconds, fraction = divmod(int(ns), 1_000_000_000)
    if simulation_time or seconds < DATE_THRESHOLD_S:
        return f"simulation time {seconds}.{fraction:09d} s ({seconds}.{fraction:09d})"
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
    path = Path(bag_path)
    reader = _open_reader(path)
    try:
        if path.is_dir():
            import yaml

            metadata = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            files, storage = list(metadata["relative_file_paths"]), metadata["storage_identifier"]
            start = int(metadata["starting_time"]["nanoseconds_since_epoch"])
            duration = int(metadata["duration"]["nanoseconds"])
            # What stewart-ros bag record says of its clock (stewart_ros.ros.bag_recorder).
            simulation_time = str((metadata.get("custom_data") or {}).get("stewart_ros.time", "")).startswith(
                "sim_time"
            )
        else:
            files, storage = [path.name], path.suffix.lstrip(".")
            start, duration = reader.start_time, reader.duration
            simulation_time = False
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
    lines += [
        f"Bag size:          {_format_size(size)}",
        f"Storage id:        {storage}",
        f"ROS Distro:        {distro}",
        f"Duration:          {duration // 1_000_000_000}.{duration % 1_000_000_000:09d}s",
        f"Start:             {_format_time(start, simulation_time)}",
        f"End:               {_format_time(start + duration, simulation_time)}",
        f"Messages:          {count}",
    ]
    rows = [
        f"Topic: {name} | Type: {msgtype} | Count: {n} | Serialization Format: {serialization} | "
        f"QoS: {_format_qos(offers)}"
        for name, (msgtype, n, serialization, offers) in topics.items()
    ]
    lines.append("Topic information: " + (rows[0] if rows else ""))
    lines += [pad + row for row in rows[1:]]
    return "\n".join(lines)
