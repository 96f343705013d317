"""``ros2 run stewart_ros trajectory_publisher``: publishes one desired motion on platform/trajectory
(the paper's Section III or IV motion, a quintic move, or a YAML/CSV file)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import yaml
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros import csv_io
from stewart_ros.model.trajectories import SampledTrajectory, built_in_motion, sample_motion
from stewart_ros.node_parameters import TRAJECTORY_PUBLISHER
from stewart_ros.ros import conversions
from stewart_ros.ros.node_main import NodeExit, run
from stewart_ros.ros.parameters import ConfigError, declare_parameters, load_platform_parameter
from stewart_ros.ros.topics import contract_publisher

# The interface is written in stewart_ros.node_parameters.TRAJECTORY_PUBLISHER, with no ROS: nothing
# changes at run time, the trajectory is published once, at start-up.
PARAMETERS = TRAJECTORY_PUBLISHER.parameters
LIVE_PARAMETERS = TRAJECTORY_PUBLISHER.live
SUMMARY = TRAJECTORY_PUBLISHER.summary


def load_trajectory_file(path: str):
    """(times, TrajectorySample) of a CSV or YAML trajectory file; ConfigError names the problem."""
    if not path:
        raise ConfigError("parameter file: required for trajectory file")
    if path.endswith(".csv"):
        try:
            return csv_io.read_trajectory(path)
        except csv_io.CsvError as error:
            raise ConfigError(f"parameter file: {error}") from None
    try:
        points = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"parameter file: {path}: {error}") from None
    if not isinstance(points, list) or not points:
        raise ConfigError(f"parameter file: {path}: expected a YAML list of points {{t, position, orientation}}")
    try:
        times = np.array([float(point["t"]) for point in points])
        positions = np.array([point["position"] for point in points], dtype=float).reshape(-1, 3)
        rotations = np.array(
            [
                conversions.quaternion_xyzw_to_matrix(point["orientation"], f"point {k}")
                for k, point in enumerate(points)
            ]
        )
        have = [("velocity" in point, "acceleration" in point) for point in points]
        velocities = np.array([point["velocity"] for point in points], dtype=float) if all(v for v, _ in have) else None
        accelerations = (
            np.array([point["acceleration"] for point in points], dtype=float) if all(a for _, a in have) else None
        )
        trajectory = SampledTrajectory(
            times,
            positions,
            rotations,
            None if velocities is None else velocities[:, :3],
            None if velocities is None else velocities[:, 3:],
            None if accelerations is None else accelerations[:, :3],
            None if accelerations is None else accelerations[:, 3:],
        )
    except (KeyError, TypeError, ValueError, conversions.MessageError) as error:
        raise ConfigError(f"parameter file: {path}: bad point: {error}") from None
    return times, trajectory(times)


class TrajectoryPublisherNode(Node):
    def __init__(self, **kwargs):
        super().__init__("trajectory_publisher", **kwargs)
        p = self.params = declare_parameters(self, TRAJECTORY_PUBLISHER)
        platform = load_platform_parameter(p.platform_file)
        home = platform.home_position
        kind = p.trajectory
        if kind == "file":
            times, sample = load_trajectory_file(p.file)
        else:
            rotation = None
            if kind == "quintic":
                try:
                    rotation = conversions.quaternion_xyzw_to_matrix(p.target_orientation, "target_orientation")
                except conversions.MessageError as error:
                    raise ConfigError(f"parameter {error}") from None
            target = np.array(p.target_position) if p.target_position else home
            trajectory, duration = built_in_motion(kind, home, p.duration, target, rotation)
            times, sample = sample_motion(trajectory, duration, p.sample_period)
        self.kind, self.times_ns, self.sample = kind, np.round((times - times[0]) * 1e9).astype(np.int64), sample
        self.publisher = contract_publisher(self, MultiDOFJointTrajectory, "platform/trajectory")
        self._seen_subscriber_at = None
        self._waiting_for_clock = None
        # Stamped with "now" on simulation time, the trajectory waits for the first /clock: before it the
        # node's clock reads 0, and a motion stamped then starts in the simulation's past (a controller
        # would jump to where it should be by now).
        if not p.stamp_zero and self.get_parameter("use_sim_time").value and not self.get_clock().now().nanoseconds:
            self.get_logger().info("waiting for /clock (use_sim_time) to stamp the trajectory")
            self._waiting_for_clock = self.create_timer(
                0.01, self._publish_once_clocked, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )
        else:
            self._publish()

    def _publish_once_clocked(self) -> None:
        if self.get_clock().now().nanoseconds:
            self.destroy_timer(self._waiting_for_clock)
            self._publish()

    def _publish(self) -> None:
        p = self.params
        stamp_ns = 0 if p.stamp_zero else self.get_clock().now().nanoseconds + round(p.start_delay * 1e9)
        self.message = conversions.trajectory_message(self.times_ns, self.sample, stamp_ns, p.base_frame)
        self.publisher.publish(self.message)
        self.get_logger().info(
            f"published {self.kind} trajectory: {len(self.times_ns)} points over "
            f"{self.times_ns[-1] * 1e-9:.3f} s" + ("" if p.stamp_zero else f", starting at t = {stamp_ns * 1e-9:.3f} s")
        )
        if p.exit_after_publish:
            self.create_timer(0.1, self._maybe_exit)

    def _maybe_exit(self) -> None:
        if self.publisher.get_subscription_count() == 0:
            return
        if self._seen_subscriber_at is None:
            self._seen_subscriber_at = time.monotonic()
        elif time.monotonic() - self._seen_subscriber_at > 2.0:
            raise NodeExit()


def main(args=None) -> int:
    return run(TrajectoryPublisherNode, TRAJECTORY_PUBLISHER.name, SUMMARY, PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
