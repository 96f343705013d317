"""A bag's run as numpy series, by message stamp (simulation time): poses, desired poses, twists,
the six legs of the joint states, the leg force commands, and the tracking error. No ROS import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stewart_ros.bags.store import Bag, BagError, typestore


def deserialize(bag: Bag, topic: str, index: int, timestamp: int, data: bytes):
    try:
        return typestore().deserialize_cdr(data, bag.topics[topic].msgtype)
    except Exception as error:
        raise BagError(
            f"{bag.path}: topic {topic}, message {index} (bag time {timestamp} ns): cannot decode "
            f"{bag.topics[topic].msgtype}: {error}"
        ) from None


def stamp_ns(header) -> int:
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
        stamp = stamp_ns(message.header)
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
        stamp = stamp_ns(message.header)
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
    return PoseSeries(
        np.array(stamps, dtype=np.int64)[order],
        np.array(positions)[order],
        quaternion_to_matrix(np.array(quaternions)[order]),
    )


LEG_JOINTS = tuple(f"leg_{i}" for i in range(1, 7))


def leg_joints(message) -> tuple[np.ndarray, np.ndarray] | None:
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
    efforts = (
        np.asarray(message.effort, dtype=float)[index]
        if len(message.effort) == len(message.position)
        else np.full(6, np.nan)
    )
    return positions, efforts


def run_series(bag: Bag) -> RunSeries:
    """Decode the poses, desired poses, joint states and leg force commands of a bag."""
    roles = {
        role: find_topic(bag, role)
        for role in (
            "platform/pose",
            "platform/desired_pose",
            "joint_states",
            "leg_forces",
            "platform/twist",
            "platform/desired_twist",
        )
    }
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
            stamp = stamp_ns(message.header)
            legs = leg_joints(message)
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
