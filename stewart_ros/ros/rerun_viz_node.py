"""``ros2 run stewart_ros rerun_viz``: logs the platform's state, commands and desired motion to Rerun,
on the timeline of the message stamps (simulation time), so a live run and its bag look the same.

What it reads (``source``): the viewers' stream (stewart_ros.ros.viewer_stream: the ``viewer/``
topics, 100 messages per simulated second and topic), or the 1 kHz topics of the contract, which a
played-back bag or another simulator offers; ``auto`` takes the stream when it has a publisher. The
messages are taken off their queues in batches by a timer (``POLL_PERIOD_S``), not by the executor
one callback each (~120 us per message in rclpy's SingleThreadedExecutor, against ~7 us to take it)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import numpy as np
import rerun as rr
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from stewart_ros.node_parameters import FLUSH_AGE_S, RERUN_VIZ, SAVE_FLUSH_AGE_S, NodeParameters
from stewart_ros.ros import cdr, conversions
from stewart_ros.ros.diagnostics import Diagnostics, matched_publishers
from stewart_ros.ros.node_main import SHUTDOWN_WATCHDOG_S, run
from stewart_ros.ros.parameters import ConfigError, declare_parameters, load_platform_parameter, watch_parameters
from stewart_ros.ros.topics import contract_subscription
from stewart_ros.viz.batching import StateBatch
from stewart_ros.viz.blueprint import default_blueprint
from stewart_ros.viz.matching import CommandPlacer
from stewart_ros.viz.paths import TRAIL_WINDOW_S, trails
from stewart_ros.viz.recording import add_footer
from stewart_ros.viz.scene import log_static_scene
from stewart_ros.viz.server import free_port, rerun_executable, start_rerun_server, stop_rerun_server, wait_for_port

FLUSH_TIMEOUT_S = 5.0
# s before the shutdown watchdog (node_main) ends the process that the file's footer may take at most
FOOTER_MARGIN_S = 2.0
# s of wall time between two takes of every queued message (and looks at the diagnostics): each turn
# of rclpy's executor costs ~0.3-1 ms of Python here, whatever it does.
POLL_PERIOD_S = 0.1
SPAWN_TIMEOUT_S = 30.0  # s for a spawned viewer to listen
SPAWN_SETTLE_S = 1.5  # s a spawned viewer must stay up once it listens (it opens its window then)
WARN_EVERY_S = 1.0  # s between two warnings of one kind
# s of wall time the 1 kHz topics have had a publisher, and the viewers' stream none, before auto takes
# them: one node's endpoints are not all matched at once. Their queues keep what comes meanwhile.
SOURCE_GRACE_S = 0.5
# s of wall time between two looks whether the chosen sources still have publishers (and between two
# counts of the matched publishers for the diagnostics): a subscription's count costs ~20 us.
SOURCE_CHECK_S = 1.0
PRUNE_EVERY_NS = 100_000_000  # ns of simulation time between two looks for stored messages to forget
# Rerun stores float32 (at most 3.4e38), and the plots scale some values by up to 57.3 (rad to deg):
# a finite value beyond this would be written as inf.
SHOWABLE = 1e30

# The interface is written in stewart_ros.node_parameters.RERUN_VIZ, with no ROS.
PARAMETERS = RERUN_VIZ.parameters
LIVE_PARAMETERS = RERUN_VIZ.live
SUMMARY = RERUN_VIZ.summary

# What the node logs, by role, from each source: (message type, topic). The state's roles come from
# one source together (placing a leg_forces command takes every joint state's effort); the desired
# motion's from its own (a controller of the user's may publish only the 1 kHz topics). A poll takes
# them in this order: the joint states before the poses, so that a state logged once its pose is
# here has its joint state (forces) from the same batch.
STATE_ROLES, DESIRED_ROLES = ("joints", "pose", "twist", "commands"), ("desired", "desired_twist")
TOPICS = {
    "viewer": {
        "pose": (PoseStamped, "viewer/platform/pose"),
        "twist": (TwistStamped, "viewer/platform/twist"),
        "joints": (JointState, "viewer/joint_states"),
        "commands": (JointState, "viewer/leg_force_commands"),
        "desired": (PoseStamped, "viewer/platform/desired_pose"),
        "desired_twist": (TwistStamped, "viewer/platform/desired_twist"),
    },
    "full": {
        "pose": (PoseStamped, "platform/pose"),
        "twist": (TwistStamped, "platform/twist"),
        "joints": (JointState, "joint_states"),
        "commands": (Float64MultiArray, "leg_forces"),
        "desired": (PoseStamped, "platform/desired_pose"),
        "desired_twist": (TwistStamped, "platform/desired_twist"),
    },
}


class Polled(CallbackGroup):
    """A callback group no executor runs: its subscriptions' messages are taken by their node (take_all)."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def take_all(subscription) -> list[tuple]:
    """Every message queued on a subscription of a Polled group, oldest first: (message, info) each,
    as rclpy's executor would pass them to the callback (as rclpy.wait_for_message takes them)."""
    taken = []
    with subscription.handle:
        while (message := subscription.handle.take_message(subscription.msg_type, subscription.raw)) is not None:
            taken.append(message)
    return taken


class RerunVizNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rerun_viz", **kwargs)
        p = self.params = declare_parameters(self, RERUN_VIZ)
        self.platform = load_platform_parameter(p.platform_file)
        self.interval_ns = round(1e9 / p.max_rate)
        self.recording = rr.RecordingStream(p.application_id)
        # Only the stamps' timeline: a live run and its bag converted with `bag to-rrd` look the same.
        rr.set_log_time_enabled(False, recording=self.recording)
        self._server = self._viewer = None
        self._open_output(p)
        log_static_scene(self.platform, recording=self.recording)
        self.batch = StateBatch(self.platform, recording=self.recording)
        self.actual_path, self.desired_path = trails(segments=True)
        self.poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.joints: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}  # stamp -> lengths (6,) m, forces (6,) N
        self.desired: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.twists: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.desired_twists: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.logged: set[int] = set()
        self.twists_logged: set[tuple[int, bool]] = set()  # (stamp, desired)
        # Commands and joint states come through queues of queue_depth each: one topic can lag the
        # other by that much, and a placer that kept fewer would lose the match for good.
        self.commands = CommandPlacer(self.platform.max_force, keep=max(200, p.queue_depth))
        self.last_command_ns = None  # stamp the last logged command was placed at
        self.joints_seen = -1e9
        self.last_logged_ns = None
        self._pruned_at: int | None = None  # stamp of the last look for what to forget
        self.newest_ns: dict[str, int] = {}
        self.counts = {
            "states_logged": 0,
            "messages_received": 0,
            "messages_ignored": 0,
            "messages_missed": 0,
            "time_jumps": 0,
        }
        self.sequences: dict[str, int] = {}
        self._missed_reported = 0
        self._warned: dict[str, float] = {}  # kind -> time.monotonic() of its last warning
        self.diagnostics = Diagnostics(self, "logging", self.diagnostic_status, timer=False)  # looked at by poll
        # The subscriptions, by (source, role), raw: every message is read from its bytes
        # (conversions.*_from_cdr; rclpy would build a Python message of each in 40-80 us), checked
        # (what the contract refuses is counted), and then a state between two logged stamps is
        # dropped. Placing a 1 kHz command takes every step's effort. Until a source is chosen
        # (auto: the first to have a publisher), both are subscribed; nothing comes before then.
        self._polled = Polled()
        self.subscribed: dict[tuple[str, str], object] = {}
        self.source = {"state": None, "desired": None}  # the source each group of roles is taken from
        self._heard_since: dict[tuple[str, str], float] = {}  # (group, source) -> time.monotonic()
        self._sources_checked = -1e9  # time.monotonic() of the last look, once both groups are chosen
        self._matched: dict[str, int] = {}  # matched_publishers, counted at most every SOURCE_CHECK_S
        sources = ("viewer", "full") if p.source == "auto" else (p.source,)
        for source in sources:
            for role in STATE_ROLES + DESIRED_ROLES:
                self._subscribe(source, role)
        watch_parameters(self, lambda: self.params, self._apply_parameters)
        # On the steady clock, not the node's: with use_sim_time a paused /clock would hold the rows.
        self.create_timer(POLL_PERIOD_S, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"logging to Rerun ({p.output}), from "
            + {
                "auto": "the viewers' stream (viewer/...) or else the 1 kHz topics",
                "viewer": "the viewers' stream (viewer/...)",
                "full": "the 1 kHz topics",
            }[p.source]
        )

    # -- where the recording goes -------------------------------------------------------------------

    def _open_output(self, p: NodeParameters) -> None:
        blueprint = default_blueprint(trail_window=TRAIL_WINDOW_S)
        if p.output == "save":
            # Without the footer while it runs: Rerun's writer would keep the footer's index of every
            # chunk in memory until the file is closed (~0.2 MB a minute, without end); stop() adds it.
            self.recording.save(p.rrd_path, default_blueprint=blueprint, write_footer=False)
        elif p.output == "spawn":
            self._spawn_viewer(blueprint)
        elif p.output == "connect":
            self.recording.connect_grpc(p.url, default_blueprint=blueprint)
        else:  # serve: the rerun CLI binds the web viewer and its gRPC proxy to loopback only
            grpc_port = free_port()
            self._server = start_rerun_server(["--web-viewer-port", str(p.web_port), "--port", str(grpc_port)])
            if not wait_for_port(grpc_port, 30.0):
                raise ConfigError("parameter output serve: rerun --serve-web did not start")
            self.recording.connect_grpc(f"rerun+http://127.0.0.1:{grpc_port}/proxy", default_blueprint=blueprint)
            self.get_logger().info(
                f"web viewer at http://127.0.0.1:{p.web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"
            )

    def _spawn_viewer(self, blueprint) -> None:
        """A native viewer listening on url's port (the `rerun` of this environment, as `rerun --port
        PORT` would start it), or the one already listening there; ConfigError where none can open a
        window: no display, or a viewer that exits within SPAWN_SETTLE_S of listening."""
        instead = (
            f"use output:=serve (a web viewer at http://127.0.0.1:{self.params.web_port} for a browser) "
            f"or output:=save (an .rrd file, rrd_path, to open with rerun later)"
        )
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ConfigError(
                f"parameter output spawn: no display for a viewer window (DISPLAY and WAYLAND_DISPLAY "
                f"are not set); {instead}"
            )
        url = urllib.parse.urlsplit(self.params.url.replace("rerun+http", "http", 1))
        if url.hostname not in ("127.0.0.1", "localhost") or url.port is None:
            raise ConfigError(
                f"parameter url {self.params.url!r}: output spawn starts a viewer on this machine, at "
                f"url's port (rerun+http://127.0.0.1:PORT/proxy)"
            )
        port = url.port
        if not _listening(port):
            executable = rerun_executable()
            try:
                # Its own session: the viewer stays open when the node stops, as with rerun.spawn.
                self._viewer = subprocess.Popen(
                    [executable, "--port", str(port), "--expect-data-soon"],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    start_new_session=True,
                )
            except OSError as error:
                raise ConfigError(
                    f"parameter output spawn: cannot start the Rerun viewer {executable!r} ({error}): "
                    f"it comes with rerun-sdk, found beside {sys.executable} or on PATH; "
                    f"{instead}"
                ) from None
            deadline = time.monotonic() + SPAWN_TIMEOUT_S
            while not wait_for_port(port, 0.2) and self._viewer.poll() is None and time.monotonic() < deadline:
                pass
            listened = _listening(port)
            # It listens before it opens its window: one that cannot open it exits right after.
            settled = time.monotonic() + SPAWN_SETTLE_S
            while listened and self._viewer.poll() is None and time.monotonic() < settled and _listening(port):
                time.sleep(0.05)
            if self._viewer.poll() is not None or not _listening(port):
                try:  # the wrapper (bin/rerun) exits just after the viewer it runs
                    code = self._viewer.wait(1.0)
                    how = f"exited with {code}"
                except subprocess.TimeoutExpired:
                    how = "stopped listening at once" if listened else f"did not listen within {SPAWN_TIMEOUT_S:g} s"
                stop_rerun_server(self._viewer)
                raise ConfigError(
                    f"parameter output spawn: the Rerun viewer {executable} {how} (no usable display "
                    f"{os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')}?); {instead}"
                )
        self.recording.connect_grpc(self.params.url, default_blueprint=blueprint)

    def _viewer_gone(self) -> bool:
        """The viewer this node spawned has exited (its window closed, or it could not open one)."""
        return self._viewer is not None and self._viewer.poll() is not None

    # -- taking the messages ----------------------------------------------------------------------

    def _subscribe(self, source: str, role: str) -> None:
        """A raw subscription of the Polled group: the poll calls receive(bytes, info) for each
        message, which reads it (the role's handler) and counts and ignores one the contract refuses
        (MessageError: or bytes that do not decode)."""
        message_type, topic = TOPICS[source][role]
        handler = getattr(self, f"_on_{role}" if (source, role) != ("viewer", "commands") else "_on_stamped_commands")

        def receive(data: bytes, info) -> None:  # two arguments: as rclpy passes the message info
            self.counts["messages_received"] += 1
            self._count_missed(topic, info.get("publication_sequence_number"))
            try:
                handler(data, topic)
            except conversions.MessageError as error:
                self._warn(f"ignored {topic}", f"{topic} ignored: {error}")
                self.counts["messages_ignored"] += 1

        self.subscribed[(source, role)] = contract_subscription(
            self,
            message_type,
            topic,
            receive,
            f"source: {source}",
            depth=self.params.queue_depth,
            raw=True,
            callback_group=self._polled,
        )

    def _choose_sources(self) -> None:
        """Auto: take each group of roles from the viewers' stream when one of its topics has a
        publisher, else from the 1 kHz topics when one of those has; drop the other's subscriptions.
        A source whose publishers are all gone is given up, and both are subscribed again."""
        if self.params.source != "auto":
            self.source = {"state": self.params.source, "desired": self.params.source}
            return
        now = time.monotonic()
        if None not in self.source.values() and now - self._sources_checked < SOURCE_CHECK_S:
            return
        self._sources_checked = now
        for group, roles in (("state", STATE_ROLES), ("desired", DESIRED_ROLES)):
            chosen = self.source[group]
            # By the state's own topics: the 1 kHz commands come from the controller, which may be up
            # long before the simulator.
            deciding = [role for role in roles if role != "commands"]
            heard = {
                source: any(
                    sub.get_publisher_count()
                    for (s, role), sub in self.subscribed.items()
                    if s == source and role in deciding
                )
                for source in ("viewer", "full")
            }
            for source, yes in heard.items():
                if yes:
                    self._heard_since.setdefault((group, source), now)
                else:
                    self._heard_since.pop((group, source), None)
            if chosen is not None and heard[chosen]:
                continue
            full_long = heard["full"] and now - self._heard_since[(group, "full")] >= SOURCE_GRACE_S
            new = "viewer" if heard["viewer"] else "full" if full_long else None
            if new == chosen:
                continue
            self.source[group] = new
            for source in ("viewer", "full"):
                for role in roles:
                    if (source, role) in self.subscribed and new is not None and source != new:
                        self.destroy_subscription(self.subscribed.pop((source, role)))
                    elif (source, role) not in self.subscribed and (new is None or source == new):
                        self._subscribe(source, role)
            if new is not None:
                what = "the viewers' stream" if new == "viewer" else "the 1 kHz topics"
                self.get_logger().info(
                    f"{'state and commands' if group == 'state' else 'desired motion'} from "
                    f"{what}: {', '.join(TOPICS[new][role][1] for role in roles)}"
                )

    def poll(self) -> None:
        """Take every queued message of the chosen sources (STATE_ROLES, then DESIRED_ROLES, each
        role's in the order sent) and send what is due. Taken before the sources are looked at: a
        bag player exits once this node's queues have acknowledged its last messages, and a source
        given up keeps its queue untaken."""
        for group, roles in (("state", STATE_ROLES), ("desired", DESIRED_ROLES)):
            source = self.source[group]
            for role in roles if source is not None else ():
                subscription = self.subscribed.get((source, role))
                if subscription is not None:
                    for data, info in take_all(subscription):
                        subscription.callback(data, info)
        self._choose_sources()
        self._log_poses_left_waiting()
        self._flush_when_due()
        if self._viewer_gone() and not self._warned.get("viewer gone"):
            self._warn(
                "viewer gone",
                f"the Rerun viewer exited ({self._viewer.returncode}): nothing logged from now on is shown",
            )
        self.diagnostics.update()

    def _warn(self, kind: str, text: str) -> None:
        """A warning at most every WARN_EVERY_S per kind, decided before rclpy's logger is called: its
        own throttle inspects the caller's frame first (~0.1 ms a call)."""
        now = time.monotonic()
        if now - self._warned.get(kind, -1e9) >= WARN_EVERY_S:
            self._warned[kind] = now
            self.get_logger().warning(text)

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
        self._warn(
            f"missed {topic}",
            f"{topic}: {sequence - last - 1} messages missed (queue_depth "
            f"{self.params.queue_depth} overflowed: logging fell behind)",
        )

    # -- what is logged, and when ---------------------------------------------------------------------

    def _apply_parameters(self, new: NodeParameters, changed: frozenset[str]) -> None:
        self.params = new
        self.interval_ns = round(1e9 / new.max_rate)

    def _flush_age(self) -> float:
        if self.params.flush_period > 0:
            return self.params.flush_period
        return SAVE_FLUSH_AGE_S if self.params.output == "save" else FLUSH_AGE_S

    def _flush_when_due(self) -> None:
        """Send the batch once it holds `batch` states or its oldest row has waited flush_period."""
        held_since = self.batch.held_since
        if held_since is not None and (
            len(self.batch) >= self.params.batch or time.monotonic() - held_since >= self._flush_age()
        ):
            self.batch.flush()

    def _slot(self, stamp: int) -> int:
        return stamp // self.interval_ns

    def _due(self, stamp: int, last: int | None) -> bool:
        """A stamp in a later 1/max_rate slot than the last logged one: the first of its slot."""
        return last is None or self._slot(stamp) > self._slot(last)

    def _may_log(self, stamp: int) -> bool:
        """False for a stamp _log_state will never log: neither logged nor the first of a new slot.
        (A stamp before the last logged one is time going back, which _check_time handles.)"""
        return stamp in self.logged or self._due(stamp, self.last_logged_ns)

    def _check_time(self, topic: str, stamp: int) -> None:
        """A stamp older than the newest seen on the same topic (topics are not ordered among each
        other): time jumped back (a looped bag, a restarted simulator)."""
        if stamp < self.newest_ns.get(topic, -1):
            self.get_logger().warning(f"time jumped back to {stamp * 1e-9:.3f} s: starting over on the timeline")
            self.counts["time_jumps"] += 1
            self.batch.flush()  # the rows of the old timeline, before the stores are cleared
            for store in (
                self.poses,
                self.joints,
                self.desired,
                self.twists,
                self.desired_twists,
                self.logged,
                self.twists_logged,
            ):
                store.clear()
            self.actual_path.clear(), self.desired_path.clear()
            self.last_logged_ns = self.last_command_ns = None
            self.commands.clear()
            self.newest_ns.clear()
        self.newest_ns[topic] = stamp

    def _on_pose(self, data: bytes, topic: str) -> None:
        stamp, position, rotation = cdr.pose_stamped_from_cdr(data, topic)
        _showable(f"{topic} position", position)
        self._check_time("pose", stamp)
        if not self._may_log(stamp):
            return
        self.poses[stamp] = position, rotation
        self._log_state(stamp)

    def _on_joints(self, data: bytes, topic: str) -> None:
        stamp, names, position, _, effort = cdr.joint_state_from_cdr(data)
        if len(position) != 6 or len(effort) not in (0, 6):
            raise conversions.MessageError("expected 6 legs")
        if names not in ([], conversions.LEG_NAMES):
            raise conversions.MessageError(f"joint names {names}, expected {conversions.LEG_NAMES}")
        if not (np.isfinite(position).all() and np.isfinite(effort).all()):
            raise conversions.MessageError("non-finite leg lengths or forces")
        _showable(topic, position, effort)
        self._check_time("joints", stamp)
        self.joints[stamp] = position, effort if len(effort) == 6 else None
        self.joints_seen = time.monotonic()
        self._log_state(stamp)
        if len(effort) == 6 and topic == TOPICS["full"]["joints"][1]:
            self._log_command(self.commands.joint_state(stamp, effort))

    def _on_desired(self, data: bytes, topic: str) -> None:
        stamp, position, rotation = cdr.pose_stamped_from_cdr(data, topic)
        _showable(f"{topic} position", position)
        if not self._may_log(stamp):
            return
        self.desired[stamp] = position, rotation
        self._log_error(stamp)

    def _on_twist(self, data: bytes, topic: str) -> None:
        stamp, linear, angular = cdr.twist_stamped_from_cdr(data, topic)
        _showable(topic, linear, angular)
        self._check_time("twist", stamp)
        if not self._may_log(stamp):
            return
        self.twists[stamp] = linear, angular
        self._log_twists(stamp)

    def _on_desired_twist(self, data: bytes, topic: str) -> None:
        stamp, linear, angular = cdr.twist_stamped_from_cdr(data, topic)
        _showable(topic, linear, angular)
        if not self._may_log(stamp):
            return
        self.desired_twists[stamp] = linear, angular
        self._log_twists(stamp)

    def _on_commands(self, data: bytes, topic: str) -> None:
        """A leg_forces command has no stamp: it is logged where the simulator's joint states show it
        applied (stewart_ros.viz.matching.CommandPlacer), at most max_rate."""
        forces = cdr.leg_forces_from_cdr(data)
        _showable(topic, forces)
        self._log_command(self.commands.command(forces))

    def _on_stamped_commands(self, data: bytes, topic: str) -> None:
        """The simulator's viewer/leg_force_commands: the command applied over the step from the stamp."""
        stamp, names, _, _, effort = cdr.joint_state_from_cdr(data)
        if len(effort) != 6 or names not in ([], conversions.LEG_NAMES):
            raise conversions.MessageError(f"expected the efforts of {conversions.LEG_NAMES}")
        if not np.isfinite(effort).all():
            raise conversions.MessageError("non-finite leg forces")
        _showable(topic, effort)
        self._check_time("commands", stamp)
        self._log_command((stamp, effort))

    def _log_command(self, placed: tuple[int, np.ndarray] | None) -> None:
        if placed is None:
            return
        stamp, forces = placed
        if not self._due(stamp, self.last_command_ns):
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
        if not self._due(stamp, self.last_logged_ns):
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
        if len(self.batch) >= self.params.batch:
            self.batch.flush()

    def _log_poses_left_waiting(self) -> None:
        """Once joint states have stopped coming (a second of wall time), the poses still waiting for
        theirs (the last ones of a run whose final joint states were lost) are logged without them."""
        if time.monotonic() - self.joints_seen < 1.0:
            return
        last = -1 if self.last_logged_ns is None else self.last_logged_ns
        for stamp in sorted(s for s in self.poses if s > last and s not in self.logged):
            self._log_state(stamp)

    def _log_error(self, stamp: int) -> None:
        """The desired pose and the tracking error at a logged stamp, once both poses are here."""
        if stamp not in self.logged or stamp not in self.desired or stamp not in self.poses:
            return
        t = np.timedelta64(stamp, "ns")
        (d_position, d_rotation), (position, rotation) = self.desired.pop(stamp), self.poses[stamp]
        self.batch.add_desired(t, d_position, d_rotation)
        self.desired_path.add(t, d_position, self.batch)
        self.batch.add_pose_error(t, d_position, d_rotation, position, rotation)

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
        values = dict(
            self.counts,
            output=self.params.output,
            last_logged_stamp=last,
            source_state=self.source["state"] or "none",
            source_desired=self.source["desired"] or "none",
            max_rate=f"{self.params.max_rate:g}",
        )
        if full_period or not self._matched:
            self._matched = matched_publishers(self)
        values.update(self._matched)
        # WARN while messages were missed in the current second (the status's window, as the simulator's)
        missed = self.counts["messages_missed"] - self._missed_reported
        if full_period:
            self._missed_reported = self.counts["messages_missed"]
        if missed:
            return "WARN", f"{missed} messages missed (queue_depth overflowed)", values
        if self._viewer_gone():
            return "WARN", f"the viewer it spawned has exited; {self.counts['states_logged']} states logged", values
        return "OK", f"{self.counts['states_logged']} states logged", values

    def stop(self) -> None:
        # Bounded, and under run()'s shutdown watchdog: a viewer that has gone away must not keep
        # the node from closing the file or exiting.
        deadline = time.monotonic() + SHUTDOWN_WATCHDOG_S - FOOTER_MARGIN_S
        if self.context.ok():
            self.poll()  # what is queued: taken and logged before the end
        self.batch.flush()
        if not self._viewer_gone():
            try:
                self.recording.flush(timeout_sec=FLUSH_TIMEOUT_S)
            except Exception as error:  # rerun raises when the timeout is reached
                self.get_logger().error(f"Rerun did not take every logged state within {FLUSH_TIMEOUT_S} s: {error}")
        self.recording.disconnect()
        if self.params.output == "save":
            try:
                add_footer(Path(self.params.rrd_path), timeout=max(deadline - time.monotonic(), 0.5))
            except (RuntimeError, OSError) as error:
                self.get_logger().error(
                    f"{self.params.rrd_path} has every logged state but no footer (the index of its chunks, "
                    f"which `rerun rrd verify` asks for; `rerun rrd optimize` adds it): {error}"
                )
        if self._server is not None:
            stop_rerun_server(self._server)


def _listening(port: int) -> bool:
    """Something accepts connections on 127.0.0.1:port."""
    with socket.socket() as probe:
        return probe.connect_ex(("127.0.0.1", port)) == 0


def _showable(what: str, *values) -> None:
    """MessageError for a finite value Rerun cannot store (beyond SHOWABLE)."""
    for array in values:  # a few numbers each: plain floats (numpy's reductions cost ~5 us a call)
        if max(map(abs, np.asarray(array, dtype=float).ravel().tolist()), default=0.0) > SHOWABLE:
            raise conversions.MessageError(f"{what}: beyond +-{SHOWABLE:g}, which Rerun's float32 cannot show")


def main(args=None) -> int:
    return run(RerunVizNode, RERUN_VIZ.name, SUMMARY, PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
