"""Speed, tracking and timing of the ROS 2 system (nodes as separate processes over DDS): prints
figures, asserts nothing. The machines here are shared and noisy (2 cores): the load average is
printed with every section, and ratios measured within one run mean more than absolute figures.

    .venv/bin/python bench/bench_ros.py [--quick] [--seconds N] [--domain-base 161] [--rt-priority N]

1. lockstep speed: simulator (lockstep) + inverse_dynamics (trigger state), control period 1 ms,
   simulated seconds per wall second, with no observer (read from /diagnostics), with a /clock
   probe, and with a monitor on platform/pose + joint_states (target >= 2x real time), next to the
   transport floor: a bare rclpy exchange of the same messages with no computation;
2. lockstep tracking of the paper's Section IV example, computed torque (target <= 0.01 mm and
   <= 0.005 deg) and feed-forward only (error growth);
3. realtime mode at 1 kHz, inverse_dynamics with trigger state (one command per state stamp, the
   state's own time; trigger timer on /clock is measured for comparison): (a) Section IV tracking (<= 0.5 mm, <= 0.1 deg), (b) real-time factor
   over --seconds (1.00 +- 0.01), (c) latency from a leg_forces publish to the first joint_states
   whose effort is that command (median <= 2 ms), (d) physics-loop deadline misses;
4. a table of every figure against its target.

Each section uses its own ROS_DOMAIN_ID (--domain-base, +0..+7), discovery on localhost only, and
logs under out/bench_ros/. --rt-priority N runs the realtime sections' nodes, and this process,
under SCHED_RR (to tell CPU starvation by other load from the nodes' own cost).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from stewart_ros.apps.demo import run_closed_loop
from stewart_ros.model.platform import default_platform_path, paper_platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.processes import die_with_parent, start_node, stop_processes
from stewart_ros.ros.session import Session as RclpySession

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "bench_ros"
SIMULATOR_STATUS = "simulator: state"
CONTROLLER_STATUS = "inverse_dynamics: controller"
ROWS: list[tuple[str, str, str, bool | None]] = []  # figure, value, target, met
RT_PRIORITY = 0  # --rt-priority: SCHED_RR priority for the realtime sections' node processes (0: none)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def row(figure: str, value: str, target: str = "", met: bool | None = None) -> None:
    ROWS.append((figure, value, target, met))


def environment(domain: int, section: str) -> dict:
    """The environment of one section's processes (and of this process's node while it runs)."""
    log_dir = OUT / section
    (log_dir / "ros_log").mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(log_dir / "ros_log"),
        PYTHONUNBUFFERED="1",
    )
    return env


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (all its threads)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def realtime_priority(processes) -> None:
    """--rt-priority: every thread of the node processes, and of this one (its probes would
    otherwise be starved by them), to SCHED_RR (the threads exist by now)."""
    if not RT_PRIORITY:
        return
    for pid in [p.pid for p in processes] + [os.getpid()]:
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                os.sched_setscheduler(int(task), os.SCHED_RR, os.sched_param(RT_PRIORITY))
            except OSError as error:
                print(f"      --rt-priority: thread {task} of pid {pid}: {error}")


def revision() -> str:
    import subprocess

    try:
        commit = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(REPO), "status", "--porcelain", "--", "stewart_ros"], capture_output=True, text=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown revision"
    return f"commit {commit}" + (" + uncommitted changes in stewart_ros/" if dirty else "")


def percentiles(values, qs=(50, 90, 99)) -> list[float]:
    return [float(np.percentile(values, q)) for q in qs]


class Session(RclpySession):
    """rclpy in this process for one section: a node that always records /diagnostics (the nodes
    publish it anyway, so it costs them nothing), plus whatever a section subscribes."""

    def __init__(self, env: dict, name: str):
        from diagnostic_msgs.msg import DiagnosticArray

        super().__init__(name, environment=env)
        self.diagnostics: dict[str, list[tuple[float, float, dict]]] = {}  # name: [(stamp wall s, receipt, values)]
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)

    def _on_diagnostics(self, message) -> None:
        received = time.monotonic()
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            values["_level"] = (
                int.from_bytes(status.level, "little") if isinstance(status.level, bytes) else int(status.level)
            )
            self.diagnostics.setdefault(status.name, []).append((stamp, received, values))

    def latest(self, name: str) -> dict | None:
        entries = self.diagnostics.get(name)
        return entries[-1][2] if entries else None


def check_alive(processes, names, log_dir: Path) -> None:
    for process, name in zip(processes, names):
        if process.poll() is not None:
            raise RuntimeError(f"node {name} exited with {process.returncode}; see {log_dir}/{name}.log")


def per_second_rtfs(entries, start_index: int = 0, end_index: int | None = None) -> list[float]:
    """The real_time_factor values the simulator measured over a full second. A status published
    early, on a change of level, repeats the previous value; it comes < 1 s after the one before."""
    end_index = len(entries) - 1 if end_index is None else end_index
    return [
        float(entries[k][2]["real_time_factor"])
        for k in range(max(start_index, 1), end_index + 1)
        if k > start_index and entries[k][0] - entries[k - 1][0] >= 0.98
    ]


def diagnostics_window(entries, start_index: int, end_index: int):
    """RTF over diagnostics entries [start, end] (sim_time over the stamps' wall time) and the
    per-second RTFs the simulator measured within it."""
    first, last = entries[start_index], entries[end_index]
    sim = float(last[2]["sim_time"]) - float(first[2]["sim_time"])
    wall = last[0] - first[0]
    return sim, wall, per_second_rtfs(entries, start_index, end_index) or [sim / wall]


# -- transport floor --------------------------------------------------------------------------


def pong_main() -> None:
    """(internal, --pong) The controller's side of a bare lockstep exchange: one Float64MultiArray
    for each pose + twist pair of one stamp, no computation, rclpy's SingleThreadedExecutor as the
    nodes use."""
    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.stamps import stamp_to_ns
    from stewart_ros.ros.topics import COMMAND_QOS, STATE_QOS

    rclpy.init()
    node = rclpy.create_node("bench_pong")
    publisher = node.create_publisher(Float64MultiArray, "bench/command", COMMAND_QOS)
    last = {"pose": -1, "twist": -1}

    def on_message(kind):
        def callback(message):
            last[kind] = stamp_to_ns(message.header.stamp)
            if last["pose"] == last["twist"]:
                publisher.publish(Float64MultiArray(data=[float(last["pose"])] * 6))

        return callback

    node.create_subscription(PoseStamped, "bench/pose", on_message("pose"), STATE_QOS)
    node.create_subscription(TwistStamped, "bench/twist", on_message("twist"), STATE_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def transport_floor(session: Session, env: dict, rounds: int) -> float | None:
    """Round trips per wall second of the lockstep message pattern (pose + twist out, one command
    back) between this process and a bare rclpy process: the speed a lockstep loop of two rclpy
    processes reaches with zero computation. Returns the round trip in seconds."""
    import subprocess

    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.stamps import ns_to_stamp
    from stewart_ros.ros.topics import COMMAND_QOS, STATE_QOS

    log = open(OUT / "lockstep_speed" / "pong.log", "w")
    pong = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--pong"],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        preexec_fn=die_with_parent,
    )
    node = session.node
    pose_publisher = node.create_publisher(PoseStamped, "bench/pose", STATE_QOS)
    twist_publisher = node.create_publisher(TwistStamped, "bench/twist", STATE_QOS)
    state = {"n": 0, "times": []}

    def send():
        stamp = ns_to_stamp(state["n"] * 1_000_000, Time)
        pose, twist = PoseStamped(), TwistStamped()
        pose.header.stamp = twist.header.stamp = stamp
        pose_publisher.publish(pose)
        twist_publisher.publish(twist)

    def on_command(message):
        if int(message.data[0]) != state["n"] * 1_000_000:
            return
        state["times"].append(time.perf_counter())
        state["n"] += 1
        if state["n"] <= rounds + 100:
            send()

    subscription = node.create_subscription(Float64MultiArray, "bench/command", on_command, COMMAND_QOS)
    try:

        def ready():
            return (
                pose_publisher.get_subscription_count()
                and twist_publisher.get_subscription_count()
                and node.count_publishers("bench/command")
            )

        if not session.spin_until(ready, 30.0):
            return None
        session.spin_for(0.5)
        for _ in range(20):  # a first message sent before the match is complete is lost: send it again
            send()
            if session.spin_until(lambda: state["n"] > 0, 0.5):
                break
        session.spin_until(lambda: state["n"] > rounds + 100, 60.0)
    finally:
        pong.send_signal(2)
        try:
            pong.wait(5.0)
        except Exception:
            pong.kill()
        for entity in (pose_publisher, twist_publisher):
            node.destroy_publisher(entity)
        node.destroy_subscription(subscription)
    times = np.array(state["times"][100:])  # the first hundred warm up
    return float(np.mean(np.diff(times))) if times.size > 10 else None


# -- 1. lockstep speed --------------------------------------------------------------------------


def lockstep_speed(domain: int, sim_seconds: float) -> None:
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from stewart_ros.ros.stamps import stamp_to_ns
    from stewart_ros.ros.topics import CLOCK_QOS, STATE_QOS

    print(
        f"\n== 1. lockstep speed: simulator (lockstep, control period 1 ms) + inverse_dynamics (trigger state), "
        f"{sim_seconds:g} s of simulated time per measurement ({load()})"
    )
    env = environment(domain, "lockstep_speed")
    log_dir = OUT / "lockstep_speed"
    session = Session(env, "bench_lockstep_speed")
    names = ["inverse_dynamics", "simulator"]
    processes = []
    try:
        floor = transport_floor(session, env, int(sim_seconds * 1000))
        if floor is None:
            print("  transport floor: the bare rclpy exchange did not run")
        else:
            print(
                f"  transport floor: bare rclpy exchange, same pattern (pose + twist out, one command back), no "
                f"computation: round trip {floor * 1e6:.0f} us = at most {1e-3 / floor:.2f}x real time at 1 ms"
            )
        processes.append(start_node("inverse_dynamics", {"trigger": "state"}, log_dir / "inverse_dynamics.log", env))
        processes.append(
            start_node(
                "simulator",
                {"mode": "lockstep", "control_period": 0.001, "physics_step": 0.001},
                log_dir / "simulator.log",
                env,
            )
        )

        def sim_diag():
            return session.diagnostics.get(SIMULATOR_STATUS, [])

        if not session.spin_until(lambda: sim_diag() and float(sim_diag()[-1][2]["sim_time"]) > 0.5, 90.0):
            check_alive(processes, names, log_dir)
            raise RuntimeError(f"the lockstep loop did not start; see {log_dir}")

        clock_log: list[tuple[float, int]] = []

        def measure(label: str):
            """From the next diagnostics message until sim_seconds more of simulated time."""
            entries = sim_diag()
            count = len(entries)
            session.spin_until(lambda: len(sim_diag()) > count, 5.0)
            start = len(sim_diag()) - 1
            cpu0 = [cpu_seconds(p.pid) for p in processes]
            own0 = time.process_time()
            clock_log.clear()
            start_sim = float(sim_diag()[start][2]["sim_time"])
            session.spin_until(
                lambda: float(sim_diag()[-1][2]["sim_time"]) - start_sim >= sim_seconds, sim_seconds * 20 + 10
            )
            check_alive(processes, names, log_dir)
            cpu = [cpu_seconds(p.pid) - c for p, c in zip(processes, cpu0)]
            own = time.process_time() - own0
            sim, wall, per_second = diagnostics_window(sim_diag(), start, len(sim_diag()) - 1)
            speed = sim / wall if wall > 0 else float("nan")
            cpu_text = ", ".join(f"{n} {c / wall * 100:.0f}%" for n, c in zip(names, cpu))
            per_step = ", ".join(f"{n} {c / sim * 1e3:.0f} us" for n, c in zip(names, cpu))
            print(
                f"  {label:50s} {speed:6.3f}x real time  ({sim:.2f} s simulated in {wall:.2f} s wall; per-second "
                f"{min(per_second):.3f}..{max(per_second):.3f})"
            )
            print(
                f"  {'':50s} CPU: {cpu_text}, this process {own / wall * 100:.0f}%; CPU per 1 ms step: {per_step}; "
                f"load {os.getloadavg()[0]:.2f}"
            )
            return speed

        counts = {"pose": 0, "joints": 0}

        def on_pose(message):
            counts["pose"] += 1

        def on_joints(message):
            counts["joints"] += 1

        def observe(kind: str) -> list:
            """Subscriptions of one observer (the simulator publishes only what is subscribed)."""
            if kind == "clock":
                return [
                    session.node.create_subscription(
                        Clock, "/clock", lambda m: clock_log.append((time.monotonic(), stamp_to_ns(m.clock))), CLOCK_QOS
                    )
                ]
            if kind == "monitor":
                return [
                    session.node.create_subscription(PoseStamped, "platform/pose", on_pose, STATE_QOS),
                    session.node.create_subscription(JointState, "joint_states", on_joints, STATE_QOS),
                ]
            return []

        labels = {
            "none": "no observer (/diagnostics only)",
            "clock": "probe on /clock",
            "monitor": "monitor on platform/pose + joint_states",
        }
        speeds: dict[str, list[float]] = {kind: [] for kind in labels}
        # Interleaved rounds, best of each: on a shared machine the load changes within seconds.
        for round_ in (1, 2):
            for kind in labels:
                subscriptions = observe(kind)
                session.spin_for(1.0)  # discovery: the simulator starts (or stops) publishing
                speeds[kind].append(measure(f"round {round_}: {labels[kind]}"))
                if kind == "clock" and len(clock_log) > 1:
                    (w0, t0), (w1, t1) = clock_log[0], clock_log[-1]
                    print(
                        f"  {'':50s} same window from /clock receipts: {(t1 - t0) * 1e-9 / (w1 - w0):.3f}x "
                        f"({len(clock_log)} messages)"
                    )
                for subscription in subscriptions:
                    session.node.destroy_subscription(subscription)
        stop_processes(processes)
        again = transport_floor(session, env, int(sim_seconds * 1000))
        if again is not None:
            print(
                f"  transport floor again, after the nodes stopped: round trip {again * 1e6:.0f} us = at most "
                f"{1e-3 / again:.2f}x real time"
            )
            floor = again if floor is None else min(floor, again)
    finally:
        stop_processes(processes)
        session.close()
    best = {kind: max(values) for kind, values in speeds.items()}
    if floor is not None:
        print(
            f"  best no-observer speed / best transport floor = {best['none'] * floor / 1e-3:.2f}: the nodes' own work "
            f"takes {(1e-3 / best['none'] - floor) * 1e6:.0f} us of each step's {1e3 / best['none']:.0f} us"
        )
        row("lockstep transport floor (bare rclpy exchange)", f"{1e-3 / floor:.2f}x", "(report)", None)
    import rcl_floor  # bench/: the same exchange with no executor at all

    bare = rcl_floor.measure(int(sim_seconds * 1000), domain + 7)
    if bare is not None:
        print(
            f"  transport floor without an executor (bare rcl wait sets, bench/rcl_floor.py): round trip median "
            f"{bare[0] * 1e6:.0f} us = at most {1e-3 / bare[0]:.2f}x real time with no computation"
        )
        row("lockstep transport floor, no executor", f"{1e-3 / bare[0]:.2f}x", "(report)", None)
    print(
        f"  best of two: none {best['none']:.3f}x, /clock {best['clock']:.3f}x, monitor {best['monitor']:.3f}x; ratios "
        f"/clock / none = {best['clock'] / best['none']:.3f}, monitor / none = {best['monitor'] / best['none']:.3f}; "
        f"round 2 / round 1 (noise): " + ", ".join(f"{k} {v[1] / v[0]:.2f}" for k, v in speeds.items())
    )
    row("lockstep speed, no observer", f"{best['none']:.2f}x", ">= 2x", best["none"] >= 2.0)
    row("lockstep speed, /clock probe", f"{best['clock']:.2f}x", ">= 2x", best["clock"] >= 2.0)
    row("lockstep speed, pose+joint_states monitor", f"{best['monitor']:.2f}x", ">= 2x", best["monitor"] >= 2.0)


# -- 2. lockstep tracking -----------------------------------------------------------------------


def lockstep_tracking(domain: int) -> None:
    print(f"\n== 2. lockstep tracking, paper Section IV (stewart_ros.apps.demo.run_closed_loop) ({load()})")
    platform = paper_platform()
    out = OUT / "lockstep_tracking"
    feedback = run_closed_loop(
        platform, out, 2500.0, 100.0, "computed torque kp=2500 kd=100", "feedback", domain_id=domain
    )
    position, orientation = feedback.position_error.max() * 1e3, np.degrees(feedback.orientation_error.max())
    print(
        f"  computed torque kp 2500 kd 100: max error {position:.3e} mm, {orientation:.3e} deg over "
        f"{feedback.times[-1]:.2f} s; speed {feedback.speed:.2f}x (monitor on pose + joint_states); "
        f"exit codes {feedback.exit_codes}"
    )
    row("lockstep tracking, position (feedback)", f"{position:.2e} mm", "<= 0.01 mm", position <= 0.01)
    row("lockstep tracking, orientation (feedback)", f"{orientation:.2e} deg", "<= 0.005 deg", orientation <= 0.005)

    forward = run_closed_loop(platform, out, 0.0, 0.0, "feed-forward only", "feedforward", domain_id=domain + 1)
    marks = [0.25, 0.5, 0.75, 1.0]
    p = [float(np.interp(t, forward.times, forward.position_error)) * 1e3 for t in marks]
    o = [float(np.degrees(np.interp(t, forward.times, forward.orientation_error))) for t in marks]
    print(f"  feed-forward only (kp = kd = 0): speed {forward.speed:.2f}x, exit codes {forward.exit_codes}")
    exact = force_check(forward)
    row("lockstep feed-forward: applied - offline force", f"{exact:.1e} N", "<= 1e-9 N (exact)", exact <= 1e-9)
    print("     t (s)   position error (mm)   orientation error (deg)")
    for t, pe, oe in zip(marks, p, o):
        print(f"    {t:6.2f}   {pe:19.3e}   {oe:23.3e}")
    print(
        f"    {forward.times[-1]:6.2f}   {forward.position_error[-1] * 1e3:19.3e}   "
        f"{np.degrees(forward.orientation_error[-1]):23.3e}   (end of the run, {forward.times[-1] - 1:.1f} s of hold)"
    )
    if p[2] > 0 and p[3] > p[2]:
        print(
            f"    growth 0.75 -> 1.0 s: x{p[3] / p[2]:.2f} (e-folding time {0.25 / math.log(p[3] / p[2]):.3f} s; "
            "the model's open-loop e-fold is 0.11 s)"
        )
    row("lockstep feed-forward error at 1.0 s", f"{p[3]:.3g} mm / {o[3]:.3g} deg", "(report)", None)


def force_check(result) -> float:
    """Largest |applied - offline| leg force: the force applied over each step against eq. (22) at
    the desired state at the step's start. Feed-forward only, they are equal to rounding when each
    state gets exactly one command; a second command in flight applies every force a step late."""
    difference = np.abs(result.forces - result.offline_forces).max(axis=1)
    late = np.flatnonzero(difference > 1e-9)
    where = f", first above 1e-9 N at t = {result.force_times[late[0]]:.3f} s" if late.size else ""
    print(f"      {result.label}: applied vs offline leg forces, max |difference| {difference.max():.3e} N{where}")
    return float(difference.max())


# -- 3. realtime ----------------------------------------------------------------------------------


def section4_message(start_ns: int):
    from stewart_ros.ros.conversions import trajectory_message

    trajectory = PaperSectionIV(paper_platform().home_position)
    times = np.arange(1001) * 1e-3
    return trajectory, trajectory_message(np.round(times * 1e9).astype(np.int64), trajectory(times), start_ns)


def realtime_tracking(domain: int, trigger: str) -> dict:
    """Simulator realtime 1 kHz + inverse_dynamics (trigger state, or timer 1 kHz on sim time); the
    Section IV trajectory is stamped 0.5 s of simulated time after the loop is seen running."""
    from geometry_msgs.msg import PoseStamped
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from stewart_ros.ros.conversions import quaternion_xyzw_to_matrix
    from stewart_ros.ros.stamps import stamp_to_ns
    from stewart_ros.ros.topics import STATE_QOS, TRAJECTORY_QOS

    section = f"realtime_tracking_{trigger}"
    env = environment(domain, section)
    log_dir = OUT / section
    session = Session(env, "bench_" + section)
    poses: list[tuple[int, float, tuple, tuple]] = []

    def on_pose(m):
        p, q = m.pose.position, m.pose.orientation
        poses.append((stamp_to_ns(m.header.stamp), time.monotonic(), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))

    session.node.create_subscription(PoseStamped, "platform/pose", on_pose, STATE_QOS)
    trajectory_publisher = session.node.create_publisher(MultiDOFJointTrajectory, "platform/trajectory", TRAJECTORY_QOS)
    controller = (
        {"trigger": "state"} if trigger == "state" else {"trigger": "timer", "rate": 1000.0, "use_sim_time": True}
    )
    names = ["inverse_dynamics", "simulator"]
    processes = []
    try:
        processes.append(start_node("inverse_dynamics", controller, log_dir / "inverse_dynamics.log", env))
        processes.append(
            start_node(
                "simulator",
                {"mode": "realtime", "physics_step": 0.001, "publish_rate": 1000.0},
                log_dir / "simulator.log",
                env,
            )
        )

        def running() -> bool:
            sim, ctl = session.latest(SIMULATOR_STATUS), session.latest(CONTROLLER_STATUS)
            return (
                sim is not None
                and sim.get("holding") == "False"
                and ctl is not None
                and int(ctl["commands_published"]) > 0
                and trajectory_publisher.get_subscription_count() > 0
            )

        if not session.spin_until(running, 90.0):
            check_alive(processes, names, log_dir)
            raise RuntimeError(
                f"the realtime loop did not start (the simulator holds until the first command); see {log_dir}"
            )
        realtime_priority(processes)
        session.spin_for(0.5)  # the platform settles under feedback after the hold is released
        start_ns = (poses[-1][0] // 1_000_000 + 500) * 1_000_000
        trajectory, message = section4_message(start_ns)
        trajectory_publisher.publish(message)
        diag_start = len(session.diagnostics[SIMULATOR_STATUS])
        end_ns = start_ns + 1_200_000_000
        if not session.spin_until(lambda: poses[-1][0] >= end_ns, 30.0):
            check_alive(processes, names, log_dir)
            raise RuntimeError(f"the simulation did not reach t = {end_ns * 1e-9:.3f} s; see {log_dir}")
        session.spin_for(1.1)  # one more diagnostics message from each node
        check_alive(processes, names, log_dir)
    finally:
        stop_processes(processes)
        session.close()
    stamps = np.array([p[0] for p in poses])
    keep = (stamps >= start_ns) & (stamps <= end_ns) & np.r_[True, np.diff(stamps) > 0]
    if keep.sum() < 10:
        raise RuntimeError(
            f"only {int(keep.sum())} states between t = {start_ns * 1e-9:.3f} and {end_ns * 1e-9:.3f} s "
            f"({stamps.size} received, stamps {stamps[:3].tolist()} .. {stamps[-3:].tolist()})"
        )
    times = (stamps[keep] - start_ns) * 1e-9
    desired = trajectory(times)
    positions = np.array([p[2] for p in poses])[keep]
    rotations = np.array([quaternion_xyzw_to_matrix(poses[k][3]) for k in np.flatnonzero(keep)])
    position_error = np.linalg.norm(positions - desired.position, axis=1) * 1e3
    orientation_error = np.degrees(rotation_angle_between(desired.rotation, rotations))
    entries = session.diagnostics[SIMULATOR_STATUS]
    rtfs = per_second_rtfs(entries, diag_start)
    controller_status = session.latest(CONTROLLER_STATUS)
    worst = int(np.argmax(position_error))
    last = entries[-1][2]
    return dict(
        load=os.getloadavg()[0],
        steps=int(last["steps"]),
        position=float(position_error.max()),
        orientation=float(orientation_error.max()),
        worst_at=float(times[worst]),
        states=int(keep.sum()),
        expected=int(round((end_ns - start_ns) * 1e-6)) + 1,
        rtfs=rtfs,
        controller=controller_status,
        rms=float(np.sqrt(np.mean(position_error**2))),
    )


def realtime_rtf(domain: int, seconds: float, probe_seconds: float) -> dict:
    """The 1 kHz loop (simulator realtime + inverse_dynamics trigger state) held at home: the RTF
    over `seconds` from /diagnostics alone (nothing else attached), then `probe_seconds` more with a
    platform/pose probe in this process that sees every state (gaps in the stream)."""
    from geometry_msgs.msg import PoseStamped

    from stewart_ros.ros.stamps import stamp_to_ns
    from stewart_ros.ros.topics import STATE_QOS

    env = environment(domain, "realtime_rtf")
    log_dir = OUT / "realtime_rtf"
    session = Session(env, "bench_realtime_rtf")
    stamps: list[int] = []
    receipts: list[float] = []

    def on_pose(m):
        receipts.append(time.monotonic())
        stamps.append(stamp_to_ns(m.header.stamp))

    names = ["inverse_dynamics", "simulator"]
    processes = []
    result = {}
    try:
        processes.append(start_node("inverse_dynamics", {"trigger": "state"}, log_dir / "inverse_dynamics.log", env))
        processes.append(
            start_node(
                "simulator",
                {"mode": "realtime", "physics_step": 0.001, "publish_rate": 1000.0},
                log_dir / "simulator.log",
                env,
            )
        )
        running = lambda: (session.latest(SIMULATOR_STATUS) or {}).get("holding") == "False"  # noqa: E731
        if not session.spin_until(running, 90.0):
            check_alive(processes, names, log_dir)
            raise RuntimeError(f"the realtime loop did not start; see {log_dir}")
        realtime_priority(processes)
        session.spin_for(2.0)  # warm-up
        entries = session.diagnostics[SIMULATOR_STATUS]
        controller = session.diagnostics[CONTROLLER_STATUS]

        def window(length: float, key: str) -> None:
            count = len(entries)
            session.spin_until(lambda: len(entries) > count, 3.0)
            start, controller_start = len(entries) - 1, len(controller) - 1
            cpu0 = [cpu_seconds(p.pid) for p in processes]
            own0, load0 = time.process_time(), os.getloadavg()[0]
            session.spin_until(lambda: entries[-1][0] >= entries[start][0] + length - 0.5, length + 30.0)
            check_alive(processes, names, log_dir)
            end = len(entries) - 1
            sim, wall, per_second = diagnostics_window(entries, start, end)
            steps = int(entries[end][2]["steps"]) - int(entries[start][2]["steps"])
            commands = int(controller[-1][2]["commands_published"]) - int(
                controller[controller_start][2]["commands_published"]
            )
            result[key] = dict(
                rtf=sim / wall,
                sim=sim,
                wall=wall,
                per_second=per_second,
                steps=steps,
                commands=commands,
                cpu={n: (cpu_seconds(p.pid) - c) / wall for n, p, c in zip(names, processes, cpu0)},
                own_cpu=(time.process_time() - own0) / wall,
                load=(load0 + os.getloadavg()[0]) / 2,
                lost_ms=(wall - sim) * 1e3,
                status=entries[end][2],
            )

        window(seconds, "plain")
        session.node.create_subscription(PoseStamped, "platform/pose", on_pose, STATE_QOS)
        session.spin_for(1.0)
        first_pose = len(stamps)
        window(probe_seconds, "probed")
        s = np.array(stamps[first_pose:], dtype=np.int64)
        r = np.array(receipts[first_pose:])
    finally:
        stop_processes(processes)
        session.close()
    if s.size > 10:
        gaps = np.diff(r) * 1e3
        result["probed"].update(
            states=int(s.size),
            missing=int(np.sum(np.maximum(np.round(np.diff(s) * 1e-6) - 1, 0))),
            gap_p50=float(np.median(gaps)),
            gap_p99=float(np.percentile(gaps, 99)),
            gap_max=float(gaps.max()),
            gaps_over_2=int(np.sum(gaps > 2)),
            gaps_over_5=int(np.sum(gaps > 5)),
            gaps_over_20=int(np.sum(gaps > 20)),
        )
    return result


def zero_gravity_platform() -> Path:
    """The paper platform without gravity: under the probe's tiny forces it stays at home, so the
    latency run needs no controller (with gravity the open-loop platform falls)."""
    data = yaml.safe_load(default_platform_path().read_text())
    data["platform"]["gravity"] = [0.0, 0.0, 0.0]
    path = OUT / "latency" / "zero_gravity_platform.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return path


def realtime_latency(domain: int, samples: int, rate: float = 50.0) -> dict:
    """A probe (no inverse_dynamics running) publishes leg_forces at `rate` Hz, each with a distinct
    value; the latency is the wall time to the first joint_states whose effort equals it."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.stamps import stamp_to_ns
    from stewart_ros.ros.topics import COMMAND_QOS, STATE_QOS

    env = environment(domain, "latency")
    log_dir = OUT / "latency"
    platform_file = zero_gravity_platform()
    session = Session(env, "bench_latency")
    pending: dict[tuple, float] = {}
    latencies: list[float] = []
    unmatched = {"count": 0}
    joint_count = {"n": 0, "last_stamp": 0}
    sequence = {"n": 0}

    def on_joints(m):
        received = time.perf_counter()
        joint_count["n"] += 1
        joint_count["last_stamp"] = stamp_to_ns(m.header.stamp)
        sent = pending.pop(tuple(m.effort), None)
        if sent is not None:
            latencies.append(received - sent)

    session.node.create_subscription(JointState, "joint_states", on_joints, STATE_QOS)
    publisher = session.node.create_publisher(Float64MultiArray, "leg_forces", COMMAND_QOS)
    warmup = 10

    def on_timer():
        if len(latencies) >= samples + warmup:
            return
        n = sequence["n"] = sequence["n"] + 1
        sign = 1.0 if n % 2 else -1.0
        value = sign * (1e-3 + n * 1e-9)  # alternating sign: no net drift; n: each command distinct
        data = [value, -value, value, -value, value, -value]
        unmatched["count"] += len(pending)  # a previous command never seen in joint_states
        pending.clear()
        message = Float64MultiArray(data=data)
        pending[tuple(data)] = time.perf_counter()
        publisher.publish(message)

    processes = []
    try:
        processes.append(
            start_node(
                "simulator",
                {
                    "mode": "realtime",
                    "physics_step": 0.001,
                    "publish_rate": 1000.0,
                    "platform_file": str(platform_file),
                },
                log_dir / "simulator.log",
                env,
            )
        )
        ready = lambda: publisher.get_subscription_count() > 0 and joint_count["n"] > 100  # noqa: E731
        if not session.spin_until(ready, 90.0):
            check_alive(processes, ["simulator"], log_dir)
            raise RuntimeError(f"the simulator did not come up; see {log_dir}")
        realtime_priority(processes)
        cpu0 = cpu_seconds(processes[0].pid)
        wall0 = time.monotonic()
        session.node.create_timer(1.0 / rate, on_timer)
        session.spin_until(lambda: len(latencies) >= samples + warmup, (samples + warmup) / rate * 3 + 10)
        cpu = (cpu_seconds(processes[0].pid) - cpu0) / (time.monotonic() - wall0)
        check_alive(processes, ["simulator"], log_dir)
        entries = session.diagnostics.get(SIMULATOR_STATUS, [])
        first = next((k for k, e in enumerate(entries) if e[1] > wall0 + 1.0), len(entries))
        rtfs = per_second_rtfs(entries, first)
        rtf_range = f"{min(rtfs):.3f}..{max(rtfs):.3f}" if rtfs else "n/a"
    finally:
        stop_processes(processes)
        session.close()
    values = np.array(latencies[warmup:]) * 1e3
    return dict(
        latencies=values, sent=sequence["n"], unmatched=unmatched["count"], simulator_cpu=cpu, rtf_range=rtf_range
    )


def attempt(label: str, function):
    """A sub-measurement that cannot run is reported (and marked missed); the others still run."""
    try:
        return function()
    except Exception as error:
        print(f"      {label}: FAILED: {type(error).__name__}: {error}")
        row(label, "FAILED", "", False)
        return None


def realtime(domain: int, seconds: float, samples: int, probe_seconds: float) -> None:
    print(f"\n== 3. realtime mode: physics_step 1 ms, publish_rate 1000 Hz, feedback kp 2500 kd 100 ({load()})")
    print("  The simulator's hold_until_first_command (default true) locks the platform at home, with the clock")
    print("  running, until the first command; the trajectory is stamped 0.5 s (simulated) after the loop is seen")
    print("  running (simulator not holding, controller publishing), so it starts under control at a known time.")
    for offset, trigger in ((0, "state"), (1, "timer")):
        what = (
            "trigger state (one command per state)"
            if trigger == "state"
            else "trigger timer 1 kHz, use_sim_time (/clock)"
        )
        r = attempt(f"realtime tracking (trigger {trigger})", lambda: realtime_tracking(domain + offset, trigger))
        if r is None:
            continue
        rtf = f"{min(r['rtfs']):.3f}..{max(r['rtfs']):.3f}" if r["rtfs"] else "n/a"
        print(
            f"  (a) {what:44s} max error {r['position']:.4f} mm (worst at {r['worst_at']:.3f} s, rms "
            f"{r['rms']:.4f} mm), {r['orientation']:.4f} deg; {r['states']}/{r['expected']} states received; "
            f"per-second RTF {rtf}"
        )
        c = r["controller"] or {}
        print(
            f"      controller at the end: mode {c.get('mode')}, {c.get('commands_published')} commands for "
            f"{r['steps']} physics steps, error {c.get('position_error_mm')} mm / {c.get('orientation_error_deg')} deg; "
            f"load {r['load']:.2f}"
        )
        suffix = "" if trigger == "state" else " (comparison)"
        row(
            f"realtime tracking, position (trigger {trigger})",
            f"{r['position']:.3f} mm",
            "<= 0.5 mm" + suffix,
            r["position"] <= 0.5,
        )
        row(
            f"realtime tracking, orientation (trigger {trigger})",
            f"{r['orientation']:.4f} deg",
            "<= 0.1 deg" + suffix,
            r["orientation"] <= 0.1,
        )

    print(
        f"  (b) real-time factor over {seconds:g} s: the loop of (a) with trigger state, holding home, nothing "
        f"attached but /diagnostics ({load()})"
    )
    rtf = attempt("realtime RTF", lambda: realtime_rtf(domain + 2, seconds, probe_seconds))
    if rtf is not None:
        r = rtf["plain"]
        print(
            f"      {r['sim']:.3f} s simulated in {r['wall']:.3f} s wall: RTF {r['rtf']:.4f}; per-second min "
            f"{min(r['per_second']):.4f}, max {max(r['per_second']):.4f} ({len(r['per_second'])} values); "
            f"load {r['load']:.2f}"
        )
        print(
            f"      CPU: {', '.join(f'{n} {c * 100:.0f}%' for n, c in r['cpu'].items())}, this process "
            f"{r['own_cpu'] * 100:.0f}%; {r['steps']} physics steps, {r['commands']} commands published "
            f"({r['commands'] / max(r['steps'], 1) * 100:.0f}% of the states answered)"
        )
        row(f"realtime RTF over {r['wall']:.0f} s", f"{r['rtf']:.4f}", "1.00 +- 0.01", abs(r["rtf"] - 1.0) <= 0.01)
        row(
            "realtime RTF per second, min..max",
            f"{min(r['per_second']):.3f}..{max(r['per_second']):.3f}",
            "1.00 +- 0.01",
            abs(min(r["per_second"]) - 1) <= 0.01 and abs(max(r["per_second"]) - 1) <= 0.01,
        )
        row(
            "realtime states answered by the controller",
            f"{r['commands'] / max(r['steps'], 1) * 100:.0f}%",
            "(report)",
            None,
        )

    print(
        f"  (c) latency leg_forces publish -> first joint_states with that effort, {samples} samples at 50 Hz, "
        f"simulator alone (zero-gravity copy of the platform, no controller) ({load()})"
    )
    lat = attempt("leg_forces -> joint_states latency", lambda: realtime_latency(domain + 3, samples))
    if lat is not None:
        v = lat["latencies"]
        p50, p90, p99 = percentiles(v)
        print(
            f"      p50 {p50:.3f} ms, p90 {p90:.3f} ms, p99 {p99:.3f} ms, min {v.min():.3f}, max {v.max():.3f} ms "
            f"({v.size} samples, {lat['unmatched']} commands never seen); simulator CPU "
            f"{lat['simulator_cpu'] * 100:.0f}%, its per-second RTF {lat['rtf_range']}"
        )
        print("      (includes waiting for the next 1 ms physics step, 0.5 ms on average, and this process's receipt)")
        row("leg_forces -> joint_states latency p50", f"{p50:.3f} ms", "<= 2 ms", p50 <= 2.0)
        row("leg_forces -> joint_states latency p90 / p99", f"{p90:.3f} / {p99:.3f} ms", "(report)", None)

    if rtf is None:
        return
    print("  (d) deadline behaviour. The physics loop keeps absolute deadlines (it catches up after a late step)")
    print("      and drops its debt when more than 50 ms behind: simulated time is lost only by such drops.")
    r = rtf["plain"]
    lost_seconds = sum(1 for x in r["per_second"] if x < 0.99)
    print(
        f"      run (b): {r['lost_ms']:.1f} ms of simulated time lost in {r['wall']:.1f} s (at most "
        f"{max(int(r['lost_ms'] // 50), 0)} debt drops of > 50 ms); {lost_seconds} of {len(r['per_second'])} seconds "
        f"with RTF < 0.99"
    )
    q = rtf["probed"]
    if "states" in q:
        print(
            f"      then {q['wall']:.1f} s with a platform/pose probe here: RTF {q['rtf']:.4f} (per-second "
            f"{min(q['per_second']):.3f}..{max(q['per_second']):.3f}), CPU this process {q['own_cpu'] * 100:.0f}%; "
            f"{q['states']} states, {q['missing']} missing; receipt gaps p50 {q['gap_p50']:.2f} ms, p99 "
            f"{q['gap_p99']:.2f} ms, max {q['gap_max']:.1f} ms; gaps > 2 ms: {q['gaps_over_2']}, > 5 ms: "
            f"{q['gaps_over_5']}, > 20 ms: {q['gaps_over_20']}"
        )
    row("physics deadline: sim time lost (run b)", f"{r['lost_ms']:.0f} ms / {r['wall']:.0f} s", "(report)", None)
    if "states" in q:
        row("physics deadline: state gaps > 5 ms (probed)", f"{q['gaps_over_5']} of {q['states']}", "(report)", None)


def main() -> None:
    parser = argparse.ArgumentParser(
        description="Speed, tracking and timing of the ROS 2 system (nodes as "
        "separate processes over DDS); prints figures, asserts nothing."
    )
    parser.add_argument("--quick", action="store_true", help="short durations")
    parser.add_argument(
        "--seconds", type=float, default=None, help="realtime RTF window, s (default 60; 10 with --quick)"
    )
    parser.add_argument("--domain-base", type=int, default=161, help="first ROS_DOMAIN_ID; sections use +0..+7")
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the realtime sections' nodes at SCHED_RR priority N (needs CAP_SYS_NICE; default: normal scheduling)",
    )
    parser.add_argument(
        "--only",
        action="append",
        choices=("speed", "tracking", "realtime"),
        help="run only this section (repeatable): 1 lockstep speed, 2 lockstep tracking, 3 realtime",
    )
    parser.add_argument("--pong", action="store_true", help=argparse.SUPPRESS)  # internal: transport floor
    args = parser.parse_args()
    if args.pong:
        pong_main()
        return
    global RT_PRIORITY
    RT_PRIORITY = args.rt_priority
    seconds = args.seconds if args.seconds is not None else (10.0 if args.quick else 60.0)
    sim_seconds = 1.5 if args.quick else 3.0
    samples = 200 if args.quick else 1000
    OUT.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    print(
        f"bench_ros: {'quick' if args.quick else 'full'} run of {revision()}, Python {sys.version.split()[0]}, "
        f"RMW {os.environ.get('RMW_IMPLEMENTATION', 'default (rmw_fastrtps_cpp)')}, domains "
        f"{args.domain_base}..{args.domain_base + 7}, logs in {OUT.relative_to(REPO)} ({load()})"
        + (f"; realtime nodes at SCHED_RR {RT_PRIORITY}" if RT_PRIORITY else "")
    )
    sections = [
        ("speed", "lockstep speed", lambda: lockstep_speed(args.domain_base, sim_seconds)),
        ("tracking", "lockstep tracking", lambda: lockstep_tracking(args.domain_base + 1)),
        ("realtime", "realtime", lambda: realtime(args.domain_base + 3, seconds, samples, 5.0 if args.quick else 10.0)),
    ]
    for key, name, section in sections:
        if args.only and key not in args.only:
            continue
        try:
            section()
        except Exception as error:  # a section that cannot run is reported, the others still run
            print(f"  {name}: FAILED: {type(error).__name__}: {error}")
            row(name, "FAILED", "", False)

    print(f"\n== 4. summary ({load()}; {time.monotonic() - started:.0f} s)")
    width = max(len(r[0]) for r in ROWS)
    print(f"  {'figure':{width}s}  {'value':>22s}  {'target':24s}  result")
    for figure, value, target, met in ROWS:
        verdict = "" if met is None else ("met" if met else "MISSED")
        print(f"  {figure:{width}s}  {value:>22s}  {target:24s}  {verdict}")


if __name__ == "__main__":
    main()
