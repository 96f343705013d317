"""The fuzzer of test_ros_fuzz.py: what is malformed by the contract (msg_docs), the hypothesis
strategies that draw it, the watch on what the nodes publish, and the harness that sends a batch to
every node and checks their counters. (test_ros_fuzz.py says what it fuzzes, and how.)"""

from __future__ import annotations

import math
import os
import struct
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Transform, Twist, TwistStamped
from hypothesis import assume
from hypothesis import strategies as st
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from scipy.spatial.transform import Rotation, Slerp
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from stewart_ros.ros.session import Session

from reference import CONTRACT, legs_and_condition, legs_and_conditions
from ros_helpers import BIN, LATCHED, STARTUP_TIMEOUT, Processes, RosSession, TopicLog, stamp_ns, wait_until

# The contract's platform, read from its file by test/reference.py (the verdicts below use none of
# the package's code).
MIN_LENGTH, MAX_LENGTH, HOME, MAX_FORCE = CONTRACT.min_length, CONTRACT.max_length, CONTRACT.home, CONTRACT.max_force
MAX_CONDITION = 500.0  # the nodes' default max_jacobian_condition
STATE_MARGIN = 0.010  # m: msg_docs, a measured pose more than this beyond a stroke limit is refused
MAX_SPEED, MAX_TURN = 100.0, 1000.0  # m/s, rad/s: msg_docs, max_state_speed and max_state_angular_speed
MS = 1_000_000
# 75 examples (~3000 messages) per run, each run a new random sample (no example database), with every
# check of the test; STEWART_FUZZ_EXAMPLES=300 (or more) is the deeper search, with the same checks.
EXAMPLES = int(os.environ.get("STEWART_FUZZ_EXAMPLES", "75"))
SYNC_TIMEOUT = 60.0  # s: a loaded machine stalls processes for seconds

NAMESPACES = {"simulator": "/fz_sim", "state_controller": "/fz_ida", "viz": "/fz_viz"}
MOTION_NAMESPACES = ("/fz_idb", "/fz_idc")  # two motion controllers: twice the trajectories per second
MOTION_RATE = 20.0  # Hz, their command timers (each tick samples the motion; the test process checks every output)
OUTPUTS = {  # everything the nodes publish, checked float by float
    "/fz_sim/joint_states": JointState,
    "/fz_sim/platform/pose": PoseStamped,
    "/fz_sim/platform/twist": TwistStamped,
    "/fz_ida/leg_forces": Float64MultiArray,
    "/fz_ida/platform/desired_pose": PoseStamped,
    "/fz_ida/platform/desired_twist": TwistStamped,
    "/fz_idb/leg_forces": Float64MultiArray,
    "/fz_idb/platform/desired_pose": PoseStamped,
    "/fz_idb/platform/desired_twist": TwistStamped,
    "/fz_idc/leg_forces": Float64MultiArray,
    "/fz_idc/platform/desired_pose": PoseStamped,
    "/fz_idc/platform/desired_twist": TwistStamped,
}
DEPTH = {"commands": 100, "state": 100}  # the nodes' subscription depths (msg_docs: QoS)
BURST = 30  # at most this many messages on one topic before waiting for the node


# -- the contract, as the generator applies it ------------------------------------------------------


def pose_in_workspace(position, rotation, margin: float = 1e-3, condition_factor: float = 0.2) -> bool | None:
    """True inside the stroke limits and away from singularities, False clearly outside, None
    near a boundary (such poses are not generated): within margin (m) of a limit, or of
    max_jacobian_condition by condition_factor."""
    lengths, condition = legs_and_condition(position, rotation)
    low, high = lengths.min(), lengths.max()
    if not (np.isfinite(low) and np.isfinite(high) and np.isfinite(condition)):
        return False
    if low < MIN_LENGTH - margin or high > MAX_LENGTH + margin or condition > (1 + condition_factor) * MAX_CONDITION:
        return False
    if low > MIN_LENGTH + margin and high < MAX_LENGTH - margin and condition < (1 - condition_factor) * MAX_CONDITION:
        return True
    return None


PATH_MARGIN = 0.03  # m, and half of max_jacobian_condition: room for the interpolant to bow out


def path_in_workspace(message: MultiDOFJointTrajectory) -> bool | None:
    """For a trajectory whose points are all good: msg_docs checks its interpolated path too. The
    verdict here does not use the package's interpolant: the straight line and the slerp between
    consecutive points (the generator keeps the points' derivatives small, so the path stays within
    millimetres and a fraction of a degree of them), True when it keeps PATH_MARGIN from every
    stroke limit and cond(J) under half the maximum, False when it goes clearly out, None between."""
    points = message.points
    if len(points) < 2:
        return True
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in points])
    positions = np.array(
        [[p.transforms[0].translation.x, p.transforms[0].translation.y, p.transforms[0].translation.z] for p in points]
    )
    rotations = Rotation.from_quat(
        [
            [
                p.transforms[0].rotation.x,
                p.transforms[0].rotation.y,
                p.transforms[0].rotation.z,
                p.transforms[0].rotation.w,
            ]
            for p in points
        ]
    )
    grid = np.linspace(times[0], times[-1], int(np.ceil((times[-1] - times[0]) / 1e-3)) + 1)
    path_positions = np.column_stack([np.interp(grid, times, positions[:, k]) for k in range(3)])
    path_rotations = Slerp(times, rotations)(grid).as_matrix()
    lengths, condition = legs_and_conditions(path_positions, path_rotations)
    low, high = lengths.min(axis=1), lengths.max(axis=1)
    inside = (low > MIN_LENGTH + PATH_MARGIN) & (high < MAX_LENGTH - PATH_MARGIN) & (condition < 0.5 * MAX_CONDITION)
    if np.all(inside):
        return True
    outside = (low < MIN_LENGTH - PATH_MARGIN) | (high > MAX_LENGTH + PATH_MARGIN) | ~(condition <= 2.0 * MAX_CONDITION)
    return False if np.any(outside) else None


def measured_pose_accepted(position, quaternion) -> bool | None:
    """msg_docs, measured states: a finite pose with a unit quaternion and no leg more than
    STATE_MARGIN beyond a stroke limit is taken. None within 1 mm of that bound, or at a pose so near
    a singularity (cond(J) > 1e6) that its forces may not be finite: not generated."""
    if not (all(math.isfinite(v) for v in position) and quaternion_ok(quaternion)):
        return False
    lengths, condition = legs_and_condition(position, rotation_of(quaternion))
    excess = max(MIN_LENGTH - lengths.min(), lengths.max() - MAX_LENGTH)
    if abs(excess - STATE_MARGIN) < 1e-3 or not np.isfinite(excess):
        return None
    if excess > STATE_MARGIN:
        return False
    return True if condition < 1e6 else None


