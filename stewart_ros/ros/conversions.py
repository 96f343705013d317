"""rclpy messages <-> numpy, with the checks that keep bad input out of the model. The hand-written
CDR codec of the same messages (the nodes' fast path) is ``stewart_ros.ros.cdr``.

Quaternions in messages are (x, y, z, w); the model uses rotation matrices. A quaternion whose norm is
within QUATERNION_TOLERANCE of 1 is normalised, one further off is refused.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseStamped, Transform, Twist, TwistStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from stewart_ros.model.rotations import matrix_to_quaternion, quaternion_to_matrix
from stewart_ros.model.trajectories import TrajectorySample
from stewart_ros.ros.stamps import ns_to_stamp, stamp_to_ns

LEG_NAMES = [f"leg_{i}" for i in range(1, 7)]
TRAJECTORY_JOINT = "platform"
QUATERNION_TOLERANCE = 1e-3


class MessageError(ValueError):
    """A message that breaks the contract of msg_docs/README.md; the text says how."""


def quaternion_xyzw_to_matrix(q, what: str = "orientation") -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        raise MessageError(f"{what}: quaternion is not finite: {q.tolist()}")
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError(f"{what}: quaternion norm {norm:.6g} is not 1")
    return quaternion_to_matrix(np.array([q[3], q[0], q[1], q[2]]) / norm)


def matrix_to_quaternion_xyzw(rotation) -> np.ndarray:
    w, x, y, z = matrix_to_quaternion(rotation)
    return np.array([x, y, z, w])


def _vector(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def _set_vector(target, values) -> None:
    target.x, target.y, target.z = (float(v) for v in values)


def pose_to_arrays(pose: Pose, what: str = "pose") -> tuple[np.ndarray, np.ndarray]:
    position = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
    if not np.all(np.isfinite(position)):
        raise MessageError(f"{what}: position is not finite: {position.tolist()}")
    o = pose.orientation
    return position, quaternion_xyzw_to_matrix([o.x, o.y, o.z, o.w], what)


def pose_stamped(position, rotation, stamp_ns: int, frame_id: str) -> PoseStamped:
    message = PoseStamped()
    message.header.stamp = ns_to_stamp(stamp_ns, Time)
    message.header.frame_id = frame_id
    _set_vector(message.pose.position, position)
    o = message.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in matrix_to_quaternion_xyzw(rotation))
    return message


def twist_to_arrays(twist: Twist, what: str = "twist") -> tuple[np.ndarray, np.ndarray]:
    linear, angular = _vector(twist.linear), _vector(twist.angular)
    if not (np.all(np.isfinite(linear)) and np.all(np.isfinite(angular))):
        raise MessageError(f"{what}: not finite: {linear.tolist()} {angular.tolist()}")
    return linear, angular


def twist_stamped(linear, angular, stamp_ns: int, frame_id: str) -> TwistStamped:
    message = TwistStamped()
    message.header.stamp = ns_to_stamp(stamp_ns, Time)
    message.header.frame_id = frame_id
    _set_vector(message.twist.linear, linear)
    _set_vector(message.twist.angular, angular)
    return message


def joint_state(lengths, rates, forces, stamp_ns: int) -> JointState:
    message = JointState()
    message.header.stamp = ns_to_stamp(stamp_ns, Time)
    message.name = list(LEG_NAMES)
    message.position = [float(v) for v in lengths]
    message.velocity = [float(v) for v in rates]
    message.effort = [float(v) for v in forces]
    return message


def leg_forces_to_array(message) -> np.ndarray:
    """Six finite forces from a Float64MultiArray, or MessageError saying what is wrong."""
    layout = message.layout
    if layout.data_offset != 0:
        raise MessageError(f"layout.data_offset is {layout.data_offset}, expected 0")
    if len(layout.dim) > 1 or (layout.dim and layout.dim[0].size != 6):
        raise MessageError("layout must be empty or one dimension of size 6")
    data = np.asarray(message.data, dtype=float)
    if data.shape != (6,):
        raise MessageError(f"expected 6 forces, got {data.size}")
    if not np.all(np.isfinite(data)):
        raise MessageError(f"forces must be finite, got {data.tolist()}")
    return data


def duration_to_ns(duration: Duration) -> int:
    return int(duration.sec) * 1_000_000_000 + int(duration.nanosec)


class ParsedTrajectory:
    """A MultiDOFJointTrajectory as arrays: point times in ns relative to the stamp, poses and the
    optional twists and their derivatives."""

    def __init__(
        self,
        stamp_ns,
        times_ns,
        positions,
        rotations,
        velocities,
        angular_velocities,
        accelerations,
        angular_accelerations,
        frame_id: str = "",
    ):
        self.stamp_ns = stamp_ns
        self.frame_id = frame_id
        self.times_ns = times_ns
        self.positions, self.rotations = positions, rotations
        self.velocities, self.angular_velocities = velocities, angular_velocities
        self.accelerations, self.angular_accelerations = accelerations, angular_accelerations

    @property
    def times(self) -> np.ndarray:
        return self.times_ns * 1e-9


def parse_trajectory(message: MultiDOFJointTrajectory) -> ParsedTrajectory:
    """Check a trajectory message against the contract and convert it; MessageError says what is wrong."""
    points = message.points
    n = len(points)
    counts = np.array(
        [(len(p.transforms), len(p.velocities), len(p.accelerations)) for p in points], dtype=np.int64
    ).reshape(n, 3)
    transforms, velocities, accelerations = np.zeros((n, 7)), np.zeros((n, 6)), np.zeros((n, 6))
    for k, point in enumerate(points):
        if point.transforms:
            v, r = point.transforms[0].translation, point.transforms[0].rotation
            transforms[k] = v.x, v.y, v.z, r.x, r.y, r.z, r.w
        for twists, target in ((point.velocities, velocities), (point.accelerations, accelerations)):
            if twists:
                target[k] = *_vector(twists[0].linear), *_vector(twists[0].angular)
    times = np.array([duration_to_ns(p.time_from_start) for p in points], dtype=np.int64)
    parsed = checked_trajectory(
        stamp_to_ns(message.header.stamp),
        list(message.joint_names),
        times,
        counts,
        transforms,
        velocities,
        accelerations,
    )
    parsed.frame_id = message.header.frame_id
    return parsed


def checked_trajectory(
    stamp_ns: int,
    joint_names: list[str],
    times: np.ndarray,
    counts: np.ndarray,
    transforms: np.ndarray,
    velocities: np.ndarray,
    accelerations: np.ndarray,
) -> ParsedTrajectory:
    """The contract's checks on a trajectory given as arrays, one row per point: counts of
    (transforms, velocities, accelerations), the first transform (x y z qx qy qz qw) and the first
    velocity and acceleration (linear, angular) of each point. The first offending point is named."""
    if joint_names != [TRAJECTORY_JOINT]:
        raise MessageError(f"joint_names must be ['{TRAJECTORY_JOINT}'], got {joint_names}")
    n = len(times)
    if n == 0:
        raise MessageError("the trajectory has no points")
    if np.any(np.diff(times) <= 0):
        k = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 1
        raise MessageError(f"point {k}: time_from_start does not increase")
    if times[0] < 0:
        raise MessageError("point 0: time_from_start is negative")
    for name, column in (("velocities", counts[:, 1]), ("accelerations", counts[:, 2])):
        if set(column.tolist()) - {0, 1} or len(set(column.tolist())) > 1:
            raise MessageError(
                f"{name}: every point must have none or exactly one (got counts {sorted(set(column.tolist()))})"
            )
    with_velocities, with_accelerations = bool(counts[0, 1]), bool(counts[0, 2])
    quaternions = transforms[:, 3:]
    with np.errstate(over="ignore", invalid="ignore"):
        norms = np.linalg.norm(quaternions, axis=1)
    bad = (
        (counts[:, 0] != 1)
        | ~np.all(np.isfinite(transforms), axis=1)
        | ~(np.abs(norms - 1.0) <= QUATERNION_TOLERANCE)
        | ~np.all(np.isfinite(velocities), axis=1)
        | ~np.all(np.isfinite(accelerations), axis=1)
    )
    if np.any(bad):  # the first bad point, checked in the contract's order for the message
        k = int(np.flatnonzero(bad)[0])
        if counts[k, 0] != 1:
            raise MessageError(f"point {k}: expected one transform, got {counts[k, 0]}")
        if not np.all(np.isfinite(transforms[k, :3])):
            raise MessageError(f"point {k}: translation is not finite")
        quaternion_xyzw_to_matrix(quaternions[k], f"point {k}: rotation")
        for values, what in ((velocities, "velocity"), (accelerations, "acceleration")):
            if not np.all(np.isfinite(values[k])):
                raise MessageError(f"point {k}: {what}: not finite: {values[k, :3].tolist()} {values[k, 3:].tolist()}")
        raise MessageError(f"point {k}: rotation: quaternion norm {norms[k]:.6g} is not 1")  # at the tolerance
    x, y, z, w = (quaternions / norms[:, None]).T
    rotations = quaternion_to_matrix(np.stack([w, x, y, z], axis=1))
    positions = transforms[:, :3].copy()
    return ParsedTrajectory(
        stamp_ns,
        times,
        positions,
        rotations,
        velocities[:, :3].copy() if with_velocities else None,
        velocities[:, 3:].copy() if with_velocities else None,
        accelerations[:, :3].copy() if with_accelerations else None,
        accelerations[:, 3:].copy() if with_accelerations else None,
    )


def trajectory_message(
    times_ns, sample: TrajectorySample, stamp_ns: int = 0, frame_id: str = "base", with_derivatives: bool = True
) -> MultiDOFJointTrajectory:
    """A MultiDOFJointTrajectory of sampled motion (times in ns from the stamp)."""
    message = MultiDOFJointTrajectory()
    message.header.stamp = ns_to_stamp(stamp_ns, Time)
    message.header.frame_id = frame_id
    message.joint_names = [TRAJECTORY_JOINT]
    quaternions = matrix_to_quaternion(sample.rotation)  # w, x, y, z
    for k, t in enumerate(times_ns):
        point = MultiDOFJointTrajectoryPoint()
        transform = Transform()
        _set_vector(transform.translation, sample.position[k])
        w, x, y, z = (float(v) for v in quaternions[k])
        transform.rotation.x, transform.rotation.y, transform.rotation.z, transform.rotation.w = x, y, z, w
        point.transforms = [transform]
        if with_derivatives:
            velocity, acceleration = Twist(), Twist()
            _set_vector(velocity.linear, sample.velocity[k])
            _set_vector(velocity.angular, sample.angular_velocity[k])
            _set_vector(acceleration.linear, sample.acceleration[k])
            _set_vector(acceleration.angular, sample.angular_acceleration[k])
            point.velocities, point.accelerations = [velocity], [acceleration]
        point.time_from_start = ns_to_stamp(int(t), Duration)
        message.points.append(point)
    return message
