"""Soak test of the realtime closed loop (issue 5, "Reliability"): prints figures, asserts nothing.

    .venv/bin/python bench/soak.py [--minutes 10] [--quick] [--domain 61] [--trigger state|timer]
    .venv/bin/python bench/soak.py --viewer [--minutes 10] [--quick] [--domain 61]

``--viewer``: the live view beside the loop (issue 24). simulator, inverse_dynamics and rerun_viz
(output save) on their defaults, realtime, holding home, and a 1 kHz platform/pose observer in a
separate Python process, as a user's monitor would be (this script with --observe, recording every
pose it gets). Every 60 s (15 s with --quick) this process sends the paper's Section IV motion out
and back (1 s up 30 mm and 10 deg about x, 1 s held, 1 s back), stamped to start 1 s of simulation
time later; its tracking is the observer's poses against the model's motion at their stamps. Per
period: the real-time factor, the CPU of each process (and rerun_viz's beside the simulator's), the
RSS of each, what rerun_viz logged and missed. At the end: the same over the run against the
targets (rerun_viz CPU <= 0.25x the simulator's; no state missed, read back from the .rrd: a state
every 10 ms of simulation time from its first to its last; rerun_viz RSS growth <= 5 MB from
minute 1 on, the others flat; no "falls behind" ERROR; RTF 1.00 +- 0.01; tracking within 0.5 mm
and 0.1 deg), with the date and the load.

The loop: the simulator in realtime mode (physics 1 kHz, states and /clock 1 kHz) and inverse_dynamics
with ``trigger: state`` (one command per state; ``--trigger timer``: a 1 kHz timer on ``use_sim_time``,
which costs rclpy a /clock message and a timer callback per command and is measured for comparison),
each its own process over DDS; this process
re-publishes the paper's Section III sinusoid (z +- 5 mm at 1 Hz, 1 s) every 3 s, so the controller
keeps taking new trajectories and the platform keeps moving. Measured, after a warm-up:

* memory: RSS of each process (simulator, inverse_dynamics, this monitor) every 10 s (psutil):
  first, last, max and the growth (target <= 5 MB over the run);
* per period (a minute; 15 s with --quick): the real-time factor (simulated over wall time between
  two statuses of the simulator), the per-second RTFs it measured, the simulated time lost (what the
  physics loop dropped while more than 50 ms behind), the controller's timer deadlines kept
  (commands published per simulated second, of 1000), stale-command episodes (the simulator reports
  each at once), the largest tracking error the controller reported, CPU of each process;
* latency, 2 s out of every 10 s, in simulation time: from the controller's clock when it computed a
  command (the stamp of the desired pose it publishes right after it) to the first joint_states whose
  effort is that command, p50 and p99; and the share of commands that a newer one replaced before
  any physics step applied them.

ROS_DOMAIN_ID --domain (61), discovery on localhost, node logs under out/soak/.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from stewart_ros.processes import start_node, stop_processes
from stewart_ros.ros.session import Session

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "soak"
SIM_STATUS = "simulator: state"
ID_STATUS = "inverse_dynamics: controller"
SAMPLE_PERIOD = 10.0  # s between RSS samples and between latency windows
LATENCY_WINDOW = 2.0  # s
TRAJECTORY_PERIOD = 3.0  # s between re-published trajectories
RSS_TARGET_MB = 5.0


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


class Monitor(Session):
    """rclpy in this process: /diagnostics always, leg_forces + joint_states in latency windows."""

    def __init__(self, env: dict):
        from diagnostic_msgs.msg import DiagnosticArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from stewart_ros.ros.topics import TRAJECTORY_QOS

        super().__init__("soak_monitor", environment=env)
        self.statuses: dict[str, list[tuple[float, float, dict]]] = {SIM_STATUS: [], ID_STATUS: []}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        self.trajectory_publisher = self.node.create_publisher(
            MultiDOFJointTrajectory, "platform/trajectory", TRAJECTORY_QOS
        )
        self.window_subscriptions = []
        self.commands: list[tuple[float, tuple]] = []
        self.applied: list[tuple[float, tuple]] = []

    def _on_diagnostics(self, message) -> None:
        received = time.monotonic()
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        for status in message.status:
            if status.name in self.statuses:
                values = {kv.key: kv.value for kv in status.values}
                level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                values["_level"], values["_message"] = level, status.message
                self.statuses[status.name].append((stamp, received, values))

    def latest(self, name: str) -> dict | None:
        entries = self.statuses[name]
        return entries[-1][2] if entries else None

    def open_latency_window(self) -> None:
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from stewart_ros.ros.stamps import stamp_to_ns
        from stewart_ros.ros.topics import COMMAND_QOS, STATE_QOS

        self.commands, self.applied, self.desired = [], [], []
        self.window_subscriptions = [
            self.node.create_subscription(
                Float64MultiArray,
                "leg_forces",
                lambda m: self.commands.append((time.perf_counter(), tuple(m.data))),
                COMMAND_QOS,
            ),
            self.node.create_subscription(
                PoseStamped,
                "platform/desired_pose",
                lambda m: self.desired.append((time.perf_counter(), stamp_to_ns(m.header.stamp))),
                STATE_QOS,
            ),
            self.node.create_subscription(
                JointState,
                "joint_states",
                lambda m: self.applied.append((stamp_to_ns(m.header.stamp), tuple(m.effort))),
                STATE_QOS,
            ),
        ]

    def close_latency_window(self) -> dict:
        """Latency in simulation time from the controller's clock when it computed a command (the
        stamp of the desired pose it publishes with it, right after the command) to the first state
        whose applied force is that command. A command is paired with a desired pose only when that
        one arrived within 0.2 ms of it and no other within 0.5 ms (a burst here is ambiguous)."""
        for subscription in self.window_subscriptions:
            self.node.destroy_subscription(subscription)
        self.window_subscriptions = []
        commands, applied, desired = self.commands, self.applied, self.desired
        first_applied: dict[tuple, int] = {}
        for stamp, effort in applied:
            first_applied.setdefault(effort, stamp)
        arrivals = np.array([a for a, _ in desired])
        latencies, superseded, paired, unpaired = [], 0, 0, 0
        horizon = applied[-1][0] if applied else 0
        for arrival, value in commands[5:]:  # the window's first: perhaps applied before it opened
            stamp = first_applied.get(value)
            if arrivals.size:
                k = int(np.searchsorted(arrivals, arrival))
                near = [j for j in (k - 1, k, k + 1) if 0 <= j < arrivals.size]
                gaps = sorted((abs(arrivals[j] - arrival), j) for j in near)
            else:
                gaps = []
            if stamp is None:
                superseded += 1
                continue
            if gaps and gaps[0][0] < 0.2e-3 and (len(gaps) < 2 or gaps[1][0] > 0.5e-3):
                computed = desired[gaps[0][1]][1]
                if stamp >= computed and stamp <= horizon:
                    latencies.append((stamp - computed) * 1e-6)
                    paired += 1
                    continue
            unpaired += 1
        counted = superseded + paired + unpaired
        return dict(
            latencies=np.array(latencies),
            superseded=superseded / counted if counted else float("nan"),
            paired=paired,
            commands=len(commands),
            states=len(applied),
        )

    def publish_trajectory(self, message) -> None:
        self.trajectory_publisher.publish(message)


def section3_message():
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.trajectories import PaperSinusoid
    from stewart_ros.ros.conversions import trajectory_message

    trajectory = PaperSinusoid(paper_platform().home_position)
    times = np.arange(1001) * 1e-3
    return trajectory_message(np.round(times * 1e9).astype(np.int64), trajectory(times))  # zero stamp: on receipt


def rss_mb(process) -> float:
    try:
        return process.memory_info().rss / 2**20
    except Exception:
        return float("nan")


def cpu_seconds(process) -> float:
    try:
        times = process.cpu_times()
        return times.user + times.system
    except Exception:
        return float("nan")


def period_figures(monitor: Monitor, start: float, end: float) -> dict:
    """Figures of one period from the statuses received within [start, end] (monotonic)."""
    sim = [e for e in monitor.statuses[SIM_STATUS] if start <= e[1] <= end]
    ctl = [e for e in monitor.statuses[ID_STATUS] if start <= e[1] <= end]
    out = dict(
        rtf=float("nan"),
        rtf_min=float("nan"),
        rtf_max=float("nan"),
        lost_ms=float("nan"),
        commands_per_sim_s=float("nan"),
        stale_episodes=0,
        error_mm=float("nan"),
        faults=0,
    )
    if len(sim) >= 2:
        wall = sim[-1][0] - sim[0][0]
        simulated = float(sim[-1][2]["sim_time"]) - float(sim[0][2]["sim_time"])
        out["rtf"] = simulated / wall if wall > 0 else float("nan")
        out["lost_ms"] = (wall - simulated) * 1e3
        # The per-second RTF is measured over a full second only at the periodic statuses.
        periodic = [
            float(e[2]["real_time_factor"]) for e in sim[1:] if e[2]["_level"] == 0 or "stale" not in e[2]["_message"]
        ]
        if periodic:
            out["rtf_min"], out["rtf_max"] = min(periodic), max(periodic)
        stale = [e[2]["stale_commands"] == "True" for e in sim]
        out["stale_episodes"] = sum(1 for a, b in zip(stale, stale[1:]) if b and not a)
        out["faults"] = sum(1 for e in sim if e[2]["_level"] == 2)
    if len(ctl) >= 2 and len(sim) >= 2:
        commands = int(ctl[-1][2]["commands_published"]) - int(ctl[0][2]["commands_published"])
        # The controller's statuses are stamped with simulation time (use_sim_time).
        simulated = ctl[-1][0] - ctl[0][0]
        out["commands_per_sim_s"] = commands / simulated if simulated > 0 else float("nan")
    if ctl:
        out["error_mm"] = max(float(e[2]["position_error_mm"]) for e in ctl)
    return out


def print_period(f: dict) -> None:
    cpu = f["cpu"]
    print(
        f"{f['t0']:3.0f}-{f['t1']:3.0f}s {f['rtf']:7.4f} {f['rtf_min']:7.3f}..{f['rtf_max']:5.3f} "
        f"{f['lost_ms']:8.1f} {f['commands_per_sim_s']:9.1f} {f['stale_episodes']:5d} {f['error_mm']:7.3f} "
        f"{f['p50']:8.3f} {f['p99']:8.3f} {f['replaced'] * 100:7.1f}%  "
        f"{f['rss']['simulator']:6.1f}/{f['rss']['inverse_dynamics']:5.1f}/{f['rss']['monitor']:5.1f}  "
        f"{cpu['simulator']:5.0f}/{cpu['inverse_dynamics']:4.0f}/{cpu['monitor']:4.0f}"
        + (f"  FAULTS {f['faults']}" if f["faults"] else ""),
        flush=True,
    )


OBSERVED = np.dtype([("stamp", "<i8"), ("position", "<f8", 3), ("quaternion", "<f8", 4)])


def observe(path: Path) -> None:
    """--observe: a user's 1 kHz monitor of platform/pose (rclpy's defaults: typed messages, the
    SingleThreadedExecutor), writing every pose it gets to path (OBSERVED records) until SIGINT."""
    import signal

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import ExternalShutdownException

    from stewart_ros.ros.topics import STATE_QOS

    rclpy.init()
    node = rclpy.create_node("pose_observer")
    out = open(path, "wb")

    def on_pose(message) -> None:
        record = np.zeros(1, OBSERVED)
        record["stamp"] = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        p, q = message.pose.position, message.pose.orientation
        record["position"], record["quaternion"] = (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)
        out.write(record.tobytes())

    node.create_subscription(PoseStamped, "platform/pose", on_pose, STATE_QOS)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        out.close()
        node.destroy_node()
        rclpy.try_shutdown()


SECTION4_EVERY_S = 60.0  # s of wall time between two Section IV motions (15 with --quick)
MOTION_LEAD_NS = 1_000_000_000  # a motion starts this long (simulation time) after it is sent


def section4_out_and_back(home: np.ndarray):
    """The Section IV motion up (1 s), held (1 s) and back (1 s): t (s) -> TrajectorySample, from the
    model (stewart_ros.model.trajectories.PaperSectionIV), the oracle of the tracking figures too."""
    from stewart_ros.model.trajectories import PaperSectionIV, TrajectorySample

    up = PaperSectionIV(home)

    def sample(t) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        back = t > 2.0
        s = up(np.where(back, 3.0 - t, np.minimum(t, 1.0)))
        sign = np.where(back, -1.0, np.where(t <= 1.0, 1.0, 0.0))[..., None]
        moving = (t <= 1.0) | back  # held: no velocity, no acceleration
        return TrajectorySample(
            s.position,
            s.rotation,
            s.velocity * sign,
            s.angular_velocity * sign,
            s.acceleration * moving[..., None],
            s.angular_acceleration * moving[..., None],
        )

    return sample, 3.0


def rrd_states(rrd: Path) -> np.ndarray:
    """The stamps (ns) of the states in rerun_viz's .rrd (its /world/platform transforms), read back
    with Rerun's reader."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    stamps = []
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path == "/world/platform" and not chunk.is_static:
            stamps += chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist()
    return np.unique(np.array(stamps, dtype=np.int64))


