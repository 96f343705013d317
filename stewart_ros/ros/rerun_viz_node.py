"""``ros2 run stewart_ros rerun_viz``: logs the platform's state, commands and desired motion to Rerun,
on the timeline of the message stamps (simulation time), so a live run and its bag look the same."""

from __future__ import annotations

import time

import numpy as np
import rerun as rr
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from stewart_ros import rerun_logging
from stewart_ros.model.control import pose_error
from stewart_ros.ros import conversions
from stewart_ros.ros.diagnostics import Diagnostics, matched_publishers
from stewart_ros.ros.node_main import run
from stewart_ros.ros.parameters import ConfigError, Param, declare_parameters, load_platform_parameter, watch_parameters
from stewart_ros.screenshot import _free_port, _wait_for_port, start_rerun_server, stop_rerun_server

FLUSH_TIMEOUT_S = 5.0
FLUSH_AGE_S = 0.1  # s of wall time a logged row waits for its batch at most: a live viewer updates at ~10 Hz
PRUNE_EVERY_NS = 100_000_000  # ns of simulation time between two looks for stored messages to forget
# Rerun stores float32 (at most 3.4e38), and the plots scale some values by up to 57.3 (rad to deg):
# a finite value beyond this would be written as inf.
SHOWABLE = 1e30

PARAMETERS = [
    Param("output", "save", "spawn: a native viewer; save: an .rrd file; connect: a running viewer at url; "
          "serve: a web viewer on 127.0.0.1 (web_port)", choices=("spawn", "save", "connect", "serve")),
    Param("rrd_path", "stewart_ros.rrd", "file for output save"),
    Param("url", "rerun+http://127.0.0.1:9876/proxy", "viewer for output connect"),
    Param("web_port", 9090, "port of the web viewer for output serve (127.0.0.1)", minimum=0, maximum=65535),
    Param("platform_file", "", "platform YAML (hinge points, limits); empty = the installed paper platform"),
    Param("max_rate", 100.0, "Hz of simulation time: states logged at most this often (0 < rate)", minimum=0.0),
    # A rr.log per entity and state costs 0.1-0.5 ms of CPU (~1 s per simulated second at 100 Hz); a
    # chunk of columns per entity costs about as much as three rows, whatever its length.
    Param("batch", 20, "states sent to Rerun together, as a chunk of columns per entity (1 <= batch); held at most "
          f"{FLUSH_AGE_S:g} s of wall time", minimum=0),
    Param("application_id", "stewart_ros", "Rerun application id"),
    # A visualiser lags behind a 1 kHz loop at times (a Rerun flush, a busy machine); depth 100 lost
    # 10-30 ms stretches of demo runs.
    Param("queue_depth", 1000, "messages queued per subscribed topic (reliable); what a stall of the logging "
          "can absorb before messages are missed", at_least=1),
]  # fmt: skip

LIVE_PARAMETERS = {"max_rate", "batch"}

SUMMARY = ("Logs the state (platform/pose, platform/twist, joint_states), the commands (leg_forces) and the "
           "desired motion (platform/desired_pose, platform/desired_twist) to Rerun (3D view and plots).")


class RerunVizNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rerun_viz", **kwargs)
        p = self.params = declare_parameters(self, PARAMETERS, LIVE_PARAMETERS)
        self.platform = load_platform_parameter(p["platform_file"])
        self.min_interval_ns = round(1e9 / p["max_rate"])
        self.recording = rr.RecordingStream(p["application_id"])
        # Only the stamps' timeline: a live run and its bag converted with `bag to-rrd` look the same.
        rr.set_log_time_enabled(False, recording=self.recording)
        self._server = None
        blueprint = rerun_logging.default_blueprint()
        if p["output"] == "save":
            self.recording.save(p["rrd_path"], default_blueprint=blueprint)
        elif p["output"] == "spawn":
            self.recording.spawn(default_blueprint=blueprint)
        elif p["output"] == "connect":
            self.recording.connect_grpc(p["url"], default_blueprint=blueprint)
        else:  # serve: the rerun CLI binds the web viewer and its gRPC proxy to loopback only
            grpc_port = _free_port()
            self._server = start_rerun_server(["--web-viewer-port", str(p["web_port"]), "--port", str(grpc_port)])
            if not _wait_for_port(grpc_port, 30.0):
                raise ConfigError("parameter output serve: rerun --serve-web did not start")
            self.recording.connect_grpc(f"rerun+http://127.0.0.1:{grpc_port}/proxy", default_blueprint=blueprint)
            self.get_logger().info(f"web viewer at http://127.0.0.1:{p['web_port']}/?url=rerun%2Bhttp%3A%2F%2F"
                                   f"127.0.0.1%3A{grpc_port}%2Fproxy")
        rerun_logging.log_static_scene(self.platform, recording=self.recording)
        self.batch = rerun_logging.StateBatch(self.platform, recording=self.recording)
        self.actual_path, self.desired_path = rerun_logging.trails()
        self.poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.joints: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}  # stamp -> lengths (6,) m, forces (6,) N
        self.desired: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.twists: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.desired_twists: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.logged: set[int] = set()
        self.twists_logged: set[tuple[int, bool]] = set()  # (stamp, desired)
        # Commands and joint states come through queues of queue_depth each: one topic can lag the
        # other by that much, and a placer that kept fewer would lose the match for good.
        self.commands = rerun_logging.CommandPlacer(self.platform.max_force, keep=max(200, p["queue_depth"]))
        self.last_command_ns = None  # stamp the last logged command was placed at
        self.joints_seen = -1e9
        self.last_logged_ns = None
        self._pruned_at: int | None = None  # stamp of the last look for what to forget
        self.newest_ns: dict[str, int] = {}
        self.counts = {"states_logged": 0, "messages_received": 0, "messages_ignored": 0, "messages_missed": 0,
                       "time_jumps": 0}  # fmt: skip
        self.sequences: dict[str, int] = {}
        self._missed_reported = 0
        self.diagnostics = Diagnostics(self, "logging", self.diagnostic_status)
        # Every message comes in raw and is read from its bytes (conversions.*_from_cdr): rclpy would
        # build a Python message of each in 40-80 us, at 1 kHz on four topics. Every message is read
        # and checked (what the contract refuses is counted), then a state between two logged stamps is
        # dropped. Placing a command takes every step's effort.
        self._subscribe(PoseStamped, "platform/pose", self.on_pose)
        self._subscribe(JointState, "joint_states", self.on_joints)
        self._subscribe(PoseStamped, "platform/desired_pose", self.on_desired)
        self._subscribe(TwistStamped, "platform/twist", self.on_twist)
        self._subscribe(TwistStamped, "platform/desired_twist", self.on_desired_twist)
        self._subscribe(Float64MultiArray, "leg_forces", self.on_leg_forces)
        watch_parameters(self, PARAMETERS, LIVE_PARAMETERS, self._apply_parameters)
        # On the steady clock, not the node's: with use_sim_time a paused /clock would hold the rows.
        self.create_timer(FLUSH_AGE_S / 2, self._flush_when_due, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"logging to Rerun ({p['output']})")

    def _apply_parameters(self, changes: dict) -> None:
        self.params.update(changes)
        self.min_interval_ns = round(1e9 / self.params["max_rate"])

    def _flush_when_due(self) -> None:
        """Send the batch once it holds `batch` states or its oldest row has waited FLUSH_AGE_S."""
        held_since = self.batch.held_since
        if held_since is not None and (len(self.batch) >= self.params["batch"]
                                       or time.monotonic() - held_since >= FLUSH_AGE_S):  # fmt: skip
            self.batch.flush()

    def _subscribe(self, message_type, topic: str, callback) -> None:
        """A raw subscription: callback(bytes) reads the message, and raises MessageError for one the
        contract refuses (or bytes that do not decode), which is counted and ignored."""
        qos = QoSProfile(depth=self.params["queue_depth"], reliability=ReliabilityPolicy.RELIABLE)

        def receive(data: bytes, info) -> None:  # two arguments: rclpy passes the message info
            self.counts["messages_received"] += 1
            self._count_missed(topic, info.get("publication_sequence_number"))
            try:
                callback(data)
            except conversions.MessageError as error:
                self.get_logger().warning(f"{topic} ignored: {error}", throttle_duration_sec=1.0)
                self.counts["messages_ignored"] += 1

        self.create_subscription(message_type, topic, receive, qos, raw=True)

    def _may_log(self, stamp: int) -> bool:
        """False for a stamp _log_state will never log: less than 1/max_rate after the last logged
        one. (A stamp before it is time going back, which _check_time handles.)"""
        last = self.last_logged_ns
        return last is None or not 0 < stamp - last < self.min_interval_ns

    def _count_missed(self, topic: str, sequence: int | None) -> None:
        """Messages lost on the way (our queue overflowed): gaps in the publisher's sequence numbers.
        Counted while the topic has one publisher; with several, their numbers interleave. A number
        that goes back is a new publisher (a restarted node), not a loss."""
        last = self.sequences.get(topic)
        if sequence is None:  # an rmw that does not number its messages
            return
        self.sequences[topic] = sequence
        if last is None or sequence <= last + 1 or self.count_publishers(topic) != 1:
            return
        self.counts["messages_missed"] += sequence - last - 1
        self.get_logger().warning(f"{topic}: {sequence - last - 1} messages missed (queue_depth "
                                  f"{self.params['queue_depth']} overflowed: logging fell behind)",
                                  throttle_duration_sec=1.0)  # fmt: skip

    def _check_time(self, topic: str, stamp: int) -> None:
        """A stamp older than the newest seen on the same topic (topics are not ordered among each
        other): time jumped back (a looped bag, a restarted simulator)."""
        if stamp < self.newest_ns.get(topic, -1):
            self.get_logger().warning(f"time jumped back to {stamp * 1e-9:.3f} s: starting over on the timeline")
            self.counts["time_jumps"] += 1
            self.batch.flush()  # the rows of the old timeline, before the stores are cleared
            for store in (self.poses, self.joints, self.desired, self.twists, self.desired_twists, self.logged,
                          self.twists_logged):  # fmt: skip
                store.clear()
            self.actual_path.clear(), self.desired_path.clear()
            self.last_logged_ns = self.last_command_ns = None
            self.commands.clear()
            self.newest_ns.clear()
        self.newest_ns[topic] = stamp

    def on_pose(self, data: bytes) -> None:
        stamp, position, rotation = conversions.pose_stamped_from_cdr(data, "platform/pose")
        _showable("platform/pose position", position)
        self._check_time("pose", stamp)
        if not self._may_log(stamp):
            return
        self.poses[stamp] = position, rotation
        self._log_state(stamp)

    def on_joints(self, data: bytes) -> None:
        stamp, names, position, _, effort = conversions.joint_state_from_cdr(data)
        if len(position) != 6 or len(effort) not in (0, 6):
            raise conversions.MessageError("expected 6 legs")
        if names not in ([], conversions.LEG_NAMES):
            raise conversions.MessageError(f"joint names {names}, expected {conversions.LEG_NAMES}")
        if not (np.isfinite(position).all() and np.isfinite(effort).all()):
            raise conversions.MessageError("non-finite leg lengths or forces")
        _showable("joint_states", position, effort)
        self._check_time("joints", stamp)
        self.joints[stamp] = position, effort if len(effort) == 6 else None
        self.joints_seen = time.monotonic()
        self._log_state(stamp)
        if len(effort) == 6:
            self._log_command(self.commands.joint_state(stamp, effort))

    def on_desired(self, data: bytes) -> None:
        stamp, position, rotation = conversions.pose_stamped_from_cdr(data, "platform/desired_pose")
        _showable("platform/desired_pose position", position)
        if not self._may_log(stamp):
            return
        self.desired[stamp] = position, rotation
        self._log_error(stamp)

    def on_twist(self, data: bytes) -> None:
        stamp, linear, angular = conversions.twist_stamped_from_cdr(data, "platform/twist")
        _showable("platform/twist", linear, angular)
        self._check_time("twist", stamp)
        if not self._may_log(stamp):
            return
        self.twists[stamp] = linear, angular
        self._log_twists(stamp)

    def on_desired_twist(self, data: bytes) -> None:
        stamp, linear, angular = conversions.twist_stamped_from_cdr(data, "platform/desired_twist")
        _showable("platform/desired_twist", linear, angular)
        if not self._may_log(stamp):
            return
        self.desired_twists[stamp] = linear, angular
        self._log_twists(stamp)

    def on_leg_forces(self, data: bytes) -> None:
        """A command has no stamp: it is logged where the simulator's joint states show it applied
        (rerun_logging.CommandPlacer), at most max_rate."""
        forces = conversions.leg_forces_from_cdr(data)
        _showable("leg_forces", forces)
        self._log_command(self.commands.command(forces))

    def _log_command(self, placed: tuple[int, np.ndarray] | None) -> None:
        if placed is None:
            return
        stamp, forces = placed
        last = self.last_command_ns
        if last is not None and 0 <= stamp - last < self.min_interval_ns:
            return
        self.batch.add_leg_force_commands(np.timedelta64(stamp, "ns"), forces)
        self.last_command_ns = stamp

    def _log_twists(self, stamp: int) -> None:
        """The measured and the desired twist of a logged stamp, each once it is here."""
        if stamp not in self.logged:
            return
        for store, desired in ((self.twists, False), (self.desired_twists, True)):
            if stamp in store and (stamp, desired) not in self.twists_logged:  # a re-sent state's once
                self.batch.add_twist(np.timedelta64(stamp, "ns"), *store.pop(stamp), desired=desired)
                self.twists_logged.add((stamp, desired))

    def _log_state(self, stamp: int) -> None:
        """Log the state of one stamp once its pose, and its joint state while those flow, are here.
        The simulator publishes the pose before the joint state, so waiting keeps the forces."""
        joints_flowing = time.monotonic() - self.joints_seen < 1.0
        if stamp not in self.poses or (joints_flowing and stamp not in self.joints) or stamp in self.logged:
            return
        if self.last_logged_ns is not None and 0 <= stamp - self.last_logged_ns < self.min_interval_ns:
            return
        position, rotation = self.poses[stamp]
        lengths, forces = self.joints.get(stamp, (None, None))
        self.batch.add_state(np.timedelta64(stamp, "ns"), position, rotation, lengths, forces)
        self.actual_path.add(np.timedelta64(stamp, "ns"), position, self.batch)
        self.last_logged_ns = stamp
        self.counts["states_logged"] += 1
        self.logged.add(stamp)
        self._log_error(stamp)
        self._log_twists(stamp)
        self._prune(stamp)
        self._flush_when_due()

    def _log_error(self, stamp: int) -> None:
        """The desired pose and the tracking error at a logged stamp, once both poses are here."""
        if stamp not in self.logged or stamp not in self.desired or stamp not in self.poses:
            return
        t = np.timedelta64(stamp, "ns")
        (d_position, d_rotation), (position, rotation) = self.desired.pop(stamp), self.poses[stamp]
        self.batch.add_desired(t, d_position, d_rotation)
        self.desired_path.add(t, d_position, self.batch)
        error = pose_error(d_position, d_rotation, position, rotation)
        self.batch.add_tracking_error(t, np.linalg.norm(error[:3]) * 1e3, np.degrees(np.linalg.norm(error[3:])))

    def _prune(self, stamp: int) -> None:
        """Forget what is more than a second of simulation time older than the newest logged state;
        looked for every PRUNE_EVERY_NS of simulation time (a look goes through all the stores)."""
        if self._pruned_at is not None and 0 <= stamp - self._pruned_at < PRUNE_EVERY_NS:
            return
        self._pruned_at = stamp
        horizon = stamp - 1_000_000_000
        for store in (self.poses, self.joints, self.desired, self.twists, self.desired_twists):
            for old in [s for s in store if s < horizon]:
                del store[old]
        self.logged = {s for s in self.logged if s >= horizon}
        self.twists_logged = {k for k in self.twists_logged if k[0] >= horizon}

    def diagnostic_status(self, full_period: bool) -> tuple[str, str, dict]:
        last = "none" if self.last_logged_ns is None else f"{self.last_logged_ns * 1e-9:.9f}"
        values = dict(self.counts, output=self.params["output"], last_logged_stamp=last)
        values.update(matched_publishers(self))
        # WARN while messages were missed in the current second (the status's window, as the simulator's)
        missed = self.counts["messages_missed"] - self._missed_reported
        if full_period:
            self._missed_reported = self.counts["messages_missed"]
        if missed:
            return "WARN", f"{missed} messages missed (queue_depth overflowed)", values
        return "OK", f"{self.counts['states_logged']} states logged", values

    def stop(self) -> None:
        # Bounded, and under run()'s shutdown watchdog: a viewer that has gone away must not keep
        # the node from closing the file or exiting.
        self.batch.flush()
        try:
            self.recording.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as error:  # rerun raises when the timeout is reached
            self.get_logger().error(f"Rerun did not take every logged state within {FLUSH_TIMEOUT_S} s: {error}")
        self.recording.disconnect()
        if self._server is not None:
            stop_rerun_server(self._server)


def _showable(what: str, *values) -> None:
    """MessageError for a finite value Rerun cannot store (beyond SHOWABLE)."""
    for array in values:
        if np.abs(np.asarray(array, dtype=float)).max(initial=0.0) > SHOWABLE:
            raise conversions.MessageError(f"{what}: beyond +-{SHOWABLE:g}, which Rerun's float32 cannot show")


def main(args=None) -> int:
    return run(RerunVizNode, "rerun_viz", SUMMARY, PARAMETERS, args, live=LIVE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
