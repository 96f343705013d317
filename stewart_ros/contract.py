"""The topic contract of msg_docs/README.md as data: every topic the nodes publish, its type, the QoS
its publishers offer, and which nodes publish it (TOPICS); and every subscription the nodes make, with
its QoS and when they make it (SUBSCRIPTIONS).

These tables are the one place the topics are written. The nodes' publishers and subscriptions take
their QoS from them (stewart_ros.ros.topics.contract_publisher and contract_subscription look the
topic up and check the message type), the bag recorder records its ``recorded`` topics when none is
named and assumes its QoS for them, msg_docs/README.md's QoS tables are written from them
(``python -m stewart_ros.contract_docs --write``), and the tests check msg_docs' topic table and the
QoS the running nodes offer against them (test/test_contract.py). A node's parameters are in
stewart_ros.node_parameters, whose NodeInterface gathers both.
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


# -- what the nodes subscribe to ----------------------------------------------------------------------

# A subscription to a stream of which only the newest sample matters (leg_forces in realtime, the state
# for a timer-driven controller). Reliable in-order delivery would hold every later sample back behind
# one lost packet until the writer's next heartbeat (100-300 ms with Fast DDS): longer than
# command_timeout. Best effort takes what arrives; the next sample replaces a lost one a period later.
# A best-effort reader matches the (reliable) publishers, so recorders still get everything.
BEST_EFFORT_COMMANDS = Qos("best_effort", "volatile", 100)
BEST_EFFORT_NEWEST = Qos("best_effort", "volatile", 1)
# A controller answering each state: every state counts, but only the newest is worth answering.
RELIABLE_NEWEST = Qos("reliable", "volatile", 1)
# What a default-QoS publisher (`ros2 topic pub`, a user's node: reliable, volatile, depth 10) reaches.
DEFAULT = Qos("reliable", "volatile", 10)


@dataclass(frozen=True)
class Subscription:
    topic: str  # relative names resolve against the node's namespace
    type: str  # package/msg/Name
    qos: Qos  # what the subscription asks for
    subscribers: tuple[str, ...]  # the nodes of this package that make it
    # Which of a topic's subscriptions this is, in the parameters' words: when it is made ("mode:
    # realtime"), or why a node makes two ("transient local"). Empty for a topic's only one.
    case: str = ""
    depth_parameter: str = ""  # the parameter that sets the depth (qos.depth is its default)


_TRAJECTORY = "trajectory_msgs/msg/MultiDOFJointTrajectory"
_POSE, _TWIST = "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TwistStamped"
_JOINTS, _FORCES = "sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray"

SUBSCRIPTIONS = (
    # Realtime needs the newest command; lockstep every one (each advances the simulation).
    Subscription("leg_forces", _FORCES, BEST_EFFORT_COMMANDS, (SIMULATOR,), "mode: realtime"),
    Subscription("leg_forces", _FORCES, STREAM, (SIMULATOR,), "mode: lockstep"),
    Subscription("platform/wrench", "geometry_msgs/msg/WrenchStamped", DEFAULT, (SIMULATOR,)),
    # The external controller's desired pose, drawn in platform/markers while they are subscribed.
    Subscription("platform/desired_pose", _POSE, BEST_EFFORT_NEWEST, (SIMULATOR,), "controller: external"),
    # The motion, for inverse_dynamics and the simulator's in-process controller. Transient local, so
    # that a late-joining controller still gets the latest trajectory from a transient-local publisher
    # (trajectory_publisher); beside it a volatile subscription, which is what a default-QoS publisher
    # (`ros2 topic pub`, a planner's script) can reach. A transient-local writer matches both, so each
    # of its messages arrives twice, once through each (stewart_ros.ros.motion_input takes it once).
    Subscription("platform/trajectory", _TRAJECTORY, LATCHED, (CONTROLLER, SIMULATOR), "transient local"),
    Subscription("platform/trajectory", _TRAJECTORY, DEFAULT, (CONTROLLER, SIMULATOR), "volatile"),
    Subscription("platform/pose_setpoint", _POSE, STREAM, (CONTROLLER, SIMULATOR)),
    # The measured state: depth 1, a controller acts on the newest state; a backlog of older ones (a
    # loaded machine) would only make it answer late. trigger state answers each state: reliable.
    Subscription("platform/odom", "nav_msgs/msg/Odometry", RELIABLE_NEWEST, (CONTROLLER,), "trigger: state"),
    Subscription("platform/odom", "nav_msgs/msg/Odometry", BEST_EFFORT_NEWEST, (CONTROLLER,), "trigger: timer"),
    Subscription("platform/pose", _POSE, RELIABLE_NEWEST, (CONTROLLER,), "trigger: state"),
    Subscription("platform/pose", _POSE, BEST_EFFORT_NEWEST, (CONTROLLER,), "trigger: timer"),
    Subscription("platform/twist", _TWIST, RELIABLE_NEWEST, (CONTROLLER,), "trigger: state"),
    Subscription("platform/twist", _TWIST, BEST_EFFORT_NEWEST, (CONTROLLER,), "trigger: timer"),
    # rerun_viz: every message it logs (a visualiser lags behind a 1 kHz loop at times; depth 100 lost
    # 10-30 ms stretches of demo runs), from the viewers' stream or the 1 kHz topics (its source).
    *(
        Subscription(name, kind, Qos("reliable", "volatile", 1000), (VIEWER,), case, "queue_depth")
        for case, prefix in (("source: viewer", "viewer/"), ("source: full", ""))
        for name, kind in (
            (f"{prefix}platform/pose", _POSE),
            (f"{prefix}platform/twist", _TWIST),
            (f"{prefix}joint_states", _JOINTS),
            ("viewer/leg_force_commands", _JOINTS) if prefix else ("leg_forces", _FORCES),
            (f"{prefix}platform/desired_pose", _POSE),
            (f"{prefix}platform/desired_twist", _TWIST),
        )
    ),
)


def subscription(name: str, case: str = "") -> Subscription:
    """The contract's entry of a subscription: its topic's name as in SUBSCRIPTIONS and, where a topic
    has several, which one (``case``)."""
    for entry in SUBSCRIPTIONS:
        if entry.topic == name and entry.case == case:
            return entry
    cases = [entry.case for entry in SUBSCRIPTIONS if entry.topic == name]
    raise KeyError(
        f"{name!r} (case {case!r}) is not a subscription of the contract (stewart_ros.contract.SUBSCRIPTIONS)"
        + (f"; its cases: {cases}" if cases else "")
    )