def measured_twist_accepted(values) -> bool | None:
    """msg_docs: a finite twist no faster than MAX_SPEED and MAX_TURN is taken; None within 1 % of a
    bound (not generated)."""
    if not all(math.isfinite(v) for v in values):
        return False
    with np.errstate(over="ignore"):
        speed, turn = np.linalg.norm(values[:3]), np.linalg.norm(values[3:])
    if abs(speed / MAX_SPEED - 1) < 0.01 or abs(turn / MAX_TURN - 1) < 0.01:
        return None
    return bool(speed <= MAX_SPEED and turn <= MAX_TURN)


def quaternion_ok(q) -> bool:
    q = np.asarray(q, float)
    return bool(np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1.0) <= 1e-3)


def rotation_of(q) -> np.ndarray:
    return Rotation.from_quat(np.asarray(q, float) / np.linalg.norm(q)).as_matrix()


def forces_label(data, dims: list[int], offset: int) -> str:
    """msg_docs: 6 finite forces, layout empty or one dim of size 6, offset 0; beyond max_force the
    default policy clamps (counted as received and as clamped)."""
    if offset != 0 or len(dims) > 1 or (dims and dims[0] != 6) or len(data) != 6:
        return "rejected"
    if not all(math.isfinite(v) for v in data):
        return "rejected"
    return "clamped" if any(abs(v) > MAX_FORCE for v in data) else "valid"


# -- strategies ----------------------------------------------------------------------------------

NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.sampled_from([1e300, -1e300, 1.7976931348623157e308, -1e20, 1e20])
SMALL = st.floats(-0.02, 0.02, allow_nan=False)
ODD = st.sampled_from([0.0, -0.0, 5e-324, -5e-324])
TEXT = st.text(max_size=12)


OK_FORCE = st.one_of(st.floats(-MAX_FORCE + 0.01, MAX_FORCE - 0.01, allow_nan=False), ODD)
OVER_FORCE = st.builds(
    lambda sign, v: sign * v,
    st.sampled_from([1.0, -1.0]),
    st.one_of(st.floats(MAX_FORCE + 0.01, 1e6, allow_nan=False), HUGE.map(abs)),
)


FORCES = st.one_of(OK_FORCE, OK_FORCE, OK_FORCE, OVER_FORCE, NONFINITE)


@st.composite
def leg_forces(draw):
    """(payload: Float64MultiArray or CDR bytes, label). About half valid, a sixth beyond max_force,
    the rest broken in one or more ways."""
    intent = draw(st.sampled_from(["valid"] * 3 + ["clamped", "broken", "broken"]))
    data = draw(st.lists(OK_FORCE, min_size=6, max_size=6))
    layout = draw(st.sampled_from(["empty"] * 3 + ["six"]))
    if intent == "clamped":
        for k in draw(st.sets(st.integers(0, 5), min_size=1)):
            data[k] = draw(OVER_FORCE)
    elif intent == "broken":
        flaws = draw(st.sets(st.sampled_from(["length", "nonfinite", "size", "two", "offset"]), min_size=1))
        if "length" in flaws:
            data = draw(st.lists(st.one_of(OK_FORCE, OVER_FORCE), max_size=12).filter(lambda d: len(d) != 6))
        if "nonfinite" in flaws and data:
            data[draw(st.integers(0, len(data) - 1))] = draw(NONFINITE)
        layout = draw(st.sampled_from(sorted(flaws & {"size", "two", "offset"}) or [layout]))
    message = Float64MultiArray(data=[float(v) for v in data])
    dims, offset = [], 0
    if layout == "six":
        dims = [6]
    elif layout == "size":
        dims = [draw(st.sampled_from([0, 1, 5, 7, 12, 2**32 - 1]))]
    elif layout == "two":
        dims = [6, draw(st.integers(0, 7))]
    elif layout == "offset":
        offset = draw(st.integers(1, 2**32 - 1))
    message.layout.dim = [
        MultiArrayDimension(label=draw(TEXT), size=size, stride=draw(st.integers(0, 2**32 - 1))) for size in dims
    ]
    message.layout.data_offset = offset
    label = forces_label(message.data, dims, offset)
    raw = draw(st.sampled_from([None] * 12 + ["truncate", "header", "garbage", "counts"]))
    if raw is None:
        return message, label
    cdr = serialize_message(message)
    if raw == "truncate":  # a prefix of a message holding 6 forces: never decodable
        message.data = [1.0] * 6
        cdr = serialize_message(message)
        # Whole 4-byte words: the middleware pads a payload to a multiple of 4 bytes, so a message cut
        # short by 1-3 bytes arrives complete (zero-filled). At least the encapsulation header: an
        # empty payload stalls the publisher's stream for good (Fast DDS; see the report).
        return cdr[: 4 * draw(st.integers(1, (len(cdr) - 1) // 4))], "rejected"
    if raw == "header":  # not a CDR encapsulation the contract allows
        return bytes([draw(st.integers(1, 255)), draw(st.integers(0, 255))]) + cdr[2:], "rejected"
    if raw == "counts":  # a dimension or data count beyond the bytes that follow
        count = draw(st.sampled_from([1001, 2**20, 2**31, 2**32 - 1]))
        where = draw(st.sampled_from(["dims", "data"]))
        body = (
            b"\x00\x01\x00\x00" + struct.pack("<I", count)
            if where == "dims"
            else b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, count) + b"\x00" * 4
        )
        return body + bytes(draw(st.binary(max_size=64))), "rejected"
    # garbage: random bytes after a valid header; rejected unless they decode to 6 finite forces
    # under an empty layout, which a 12-byte prefix of 0, 0, 6 would need (not drawn: 2**-96).
    blob = draw(st.binary(min_size=0, max_size=80))
    if blob[:12] == struct.pack("<III", 0, 0, 6):
        blob = b"\xff" + blob[1:]
    return b"\x00\x01\x00\x00" + blob, "rejected"


def unit_quaternions():
    def make(axis, angle):
        axis = np.asarray(axis, float)
        norm = np.linalg.norm(axis)
        axis = axis / norm if norm > 1e-6 else np.array([0.0, 0.0, 1.0])
        w, (x, y, z) = math.cos(angle / 2), axis * math.sin(angle / 2)
        return [float(x), float(y), float(z), float(w)]

    return st.builds(make, st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(-math.pi, math.pi))


@st.composite
def orientations(draw):
    """(quaternion x y z w, kind) with kind 'unit', 'near' (norm within 1e-5 of 1), 'bad'."""
    kind = draw(st.sampled_from(["unit"] * 4 + ["small"] * 6 + ["near", "near", "zero", "scaled", "nonfinite"]))
    if kind == "small":  # within 15 degrees of the identity: the workspace
        axis = draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3))
        q = draw(unit_quaternions()) if np.linalg.norm(axis) < 1e-6 else None
        if q is None:
            angle = draw(st.floats(-math.radians(15), math.radians(15)))
            a = np.asarray(axis) / np.linalg.norm(axis) * math.sin(angle / 2)
            q = [float(a[0]), float(a[1]), float(a[2]), math.cos(angle / 2)]
        return q, "unit"
    q = draw(unit_quaternions())
    if kind == "unit":
        return q, "unit"
    if kind == "near":
        return [v * (1 + draw(st.floats(-1e-5, 1e-5))) for v in q], "unit"
    if kind == "zero":
        return [0.0, 0.0, 0.0, 0.0], "bad"
    if kind == "scaled":
        return [v * draw(st.sampled_from([0.5, 0.9, 0.98, 1.02, 2.0, 1e3, 1e200])) for v in q], "bad"
    q[draw(st.integers(0, 3))] = draw(NONFINITE)
    return q, "bad"


