"""The topic contract of msg_docs/README.md as data: every topic the nodes publish, its type, the QoS
its publishers offer, and which nodes publish it.

This table is the one place the contract is written. The nodes' publishers take their QoS from it
(stewart_ros.ros.topics.contract_publisher looks the topic up and checks the message type), the bag
recorder records its ``recorded`` topics when none is named and assumes its QoS for them, and the
tests check msg_docs/README.md's tables and the QoS the running nodes offer against it
(test/test_contract.py).
No ROS import: the bag tools read it without rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Qos:
    """A publisher's QoS, in rosbag2's words: keep last ``depth``."""

    reliability: str  # "reliable" | "best_effort"
    durability: str  # "volatile" | "transient_local"
    depth: int


# A burst of commands is queued, not dropped, and a sample the transport lost can be sent again for
# a second of a 1 kHz stream before the writer overwrites it. (With 0.1 s, a lockstep loop at several
# times real time on a loaded machine overwrote samples the shared-memory transport had dropped
# before their repair: rerun_viz's .rrd had gaps of 55 ms.)
STREAM = Qos("reliable", "volatile", 1000)
# The latest one for a subscriber that joins later (a trajectory, the URDF).
LATCHED = Qos("reliable", "transient_local", 1)
# Low-rate topics: /diagnostics, the viewers'.
SHALLOW = Qos("reliable", "volatile", 10)
# /clock: one a step, read by rclpy's best-effort time source and by recorders that place every
# message between two of them (`bag record --use-sim-time`); a reliable reader a second behind still
# gets every one.
CLOCK = Qos("reliable", "volatile", 1000)
# The viewers' streams, at viewer_stream_rate (100 Hz of simulation time by default): a second of it.
VIEWER_STREAM = Qos("reliable", "volatile", 100)


@dataclass(frozen=True)
class Topic:
    name: str  # relative names resolve against the node's namespace
    type: str  # package/msg/Name
    qos: Qos  # what every publisher of this package offers
    publishers: tuple[str, ...]  # the nodes of this package that publish it
    # Recorded by `stewart-ros bag record` when no topic is named: not platform/odom (pose and twist
    # of the same instant again) nor what viewers draw (made again from the state by `bag play`).
    recorded: bool


SIMULATOR, CONTROLLER, TRAJECTORY, VIEWER = "simulator", "inverse_dynamics", "trajectory_publisher", "rerun_viz"

TOPICS = (
    # The simulator publishes the commands and the desired motion with `controller: computed_torque`.
    Topic("leg_forces", "std_msgs/msg/Float64MultiArray", STREAM, (CONTROLLER, SIMULATOR), True),
    Topic("joint_states", "sensor_msgs/msg/JointState", STREAM, (SIMULATOR,), True),
    Topic("platform/odom", "nav_msgs/msg/Odometry", STREAM, (SIMULATOR,), False),
    Topic("platform/pose", "geometry_msgs/msg/PoseStamped", STREAM, (SIMULATOR,), True),
    Topic("platform/twist", "geometry_msgs/msg/TwistStamped", STREAM, (SIMULATOR,), True),
    # With a sensor model (the simulator's sensor_* parameters) the state topics above carry what is
    # measured, and these the true state, for evaluation.
    Topic("ground_truth/joint_states", "sensor_msgs/msg/JointState", STREAM, (SIMULATOR,), True),
    Topic("ground_truth/platform/odom", "nav_msgs/msg/Odometry", STREAM, (SIMULATOR,), False),
    Topic("ground_truth/platform/pose", "geometry_msgs/msg/PoseStamped", STREAM, (SIMULATOR,), True),
    Topic("ground_truth/platform/twist", "geometry_msgs/msg/TwistStamped", STREAM, (SIMULATOR,), True),
    Topic("platform/trajectory", "trajectory_msgs/msg/MultiDOFJointTrajectory", LATCHED, (TRAJECTORY,), True),
    Topic("platform/pose_setpoint", "geometry_msgs/msg/PoseStamped", STREAM, (), True),
    # A disturbance on the platform, from the user's node or `ros2 topic pub`; the simulator takes it.
    Topic("platform/wrench", "geometry_msgs/msg/WrenchStamped", SHALLOW, (), True),
    Topic("platform/desired_pose", "geometry_msgs/msg/PoseStamped", STREAM, (CONTROLLER, SIMULATOR), True),
    Topic("platform/desired_twist", "geometry_msgs/msg/TwistStamped", STREAM, (CONTROLLER, SIMULATOR), True),
    # The viewers' stream (stewart_ros.ros.viewer_stream): the state, the commands the simulator
    # applied and the desired motion, thinned by their publishers to one stamp per 1/viewer_stream_rate
    # of simulation time. rerun_viz takes these instead of the 1 kHz topics above, which would cost it
    # ten times the messages it logs.
    Topic("viewer/platform/pose", "geometry_msgs/msg/PoseStamped", VIEWER_STREAM, (SIMULATOR,), False),
    Topic("viewer/platform/twist", "geometry_msgs/msg/TwistStamped", VIEWER_STREAM, (SIMULATOR,), False),
    Topic("viewer/joint_states", "sensor_msgs/msg/JointState", VIEWER_STREAM, (SIMULATOR,), False),
    Topic("viewer/leg_force_commands", "sensor_msgs/msg/JointState", VIEWER_STREAM, (SIMULATOR,), False),
    Topic(
        "viewer/platform/desired_pose", "geometry_msgs/msg/PoseStamped", VIEWER_STREAM, (CONTROLLER, SIMULATOR), False
    ),
    Topic(
        "viewer/platform/desired_twist", "geometry_msgs/msg/TwistStamped", VIEWER_STREAM, (CONTROLLER, SIMULATOR), False
    ),
    Topic("robot_description", "std_msgs/msg/String", LATCHED, (SIMULATOR,), False),
    Topic("description/joint_states", "sensor_msgs/msg/JointState", SHALLOW, (SIMULATOR,), False),
    Topic("platform/markers", "visualization_msgs/msg/MarkerArray", SHALLOW, (SIMULATOR,), False),
    Topic("/clock", "rosgraph_msgs/msg/Clock", CLOCK, (SIMULATOR,), True),
    # trajectory_publisher publishes once and is done: it has nothing to report.
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", SHALLOW, (SIMULATOR, CONTROLLER, VIEWER), True),
)
BY_NAME = {topic.name: topic for topic in TOPICS}


def topic(name: str) -> Topic:
    """The contract's entry of a topic (its relative or absolute name as in TOPICS)."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"{name!r} is not a topic of the contract (stewart_ros.contract.TOPICS)") from None
