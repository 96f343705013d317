#!/usr/bin/env python3
"""A pose-space PD controller for the stewart_ros simulator, written from the contract alone
(msg_docs/README.md and the platform file's hinge points) with rclpy, numpy and PyYAML: no
stewart_ros import.

It reads the state from ``platform/odom`` (the pose of ``platform`` in ``base``; the twist in the
platform frame, as REP 105 has it) and answers each state with six leg forces on ``leg_forces``:

    w   = [ kp_linear (p_ref - p) - kd_linear v ;  kp_angular theta - kd_angular omega ]   (base frame)
    tau = f_hold + J^-T w

theta is the rotation vector of R_ref R^T, v and omega the twist turned into the base frame, and
f_hold the forces that hold the platform at rest at the reference (3.010725 N on every leg of the
paper platform at home; `stewart-ros platform --position X Y Z` prints them for other poses and
platform files). J is the platform's Jacobian: row i is [s_i, (R b_i) x s_i], s_i the unit vector
along leg i from its base hinge a_i to its platform hinge p + R b_i, so that J^T tau is the wrench
(force, moment about the platform origin) the legs exert. A wrench PD is a stiffness at the platform:
it needs no model of the legs' masses, which f_hold carries at the reference.

Run it against the simulator, in lockstep (deterministic) or in realtime:

    .venv/bin/simulator --ros-args -p mode:=lockstep &
    .venv/bin/python examples/pose_space_pd.py

and push the platform for 0.1 s of simulated time:

    .venv/bin/stewart-ros param set simulator wrench_timeout 0.1
    .venv/bin/stewart-ros topic pub --once platform/wrench geometry_msgs/msg/WrenchStamped \
        "{header: {frame_id: base}, wrench: {force: {x: 5.0}}}"

Parameters: ``platform_file`` (default: config/paper_platform.yaml beside this folder),
``position`` (m, default: the file's home), ``orientation`` (x, y, z, w), ``holding_forces`` (N,
six), ``kp_linear`` (N/m), ``kd_linear`` (N*s/m), ``kp_angular`` (N*m/rad), ``kd_angular``
(N*m*s/rad). Ctrl-C ends it.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

import numpy as np
import rclpy
import yaml
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray

PAPER_PLATFORM = Path(__file__).resolve().parent.parent / "config" / "paper_platform.yaml"
HOME_HOLDING_FORCE = 3.010725  # N per leg, the paper platform at home (msg_docs/README.md)


def rotation_matrix(q) -> np.ndarray:
    """R of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The axis times the angle (rad) of a rotation matrix; for the small errors a controller sees."""
    angle = np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return axis / 2.0  # sin(angle) ~ angle
    return axis * angle / (2.0 * np.sin(angle))


def jacobian(base_points, platform_points, position, R) -> np.ndarray:
    """6x6: row i [s_i, (R b_i) x s_i], s_i the unit vector from a_i to p + R b_i (base frame)."""
    offsets = platform_points @ R.T
    legs = position + offsets - base_points
    s = legs / np.linalg.norm(legs, axis=1)[:, None]
    return np.hstack([s, np.cross(offsets, s)])


def pose_space_forces(platform: dict, reference, gains, position, R, velocity, angular_velocity) -> np.ndarray:
    """Six leg forces (N) of the law above; the state in the base frame (m, rotation matrix, m/s, rad/s)."""
    p_ref, R_ref, holding = reference
    kp_linear, kd_linear, kp_angular, kd_angular = gains
    force = kp_linear * (p_ref - position) - kd_linear * velocity
    moment = kp_angular * rotation_vector(R_ref @ R.T) - kd_angular * angular_velocity
    J = jacobian(platform["base_points"], platform["platform_points"], position, R)
    return holding + np.linalg.solve(J.T, np.concatenate([force, moment]))


def load_platform_points(path) -> dict:
    data = yaml.safe_load(Path(path).read_text())["platform"]
    return {
        "base_points": np.array(data["base_points"], dtype=float),
        "platform_points": np.array(data["platform_points"], dtype=float),
        "home_position": np.array(data["home_position"], dtype=float),
    }


class PoseSpacePD(Node):
    def __init__(self):
        super().__init__("pose_space_pd")
        self.platform = load_platform_points(self.declare_parameter("platform_file", str(PAPER_PLATFORM)).value)
        position = self.declare_parameter("position", self.platform["home_position"].tolist()).value
        orientation = self.declare_parameter("orientation", [0.0, 0.0, 0.0, 1.0]).value
        holding = self.declare_parameter("holding_forces", [HOME_HOLDING_FORCE] * 6).value
        # Stiffness and damping at the platform, far above what its open-loop instability (8.75 1/s)
        # needs: on the paper platform they take a 2 mm, 1 deg error to 0.03 mm, 0.01 deg in 0.2 s.
        self.gains = tuple(
            self.declare_parameter(name, default).value
            for name, default in (("kp_linear", 1500.0), ("kd_linear", 80.0), ("kp_angular", 20.0), ("kd_angular", 0.8))
        )
        self.reference = (np.array(position, dtype=float), rotation_matrix(orientation), np.array(holding, dtype=float))
        self.publisher = self.create_publisher(Float64MultiArray, "leg_forces", QoSProfile(depth=10))
        self.create_subscription(
            Odometry, "platform/odom", self.on_state, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        )
        self.answered = None
        self.get_logger().info(f"pose-space PD, gains {self.gains}: holding the platform at {list(position)} m")

    def on_state(self, odom: Odometry) -> None:
        stamp = (odom.header.stamp.sec, odom.header.stamp.nanosec)
        # Answer each state once, and only once the simulator listens (see leg_space_pd.py).
        if stamp == self.answered or self.publisher.get_subscription_count() == 0:
            return
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        R = rotation_matrix([q.x, q.y, q.z, q.w])
        v, w = odom.twist.twist.linear, odom.twist.twist.angular
        # The odometry twist is in the platform frame (child_frame_id); the law works in the base frame.
        velocity, angular_velocity = R @ [v.x, v.y, v.z], R @ [w.x, w.y, w.z]
        forces = pose_space_forces(
            self.platform, self.reference, self.gains, np.array([p.x, p.y, p.z]), R, velocity, angular_velocity
        )
        self.publisher.publish(Float64MultiArray(data=forces.tolist()))
        self.answered = stamp


def main() -> None:
    # Ctrl-C and SIGTERM end the loop between two callbacks (see leg_space_pd.py).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = PoseSpacePD()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