@st.composite
def poses(draw, workspace: bool = False):
    """(position, quaternion, finite-and-unit?). workspace: mostly poses around home, some outside
    the stroke limits and some near the singularity (a 90 degree turn about z)."""
    kind = draw(
        st.sampled_from(
            ["home"] * 8 + ["stroke", "singular", "far", "nonfinite"]
            if workspace
            else ["home"] * 6 + ["far", "huge", "nonfinite"]
        )
    )
    if kind == "singular":
        yaw = math.radians(draw(st.floats(88.5, 91.5)))
        return [0.0, 0.0, float(HOME[2])], [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)], True
    q, q_kind = draw(orientations())
    offset = [draw(SMALL) for _ in range(3)]
    position = [float(h + d) for h, d in zip(HOME, offset)]
    if kind == "stroke":
        position[2] = float(HOME[2] + draw(st.one_of(st.floats(0.13, 0.5), st.floats(-0.5, -0.11))))
    elif kind == "far":
        position = [draw(st.floats(-1e3, 1e3)) for _ in range(3)]
    elif kind == "huge":
        position[draw(st.integers(0, 2))] = draw(HUGE)
    elif kind == "nonfinite":
        position[draw(st.integers(0, 2))] = draw(NONFINITE)
    return position, q, all(math.isfinite(v) for v in position) and q_kind == "unit"


def twists():
    """Mostly moderate twists (the node computes with them), now and then a huge or non-finite one."""
    moderate = st.lists(st.one_of(SMALL, st.floats(-10, 10, allow_nan=False)), min_size=6, max_size=6)
    wild = st.lists(st.one_of(SMALL, HUGE, NONFINITE), min_size=6, max_size=6)
    return st.one_of(moderate, moderate, moderate, wild)


def stamps():
    """(sec, nanosec) of a fuzz message: every stamp is 0 mod 1000 ns (markers are 1 mod 1000)."""
    return st.one_of(
        st.just((0, 0)),
        st.tuples(st.integers(0, 20), st.integers(0, 999_999).map(lambda n: n * 1000)),
        st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 4_294_966).map(lambda n: n * 1000)),
    )


def pose_message(position, quaternion, stamp) -> PoseStamped:
    message = PoseStamped()
    message.header.stamp.sec, message.header.stamp.nanosec = stamp
    message.header.frame_id = "base"
    p, o = message.pose.position, message.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    return message


@st.composite
def state_chunk(draw):
    """Poses and twists for the trigger-state controller; (messages by topic, rejected count).
    Some pose + twist pairs share a stamp, so that the node computes with the fuzzed state. By
    msg_docs every state it takes is answered with finite forces: none is withheld."""
    poses_out, twists_out, rejected, order = [], [], 0, []
    for _ in range(draw(st.integers(3, 10))):
        stamp = draw(stamps())
        position, q, _ = draw(poses())
        accepted = measured_pose_accepted(position, q)
        if accepted is None:  # near a bound of the contract: home instead
            position, q, accepted = [float(v) for v in HOME], [0.0, 0.0, 0.0, 1.0], True
        poses_out.append(pose_message(position, q, stamp))
        order.append(("pose", poses_out[-1], not accepted))
        rejected += not accepted
        if draw(st.booleans()):
            values = draw(twists())
            accepted = measured_twist_accepted(values)
            if accepted is None:
                values, accepted = [0.0] * 6, True
            twists_out.append(twist_message(values, stamp))
            order.append(("twist", twists_out[-1], not accepted))
            rejected += not accepted
    return {"pose": poses_out, "twist": twists_out, "order": order}, rejected


def twist_message(values, stamp) -> TwistStamped:
    message = TwistStamped()
    message.header.stamp.sec, message.header.stamp.nanosec = stamp
    message.header.frame_id = "base"
    t = message.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (float(v) for v in values)
    return message


@dataclass
class SetpointSpec:
    position: list
    quaternion: list
    ok: bool  # finite, unit quaternion, inside the workspace
    stamp: tuple  # ("zero",) | ("next", ms) | ("now", ms) | ("absolute", sec, ns) | ("repeat",) | ("before", ms)


@st.composite
def setpoint_specs(draw):
    position, q, ok = draw(poses(workspace=True))
    if ok:
        inside = pose_in_workspace(position, rotation_of(q))
        if inside is None:  # near a boundary: make it clearly inside
            position, q, inside = [float(v) for v in HOME], [0.0, 0.0, 0.0, 1.0], True
        ok = inside
    # "next": a little after the newest accepted time (a stream that goes on); "now": the wall clock
    # +- a few seconds; "absolute": seconds since 0 (long ago); "repeat"/"before": not increasing.
    stamp = draw(
        st.one_of(
            *[st.tuples(st.just("next"), st.integers(1, 200))] * 3,
            st.just(("zero",)),
            st.just(("zero",)),
            st.tuples(st.just("now"), st.integers(-100, 500)),
            st.tuples(st.just("absolute"), st.integers(0, 100), st.integers(0, 999_999_999)),
            st.just(("repeat",)),
            st.tuples(st.just("before"), st.integers(1, 5000)),
        )
    )
    return SetpointSpec(position, q, ok, stamp)


@dataclass
class TrajectorySpec:
    message: MultiDOFJointTrajectory
    ok: bool
    why: str
    stamp: tuple  # ("zero",) | ("now", ms) | ("absolute", sec)