def tracking(observed: np.ndarray, motions: list[int], sample, duration: float) -> list[tuple[float, float, int]]:
    """Per motion started at stamp t0 (ns): (max position error mm, max orientation error deg, poses
    compared) of the observed poses within [t0, t0 + duration + 0.2 s] against the model's motion."""
    from stewart_ros.model.rotations import quaternion_to_matrix, rotation_angle_between

    results = []
    for t0 in motions:
        inside = observed[(observed["stamp"] >= t0) & (observed["stamp"] <= t0 + round((duration + 0.2) * 1e9))]
        if not inside.size:
            results.append((float("nan"), float("nan"), 0))
            continue
        desired = sample((inside["stamp"] - t0) * 1e-9)
        xyzw = inside["quaternion"]
        rotations = quaternion_to_matrix(xyzw[:, [3, 0, 1, 2]] / np.linalg.norm(xyzw, axis=1, keepdims=True))
        position = np.linalg.norm(inside["position"] - desired.position, axis=1).max() * 1e3
        angle = np.degrees(rotation_angle_between(desired.rotation, rotations)).max()
        results.append((float(position), float(angle), int(inside.size)))
    return results


def viewer_soak(args) -> None:
    """--viewer: see the module's docstring."""
    import datetime

    import psutil
    from builtin_interfaces.msg import Time

    from stewart_ros.model.platform import paper_platform
    from stewart_ros.processes import start_process
    from stewart_ros.ros.conversions import ns_to_stamp, trajectory_message

    minutes = 1.0 if args.quick else args.minutes
    period = 15.0 if args.quick else 60.0
    every = 15.0 if args.quick else SECTION4_EVERY_S
    out = OUT / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    (out / "ros_log").mkdir(exist_ok=True)
    rrd, observed_path = out / "viewer.rrd", out / "observed_poses.bin"
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(out / "ros_log"),
        PYTHONUNBUFFERED="1",
    )
    print(
        f"soak --viewer: {minutes:g} min, {datetime.datetime.now():%Y-%m-%d %H:%M}, Python {sys.version.split()[0]}, "
        f"domain {args.domain}, logs in {out.relative_to(REPO)} ({load()})",
        flush=True,
    )
    sample, duration = section4_out_and_back(paper_platform().home_position)
    times = np.arange(round(duration * 1000) + 1) * 1_000_000
    # Built once, before the clock starts: its 3001 points take ~0.4 s (more the first time, which
    # imports scipy), which would come out of each motion's MOTION_LEAD_NS; each send sets the stamp.
    motion = trajectory_message(times, sample(times * 1e-9))
    monitor = Monitor(env)
    viz_status = "rerun_viz: logging"
    monitor.statuses[viz_status] = []
    names = ["simulator", "inverse_dynamics", "rerun_viz", "observer"]
    processes = []
    try:
        processes.append(start_node("simulator", {}, out / "simulator.log", env))
        processes.append(start_node("inverse_dynamics", {}, out / "inverse_dynamics.log", env))
        processes.append(start_node("rerun_viz", {"output": "save", "rrd_path": str(rrd)}, out / "rerun_viz.log", env))
        processes.append(
            start_process([sys.executable, __file__, "--observe", str(observed_path)], out / "observer.log", env)
        )

        def running() -> bool:
            viz, ctl = monitor.latest(viz_status), monitor.latest(ID_STATUS)
            return (
                viz is not None
                and viz.get("source_desired") == "viewer"
                and viz.get("last_logged_stamp") != "none"
                and ctl is not None
                and int(ctl["commands_published"]) > 0
                and monitor.trajectory_publisher.get_subscription_count() > 0
            )

        if not monitor.spin_until(running, 120.0):
            raise SystemExit(f"the loop did not start; see {out}")
        monitor.spin_for(5.0)  # warm-up
        watched = {name: psutil.Process(p.pid) for name, p in zip(names, processes)}
        rss = {name: [] for name in watched}
        rss_times: list[float] = []
        motions: list[int] = []
        start = time.monotonic()
        end = start + minutes * 60.0
        next_sample, next_motion, period_start = start, start + 5.0, start
        cpu0 = {name: cpu_seconds(p) for name, p in watched.items()}
        cpu_start = dict(cpu0)
        periods = []
        print(
            f"{'period':>8s} {'RTF':>7s} {'RTF/s min..max':>15s} {'CPU % sim/id/viz/obs':>22s} {'viz/sim':>7s} "
            f"{'RSS MB sim/id/viz':>19s} {'logged':>7s} {'missed':>6s}"
        )
        while time.monotonic() < end:
            now = time.monotonic()
            for process, name in zip(processes, names):
                if process.poll() is not None:
                    raise SystemExit(f"{name} exited with {process.returncode} after {now - start:.0f} s; see {out}")
            if now >= next_motion:
                sim = monitor.statuses[SIM_STATUS][-1]
                sim_now = float(sim[2]["sim_time"]) + (time.monotonic() - sim[1])  # realtime: it runs on
                t0 = round(sim_now * 1e9) // 1_000_000 * 1_000_000 + MOTION_LEAD_NS
                motion.header.stamp = ns_to_stamp(t0, Time)
                monitor.publish_trajectory(motion)
                motions.append(t0)
                next_motion += every
            if now >= next_sample:
                rss_times.append(now - start)
                for name, process in watched.items():
                    rss[name].append(rss_mb(process))
                next_sample += SAMPLE_PERIOD
            if now >= period_start + period or (now >= end - 0.05 and now - period_start >= 1.0):
                period_end = min(now, end)
                figures = period_figures(monitor, period_start, period_end)
                cpu = {n: (cpu_seconds(p) - cpu0[n]) / (period_end - period_start) * 100 for n, p in watched.items()}
                cpu0 = {n: cpu_seconds(p) for n, p in watched.items()}
                viz = monitor.latest(viz_status) or {}
                periods.append(dict(figures, cpu=cpu))
                print(
                    f"{period_start - start:3.0f}-{period_end - start:3.0f}s {figures['rtf']:7.4f} "
                    f"{figures['rtf_min']:7.3f}..{figures['rtf_max']:5.3f} "
                    f"{cpu['simulator']:5.1f}/{cpu['inverse_dynamics']:4.1f}/{cpu['rerun_viz']:4.1f}/{cpu['observer']:4.1f} "
                    f"{cpu['rerun_viz'] / max(cpu['simulator'], 1e-9):7.3f} "
                    f"{rss['simulator'][-1]:6.1f}/{rss['inverse_dynamics'][-1]:5.1f}/{rss['rerun_viz'][-1]:5.1f} "
                    f"{viz.get('states_logged', '?'):>7s} {viz.get('messages_missed', '?'):>6s}",
                    flush=True,
                )
                period_start = period_end
                continue
            monitor.spin_for(min(0.1, max(min(next_sample, next_motion, period_start + period, end) - now, 0.0)))
        elapsed = time.monotonic() - start
        cpu_total = {n: (cpu_seconds(p) - cpu_start[n]) / elapsed * 100 for n, p in watched.items()}
        rss_times.append(elapsed)
        for name, process in watched.items():
            rss[name].append(rss_mb(process))
        monitor.spin_for(2.0)  # the last motion's end, and rerun_viz's status after it
        viz = monitor.latest(viz_status) or {}
    finally:
        # rerun_viz first, while the others still run: it takes what is queued and closes the file.
        codes = stop_processes(processes[2:3]) + stop_processes(processes[:2] + processes[3:])
        monitor.close()
    codes = dict(zip(["rerun_viz", "simulator", "inverse_dynamics", "observer"], codes))
    print(
        f"\nafter {elapsed / 60:.1f} min ({datetime.datetime.now():%Y-%m-%d %H:%M}, {load()}; the machine is shared: "
        f"other processes' load is in it); exit codes on SIGINT {codes}"
    )
    ratio = cpu_total["rerun_viz"] / cpu_total["simulator"]
    print(
        f"CPU over the run, % of a core: simulator {cpu_total['simulator']:.1f}, inverse_dynamics "
        f"{cpu_total['inverse_dynamics']:.1f}, rerun_viz {cpu_total['rerun_viz']:.1f}, observer {cpu_total['observer']:.1f}; "
        f"rerun_viz / simulator = {ratio:.3f} (target <= 0.25: {'met' if ratio <= 0.25 else 'NOT MET'})"
    )
    stamps = rrd_states(rrd)
    gaps = np.diff(stamps)
    slots = (stamps[-1] - stamps[0]) // 10_000_000 + 1 if stamps.size else 0
    print(
        f"rerun_viz: {viz.get('states_logged')} states logged, {viz.get('messages_received')} messages received, "
        f"{viz.get('messages_missed')} missed, {viz.get('messages_ignored')} ignored (its diagnostics); the .rrd "
        f"({rrd.stat().st_size / 2**20:.1f} MB) holds {stamps.size} states from {stamps[0] * 1e-9:.3f} to "
        f"{stamps[-1] * 1e-9:.3f} s: {slots - stamps.size} of the {slots} 10 ms slots between without one, largest "
        f"gap {gaps.max() * 1e-6:.1f} ms (target: none missed, gap 10 ms: "
        f"{'met' if slots == stamps.size and gaps.max() == 10_000_000 and viz.get('messages_missed') == '0' else 'NOT MET'})"
    )
    times_min = np.array(rss_times) / 60.0
    later = times_min >= 1.0
    print(f"memory (RSS, every {SAMPLE_PERIOD:g} s, {len(rss_times)} samples), from minute 1 to the end:")
    for name, values in rss.items():
        v = np.array(values)
        growth = v[-1] - v[later][0] if later.any() else float("nan")
        slope = np.polyfit(times_min[later], v[later], 1)[0] if later.sum() >= 3 else float("nan")
        verdict = f" (target <= 5 MB: {'met' if growth <= 5.0 else 'NOT MET'})" if name == "rerun_viz" else ""
        print(
            f"  {name:17s} first {v[0]:7.1f} MB, at minute 1 {v[later][0] if later.any() else float('nan'):7.1f}, "
            f"last {v[-1]:7.1f}, max {v.max():7.1f}; growth {growth:+6.2f} MB (trend {slope:+.3f} MB/min){verdict}"
        )
    behind = (out / "inverse_dynamics.log").read_text(errors="replace").count("falls behind")
    print(f'inverse_dynamics "falls behind" ERRORs: {behind} (target 0: {"met" if behind == 0 else "NOT MET"})')
    rtfs = [p["rtf"] for p in periods if np.isfinite(p["rtf"])]
    if rtfs:
        print(
            f"real-time factor per period: min {min(rtfs):.4f}, max {max(rtfs):.4f} (target 1.00 +- 0.01: "
            f"{'met' if min(rtfs) >= 0.99 and max(rtfs) <= 1.01 else 'NOT MET'})"
        )
    observed = np.fromfile(observed_path, dtype=OBSERVED)
    results = tracking(observed, motions, sample, duration)
    done = [r for r in results if r[2]]
    if done:
        worst_mm, worst_deg = max(r[0] for r in done), max(r[1] for r in done)
        print(
            f"Section IV out and back, {len(done)} of {len(motions)} motions seen by the observer "
            f"({min(r[2] for r in done)}-{max(r[2] for r in done)} poses each): max position error {worst_mm:.4f} mm, "
            f"max orientation error {worst_deg:.5f} deg (target 0.5 mm, 0.1 deg: "
            f"{'met' if worst_mm <= 0.5 and worst_deg <= 0.1 else 'NOT MET'})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the measured run (default 10)")
    parser.add_argument("--quick", action="store_true", help="1 minute, figures every 15 s")
    parser.add_argument("--domain", type=int, default=61, help="ROS_DOMAIN_ID (default 61)")
    parser.add_argument(
        "--trigger",
        choices=("state", "timer"),
        default="state",
        help="inverse_dynamics answers each state (default; what bench_ros's realtime targets "
        "are met with) or runs a 1 kHz timer on /clock (use_sim_time)",
    )
    parser.add_argument(
        "--viewer",
        action="store_true",
        help="the live view beside the loop: rerun_viz and a 1 kHz "
        "observer with the two nodes on their defaults, Section IV sent every minute (issue 24)",
    )
    parser.add_argument("--observe", type=Path, help=argparse.SUPPRESS)  # the observer process of --viewer
    args = parser.parse_args()
    if args.observe is not None:
        return observe(args.observe)
    if args.viewer:
        return viewer_soak(args)
    import psutil

    minutes = 1.0 if args.quick else args.minutes
    period = 15.0 if args.quick else 60.0
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "ros_log").mkdir(exist_ok=True)
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(OUT / "ros_log"),
        PYTHONUNBUFFERED="1",
    )
    print(
        f"soak: {minutes:g} min of the realtime loop at 1 kHz, figures every {period:g} s; Python "
        f"{sys.version.split()[0]}, trigger {args.trigger}, domain {args.domain}, logs in {OUT.relative_to(REPO)} ({load()})",
        flush=True,
    )
    monitor = Monitor(env)
    processes, names = [], ["simulator", "inverse_dynamics"]
    try:
        processes.append(
            start_node(
                "simulator",
                {"mode": "realtime", "physics_step": 0.001, "publish_rate": 1000.0},
                OUT / "simulator.log",
                env,
            )
        )
        controller = (
            {"trigger": "state"}
            if args.trigger == "state"
            else {"trigger": "timer", "rate": 1000.0, "use_sim_time": True}
        )
        processes.append(start_node("inverse_dynamics", controller, OUT / "inverse_dynamics.log", env))
        trajectory = section3_message()

        def running() -> bool:
            sim, ctl = monitor.latest(SIM_STATUS), monitor.latest(ID_STATUS)
            return (
                sim is not None
                and sim.get("holding") == "False"
                and ctl is not None
                and int(ctl["commands_published"]) > 0
                and monitor.trajectory_publisher.get_subscription_count() > 0
            )

        if not monitor.spin_until(running, 120.0):
            raise SystemExit(f"the loop did not start; see {OUT}")
        monitor.spin_for(5.0)  # warm-up: caches, the platform settled under feedback
        watched = {
            "simulator": psutil.Process(processes[0].pid),
            "inverse_dynamics": psutil.Process(processes[1].pid),
            "monitor": psutil.Process(),
        }
        rss: dict[str, list[float]] = {name: [] for name in watched}
        rss_times: list[float] = []
        windows: list[tuple[float, dict]] = []
        periods: list[dict] = []
        start = time.monotonic()
        end = start + minutes * 60.0
        next_sample = next_trajectory = start
        period_start = start
        cpu0 = {name: cpu_seconds(p) for name, p in watched.items()}
        trajectories = 0
        print(
            f"{'period':>8s} {'RTF':>7s} {'RTF/s min..max':>15s} {'lost ms':>8s} {'cmd/sim s':>9s} {'stale':>5s} "
            f"{'err mm':>7s} {'lat p50':>8s} {'lat p99':>8s} {'replaced':>8s}  {'RSS MB sim/id/mon':>19s}  "
            f"{'CPU % sim/id/mon':>17s}"
        )
        while time.monotonic() < end:
            now = time.monotonic()
            for process, name in zip(processes, names):
                if process.poll() is not None:
                    raise SystemExit(f"{name} exited with {process.returncode} after {now - start:.0f} s; see {OUT}")
            if now >= next_trajectory:
                monitor.publish_trajectory(trajectory)
                trajectories += 1
                next_trajectory += TRAJECTORY_PERIOD
            if now >= next_sample:
                rss_times.append(now - start)
                for name, process in watched.items():
                    rss[name].append(rss_mb(process))
                monitor.open_latency_window()
                monitor.spin_for(LATENCY_WINDOW)
                windows.append((now, monitor.close_latency_window()))
                next_sample += SAMPLE_PERIOD
                continue
            if now >= period_start + period or now >= end - 0.05:
                period_end = min(now, end)
                figures = period_figures(monitor, period_start, period_end)
                lat = [w for t, w in windows if period_start <= t < period_end and w["latencies"].size]
                values = np.concatenate([w["latencies"] for w in lat]) if lat else np.array([])
                replaced = np.mean([w["superseded"] for w in lat]) if lat else float("nan")
                cpu = {
                    name: (cpu_seconds(p) - cpu0[name]) / (period_end - period_start) * 100
                    for name, p in watched.items()
                }
                cpu0 = {name: cpu_seconds(p) for name, p in watched.items()}
                figures.update(
                    t0=period_start - start,
                    t1=period_end - start,
                    cpu=cpu,
                    p50=float(np.percentile(values, 50)) if values.size else float("nan"),
                    p99=float(np.percentile(values, 99)) if values.size else float("nan"),
                    replaced=replaced,
                    rss={n: v[-1] for n, v in rss.items()},
                )
                periods.append(figures)
                print_period(figures)
                period_start = period_end
                continue
            monitor.spin_for(min(0.1, max(min(next_sample, next_trajectory, period_start + period, end) - now, 0.0)))
        if period_start < end - 1.0:  # the last, shorter period
            figures = period_figures(monitor, period_start, time.monotonic())
            lat = [w for t, w in windows if period_start <= t and w["latencies"].size]
            values = np.concatenate([w["latencies"] for w in lat]) if lat else np.array([])
            cpu = {
                name: (cpu_seconds(p) - cpu0[name]) / (time.monotonic() - period_start) * 100
                for name, p in watched.items()
            }
            figures.update(
                t0=period_start - start,
                t1=time.monotonic() - start,
                cpu=cpu,
                p50=float(np.percentile(values, 50)) if values.size else float("nan"),
                p99=float(np.percentile(values, 99)) if values.size else float("nan"),
                replaced=np.mean([w["superseded"] for w in lat]) if lat else float("nan"),
                rss={n: v[-1] for n, v in rss.items()},
            )
            periods.append(figures)
            print_period(figures)
        final = time.monotonic() - start
        rss_times.append(final)
        for name, process in watched.items():
            rss[name].append(rss_mb(process))
        sim_status, ctl_status = monitor.latest(SIM_STATUS), monitor.latest(ID_STATUS)
    finally:
        codes = stop_processes(processes)
        monitor.close()

    print(
        f"\nafter {final / 60:.1f} min ({load()}); {trajectories} trajectories published; exit codes on SIGINT "
        f"{dict(zip(names, codes))}"
    )
    print(
        f"simulator at the end: {sim_status.get('_message')!r}, {sim_status.get('steps')} steps, "
        f"{sim_status.get('commands_received')} commands received, {sim_status.get('commands_rejected')} rejected; "
        f"controller: {ctl_status.get('commands_published')} commands, {ctl_status.get('trajectories_received')} "
        f"trajectories, mode {ctl_status.get('mode')}"
    )
    print(
        f"memory (RSS, sampled every {SAMPLE_PERIOD:g} s, {len(rss_times)} samples; target growth <= "
        f"{RSS_TARGET_MB:g} MB):"
    )
    times = np.array(rss_times)
    later = times >= 60.0  # after the first minute: allocations of the start (caches, first trajectories) done
    for name, values in rss.items():
        v = np.array(values)
        growth = v[-1] - v[0]
        slope = np.polyfit(times / 60.0, v, 1)[0] if v.size >= 3 else float("nan")
        steady = (
            (
                f"; from minute 1 on {v[-1] - v[later][0]:+6.2f} MB (trend "
                f"{np.polyfit(times[later] / 60.0, v[later], 1)[0]:+.3f} MB/min)"
            )
            if later.sum() >= 3
            else ""
        )
        print(
            f"  {name:17s} first {v[0]:7.1f} MB, last {v[-1]:7.1f}, max {v.max():7.1f}; growth {growth:+6.2f} MB "
            f"(trend {slope:+.3f} MB/min){steady} {'ok' if growth <= RSS_TARGET_MB else 'OVER TARGET'}"
        )
    lat = [w for _, w in windows if w["latencies"].size]
    if len(lat) >= 2:
        p50 = np.array([np.percentile(w["latencies"], 50) for w in lat])
        p99 = np.array([np.percentile(w["latencies"], 99) for w in lat])
        t = np.array([tw for tw, w in windows if w["latencies"].size]) - start
        trend = np.polyfit(t / 60.0, p50, 1)[0] if p50.size >= 3 else float("nan")
        print(
            f"latency command computed -> applied (simulation time), {len(lat)} windows of {LATENCY_WINDOW:g} s: p50 first "
            f"{p50[0]:.3f} ms, last {p50[-1]:.3f} ms, median of windows {np.median(p50):.3f} ms (trend "
            f"{trend:+.4f} ms/min); p99 first {p99[0]:.3f}, last {p99[-1]:.3f}, max {p99.max():.3f} ms; replaced "
            f"before applied {np.mean([w['superseded'] for w in lat]) * 100:.1f}%"
        )
    rtfs = [p["rtf"] for p in periods if np.isfinite(p["rtf"])]
    if rtfs:
        print(
            f"real-time factor per period: min {min(rtfs):.4f}, max {max(rtfs):.4f}; simulated time lost in all "
            f"{sum(p['lost_ms'] for p in periods if np.isfinite(p['lost_ms'])):.0f} ms; stale episodes "
            f"{sum(p['stale_episodes'] for p in periods)}; controller deadlines kept "
            f"{np.nanmin([p['commands_per_sim_s'] for p in periods]) / 10:.1f}..."
            f"{np.nanmax([p['commands_per_sim_s'] for p in periods]) / 10:.1f}% of 1000/sim s"
        )


if __name__ == "__main__":
    main()
