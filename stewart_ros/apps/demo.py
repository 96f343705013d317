"""The paper's Section IV example end to end over ROS 2 (``stewart-ros demo``).

Starts the simulator, the inverse-dynamics node and the trajectory publisher as separate processes
over DDS, watches the run from a small monitor node in this process, stops everything and prints the
tracking errors, the leg forces and their difference to the offline inverse dynamics.
Children are started and stopped by stewart_ros.processes: none outlives this process.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from stewart_ros.apps.progress import quiet
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.processes import ros_environment, start_node, start_process, stop_processes

# Hz of simulation time at which the demo's rerun_viz logs states: a line per 10 ms looks smooth and
# leaves rerun_viz most of a core's headroom beside a 1 kHz lockstep loop on two cores.
VIEWER_RATE = 100.0
CONTROL_PERIOD = 0.001  # s, of the demo's lockstep loop
RECORDER_MATCH_TIMEOUT = 30.0  # s of wall time for rerun_viz and the bag recorder to match a publisher


@dataclass
class Recording:
    """What the monitor saw: platform poses by stamp and the forces applied over each step."""

    pose_ns: list = field(default_factory=list)
    positions: list = field(default_factory=list)
    quaternions: list = field(default_factory=list)  # x, y, z, w
    effort_ns: list = field(default_factory=list)
    efforts: list = field(default_factory=list)


class Monitor:
    """A node in this process that records platform/pose and joint_states (it must be listening
    before the motion starts, so it is created before the nodes it watches)."""

    def __init__(self, env: dict):
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        from stewart_ros.ros.session import Session
        from stewart_ros.ros.topics import STATE_QOS

        self.session = Session("demo_monitor", environment=env)
        self.node = self.session.node
        self.recording = Recording()
        self.walls: list[float] = []
        self.node.create_subscription(PoseStamped, "platform/pose", self._on_pose, STATE_QOS)
        self.node.create_subscription(JointState, "joint_states", self._on_joints, STATE_QOS)
        from diagnostic_msgs.msg import DiagnosticArray

        self.viewer_logged_ns: int | None = None  # rerun_viz's last_logged_stamp, from /diagnostics
        self.statuses: dict[str, dict[str, str]] = {}  # the newest values of each status, by its name
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)

    def _on_diagnostics(self, message) -> None:
        for status in message.status:
            values = self.statuses[status.name] = {kv.key: kv.value for kv in status.values}
            if status.name.startswith("rerun_viz:"):
                value = values.get("last_logged_stamp", "none")
                if value != "none":
                    self.viewer_logged_ns = round(float(value) * 1e9)

    def wait_for_matches(self, wanted: dict[str, dict[str, int]], timeout: float) -> bool:
        """Wait until each status (by name) reports at least the given count for each key (the
        nodes' 'publishers TOPIC' and 'subscribers TOPIC': both ends of a topic matched)."""
        return self.session.spin_until(
            lambda: all(
                int(self.statuses.get(name, {}).get(key, 0)) >= count
                for name, counts in wanted.items()
                for key, count in counts.items()
            ),
            timeout,
        )

    def _on_pose(self, message) -> None:
        from stewart_ros.ros.stamps import stamp_to_ns

        self.recording.pose_ns.append(stamp_to_ns(message.header.stamp))
        p, o = message.pose.position, message.pose.orientation
        self.recording.positions.append((p.x, p.y, p.z))
        self.recording.quaternions.append((o.x, o.y, o.z, o.w))
        self.walls.append(time.monotonic())

    def _on_joints(self, message) -> None:
        from stewart_ros.ros.stamps import stamp_to_ns

        self.recording.effort_ns.append(stamp_to_ns(message.header.stamp))
        self.recording.efforts.append(tuple(message.effort))

    def wait_for_publishers(self, timeout: float, pose_subscribers: int = 1) -> bool:
        """Wait until the simulator publishes, the inverse-dynamics node takes its state (platform/odom),
        and platform/pose has its subscribers (this monitor, a visualiser, a recorder)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.session.spin_once(0.05)
            if (
                self.node.count_publishers("platform/pose")
                and self.node.count_publishers("joint_states")
                and self.node.count_subscribers("platform/odom") >= 1
                and self.node.count_subscribers("platform/pose") >= pose_subscribers
            ):
                # Each side's discovery of the other completes on its own: this monitor has matched
                # the simulator once a state has come (the lockstep simulator re-sends the state of t = 0).
                return self.session.spin_until(lambda: bool(self.recording.pose_ns), deadline - time.monotonic())
        return False

    def spin_until(self, sim_seconds: float, timeout: float) -> None:
        self.session.spin_until(
            lambda: self.recording.pose_ns and self.recording.pose_ns[-1] >= sim_seconds * 1e9, timeout
        )

    def wait_for_viewer(self, sim_seconds: float, interval: float, stall: float = 10.0) -> bool:
        """Wait until rerun_viz has logged the states up to sim_seconds (it logs one every interval s
        of simulation time, and may lag the lockstep loop by seconds of wall time): True when it
        has, False when its logged stamp has not moved for stall s."""
        target = round((sim_seconds - interval) * 1e9)
        last, moved = self.viewer_logged_ns, time.monotonic()
        while time.monotonic() - moved < stall:
            self.session.spin_once(0.05)
            if self.viewer_logged_ns is not None and self.viewer_logged_ns >= target:
                return True
            if self.viewer_logged_ns != last:
                last, moved = self.viewer_logged_ns, time.monotonic()
        return False

    def wall_seconds(self) -> float:
        """Wall time from the first state after the start of the motion to the last one."""
        moving = [w for w, t in zip(self.walls, self.recording.pose_ns) if t > 0]
        return moving[-1] - moving[0] if len(moving) > 1 else 0.0

    def close(self) -> None:
        self.session.close()


@dataclass
class RunResult:
    label: str
    times: np.ndarray  # s of simulation time (relative to the trajectory start)
    position_error: np.ndarray  # m
    orientation_error: np.ndarray  # rad
    force_times: np.ndarray
    forces: np.ndarray  # (N, 6) N, applied over the step that ends at force_times
    offline_forces: np.ndarray  # (N, 6) N, eq. (22) at the desired state at the step's start
    speed: float  # simulated seconds per wall second
    exit_codes: list  # of the processes the run started, in the order of logs
    logs: list = field(default_factory=list)  # Path of each process's log

    def failures(self, tail_lines: int = 40) -> str:
        """The end of the log of every process that did not exit 0 (empty when all did)."""
        parts = []
        for code, log in zip(self.exit_codes, self.logs):
            if code != 0:
                lines = log.read_text(errors="replace").splitlines()[-tail_lines:] if log.exists() else []
                parts.append(f"--- {log.name} (exit code {code}), last {len(lines)} lines:\n" + "\n".join(lines))
        return "\n".join(parts)


def run_closed_loop(
    platform: Platform,
    out: Path,
    kp: float,
    kd: float,
    label: str,
    tag: str,
    hold_after: float = 0.2,
    domain_id: int | None = None,
    rrd: Path | None = None,
    bag: Path | None = None,
    say: Callable = quiet,
) -> RunResult:
    """One lockstep run of the Section IV example over DDS; with rrd, rerun_viz records it to that
    file, with bag, `stewart-ros bag record` records every topic of the contract to that folder.
    say(line) reports each stage."""
    from stewart_ros.ros.bag_recorder import progress_marks_ns
    from stewart_ros.ros.conversions import quaternion_xyzw_to_matrix

    out.mkdir(parents=True, exist_ok=True)
    env = ros_environment(out / "ros_log", domain_id)
    trajectory = PaperSectionIV(platform.home_position)
    duration = trajectory.duration + hold_after
    processes, logs = [], []

    def launch(name: str, command: list[str] | dict) -> Path:
        logs.append(out / f"{tag}_{name}.log")
        if isinstance(command, dict):  # a node's parameters
            processes.append(start_node(name, command, logs[-1], env))
        else:
            processes.append(start_process(command, logs[-1], env))
        return logs[-1]

    watcher = Monitor(env)
    say(
        f"{label}: starting the nodes"
        + (", rerun_viz" if rrd is not None else "")
        + (" and a bag recorder" if bag is not None else "")
    )
    try:
        launch("inverse_dynamics", {"trigger": "state", "kp": float(kp), "kd": float(kd), "wait_for_trajectory": True})
        launch("simulator", {"mode": "lockstep", "control_period": CONTROL_PERIOD, "physics_step": CONTROL_PERIOD})
        if rrd is not None:
            # The lockstep loop runs faster than rerun_viz logs, and on a loaded machine rerun_viz falls
            # behind by more than its default queue (1 s of states): queues for the whole run, so that
            # nothing of it is dropped however far behind the logging is.
            queue = round(2 * duration / CONTROL_PERIOD)
            launch("rerun_viz", {"output": "save", "rrd_path": str(rrd), "max_rate": VIEWER_RATE, "queue_depth": queue})
        if bag is not None:
            recorder_log = launch(
                "bag_record",
                [sys.executable, "-m", "stewart_ros.apps.cli", "bag", "record", "-o", str(bag), "--use-sim-time"],
            )
        # platform/pose: this monitor and the recorder (rerun_viz takes the simulator's viewer stream).
        subscribers = 1 + (bag is not None)
        if not watcher.wait_for_publishers(timeout=60.0, pose_subscribers=subscribers):
            raise RuntimeError(f"the simulator did not come up; see the logs in {out}")
        # Discovery is not simultaneous on both sides: a subscriber in the graph may not have matched the
        # simulator yet, and would miss the start of the run. The lockstep simulator re-sends its state
        # at t = 0 until the trajectory comes; once rerun_viz has logged it and the recorder has it, both
        # are matched.
        if rrd is not None and not watcher.wait_for_viewer(
            1.0 / VIEWER_RATE, 1.0 / VIEWER_RATE, stall=RECORDER_MATCH_TIMEOUT
        ):
            say(f"{label}: warning: rerun_viz has not logged the state at t = 0")
        # The desired motion comes from the inverse-dynamics node from the first step on, on its own
        # viewer stream (stewart_ros.ros.viewer_stream), and the commands the simulator applied on the
        # simulator's: rerun_viz logs them from t = 0 once both ends of each topic have matched. The
        # 1 kHz commands and desired motion have the simulator (leg_forces) and the recorder.
        streamed = {
            "viewer/platform/desired_pose": "inverse_dynamics",
            "viewer/platform/desired_twist": "inverse_dynamics",
            "viewer/leg_force_commands": "simulator",
        }
        listeners = {
            f"subscribers {topic}": n
            for topic, n in (
                ("leg_forces", 1 + (bag is not None)),
                ("platform/desired_pose", bag is not None),
                ("platform/desired_twist", bag is not None),
                ("viewer/platform/desired_pose", 1),
                ("viewer/platform/desired_twist", 1),
            )
            if n
        }
        if rrd is not None and not watcher.wait_for_matches(
            {
                "rerun_viz: logging": {f"publishers {topic}": 1 for topic in streamed},
                "inverse_dynamics: controller": listeners,
            },
            RECORDER_MATCH_TIMEOUT,
        ):
            say(f"{label}: warning: rerun_viz has not matched the inverse-dynamics node's and the simulator's topics")
        if bag is not None and not all(
            _wait_for_text(recorder_log, f"first message on {topic}", RECORDER_MATCH_TIMEOUT)
            for topic in ("/platform/pose", "/joint_states")
        ):
            say(f"{label}: warning: the bag recorder has not received the state at t = 0")
        # The inverse-dynamics node holds the lockstep simulation at t = 0 until the trajectory arrives.
        say(f"{label}: nodes up; publishing the trajectory, running {duration:.1f} s of simulated time")
        launch("trajectory_publisher", {"trajectory": "section4"})
        watcher.spin_until(duration, timeout=300.0)
        recording, wall = watcher.recording, watcher.wall_seconds()
        last = recording.pose_ns[-1] * 1e-9 if recording.pose_ns else 0.0
        say(f"{label}: reached t = {last:.3f} s in {wall:.1f} s of wall time")
        if rrd is not None:
            # Its recording would end where it got to: the loop runs faster than it logs.
            logged = watcher.wait_for_viewer(duration, 1.0 / VIEWER_RATE)
            at = (watcher.viewer_logged_ns or 0) * 1e-9
            say(f"{label}: rerun_viz logged up to t = {at:.3f} s" + ("" if logged else ", and stopped there"))
        if bag is not None and not _wait_for_text(
            recorder_log, "first message on /platform/trajectory", RECORDER_MATCH_TIMEOUT
        ):
            # The trajectory publisher's transient-local writer reaches the recorder once discovery
            # between the two completes: seconds on a loaded machine, maybe after the run ended.
            say(f"{label}: warning: the bag recorder has not received the trajectory")
        # The recorder can lag the run (it takes every 1 kHz topic); the loop goes on holding, so
        # it is stopped once it has recorded past the run's end.
        mark = next(m for m in progress_marks_ns() if m > duration * 1e9) * 1e-9
        if bag is not None and not _wait_for_text(
            recorder_log, f"recorded {mark:g} s of simulation time", RECORDER_MATCH_TIMEOUT
        ):
            say(f"{label}: warning: the bag recorder has not recorded up to t = {mark:g} s")
        say(f"{label}: stopping the nodes")
    finally:
        codes = stop_processes(processes)
        watcher.close()
    say(f"{label}: nodes stopped, exit codes {codes}")
    t_ns = np.array(recording.pose_ns)
    if t_ns.size < 10:
        raise RuntimeError(f"the closed loop did not run (got {t_ns.size} states); see the logs in {out}")
    keep = (t_ns <= duration * 1e9) & (np.r_[True, np.diff(t_ns) > 0])  # re-sent states once
    times = t_ns[keep] * 1e-9
    desired = trajectory(times)
    rotations = np.array([quaternion_xyzw_to_matrix(q) for q in np.array(recording.quaternions)[keep]])
    position_error = np.linalg.norm(np.array(recording.positions)[keep] - desired.position, axis=1)
    orientation_error = rotation_angle_between(desired.rotation, rotations)
    f_ns = np.array(recording.effort_ns)
    f_keep = (f_ns > 0) & (f_ns <= duration * 1e9) & (np.r_[True, np.diff(f_ns) > 0])
    force_times = f_ns[f_keep] * 1e-9
    forces = np.array(recording.efforts)[f_keep]
    offline = inverse_dynamics(platform, *trajectory(force_times - 1e-3))
    speed = (times[-1] - times[0]) / wall if wall > 0 else float("nan")
    return RunResult(label, times, position_error, orientation_error, force_times, forces, offline, speed, codes, logs)


def _wait_for_text(path: Path, text: str, timeout: float) -> bool:
    """Whether text appears in a child's log within timeout s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return True
        time.sleep(0.05)
    return False


def summary(results: list[RunResult]) -> str:
    lines = [
        "Paper Section IV over ROS 2: simulator, inverse_dynamics and trajectory_publisher as separate "
        "processes, lockstep, control period 1 ms"
    ]
    lines.append(f"  {'run':34s} {'max position error':>20s} {'max orientation error':>23s} {'speed':>8s}  exit codes")
    for r in results:
        lines.append(
            f"  {r.label:34s} {r.position_error.max() * 1e3:17.3e} mm {np.degrees(r.orientation_error.max()):19.3e} deg"
            f" {r.speed:6.2f}x  {r.exit_codes}"
        )
    for r in results:
        lines.append(
            f"{r.label}: leg forces applied (N) and difference to the offline inverse dynamics of the desired motion"
        )
        lines.append("  leg      min       max   max |tau - tau_offline|")
        for leg in range(6):
            f = r.forces[:, leg]
            lines.append(
                f"  {leg + 1:3d} {f.min():8.4f}  {f.max():8.4f}   {np.abs(f - r.offline_forces[:, leg]).max():12.3e}"
            )
        if "feed-forward" in r.label:
            marks = [0.25, 0.5, 0.75, 1.0, r.times[-1]]
            growth = ", ".join(
                f"{t:.2f} s: {np.interp(t, r.times, r.position_error) * 1e3:.3g} mm / "
                f"{np.degrees(np.interp(t, r.times, r.orientation_error)):.3g} deg"
                for t in marks
            )
            lines.append(f"  error growth without feedback: {growth}")
    return "\n".join(lines)


@dataclass
class DemoFiles:
    bag: Path | None = None
    rrd: Path | None = None
    screenshot: Path | None = None
    viewer_state: dict | None = None  # what the web viewer reported when the screenshot was taken
    overview: Path | None = None
    problems: list = field(default_factory=list)  # what went wrong: the demo exits 1
    notes: list = field(default_factory=list)  # what is missing for a reason that is not a failure


def run_demo(
    platform: Platform,
    out: Path,
    kp: float,
    kd: float,
    feedforward: bool = True,
    record: bool = True,
    say: Callable = quiet,
) -> tuple[list[RunResult], DemoFiles]:
    """The feedback run (recorded to a bag and an .rrd, with a screenshot of the web viewer and an
    overview figure), then the feed-forward run. say(line) reports each stage."""
    files = DemoFiles()
    live = out / ".section4.live.rrd"  # as rerun_viz logs it, state by state
    if record:
        files.bag, files.rrd = out / "section4_bag", out / "section4.rrd"
        shutil.rmtree(files.bag, ignore_errors=True)
        for path in (files.rrd, live):
            path.unlink(missing_ok=True)
    label = f"computed torque kp={kp:g} kd={kd:g}"
    results = [
        run_closed_loop(platform, out, kp, kd, label, "feedback", rrd=live if record else None, bag=files.bag, say=say)
    ]
    if record:
        _finish_recording(files, live, out, label, say)
    if feedforward:
        results.append(
            run_closed_loop(platform, out, 0.0, 0.0, "feed-forward only (kp = kd = 0)", "feedforward", say=say)
        )
    return results, files


def _finish_recording(files: DemoFiles, live: Path, out: Path, label: str, say: Callable) -> None:
    """Compact the .rrd, screenshot it in the web viewer, and plot the overview of the run's bag."""
    from stewart_ros.bags.reporting import overview
    from stewart_ros.bags.store import BagError
    from stewart_ros.viz.recording import optimize_rrd
    from stewart_ros.viz.screenshot import BrowserMissing, ScreenshotError, screenshot_rrd

    try:
        optimize_rrd(live, files.rrd)
        say(f"Rerun recording compacted: {live.stat().st_size / 1e6:.1f} MB -> {files.rrd.stat().st_size / 1e6:.1f} MB")
        live.unlink()
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as error:
        files.problems.append(f"the Rerun recording is not compacted: {error}")
        if live.exists():
            live.replace(files.rrd)
    try:
        say("screenshot: opening the recording in the web viewer (headless Chromium)")
        shot = screenshot_rrd(files.rrd, out / "section4_rerun.png")
        files.screenshot, files.viewer_state = shot.path, shot.state
        say(f"screenshot taken: {files.screenshot}")
    except BrowserMissing as error:  # an install without the browser tooling: the run is fine
        files.notes.append(f"no screenshot: {error}")
    except (ScreenshotError, OSError, subprocess.TimeoutExpired) as error:
        files.problems.append(f"no screenshot: {error}")
    try:
        files.overview = overview(
            files.bag,
            out / "section4_overview.png",
            f"stewart-ros demo: the paper's Sec. IV example over ROS 2 ({label}, lockstep 1 ms)",
        )
        say(f"overview figure written: {files.overview}")
    except (BagError, OSError) as error:
        files.problems.append(f"no overview figure: {error}")


def files_text(files: DemoFiles) -> str:
    lines = []
    if files.bag is not None:
        lines.append(
            f"bag (MCAP, ROS 2 Jazzy): {files.bag}/   play: stewart-ros bag play {files.bag} --clock"
            f"   report: stewart-ros bag report {files.bag}"
        )
    if files.rrd is not None:
        lines.append(f"Rerun recording: {files.rrd}   open: .venv/bin/rerun {files.rrd}")
    if files.screenshot is not None:
        lines.append(f"screenshot of the Rerun web viewer: {files.screenshot}")
    if files.overview is not None:
        lines.append(f"overview of the run (pose, tracking error, leg forces): {files.overview}")
    lines += files.notes + files.problems
    return "\n".join(lines)