def workspace_pose(draw, broken: bool):
    """(position, quaternion, problem or None): a pose around home, or (broken) one outside the
    stroke limits, near the singularity, non-finite or with a bad quaternion."""
    while True:
        position, q, ok = draw(poses(workspace=True))
        inside = pose_in_workspace(position, rotation_of(q)) if ok else False
        if inside is None:
            continue  # near a boundary: not generated
        if inside != broken:
            return (
                position,
                q,
                None if ok and inside else "outside the workspace" if ok else "non-finite or non-unit pose",
            )
        if not broken:  # a good pose is wanted: home it is
            return [float(v) for v in HOME], [0.0, 0.0, 0.0, 1.0], None


@st.composite
def trajectory_specs(draw):
    """A trajectory that is either clean or broken in one or more ways (msg_docs: platform/trajectory,
    max_jacobian_condition); ok exactly when no flaw applies."""
    flaws = set()
    if draw(st.booleans()):
        flaws = draw(
            st.sets(
                st.sampled_from(
                    [
                        "names",
                        "empty",
                        "repeat",
                        "decrease",
                        "negative",
                        "pose",
                        "transforms",
                        "missing",
                        "double",
                        "nonfinite",
                    ]
                ),
                min_size=1,
                max_size=3,
            )
        )
    problems = []
    names = (
        draw(st.sampled_from([[], ["base"], ["platform", "platform"], ["leg_1"]])) if "names" in flaws else ["platform"]
    )
    if "names" in flaws:
        problems.append("joint names")
    n = 0 if "empty" in flaws else draw(st.sampled_from([1, 2, 2, 3, 4, 5, 8]))
    if n == 0:
        problems.append("no points")
    steps = [draw(st.integers(10, 500)) * MS for _ in range(n)]
    times = [int(t) for t in np.cumsum(steps) - (steps[0] if steps else 0)]
    if "repeat" in flaws and n >= 2:
        k = draw(st.integers(1, n - 1))
        times[k] = times[k - 1]
        problems.append("times repeat")
    if "decrease" in flaws and n >= 2:
        k = draw(st.integers(1, n - 1))
        times[k] = times[k - 1] - draw(st.integers(1, 10**9))
        problems.append("times decrease")
    if "negative" in flaws and n >= 1:
        shift = draw(st.integers(1, 10**9))
        times = [t - shift for t in times]
        problems.append("negative time")
    derivatives = draw(st.sampled_from(["none", "velocities", "accelerations", "both"]))
    bad_points = set(draw(st.sets(st.integers(0, n - 1), min_size=1))) if "pose" in flaws and n else set()
    bad_transforms = set(draw(st.sets(st.integers(0, n - 1), min_size=1))) if "transforms" in flaws and n else set()
    message = MultiDOFJointTrajectory(joint_names=names)
    message.header.frame_id = "base"
    # Derivatives mostly small enough that the path between points near home stays near home (a
    # path that leaves the workspace is a flaw, found below); a single point (no path) may have any
    # finite ones.
    scale = 1e6 if n == 1 and draw(st.booleans()) else 0.05
    # Good points walk slowly (at most 0.05 m/s and 0.05 rad/s per axis between points), so that the
    # velocities a node estimates for points without them stay as small as the given ones, and the
    # path stays near the chords between the points (path_in_workspace).
    walk = None
    for k in range(n):
        point = MultiDOFJointTrajectoryPoint()
        if k in bad_points:
            position, q, problem = workspace_pose(draw, True)
            problems.append(problem)
        elif walk is None:
            position, q, _ = workspace_pose(draw, False)
            walk = (np.array(position), rotation_of(q))
        else:
            dt = (times[k] - times[k - 1]) * 1e-9 if times[k] > times[k - 1] else 0.0
            rates = np.array([draw(st.floats(-0.05, 0.05)) for _ in range(6)])
            walk = (walk[0] + rates[:3] * dt, Rotation.from_rotvec(rates[3:] * dt).as_matrix() @ walk[1])
            position, q = walk[0].tolist(), Rotation.from_matrix(walk[1]).as_quat().tolist()
            if pose_in_workspace(position, walk[1]) is not True:  # walked near a boundary: home instead
                position, q = [float(v) for v in HOME], [0.0, 0.0, 0.0, 1.0]
                walk = (HOME.copy(), np.eye(3))
        transform = Transform()
        transform.translation.x, transform.translation.y, transform.translation.z = (float(v) for v in position)
        r = transform.rotation
        r.x, r.y, r.z, r.w = (float(v) for v in q)
        count = draw(st.sampled_from([0, 2])) if k in bad_transforms else 1
        if count != 1:
            problems.append("transform count")
        point.transforms = [transform] * count

        def twist() -> Twist:
            t = Twist()
            t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (
                draw(st.floats(-scale, scale)) for _ in range(6)
            )
            return t

        if derivatives in ("velocities", "both"):
            point.velocities = [twist()]
        if derivatives in ("accelerations", "both"):
            point.accelerations = [twist()]
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(times[k], 10**9)
        message.points.append(point)
    if "missing" in flaws and n:  # one point without the velocity the others have, or the reverse
        point = message.points[draw(st.integers(0, n - 1))]
        point.velocities = [] if point.velocities else [Twist()]
        if n > 1:
            problems.append("velocities on some points only")
    if "double" in flaws and n:
        message.points[draw(st.integers(0, n - 1))].accelerations = [Twist(), Twist()]
        problems.append("two accelerations on a point")
    if "nonfinite" in flaws and n and derivatives != "none":
        point = message.points[draw(st.integers(0, n - 1))]
        if point.velocities or point.accelerations:
            twist = (point.velocities or point.accelerations)[0]
            setattr(
                twist.angular if draw(st.booleans()) else twist.linear, draw(st.sampled_from("xyz")), draw(NONFINITE)
            )
            problems.append("non-finite derivative")
    if not problems:
        inside = path_in_workspace(message)
        assume(inside is not None)  # a path near a boundary: not generated
        if not inside:
            problems.append("path outside the workspace")
    stamp = draw(
        st.one_of(
            st.just(("zero",)),
            st.tuples(st.just("now"), st.integers(-3000, 3000)),
            st.tuples(st.just("absolute"), st.integers(1, 10**6)),
        )
    )
    return TrajectorySpec(message, not problems, ", ".join(sorted(set(problems))) or "ok", stamp)


@st.composite
def joint_states(draw):
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = draw(stamps())
    names = draw(
        st.sampled_from([[f"leg_{i}" for i in range(1, 7)]] * 4 + [[], ["a"] * 6, [f"leg_{i}" for i in range(6)]])
    )
    message.name = names
    length = st.one_of(st.floats(0.27, 0.42), NONFINITE, HUGE)
    message.position = draw(st.one_of(*[st.lists(length, min_size=6, max_size=6)] * 3, st.lists(length, max_size=8)))
    message.velocity = draw(st.lists(st.floats(-1, 1), max_size=7))
    message.effort = draw(
        st.one_of(st.lists(FORCES, min_size=6, max_size=6), st.just([]), st.lists(FORCES, max_size=8))
    )
    return message


