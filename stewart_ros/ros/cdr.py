"""The hand-written CDR codec of the nodes' messages: bytes built and read without an rclpy message,
one encoder per message, each checked against rclpy's serializer (test_ros_conversions). The
decoders refuse what ``stewart_ros.ros.conversions``' checks refuse, with the same MessageError.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from stewart_ros.model.jit import njit
from stewart_ros.model.layout import STATE
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import TrajectorySample
from stewart_ros.ros.conversions import (
    LEG_NAMES,
    QUATERNION_TOLERANCE,
    MessageError,
    ParsedTrajectory,
    checked_trajectory,
    quaternion_xyzw_to_matrix,
    trajectory_message,
)
from stewart_ros.ros.stamps import stamp_fields

# -- serialized (CDR) state messages ----------------------------------------------------------------
# The simulator publishes its state, and the inverse-dynamics node its commands, as bytes built here:
# building a message in rclpy and having it serialized costs ~25 us, packing the same bytes ~3 us,
# and up to four go out per published state.
# test_ros_conversions checks each against rclpy's serialize_message.
# CDR (little endian): a 4-byte encapsulation header, then each field aligned to its size, counted
# from the end of that header; a string is uint32 length (with its NUL), bytes, NUL.

CDR_HEADER = b"\x00\x01\x00\x00"


_LEG_NAMES_CDR = struct.pack("<I", len(LEG_NAMES)) + b"".join(
    struct.pack("<I", len(n) + 1) + n.encode() + b"\0" + bytes(-(len(n) + 1) % 4) for n in LEG_NAMES
)


def joint_state_cdr(lengths, rates, forces, stamp_ns: int) -> bytes:
    """The serialized JointState of joint_state(...) (an empty frame_id, six legs)."""
    sec, nanosec = stamp_fields(stamp_ns)
    body = struct.pack("<iII", sec, nanosec, 1) + b"\0" + bytes(3) + _LEG_NAMES_CDR
    for values in (lengths, rates, forces):
        body += struct.pack("<I", 6)
        body += bytes(-len(body) % 8) + struct.pack("<6d", *values)
    return CDR_HEADER + body


def leg_efforts_cdr(forces, stamp_ns: int) -> bytes:
    """A serialized JointState of the six legs with only efforts (6,) N: no frame_id, no positions
    or velocities (the simulator's viewer/leg_force_commands)."""
    sec, nanosec = stamp_fields(stamp_ns)
    body = struct.pack("<iII", sec, nanosec, 1) + b"\0" + bytes(3) + _LEG_NAMES_CDR + struct.pack("<III", 0, 0, 6)
    return CDR_HEADER + body + bytes(-len(body) % 8) + struct.pack("<6d", *forces)


def _string_cdr(text: str, offset: int) -> bytes:
    """A CDR string at body offset ``offset`` (a multiple of 4): uint32 length with its NUL, bytes, NUL."""
    name = text.encode() + b"\0"
    return struct.pack("<I", len(name)) + name


def odometry_from_cdr(data: bytes) -> tuple[int, str, str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, frame_id, child_frame_id, position, rotation, velocity, angular_velocity) of a
    serialized nav_msgs/Odometry, the twist turned from child_frame_id into frame_id (the base frame),
    as the controller takes its measured state; MessageError for a message the contract refuses (not
    finite, a quaternion off unit norm)."""
    reader = _CdrReader(data)
    sec, nanosec = reader.unpack("iI")
    frame_id, child_frame_id = reader.string(), reader.string()
    pose = np.array(reader.unpack("7d"))
    reader.doubles(36)
    twist = np.array(reader.unpack("6d"))
    reader.doubles(36)
    if not (np.all(np.isfinite(pose[:3])) and np.all(np.isfinite(twist))):
        raise MessageError(f"odometry: not finite: {pose[:3].tolist()} {twist.tolist()}")
    rotation = quaternion_xyzw_to_matrix(pose[3:], "odometry")
    return (
        sec * 1_000_000_000 + nanosec,
        frame_id,
        child_frame_id,
        pose[:3],
        rotation,
        rotation @ twist[:3],
        rotation @ twist[3:],
    )


_ODOMETRY_POSE = struct.Struct("<7d")
_ODOMETRY_TWIST = struct.Struct("<6d")


def _unit_quaternion_matrix(qx: float, qy: float, qz: float, qw: float, what: str) -> tuple[float, ...]:
    """The rotation matrix (9 floats, row major) of a quaternion within QUATERNION_TOLERANCE of unit
    norm, normalised first; MessageError naming ``what`` otherwise. Plain floats: the decoders of
    1 kHz streams call it on every message."""
    if not all(math.isfinite(v) for v in (qx, qy, qz, qw)):
        raise MessageError(f"{what}: quaternion is not finite: {[qx, qy, qz, qw]}")
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError(f"{what}: quaternion norm {norm:.6g} is not 1")
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    return (
        1 - 2 * (qy * qy + qz * qz),
        2 * (qx * qy - qw * qz),
        2 * (qx * qz + qw * qy),
        2 * (qx * qy + qw * qz),
        1 - 2 * (qx * qx + qz * qz),
        2 * (qy * qz - qw * qx),
        2 * (qx * qz - qw * qy),
        2 * (qy * qz + qw * qx),
        1 - 2 * (qx * qx + qy * qy),
    )


def odometry_state_from_cdr(data: bytes) -> tuple[int, str, np.ndarray]:
    """(stamp ns, frame_id, packed state (layout.STATE): position, rotation row major, and the base-frame
    velocity and angular velocity) of a serialized nav_msgs/Odometry, as odometry_from_cdr reads it
    and with its refusals, in plain floats: ~10 us where the general decoder's small numpy calls
    took ~70, on every state of a 1 kHz loop. Little-endian messages only; others go the general way."""
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        stamp, frame_id, _, p, R, v, w = odometry_from_cdr(data)
        return stamp, frame_id, PlatformState(p, R, v, w).packed()
    try:
        sec, nanosec, length = struct.unpack_from("<iII", data, 4)
        end = 16 + length
        frame_id = bytes(data[16:end]).rstrip(b"\0").decode()
        child = 4 + (end - 4 + 3) // 4 * 4  # the next 4-aligned body offset, as a buffer index
        (child_length,) = struct.unpack_from("<I", data, child)
        pose_at = 4 + (child + 4 + child_length - 4 + 7) // 8 * 8
        x, y, z, qx, qy, qz, qw = _ODOMETRY_POSE.unpack_from(data, pose_at)
        vx, vy, vz, wx, wy, wz = _ODOMETRY_TWIST.unpack_from(data, pose_at + 43 * 8)
        if pose_at + 85 * 8 > len(data):
            raise MessageError("truncated message")
    except (struct.error, UnicodeDecodeError):
        raise MessageError("truncated message") from None
    values = (x, y, z, vx, vy, vz, wx, wy, wz)
    if not all(math.isfinite(v) for v in values):
        raise MessageError(f"odometry: not finite: {[x, y, z]} {[vx, vy, vz, wx, wy, wz]}")
    r = _unit_quaternion_matrix(qx, qy, qz, qw, "odometry")
    # Packed as layout.STATE, written out (this runs for every state of a 1 kHz loop): the twist from the
    # child (platform) frame into the base frame.
    state = np.array(
        [
            x,
            y,
            z,
            *r,
            r[0] * vx + r[1] * vy + r[2] * vz,
            r[3] * vx + r[4] * vy + r[5] * vz,
            r[6] * vx + r[7] * vy + r[8] * vz,
            r[0] * wx + r[1] * wy + r[2] * wz,
            r[3] * wx + r[4] * wy + r[5] * wz,
            r[6] * wx + r[7] * wy + r[8] * wz,
        ]
    )
    return sec * 1_000_000_000 + nanosec, frame_id, state


def clock_cdr(stamp_ns: int) -> bytes:
    """The serialized rosgraph_msgs/Clock of a simulation time."""
    return CDR_HEADER + struct.pack("<iI", *stamp_fields(stamp_ns))


def leg_forces_cdr(forces) -> bytes:
    """The serialized Float64MultiArray of six forces with an empty layout (the inverse-dynamics
    node's command): dim count 0, data_offset 0, data count 6, padding to 8, the doubles."""
    return CDR_HEADER + struct.pack("<III4x6d", 0, 0, 6, *forces)


def _quaternion_xyzw(r: list) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix given row major as 9 floats
    (Shepperd's method, as rotations.matrix_to_quaternion)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = r
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    # sum(), as rotations.matrix_to_quaternion: Python's sum of floats is compensated, so its last bit
    # can differ from a plain a + b + c + d, and the two must give the same message.
    n = math.sqrt(sum(v * v for v in (w, x, y, z))) * (-1.0 if w < 0 else 1.0)
    return x / n, y / n, z / n, w / n


class StateMessages:
    """The simulator's state messages serialized from a packed state (layout.STATE), for fixed frame ids: the
    layout is worked out once, each message is then one struct.pack (~5 us against ~15-60 us).
    The serialized PoseStamped and TwistStamped of conversions.pose_stamped and twist_stamped, and
    the nav_msgs/Odometry of the state (REP 105: its twist in the platform frame, covariances zero:
    the simulation's state is exact)."""

    def __init__(self, base_frame: str, platform_frame: str):
        base = _string_cdr(base_frame, 8)
        self._base_tail = base + bytes(-(8 + len(base)) % 8)  # header frame_id, to 8 (doubles follow)
        child = _string_cdr(platform_frame, 0)
        odom_frames = base + bytes(-(8 + len(base)) % 4)
        odom_frames += child + bytes(-(8 + len(odom_frames) + len(child)) % 8)
        # The whole Odometry with zero covariances, written over in place: stamp, pose, twist.
        self._odometry = bytearray(CDR_HEADER + bytes(8) + odom_frames + bytes(85 * 8))
        self._odometry_pose_at = 4 + 8 + len(odom_frames)
        self._pose = struct.Struct("<7d")
        self._twist = struct.Struct("<6d")

    @staticmethod
    def _stamp(stamp_ns: int) -> bytes:
        return struct.pack("<iI", *stamp_fields(stamp_ns))

    def pose(self, x: np.ndarray, stamp_ns: int) -> bytes:
        """PoseStamped of a packed state (layout.STATE, or a sample: layout.SAMPLE begins with one)."""
        values = x.tolist()
        return (
            CDR_HEADER
            + self._stamp(stamp_ns)
            + self._base_tail
            + self._pose.pack(*values[STATE.position], *_quaternion_xyzw(values[STATE.rotation]))
        )

    def twist(self, x: np.ndarray, stamp_ns: int) -> bytes:
        """TwistStamped of a packed state (or sample), base frame."""
        values = x.tolist()
        return (
            CDR_HEADER
            + self._stamp(stamp_ns)
            + self._base_tail
            + self._twist.pack(*values[STATE.velocity], *values[STATE.angular_velocity])
        )

    def odometry(self, x: np.ndarray, stamp_ns: int) -> bytes:
        """Odometry of a packed state: the twist turned into the platform frame (child_frame_id)."""
        values = x.tolist()
        r = values[STATE.rotation]
        vx, vy, vz = values[STATE.velocity]
        wx, wy, wz = values[STATE.angular_velocity]
        body_twist = (
            r[0] * vx + r[3] * vy + r[6] * vz,
            r[1] * vx + r[4] * vy + r[7] * vz,
            r[2] * vx + r[5] * vy + r[8] * vz,
            r[0] * wx + r[3] * wy + r[6] * wz,
            r[1] * wx + r[4] * wy + r[7] * wz,
            r[2] * wx + r[5] * wy + r[8] * wz,
        )
        message = self._odometry
        struct.pack_into("<iI", message, 4, *stamp_fields(stamp_ns))
        self._pose.pack_into(message, self._odometry_pose_at, *values[STATE.position], *_quaternion_xyzw(r))
        self._twist.pack_into(message, self._odometry_pose_at + 43 * 8, *body_twist)
        return bytes(message)


def trajectory_from_cdr(data: bytes) -> ParsedTrajectory:
    """parse_trajectory for a serialized trajectory_msgs/msg/MultiDOFJointTrajectory (as a raw
    subscription delivers it). rclpy builds ~12 Python objects per point: for a 1000-point
    trajectory ~25 ms and a ~2 MB high-water mark in the controller, which runs a 1 kHz loop.

    CDR: Header (int32 sec, uint32 nanosec, string frame_id), sequence<string> joint_names, then
    sequence of points: sequence<Transform> (7 float64: translation, rotation x y z w),
    sequence<Twist> velocities and accelerations (6 float64: linear, angular), Duration (int32 sec,
    uint32 nanosec). Only each point's first transform and twists are kept: the contract wants one,
    and checked_trajectory refuses other counts."""
    reader = _CdrReader(data)
    sec, nanosec = reader.unpack("iI")
    frame_id = reader.string()
    joint_names = [reader.string() for _ in range(reader.count(5))]
    n = reader.count(4 + 4 + 4 + 8)
    counts = np.zeros((n, 3), dtype=np.int64)
    transforms, velocities, accelerations = np.zeros((n, 7)), np.zeros((n, 6)), np.zeros((n, 6))
    times = np.empty(n, dtype=np.int64)
    words, doubles, length = reader.aligned_views()
    if (
        _decode_points(words, doubles, length, reader.position, counts, transforms, velocities, accelerations, times)
        < 0
    ):
        raise MessageError("truncated message")
    parsed = checked_trajectory(
        sec * 1_000_000_000 + nanosec, joint_names, times, counts, transforms, velocities, accelerations
    )
    parsed.frame_id = frame_id
    return parsed


@njit
def _decode_points(words, doubles, length, position, counts, transforms, velocities, accelerations, times):
    """The points of a serialized MultiDOFJointTrajectory from ``position`` (bytes from the end of the
    encapsulation header) on, as trajectory_from_cdr reads them: each point's counts of transforms,
    velocities and accelerations, the first of each, and time_from_start in ns. ``words`` and
    ``doubles`` view the same ``length`` bytes as uint32 and float64. Returns the position after the
    last point, or -1 where the bytes end first (or a count exceeds what the rest could hold)."""
    for k in range(times.shape[0]):
        for j in range(3):
            size = 7 if j == 0 else 6
            position = (position + 3) // 4 * 4
            if position + 4 > length:
                return -1
            count = words[position // 4]
            position += 4
            if count * 8 * size > length - position:
                return -1
            counts[k, j] = count
            if count:
                position = (position + 7) // 8 * 8
                if position + 8 * size * count > length:
                    return -1
                first = position // 8
                for a in range(size):
                    value = doubles[first + a]
                    if j == 0:
                        transforms[k, a] = value
                    elif j == 1:
                        velocities[k, a] = value
                    else:
                        accelerations[k, a] = value
                position += 8 * size * count
        position = (position + 3) // 4 * 4
        if position + 8 > length:
            return -1
        sec = np.int64(words[position // 4])
        if sec >= 2**31:
            sec -= 2**32
        times[k] = sec * 1_000_000_000 + np.int64(words[position // 4 + 1])
        position += 8
    return position


class _CdrReader:
    """Reads a serialized message (CDR) field by field: a 4-byte encapsulation header (byte 1: 1 =
    little endian), then each field aligned to its size from the end of that header. Running past
    the end, or a sequence longer than the bytes left could hold, is MessageError("truncated")."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise MessageError("not a CDR-encoded message")
        self.order = "<" if data[1] == 1 else ">"
        self.body = memoryview(data)[4:]
        self.position = 0
        self._layouts: dict[str, tuple[struct.Struct, int]] = {}

    def _align(self, size: int) -> None:
        self.position = (self.position + size - 1) // size * size

    def unpack(self, fields: str) -> tuple:
        """Fields of one size (struct codes, e.g. "iI", "7d")."""
        layout = self._layouts.get(fields)
        if layout is None:
            layout = self._layouts[fields] = (struct.Struct(self.order + fields), struct.calcsize(fields[-1]))
        packer, size = layout
        self._align(size)
        try:
            values = packer.unpack_from(self.body, self.position)
        except struct.error:
            raise MessageError("truncated message") from None
        self.position += packer.size
        return values

    def count(self, element_size: int) -> int:
        """A sequence's length, refused if the rest of the message cannot hold that many elements of
        at least element_size bytes (so that garbage does not make us allocate gigabytes)."""
        (n,) = self.unpack("I")
        if n * element_size > len(self.body) - self.position:
            raise MessageError("truncated message")
        return n

    def string(self) -> str:
        n = self.count(1)
        raw = bytes(self.body[self.position : self.position + n])
        self.position += n
        try:
            return raw.rstrip(b"\0").decode()
        except UnicodeDecodeError:
            raise MessageError("a string is not UTF-8") from None

    def aligned_views(self) -> tuple[np.ndarray, np.ndarray, int]:
        """The body (after the encapsulation header) as native uint32 and float64 arrays over one
        8-byte aligned copy, and its length in bytes: for decoding many fields at once."""
        length = len(self.body)
        buffer = np.zeros((length + 7) // 8 * 8, dtype=np.uint8)
        buffer[:length] = np.frombuffer(self.body, dtype=np.uint8)
        if self.order == "<":
            return buffer.view("<u4"), buffer.view("<f8"), length
        return buffer.view(">u4").astype(np.uint32), buffer.view(">f8").astype(np.float64), length

    def doubles(self, n: int) -> np.ndarray:
        if n == 0:  # no elements, no alignment: the field after an empty sequence follows its count
            return np.zeros(0)
        self._align(8)
        if self.position + 8 * n > len(self.body):
            raise MessageError("truncated message")
        values = np.frombuffer(self.body, dtype=np.dtype(self.order + "f8"), count=n, offset=self.position)
        self.position += 8 * n
        return values.astype(float)


_SIX_FORCES_LAYOUT = struct.pack("<III", 0, 0, 6)  # no dimension, data_offset 0, six doubles


def leg_forces_from_cdr(data: bytes) -> np.ndarray:
    """leg_forces_to_array for a serialized Float64MultiArray (see _leg_forces_from_cdr); the
    commands the nodes send (empty layout, six forces) are read in ~2 us by a direct path."""
    if len(data) == 68 and data[:4] == CDR_HEADER and data[4:16] == _SIX_FORCES_LAYOUT:
        values = struct.unpack_from("<6d", data, 20)
        if all(math.isfinite(v) for v in values):
            return np.array(values)
    return _leg_forces_from_cdr(data)


def _leg_forces_from_cdr(data: bytes) -> np.ndarray:
    """leg_forces_to_array for a serialized std_msgs/msg/Float64MultiArray (CDR, as a raw
    subscription delivers it), without building the Python message: at 10 kHz of commands, rclpy's
    conversion alone (~70-100 us each) would take a whole core from the physics.

    CDR: sequence of layout.dim, each (string label, uint32 size, uint32 stride), uint32
    data_offset, sequence<float64> data.
    """
    reader = _CdrReader(data)
    count = reader.unpack("I")[0]
    if count > 1000:
        raise MessageError(f"layout: {count} dimensions")
    sizes = []
    for _ in range(count):
        reader.string()
        sizes.append(reader.unpack("II")[0])
    (offset,) = reader.unpack("I")
    values = reader.doubles(reader.count(8))
    if offset != 0:
        raise MessageError(f"layout.data_offset is {offset}, expected 0")
    if len(sizes) > 1 or (sizes and sizes[0] != 6):
        raise MessageError("layout must be empty or one dimension of size 6")
    if values.shape != (6,):
        raise MessageError(f"expected 6 forces, got {values.size}")
    if not np.all(np.isfinite(values)):
        raise MessageError(f"forces must be finite, got {values.tolist()}")
    return values


# -- serialized (CDR) state messages, read ---------------------------------------------------------
# rerun_viz takes every joint state and command of a 1 kHz loop, and the stamped states it logs, as
# bytes: rclpy builds a Python message of one in ~40-80 us, these read the fields in a few.


_HEADER_FIELDS = struct.Struct("<iII")  # stamp sec, nanosec, and the frame_id's length (with its NUL)
_POSE_FIELDS = struct.Struct("<7d")
_TWIST_FIELDS = struct.Struct("<6d")


def _header_and_doubles(data: bytes, fields: struct.Struct) -> tuple[int, int, tuple] | None:
    """(sec, nanosec, the doubles) of a little-endian message of a Header and then doubles only,
    read in place; None for anything else (the general reader then reads it, and refuses what does
    not decode). ~2 us, against ~15-30 us through _CdrReader: rerun_viz reads every message."""
    if len(data) < 16 or data[:4] != CDR_HEADER:
        return None
    sec, nanosec, length = _HEADER_FIELDS.unpack_from(data, 4)
    start = 12 + length  # in the body, after the frame_id; the doubles are aligned to 8 from the body's start
    start += -start % 8
    if length == 0 or 4 + start + fields.size > len(data) or data[15 + length] != 0:
        return None
    try:
        data[16 : 15 + length].decode()
    except UnicodeDecodeError:
        return None
    return sec, nanosec, fields.unpack_from(data, 4 + start)


def pose_stamped_from_cdr(data: bytes, what: str = "pose") -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, position (3,) m, rotation (3, 3)) of a serialized geometry_msgs/PoseStamped, with
    the refusals of pose_to_arrays (MessageError), and truncated bytes refused; in plain floats (the
    small numpy calls of pose_to_arrays cost ~50 us)."""
    read = _header_and_doubles(data, _POSE_FIELDS)
    if read is None:
        reader = _CdrReader(data)
        sec, nanosec = reader.unpack("iI")
        reader.string()  # frame_id
        read = sec, nanosec, reader.unpack("7d")
    sec, nanosec, (x, y, z, qx, qy, qz, qw) = read
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise MessageError(f"{what}: position is not finite: {[x, y, z]}")
    rotation = np.array(_unit_quaternion_matrix(qx, qy, qz, qw, what)).reshape(3, 3)
    return sec * 1_000_000_000 + nanosec, np.array([x, y, z]), rotation


def twist_stamped_from_cdr(data: bytes, what: str = "twist") -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, linear (3,), angular (3,)) of a serialized geometry_msgs/TwistStamped, with the
    refusals of twist_to_arrays (MessageError), and truncated bytes refused."""
    read = _header_and_doubles(data, _TWIST_FIELDS)
    if read is None:
        reader = _CdrReader(data)
        sec, nanosec = reader.unpack("iI")
        reader.string()  # frame_id
        read = sec, nanosec, reader.unpack("6d")
    sec, nanosec, values = read
    if not all(math.isfinite(v) for v in values):
        raise MessageError(f"{what}: not finite: {list(values[:3])} {list(values[3:])}")
    return sec * 1_000_000_000 + nanosec, np.array(values[:3]), np.array(values[3:])


# What joint_state_cdr writes after the stamp (body offset 8): an empty frame_id and the six leg
# names, then, from body offset 92, three sequences of six doubles.
_JOINT_STATE_NAMES_CDR = struct.pack("<I", 1) + bytes(4) + _LEG_NAMES_CDR
_JOINT_STATE_ARRAYS = struct.Struct("<I6dI4x6dI4x6d")
_EFFORTS_ONLY = struct.Struct("<III6d")  # no positions, no velocities, six efforts


def joint_state_from_cdr(data: bytes) -> tuple[int, list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, names, position, velocity, effort) of a serialized sensor_msgs/JointState, as
    sent; MessageError for truncated bytes. The simulator's own (joint_state_cdr: no frame_id, the
    six legs) are read by a direct path."""
    if (
        len(data) == 4 + 92 + _JOINT_STATE_ARRAYS.size
        and data[:4] == CDR_HEADER
        and data[12:96] == _JOINT_STATE_NAMES_CDR
    ):
        values = _JOINT_STATE_ARRAYS.unpack_from(data, 96)
        if values[0] == values[7] == values[14] == 6:
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            return (
                sec * 1_000_000_000 + nanosec,
                list(LEG_NAMES),
                np.array(values[1:7]),
                np.array(values[8:14]),
                np.array(values[15:21]),
            )
    if len(data) == 96 + _EFFORTS_ONLY.size and data[:4] == CDR_HEADER and data[12:96] == _JOINT_STATE_NAMES_CDR:
        counts_and_values = _EFFORTS_ONLY.unpack_from(data, 96)  # what leg_efforts_cdr writes
        if counts_and_values[:3] == (0, 0, 6):
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            return (
                sec * 1_000_000_000 + nanosec,
                list(LEG_NAMES),
                np.zeros(0),
                np.zeros(0),
                np.array(counts_and_values[3:]),
            )
    reader = _CdrReader(data)
    sec, nanosec = reader.unpack("iI")
    reader.string()  # frame_id
    names = [reader.string() for _ in range(reader.count(4))]
    position, velocity, effort = (reader.doubles(reader.count(8)) for _ in range(3))
    return sec * 1_000_000_000 + nanosec, names, position, velocity, effort


def warm_up_decoders() -> float:
    """Compile or load the decoders' kernels (before a node subscribes); returns the seconds it took."""
    import time

    from rclpy.serialization import serialize_message

    started = time.perf_counter()
    sample = TrajectorySample(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)), *(np.zeros((2, 3)) for _ in range(4)))
    trajectory_from_cdr(serialize_message(trajectory_message([0, 1_000_000], sample)))
    return time.perf_counter() - started
