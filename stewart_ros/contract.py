"""The topic contract of msg_docs/README.md as data: every topic the nodes publish, its type, the QoS
its publishers offer, and which nodes publish it (TOPICS); and every subscription the nodes make, with
its QoS and when they make it (SUBSCRIPTIONS).

These tables are the one place the topics are written. The nodes' publishers and subscriptions take
their QoS from them (stewart_ros.ros.topics.contract_publisher and contract_subscription look the
topic up and check the message type), the bag recorder records its ``recorded`` topics when none is
named and assumes its QoS for them, msg_docs/README.md's topic and QoS tables are written from them
(``python -m stewart_ros.contract_docs --write``), and the tests check those tables and the QoS the
running nodes offer against them (test/test_contract.py). A node's parameters are in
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
    # msg_docs' topic table: what a message carries (units, frames, stamps), who publishes it where that
    # says more than ``publishers`` (a user's node, a mode), and who takes it.
    content: str = ""
    publisher_doc: str = ""
    subscribers_doc: str = ""


SIMULATOR, CONTROLLER, TRAJECTORY, VIEWER = "simulator", "inverse_dynamics", "trajectory_publisher", "rerun_viz"

TOPICS = (
    # The simulator publishes the commands and the desired motion with `controller: computed_torque`.
    Topic(
        "leg_forces",
        "std_msgs/msg/Float64MultiArray",
        STREAM,
        (CONTROLLER, SIMULATOR),
        True,
        content=(
            "6 leg forces, N, leg order, + = extension (ros2_control forward_command_controller convention). "
            "`layout` empty or one dim of size 6, offset 0."
        ),
        publisher_doc=(
            "`inverse_dynamics`, your controller (or the `simulator` with `controller: computed_torque`: what it "
            "applies)"
        ),
        subscribers_doc="`simulator`, `rerun_viz` (`source: full`; it takes `viewer/` by default)",
    ),
    Topic(
        "joint_states",
        "sensor_msgs/msg/JointState",
        STREAM,
        (SIMULATOR,),
        True,
        content=(
            "names `leg_1`..`leg_6`; position = leg length (m), velocity = leg rate (m/s), effort = force "
            "applied in the last step (N), after clamping and the timeout policy (joint_state_broadcaster "
            "convention); with an actuator model (`actuator_*`), the force the actuator exerts at the stamp, "
            "while `leg_forces` stays what was commanded. Joint friction is not in it. Stamp = simulation time."
        ),
        subscribers_doc="your controller, `rerun_viz` (`source: full`; it takes `viewer/` by default)",
    ),
    Topic(
        "platform/odom",
        "nav_msgs/msg/Odometry",
        STREAM,
        (SIMULATOR,),
        False,
        content=(
            "the state in one message: pose of `platform` (`child_frame_id`, the `platform_frame` parameter) in "
            "`base` (`header.frame_id`), and, as REP 105 has it, the twist in `platform`: velocity of its origin "
            "and angular velocity, both expressed in the platform frame. Covariances zero (the state is exact). "
            "Stamp = simulation time."
        ),
        subscribers_doc="`inverse_dynamics` (feedback, `state_topic: odom`), your controller",
    ),
    Topic(
        "platform/pose",
        "geometry_msgs/msg/PoseStamped",
        STREAM,
        (SIMULATOR,),
        True,
        content="pose of `platform` in `base` (m, unit quaternion), stamp = simulation time",
        subscribers_doc=(
            "`inverse_dynamics` (`state_topic: pose_twist`), `rerun_viz` (`source: full`; it takes `viewer/` by "
            "default)"
        ),
    ),
    Topic(
        "platform/twist",
        "geometry_msgs/msg/TwistStamped",
        STREAM,
        (SIMULATOR,),
        True,
        content=(
            "velocity of the platform origin (m/s) and angular velocity (rad/s), both in `base`. Same stamp as "
            "the pose it belongs to."
        ),
        subscribers_doc=(
            "`inverse_dynamics` (`state_topic: pose_twist`), `rerun_viz` (`source: full`; it takes `viewer/` by "
            "default)"
        ),
    ),
    # With a sensor model (the simulator's sensor_* parameters) the state topics above carry what is
    # measured, and these the true state, for evaluation.
    Topic(
        "ground_truth/joint_states",
        "sensor_msgs/msg/JointState",
        STREAM,
        (SIMULATOR,),
        True,
        content=(
            "as `joint_states`, the true leg lengths and rates, while the simulator has a sensor model "
            "(`sensor_*` parameters): the state topics then carry what the sensors measure. Without one the "
            "ground-truth topics are not published (the state topics are the truth)."
        ),
        subscribers_doc="your evaluation, a bag",
    ),
    Topic(
        "ground_truth/platform/odom",
        "nav_msgs/msg/Odometry",
        STREAM,
        (SIMULATOR,),
        False,
        content="as `platform/odom`, the true state (see `ground_truth/joint_states`)",
        subscribers_doc="your evaluation",
    ),
    Topic(
        "ground_truth/platform/pose",
        "geometry_msgs/msg/PoseStamped",
        STREAM,
        (SIMULATOR,),
        True,
        content="as `platform/pose`, the true pose (see `ground_truth/joint_states`)",
        subscribers_doc="your evaluation, a bag",
    ),
    Topic(
        "ground_truth/platform/twist",
        "geometry_msgs/msg/TwistStamped",
        STREAM,
        (SIMULATOR,),
        True,
        content="as `platform/twist`, the true twist (see `ground_truth/joint_states`)",
        subscribers_doc="your evaluation, a bag",
    ),
    Topic(
        "platform/trajectory",
        "trajectory_msgs/msg/MultiDOFJointTrajectory",
        LATCHED,
        (TRAJECTORY,),
        True,
        content=(
            "desired motion. One joint, `platform`. Per point: `transforms[0]` is the pose of `platform` in "
            "`base`; `velocities[0]` and `accelerations[0]` are the twist and its derivative in `base` (both "
            "optional, but all points or none). `time_from_start` is relative to `header.stamp`, and a zero "
            'stamp means "start once accepted": a trajectory is decoded and checked beside the control loop (a '
            "100,000-point one takes seconds), and the current motion goes on until then. A new trajectory "
            "replaces the active one. `header.frame_id` is empty or `base_frame`; any other frame is refused."
        ),
        publisher_doc="`trajectory_publisher`, your planner",
        subscribers_doc="`inverse_dynamics` (or the `simulator` with `controller: computed_torque`)",
    ),
    Topic(
        "platform/pose_setpoint",
        "geometry_msgs/msg/PoseStamped",
        STREAM,
        (),
        True,
        content=(
            "a stream of desired poses (recorded motion, a motion-cueing algorithm). The node estimates velocity "
            "and acceleration from the stamps (zero stamp: time of receipt). `header.frame_id` empty or "
            "`base_frame`."
        ),
        publisher_doc="your planner",
        subscribers_doc="`inverse_dynamics` (or the `simulator` with `controller: computed_torque`)",
    ),
    # A disturbance on the platform, from the user's node or `ros2 topic pub`; the simulator takes it.
    Topic(
        "platform/wrench",
        "geometry_msgs/msg/WrenchStamped",
        SHALLOW,
        (),
        True,
        content=(
            "an external wrench on the platform: force (N) and torque (N·m) applied at the platform frame's "
            "origin, expressed in the frame `header.frame_id` names: `base_frame` (or empty), or "
            "`platform_frame` (it then turns with the platform). Applied from the next step, held until the next "
            "one or for `wrench_timeout`. Not finite, or another frame: refused, counted in `wrenches_rejected`, "
            "and the last one stays. Not under `integrator: paper-euler`."
        ),
        publisher_doc="your node, `ros2 topic pub`",
        subscribers_doc="`simulator`",
    ),
    Topic(
        "platform/desired_pose",
        "geometry_msgs/msg/PoseStamped",
        STREAM,
        (CONTROLLER, SIMULATOR),
        True,
        content="what the controller is tracking, at the time of each command",
        publisher_doc="`inverse_dynamics` (or the `simulator` with `controller: computed_torque`)",
        subscribers_doc="monitoring, `rerun_viz` (`source: full`)",
    ),
    Topic(
        "platform/desired_twist",
        "geometry_msgs/msg/TwistStamped",
        STREAM,
        (CONTROLLER, SIMULATOR),
        True,
        content="the desired twist at the time of each command",
        publisher_doc="`inverse_dynamics` (or the `simulator`, as above)",
        subscribers_doc="monitoring, `rerun_viz` (`source: full`)",
    ),
    # The viewers' stream (stewart_ros.ros.viewer_stream): the state, the commands the simulator
    # applied and the desired motion, thinned by their publishers to one stamp per 1/viewer_stream_rate
    # of simulation time. rerun_viz takes these instead of the 1 kHz topics above, which would cost it
    # ten times the messages it logs.
    Topic(
        "viewer/platform/pose",
        "geometry_msgs/msg/PoseStamped",
        VIEWER_STREAM,
        (SIMULATOR,),
        False,
        content=(
            "the viewers' stream (see \"The viewers' stream\" below): the messages of `platform/pose` whose stamps "
            "come first at or after each multiple of 1/`viewer_stream_rate` of simulation time"
        ),
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "viewer/platform/twist",
        "geometry_msgs/msg/TwistStamped",
        VIEWER_STREAM,
        (SIMULATOR,),
        False,
        content="as `platform/twist`, the same stamps",
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "viewer/joint_states",
        "sensor_msgs/msg/JointState",
        VIEWER_STREAM,
        (SIMULATOR,),
        False,
        content="as `joint_states`, the same stamps",
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "viewer/leg_force_commands",
        "sensor_msgs/msg/JointState",
        VIEWER_STREAM,
        (SIMULATOR,),
        False,
        content=(
            "names `leg_1`..`leg_6`, effort only: the `leg_forces` command (N, as it came, before clamping) the "
            "simulator applied over the physics step that starts at the stamp; sent with the state at that "
            "step's end. None while no command is applied (held at start-up, stopped on a fault, a stale command "
            "replaced by zero forces)."
        ),
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "viewer/platform/desired_pose",
        "geometry_msgs/msg/PoseStamped",
        VIEWER_STREAM,
        (CONTROLLER, SIMULATOR),
        False,
        content="as `platform/desired_pose`, thinned the same way (the stamps of the states the controller answers)",
        publisher_doc="`inverse_dynamics` (or the `simulator` with `controller: computed_torque`)",
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "viewer/platform/desired_twist",
        "geometry_msgs/msg/TwistStamped",
        VIEWER_STREAM,
        (CONTROLLER, SIMULATOR),
        False,
        content="as `platform/desired_twist`, the same stamps",
        publisher_doc="`inverse_dynamics` (or the `simulator`, as above)",
        subscribers_doc="`rerun_viz`",
    ),
    Topic(
        "robot_description",
        "std_msgs/msg/String",
        LATCHED,
        (SIMULATOR,),
        False,
        content=(
            "the URDF of the platform file (`stewart_ros/description/urdf.py`: each leg a chain from `base`, "
            "universal joint then prismatic `leg_i`; the platform on a six-joint chain from `base`), with "
            "`base_frame` and `platform_frame` as its root and platform links. Reliable, transient local, depth "
            "1: published once, and a viewer that starts later still gets it."
        ),
        subscribers_doc="RViz's RobotModel, Foxglove",
    ),
    Topic(
        "description/joint_states",
        "sensor_msgs/msg/JointState",
        SHALLOW,
        (SIMULATOR,),
        False,
        content=(
            "every joint of that URDF's tree: `leg_1`..`leg_6` first (as in `joint_states`), then "
            "`leg_i_universal_x`/`_y` (rad) and `platform_x`, `_y`, `_z` (m), `platform_yaw`, `_pitch`, `_roll` "
            "(rad, R = Rz Ry Rx); velocities likewise; effort = the applied force for the legs, 0 for the "
            "passive joints. Stamp = simulation time. At `viewer_rate` Hz of wall time, while subscribed: what "
            "robot_state_publisher needs for `/tf` (remap its `joint_states` to this topic). Reliable, depth 10."
        ),
        subscribers_doc="robot_state_publisher",
    ),
    Topic(
        "platform/markers",
        "visualization_msgs/msg/MarkerArray",
        SHALLOW,
        (SIMULATOR,),
        False,
        content=(
            "frame `base_frame`: the base and platform plates, the hinges, each leg coloured by its force (blue "
            "pull, grey 0, red push, full at `max_force`; twice as thick at a stroke limit), force arrows, the "
            "desired pose (the controller's `platform/desired_pose`, followed while markers are subscribed). "
            "Namespaces and ids are listed in `stewart_ros/ros/markers.py`. Stamp = simulation time. At "
            "`viewer_rate` Hz of wall time, while subscribed. Reliable, depth 10."
        ),
        subscribers_doc="RViz, Foxglove (no `/tf` needed)",
    ),
    Topic(
        "/clock",
        "rosgraph_msgs/msg/Clock",
        CLOCK,
        (SIMULATOR,),
        True,
        content=(
            "simulation time, when the simulator owns time (`publish_clock: true`). Published after the state of "
            "the same time, so a timer-driven controller that wakes at a tick has usually already received that "
            "tick's state (topics are not ordered among each other: a controller that must use exactly that "
            'state waits for it, see "Writing your own controller").'
        ),
        subscribers_doc="every node with `use_sim_time: true`",
    ),
    # trajectory_publisher publishes once and is done: it has nothing to report.
    Topic(
        "/diagnostics",
        "diagnostic_msgs/msg/DiagnosticArray",
        SHALLOW,
        (SIMULATOR, CONTROLLER, VIEWER),
        True,
        content=(
            "one status per node, about once a second and at once on a change of level. The key/values are "
            "listed per node below."
        ),
        subscribers_doc="monitoring",
    ),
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