VIZ_TOPICS = {
    "platform/pose": PoseStamped,
    "platform/desired_pose": PoseStamped,
    "joint_states": JointState,
    "platform/twist": TwistStamped,
    "platform/desired_twist": TwistStamped,
    "leg_forces": Float64MultiArray,
}


# msg_docs: rerun_viz also ignores any value beyond +-1e30 (Rerun stores float32).
VIZ_SHOWABLE = 1e30


def showable(values) -> bool:
    return all(math.isfinite(v) and abs(v) <= VIZ_SHOWABLE for v in values)


@st.composite
def viz_batch(draw):
    """(message, good) by topic. rerun_viz takes typed messages (rclpy drops undecodable bytes
    before the node sees them, so there are no raw ones here)."""
    batch = {topic: [] for topic in VIZ_TOPICS}
    for _ in range(draw(st.integers(3, 15))):
        topic = draw(st.sampled_from(sorted(batch)))
        if len(batch[topic]) >= BURST:
            continue
        if topic == "leg_forces":
            message, label = draw(leg_forces().filter(lambda drawn: not isinstance(drawn[0], bytes)))
            # beyond max_force is a command all the same
            batch[topic].append((message, label != "rejected" and showable(message.data)))
        elif topic.endswith("twist"):
            values = draw(twists())
            batch[topic].append((twist_message(values, draw(stamps())), showable(values)))
        elif topic == "joint_states":
            message = draw(joint_states())
            good = (
                len(message.position) == 6
                and len(message.effort) in (0, 6)
                and list(message.name) in ([], [f"leg_{i}" for i in range(1, 7)])
                and showable([*message.position, *message.effort])
            )
            batch[topic].append((message, good))
        else:
            position, q, good = draw(poses())
            batch[topic].append((pose_message(position, q, draw(stamps())), good and showable(position)))
    return batch


@st.composite
def batches(draw):
    """One example: a chunk of commands, a chunk of states, a burst for rerun_viz and, for each
    motion controller, maybe a trajectory and a few setpoints. (Kept small: hypothesis slows down
    badly on large examples; many examples instead.)"""
    motion = st.tuples(st.one_of(st.none(), trajectory_specs()), st.lists(setpoint_specs(), min_size=1, max_size=8))
    return dict(
        commands=[draw(st.lists(leg_forces(), min_size=10, max_size=40))],
        states=[draw(state_chunk())],
        motion=[draw(motion) for _ in MOTION_NAMESPACES],
        viz=draw(viz_batch()),
    )


# -- checking what the nodes publish ---------------------------------------------------------------


def nonfinite_fields(message, path: str = "") -> list[str]:
    """Dotted paths of every non-finite float in a message (nested messages and arrays included)."""
    found = []
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        where = f"{path}.{name}" if path else name
        if isinstance(value, float):
            if not math.isfinite(value):
                found.append(where)
        elif hasattr(value, "get_fields_and_field_types"):
            found += nonfinite_fields(value, where)
        elif isinstance(value, (list, tuple, np.ndarray)) or type(value).__name__ == "array":
            for k, item in enumerate(value):
                if isinstance(item, float) and not math.isfinite(item):
                    found.append(f"{where}[{k}]")
                elif hasattr(item, "get_fields_and_field_types"):
                    found += nonfinite_fields(item, f"{where}[{k}]")
    return found


class OutputWatch:
    """Every message the nodes publish: counted, and checked for non-finite floats on arrival."""

    def __init__(self, node):
        self.counts = {topic: 0 for topic in OUTPUTS}
        self.bad: list[tuple[str, list[str]]] = []
        self.peak_force = 0.0
        self.lock = threading.Lock()
        for topic, msg_type in OUTPUTS.items():
            node.create_subscription(
                msg_type, topic, self._callback(topic), QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            )

    def _callback(self, topic):
        def on_message(message):
            bad = nonfinite_fields(message)
            with self.lock:
                self.counts[topic] += 1
                if bad and len(self.bad) < 50:
                    self.bad.append((topic, bad))
                if topic.endswith("leg_forces") and not bad:
                    self.peak_force = max(self.peak_force, float(np.abs(message.data).max()))

        return on_message


def diagnostic_numbers(array: DiagnosticArray) -> list[str]:
    """'node: key=value' for every value of a status that reads as a non-finite number."""
    found = []
    for status in array.status:
        for kv in status.values:
            try:
                number = float(kv.value)
            except ValueError:
                continue
            if not math.isfinite(number):
                found.append(f"{status.hardware_id}: {kv.key}={kv.value}")
    return found


# -- the harness ---------------------------------------------------------------------------------


def reliable(depth: int) -> QoSProfile:
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


@dataclass
class Expected:
    """What the contract makes of everything sent so far."""

    commands: dict = field(default_factory=lambda: {"valid": 0, "clamped": 0, "rejected": 0, "markers": 0})
    states_rejected: int = 0
    viz_ignored: int = 0
    sent: dict = field(default_factory=dict)


class MotionTarget:
    """One trigger-timer controller fuzzed on platform/trajectory and platform/pose_setpoint: what it
    was sent, what the contract expects it to count, and the time of its newest accepted setpoint."""

    def __init__(self, node, namespace: str):
        self.namespace, self.hardware_id = namespace, f"{namespace}/inverse_dynamics"
        self.trajectory_publisher = node.create_publisher(
            MultiDOFJointTrajectory, f"{namespace}/platform/trajectory", LATCHED
        )
        self.setpoint_publisher = node.create_publisher(
            PoseStamped, f"{namespace}/platform/pose_setpoint", reliable(DEPTH["state"])
        )
        self.trajectories = {"received": 0, "rejected": 0}
        self.setpoints = {"received": 0, "rejected": 0}
        # The newest accepted setpoint time (ns) lies within [lo, hi]: a zero stamp means the node's
        # receipt time, known only to lie between the send time and the status that counted it.
        self.window = (-1, -1)
        self.receipt_pending = False
        self.sent: dict = {"trajectory": None, "setpoints": []}  # since the last confirmation
        self.has_trajectory = False  # one sent and not yet counted (the subscription holds one)

    @property
    def publishers(self):
        return [self.trajectory_publisher, self.setpoint_publisher]

    def send(self, trajectory: TrajectorySpec | None, setpoints: list[SetpointSpec]) -> None:
        if trajectory is not None:
            self.sent["trajectory"], self.has_trajectory = trajectory, True
            kind = trajectory.stamp[0]
            ns = (
                0
                if kind == "zero"
                else time.time_ns() + trajectory.stamp[1] * MS
                if kind == "now"
                else trajectory.stamp[1] * 10**9
            )
            trajectory.message.header.stamp.sec, trajectory.message.header.stamp.nanosec = divmod(int(ns), 10**9)
            self.trajectory_publisher.publish(trajectory.message)
            self.trajectories["received" if trajectory.ok else "rejected"] += 1
        for spec in setpoints:
            accepted, ns = self._setpoint_time(spec)
            self.setpoint_publisher.publish(pose_message(spec.position, spec.quaternion, divmod(int(ns), 10**9)))
            self.setpoints["received" if accepted else "rejected"] += 1
            self.sent["setpoints"].append((accepted, ns, spec))

    def _setpoint_time(self, spec: SetpointSpec) -> tuple[bool, int]:
        """(accepted?, stamp to send in ns; 0 = receipt). Accepted: a good pose whose time exceeds the
        newest accepted one (the node fits the stream against its stamps). A time that may or may not
        exceed it (inside [lo, hi]) is replaced by lo, which certainly does not."""
        now = time.time_ns()
        lo, hi = self.window
        kind = spec.stamp[0]
        if kind == "zero":
            if now > hi:
                accepted = spec.ok
                if accepted:
                    self.window, self.receipt_pending = (now, now + int(SYNC_TIMEOUT * 1e9)), True
                return accepted, 0
            return False, lo
        if kind == "next":  # after the newest; while a receipt time is unknown, that could be far ahead
            ns = lo if self.receipt_pending else max(hi, now) + spec.stamp[1] * MS
        elif kind == "now":
            ns = now + spec.stamp[1] * MS
        elif kind == "absolute":
            ns = spec.stamp[1] * 10**9 + spec.stamp[2]
        elif kind == "repeat":
            ns = lo
        else:  # before the newest
            ns = lo - spec.stamp[1] * MS
        ns = max(ns, 1)
        if lo < ns <= hi:
            ns = lo
        accepted = spec.ok and ns > hi
        if accepted:
            self.window, self.receipt_pending = (ns, ns), False
        return accepted, max(ns, 1)

    def poll(self, values: dict | None) -> None:
        """Check what a status has counted in full: the trajectories, the setpoints, or both."""
        if values is None:
            return
        if self.has_trajectory and int(values["trajectories_received"]) + int(values["trajectories_rejected"]) >= sum(
            self.trajectories.values()
        ):
            self.check_trajectories(values)
        if self.sent["setpoints"] and int(values["setpoints_received"]) + int(values["setpoints_rejected"]) >= sum(
            self.setpoints.values()
        ):
            self.check_setpoints(values)

    def check_trajectories(self, values: dict) -> None:
        got = {k: int(values[f"trajectories_{k}"]) for k in ("received", "rejected")}
        trajectory = self.sent["trajectory"]
        assert got == self.trajectories, (
            f"{self.namespace}: trajectory counts {got} != the contract's {self.trajectories}; the last one sent: "
            f"{'none' if trajectory is None else (trajectory.why, trajectory.stamp, trajectory.message)}; "
            f"last_error {values['last_error']!r}"
        )
        self.sent["trajectory"], self.has_trajectory = None, False

    def check_setpoints(self, values: dict) -> None:
        got = {k: int(values[f"setpoints_{k}"]) for k in ("received", "rejected")}
        assert got == self.setpoints, (
            f"{self.namespace}: setpoint counts {got} != the contract's {self.setpoints}; sent since the last check "
            f"(accepted?, stamp, spec): {self.sent['setpoints']}; last_error {values['last_error']!r}"
        )
        if self.receipt_pending:  # counted: the receipt is in the past now
            self.window, self.receipt_pending = (self.window[0], time.time_ns()), False
        self.sent["setpoints"] = []

    def check(self, values: dict) -> None:
        """The counters of a status that has counted everything sent."""
        self.check_trajectories(values)
        self.check_setpoints(values)

    @property
    def pending(self) -> int:
        """Setpoints sent that no status has counted yet."""
        return len(self.sent["setpoints"])

    def caught_up(self, values: dict | None) -> bool:
        if values is None:
            return False
        got_t = int(values["trajectories_received"]) + int(values["trajectories_rejected"])
        got_s = int(values["setpoints_received"]) + int(values["setpoints_rejected"])
        return got_t >= sum(self.trajectories.values()) and got_s >= sum(self.setpoints.values())


class InProcessController:
    """The trigger-state inverse_dynamics node in this process, spun by an executor thread of its
    own (so that its callbacks do not wait on the test's). Stopped (thread joined) before rclpy goes."""

    def __init__(self, ros: RosSession, namespace: str):
        from rclpy.parameter import Parameter

        from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode

        self.session = Session(context=ros.context)
        self.node = self.session.add(
            InverseDynamicsNode(
                context=ros.context,
                namespace=namespace,
                parameter_overrides=[Parameter("trigger", value="state"), Parameter("state_topic", value="pose_twist")],
            )
        )
        self.session.spin_in_background()

    def check(self) -> None:
        error = self.session.error
        if error is not None:
            import traceback

            raise AssertionError(
                "the state controller raised (a node process would exit 1): "
                + "".join(traceback.format_exception(error))
            )

    def close(self) -> None:
        self.session.close()


class Fuzzer:
    def __init__(self, ros: RosSession, processes: Processes, tmp_path):
        self.ros, self.processes = ros, processes
        self.rrd = tmp_path / "fuzz.rrd"
        node = self.node = ros.node("fuzzer")
        sim, ida, viz = NAMESPACES["simulator"], NAMESPACES["state_controller"], NAMESPACES["viz"]
        self.publishers = {
            "commands": node.create_publisher(Float64MultiArray, f"{sim}/leg_forces", reliable(DEPTH["commands"])),
            "pose": node.create_publisher(PoseStamped, f"{ida}/platform/pose", reliable(DEPTH["state"])),
            "twist": node.create_publisher(TwistStamped, f"{ida}/platform/twist", reliable(DEPTH["state"])),
        }
        for topic, msg_type in VIZ_TOPICS.items():
            self.publishers[f"viz:{topic}"] = node.create_publisher(
                msg_type, f"{viz}/{topic}", reliable(DEPTH["state"])
            )
        self.motion = [MotionTarget(node, ns) for ns in MOTION_NAMESPACES]
        self.sim_states = TopicLog(node, JointState, f"{sim}/joint_states")
        self.diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        self.outputs = OutputWatch(node)
        from std_srvs.srv import Trigger

        self.reset_client = node.create_client(Trigger, f"{sim}/simulator/reset")
        ros.add(node)
        self.expected = Expected()
        self.examples = self.resets = self.seen_diag = self.deferred = 0
        self.chunks: list = []
        self.diag_numbers: list[str] = []
        self.sync_seconds = {"commands": 0.0, "states": 0.0, "counters": 0.0}

    def start(self) -> None:
        tags = {
            "simulator": ("simulator", {"mode": "lockstep"}, NAMESPACES["simulator"]),
            "viz": ("rerun_viz", {"output": "save", "rrd_path": str(self.rrd), "max_rate": 1000.0}, NAMESPACES["viz"]),
        }
        for k, namespace in enumerate(MOTION_NAMESPACES):
            tags[f"motion_controller_{k + 1}"] = (
                "inverse_dynamics",
                {"trigger": "timer", "rate": MOTION_RATE},
                namespace,
            )
        self.nodes = {}
        for tag, (name, parameters, namespace) in tags.items():
            self.nodes[tag] = self.processes.start(
                name, parameters, ["-r", f"__ns:={namespace}"], executable=BIN / name, tag=tag
            )
        self.controller = InProcessController(self.ros, NAMESPACES["state_controller"])
        publishers = list(self.publishers.values()) + [p for m in self.motion for p in m.publishers]

        def ready():
            self.check_alive()
            return (
                all(p.get_subscription_count() >= 1 for p in publishers)
                and all(self.node.count_publishers(t) >= 1 for t in OUTPUTS)
                and self.sim_states.latest() is not None
                and all(self.status(m.hardware_id) is not None for m in self.motion)
            )

        wait_until(ready, STARTUP_TIMEOUT * 2, "the fuzzed nodes and their topics")
        # Matched on this side is not yet on the nodes' (each side discovers the other on its own):
        # the first examples would be lost. The nodes say what their subscriptions have matched.
        state_topics = {f"{NAMESPACES['state_controller']}/platform/{t}" for t in ("pose", "twist")}
        heard = {
            f"{NAMESPACES['simulator']}/simulator": ["leg_forces"],
            f"{NAMESPACES['viz']}/rerun_viz": list(VIZ_TOPICS),
            **{m.hardware_id: ["platform/trajectory", "platform/pose_setpoint"] for m in self.motion},
        }

        def matched():
            self.check_alive()
            statuses = {name: self.status(name) for name in heard}
            return all(
                values is not None and all(int(values.get(f"publishers {t}", 0)) >= 1 for t in heard[name])
                for name, values in statuses.items()
            ) and all(
                s.get_publisher_count() >= 1 for s in self.controller.node.subscriptions if s.topic_name in state_topics
            )

        wait_until(matched, STARTUP_TIMEOUT, "every fuzzed subscription matched on the nodes' side")

    def check_alive(self) -> None:
        self.controller.check()
        for tag, process in self.nodes.items():
            if not process.running():
                raise AssertionError(f"{tag} exited with {process.popen.returncode}:\n{process.describe()}")
        self.ros.check()

    def status(self, hardware_id: str, start: int = 0, level: bool = False):
        """The newest status values of one node (by its fully qualified name), or None."""
        for array in reversed(self.diagnostics.snapshot(start)):
            for status in array.status:
                if status.hardware_id == hardware_id:
                    values = {kv.key: kv.value for kv in status.values}
                    values["_level"] = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                    return values
        return None

    def wait(self, predicate, what: str, timeout: float = SYNC_TIMEOUT):
        def check():
            self.check_alive()
            return predicate()

        return wait_until(check, timeout, what, interval=0.002)

    def count(self, key: str, n: int = 1) -> None:
        self.expected.sent[key] = self.expected.sent.get(key, 0) + n

    # -- one example -----------------------------------------------------------------------------

    def run(self, batch: dict) -> None:
        self.examples += 1
        self.reset_if_faulted()
        self.poll_counters()
        for target, (trajectory, setpoints) in zip(self.motion, batch["motion"]):
            # The trajectory subscription holds one: the last must be counted before the next goes
            # (not waited for: a status comes once a second; this example's is dropped instead).
            if trajectory is not None and target.has_trajectory:
                trajectory = None
                self.deferred += 1
            if target.pending + len(setpoints) > 50:
                self.wait_target(target)
            target.send(trajectory, setpoints)
            self.count("platform/trajectory", trajectory is not None)
            self.count("platform/pose_setpoint", len(setpoints))
        self.send_viz(batch["viz"])
        for chunk in batch["commands"]:
            self.send_commands(chunk)
        for chunk, rejected in batch["states"]:
            self.send_states(chunk, rejected)
        self.check_outputs()

    def reset_if_faulted(self) -> None:
        """The simulator stops on a fault (the platform driven out of its workspace) until ~/reset;
        reset it, so that the fuzzed forces go on moving the platform."""
        values = self.status("/fz_sim/simulator", max(self.seen_diag - 5, 0))
        if values is not None and values["_level"] == 2:
            from std_srvs.srv import Trigger

            response = self.ros.call(self.reset_client, Trigger.Request(), SYNC_TIMEOUT)
            assert response.success, response.message
            self.resets += 1

    def send_commands(self, chunk) -> None:
        """A chunk of fuzzed leg_forces (at most 40: two chunks fit the subscription's depth of 100),
        then a marker command; in lockstep each accepted command is a state, 1 ms later than the last."""
        started = time.monotonic()
        e = self.expected.commands
        for payload, label in chunk:
            self.publishers["commands"].publish(payload)
            e[label] += 1
        self.count("leg_forces", len(chunk))
        v = 1.0 + e["markers"] * 1e-9  # valid, and like no fuzzed command
        marker = [v, -v, v, -v, v, -v]
        self.publishers["commands"].publish(Float64MultiArray(data=marker))
        e["markers"] += 1
        expected = (e["valid"] + e["clamped"] + e["markers"]) * MS
        # Taken once the marker's state is out. (Faulted, the simulator stops applying forces, so its
        # stamp stands for the marker too: a stamp that far counts at least that many accepted.)
        start = getattr(self, "_state_index", 0)
        index, _ = self.sim_states.find(
            lambda m: list(m.effort) == marker or stamp_ns(m.header.stamp) >= expected,
            SYNC_TIMEOUT,
            start,
            "the simulator's state after the marker",
        )
        self.chunks.append((chunk, start, marker))
        self._state_index = index
        self.sync_seconds["commands"] += time.monotonic() - started

    def explain_commands(self) -> str:
        """Which commands of this example the simulator applied against the contract's verdicts: in
        lockstep each applied command is one state whose effort is that command (clamped)."""
        lines = []
        for chunk, start, marker in self.chunks:
            states = self.sim_states.snapshot(start)
            end = next((k for k, m in enumerate(states) if list(m.effort) == marker), len(states))
            applied = [tuple(m.effort) for m in states[:end]]
            applied = [a for k, a in enumerate(applied) if k == 0 or a != applied[k - 1] or True]
            for payload, label in chunk:
                if isinstance(payload, bytes):
                    text = f"bytes[{len(payload)}] {payload.hex()}"
                    seen = False
                else:
                    text = (
                        f"data {list(payload.data)} dims {[d.size for d in payload.layout.dim]} "
                        f"offset {payload.layout.data_offset}"
                    )
                    clamped = tuple(float(np.clip(v, -MAX_FORCE, MAX_FORCE)) for v in payload.data)
                    seen = clamped in applied
                if seen != (label != "rejected"):
                    lines.append(f"{label} but {'applied' if seen else 'not applied'}: {text}")
        return "; ".join(lines) or "no command could be singled out (faulted simulator, or bytes)"

    def _controller_view(self, topic: str) -> tuple:
        node = self.controller.node
        controller = node.controller
        return (
            controller.counts["states_rejected"],
            node.pose if topic == "pose" else node.twist,
            controller.last_time_ns,
            controller.counts["commands_published"],
            controller.last_error,
        )

    def send_states(self, chunk: dict, rejected: int) -> None:
        """Fuzzed poses and twists one at a time, each taken (rejected: the counter moves; accepted:
        the node's newest pose or twist is that message) before the next is sent."""
        started = time.monotonic()
        node = self.controller.node
        counts = node.controller.counts
        for topic, message, bad in chunk["order"]:
            before = self._controller_view(topic)
            self.publishers[topic].publish(message)
            if bad:

                def taken(before=before):
                    return counts["states_rejected"] > before[0]
            else:  # its pose or twist is this message, or it answered at once (which may forget them)

                def taken(before=before, topic=topic):
                    now = self._controller_view(topic)
                    return now[1] is not before[1] or now[2:] != before[2:]

            try:
                self.wait(taken, f"the state controller taking a {'bad' if bad else 'good'} {topic}")
            except AssertionError as error:
                raise AssertionError(
                    f"{error}: {message}; counters {counts}, last_error {node.controller.last_error!r}"
                ) from None
        self.count("platform/pose (controller)", len(chunk["pose"]))
        self.count("platform/twist", len(chunk["twist"]))
        self.expected.states_rejected += rejected
        assert counts["states_rejected"] == self.expected.states_rejected, (counts, self.expected.states_rejected)
        assert counts["commands_withheld"] == 0, (counts, node.controller.last_error)
        self.sync_seconds["states"] += time.monotonic() - started

    def send_viz(self, batch: dict) -> None:
        """msg_docs: rerun_viz ignores (and counts) a non-finite pose or twist, joint_states without six
        finite legs or with other joint names, a leg_forces the simulator would reject, and any value
        beyond +-1e30."""
        for topic, messages in batch.items():
            for message, good in messages:
                self.publishers[f"viz:{topic}"].publish(message)
                self.expected.viz_ignored += not good
            self.count(f"{topic} (rerun_viz)", len(messages))

    def commands_sent(self) -> int:
        c = self.expected.commands
        return c["valid"] + c["clamped"] + c["rejected"] + c["markers"]

    def check_commands(self, sim: dict) -> None:
        """The simulator's counters, from a status that counted every command sent."""
        c = self.expected.commands
        got = {k: int(sim[f"commands_{k}"]) for k in ("received", "clamped", "rejected")}
        want = {
            "received": c["valid"] + c["clamped"] + c["markers"],
            "clamped": c["clamped"],
            "rejected": c["rejected"],
        }
        if got != want:
            raise AssertionError(
                f"simulator counters {got} != the contract's {want}: {self.explain_commands()}; "
                f"last_error {sim['last_error']!r}"
            )
        self.chunks = []

    def poll_counters(self) -> None:
        """Check whichever node's newest status has counted everything sent to it (no waiting)."""
        sim = self.status("/fz_sim/simulator", self.seen_diag)
        if sim is not None and int(sim["commands_received"]) + int(sim["commands_rejected"]) == self.commands_sent():
            self.check_commands(sim)
        for target in self.motion:
            target.poll(self.status(target.hardware_id))  # counters only grow: an older status just falls short

    def wait_target(self, target: MotionTarget) -> None:
        started = time.monotonic()
        values = self.wait(
            lambda: (lambda v: v if target.caught_up(v) else None)(self.status(target.hardware_id)),
            f"{target.namespace}'s counters",
        )
        target.check(values)
        self.sync_seconds["counters"] += time.monotonic() - started

    def wait_counters(self) -> None:
        """Statuses that have counted everything sent to the simulator and the motion controllers;
        their counters split as the contract says."""
        started = time.monotonic()
        sent = self.commands_sent()
        sim = self.wait(
            lambda: (lambda v: v if v and int(v["commands_received"]) + int(v["commands_rejected"]) >= sent else None)(
                self.status("/fz_sim/simulator")
            ),
            "the simulator's counters",
        )
        self.check_commands(sim)
        for target in self.motion:
            self.wait_target(target)
        self.sync_seconds["counters"] += time.monotonic() - started

    def check_outputs(self) -> None:
        arrays = self.diagnostics.snapshot(self.seen_diag)
        self.seen_diag += len(arrays)
        for array in arrays:
            self.diag_numbers += diagnostic_numbers(array)
        with self.outputs.lock:
            bad = list(self.outputs.bad)
        assert not bad, f"non-finite values published: {bad[:5]}"


def rrd_contents(rrd) -> tuple[int, dict, int]:
    """(rows logged on the sim_time timeline, {entity/component: number of non-finite values}, rows of
    the platform's pose: one per logged state)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    rows, nonfinite, poses = 0, {}, 0
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        rows += batch.num_rows
        poses += batch.num_rows if chunk.entity_path == "/world/platform" else 0
        for name in batch.schema.names:
            if ":" not in name:
                continue
            column = batch.column(name)
            while (
                pa.types.is_list(column.type)
                or pa.types.is_fixed_size_list(column.type)
                or pa.types.is_large_list(column.type)
            ):
                column = pc.list_flatten(column)
            if pa.types.is_floating(column.type):
                values = np.asarray(column.to_numpy(zero_copy_only=False), dtype=float)
                bad = int(np.sum(~np.isfinite(values[~np.isnan(values)]))) + int(np.sum(np.isnan(values)))
                if bad:
                    key = f"{chunk.entity_path} {name}"
                    nonfinite[key] = nonfinite.get(key, 0) + bad
    return rows, nonfinite, poses
