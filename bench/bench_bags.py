"""The slow steps a newcomer meets, each beside its floor or peer of the same run: a fresh `colcon
build` and the first start after it (with the kernels compiled at build time, and without),
`bag record`'s stop after SIGINT, `bag play`'s pace and end, each node's `--help`, and how much
recording slows the lockstep loop.

    .venv/bin/python bench/bench_bags.py [--seconds S]

Figures only, no assertions (the tests check the behaviour with wide margins). Output: a table, the
date and the load average.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "bench_bags"
BIN = Path(sys.executable).parent
ROWS: list[tuple[str, str, str, str]] = []  # figure, measured, floor or peer, ratio


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def environment(section: str) -> dict:
    from stewart_ros import processes

    (OUT / section).mkdir(parents=True, exist_ok=True)
    return processes.ros_environment(OUT / section / "ros_log", domain_id=random.randint(1, 101))


def wait_for(path: Path, text: str, timeout: float = 120.0) -> float:
    """Seconds until ``text`` appears in the file ``path``."""
    started = time.monotonic()
    while time.monotonic() - started < timeout:
        if path.exists() and text in path.read_text():
            return time.monotonic() - started
        time.sleep(0.01)
    raise RuntimeError(f"no {text!r} in {path} within {timeout} s")


def timed(command: list, env: dict | None = None, runs: int = 5) -> float:
    """Median wall seconds of a command (output discarded)."""
    times = []
    for _ in range(runs):
        started = time.monotonic()
        subprocess.run(
            [str(c) for c in command], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=True
        )
        times.append(time.monotonic() - started)
    return statistics.median(times)


def bench_help() -> None:
    """Each node's --help against the interpreter's start and the import of rclpy alone."""
    python = timed([sys.executable, "-c", "pass"])
    rclpy = timed([sys.executable, "-c", "import rclpy"])
    ROWS.append(("python -c pass (floor)", f"{python:.2f} s", "", ""))
    ROWS.append(("python -c 'import rclpy' (peer)", f"{rclpy:.2f} s", f"floor {python:.2f} s", f"{rclpy / python:.1f}"))
    for node in ("simulator", "inverse_dynamics", "trajectory_publisher", "rerun_viz", "stewart-ros"):
        seconds = timed([BIN / node, "--help"])
        ROWS.append((f"{node} --help", f"{seconds:.2f} s", f"import rclpy {rclpy:.2f} s", f"{seconds / rclpy:.1f}"))


def bench_record_and_play(seconds: float) -> None:
    """A realtime simulator and controller running; `bag record` of the contract's topics for
    ``seconds``, stopped by SIGINT: the time to exit against an idle recorder's; then that bag played
    at rate 1 into a second recorder (keep-all, as rosbag2's): the pass against the bag's duration,
    and the whole command against it."""
    from stewart_ros import processes
    from stewart_ros.bags.store import read_bag

    env = environment("record")
    out = OUT / "record"
    for old in out.glob("bag*"):
        shutil.rmtree(old)
    nodes = [
        processes.start_node("simulator", {}, out / "simulator.log", env),
        processes.start_node("inverse_dynamics", {}, out / "inverse_dynamics.log", env),
        processes.start_node("trajectory_publisher", {"trajectory": "section4"}, out / "trajectory.log", env),
    ]
    record = [sys.executable, "-m", "stewart_ros.apps.cli", "bag", "record"]
    try:
        for name in ("simulator", "inverse_dynamics"):
            wait_for(out / f"{name}.log", "numba kernels:")
        stops = {}
        for label, arguments in (
            ("idle (no topic published)", ["idle/none"]),
            ("busy", []),
            ("busy, --use-sim-time", ["--use-sim-time"]),
        ):
            bag = out / f"bag_{len(stops)}"
            log = out / f"record_{len(stops)}.log"
            with open(log, "w") as stream:
                recorder = subprocess.Popen(
                    [*record, "-o", str(bag), *arguments], stdout=stream, stderr=subprocess.STDOUT, env=env
                )
            wait_for(log, "recording to")
            if label != "idle (no topic published)":
                wait_for(log, "first message on /platform/pose")
            time.sleep(seconds)
            started = time.monotonic()
            recorder.send_signal(signal.SIGINT)
            recorder.wait(60)
            stops[label] = time.monotonic() - started
        idle = stops.pop("idle (no topic published)")
        for label, stop_s in stops.items():
            ROWS.append(
                (
                    f"bag record stop after SIGINT, {label}",
                    f"{stop_s:.2f} s",
                    f"idle recorder {idle:.2f} s",
                    f"{stop_s / idle:.1f}",
                )
            )
    finally:
        processes.stop_processes(nodes)
    bag = out / "bag_1"
    recorded = read_bag(bag)
    duration = (recorded.messages[-1][1] - recorded.messages[0][1]) * 1e-9
    env = environment("play")
    log = out / "replay.log"
    with open(log, "w") as stream:
        recorder = subprocess.Popen(
            [*record, "-o", str(out / "bag_replay")], stdout=stream, stderr=subprocess.STDOUT, env=env
        )
    wait_for(log, "recording to")
    started = time.monotonic()
    player = subprocess.Popen(
        [BIN / "stewart-ros", "bag", "play", str(bag), "--wait-for-subscribers", "20"],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines = []
    for line in player.stdout:  # each line with the time it came
        lines.append((time.monotonic() - started, line))
    player.wait()
    total = time.monotonic() - started
    recorder.send_signal(signal.SIGINT)
    recorder.wait(60)
    text = "".join(line for _, line in lines)
    found = re.search(r"the last in ([\d.]+) s", text)
    played = float(found[1]) if found else float("nan")
    playing = next((t for t, line in lines if line.startswith("playing")), float("nan"))
    ended = next((t for t, line in lines if line.startswith("played")), float("nan"))
    count = len(recorded.messages)
    ROWS.append(
        (
            f"bag play, rate 1, {count} messages on {len(recorded.topics)} topics: the pass",
            f"{played:.3f} s",
            f"bag duration {duration:.3f} s",
            f"{played / duration:.4f}",
        )
    )
    ROWS.append(
        ("bag play: the whole command", f"{total:.2f} s", f"bag duration {duration:.3f} s", f"{total / duration:.2f}")
    )
    ROWS.append(("  of which start-up and matching the subscriber (to 'playing')", f"{playing:.2f} s", "", ""))
    ROWS.append(("  of which acknowledgements (pass end to 'played')", f"{ended - playing - played:.2f} s", "", ""))
    ROWS.append(("  of which the exit (after 'played')", f"{total - ended:.2f} s", "", ""))


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_rate(env: dict, out: Path, in_process: bool, recorder: bool, seconds: float) -> float:
    """Simulated seconds per wall second of a lockstep loop (the simulator's own real_time_factor in
    /diagnostics, median over the last ``seconds``), with or without `bag record` of the contract's
    topics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from stewart_ros import processes
    from stewart_ros.ros.session import Session

    tag = f"{'inproc' if in_process else 'two_node'}_{'rec' if recorder else 'norec'}"
    simulator = {"mode": "lockstep", **({"controller": "computed_torque"} if in_process else {})}
    nodes = [processes.start_node("simulator", simulator, out / f"simulator_{tag}.log", env)]
    if not in_process:
        nodes.append(processes.start_node("inverse_dynamics", {"trigger": "state"}, out / f"controller_{tag}.log", env))
    session = Session(f"bench_bags_{tag}", environment=env)
    factors = []

    def on_diagnostics(message) -> None:
        for status in message.status:
            if status.name.startswith("simulator"):
                values = {v.key: v.value for v in status.values}
                if "real_time_factor" in values and float(values["real_time_factor"]) > 0:
                    factors.append(float(values["real_time_factor"]))

    session.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    bag_process = None
    try:
        wait_for(out / f"simulator_{tag}.log", "numba kernels:")
        if recorder:
            log = out / f"record_{tag}.log"
            shutil.rmtree(out / f"bag_{tag}", ignore_errors=True)
            with open(log, "w") as stream:
                bag_process = subprocess.Popen(
                    [sys.executable, "-m", "stewart_ros.apps.cli", "bag", "record", "-o", str(out / f"bag_{tag}")],
                    stdout=stream,
                    stderr=subprocess.STDOUT,
                    env=env,
                )
            wait_for(log, "recording to")
        nodes.append(
            processes.start_node("trajectory_publisher", {"trajectory": "section4"}, out / f"trajectory_{tag}.log", env)
        )
        session.spin_for(3.0)  # the motion started, discovery settled
        factors.clear()
        session.spin_for(seconds)
        recorder_cpu = cpu_seconds(bag_process.pid) if bag_process is not None else 0.0
    finally:
        if bag_process is not None:
            bag_process.send_signal(signal.SIGINT)
            bag_process.wait(60)
        session.close()
        processes.stop_processes(nodes)
    if bag_process is not None:
        written = re.search(r"wrote (\d+) messages", (out / f"record_{tag}.log").read_text())
        if written and int(written[1]):
            ROWS.append(
                (
                    f"  bag record's CPU per message ({'in-process' if in_process else 'two nodes'}, "
                    f"{written[1]} messages, start-up included)",
                    f"{recorder_cpu / int(written[1]) * 1e6:.0f} us",
                    "",
                    "",
                )
            )
    return statistics.median(factors) if factors else float("nan")


def bench_lockstep(seconds: float) -> None:
    env = environment("lockstep")
    out = OUT / "lockstep"
    for in_process in (True, False):
        name = "in-process controller" if in_process else "two nodes over DDS"
        mark = len(ROWS)
        bare = lockstep_rate(env, out, in_process, False, seconds)
        recorded = lockstep_rate(env, out, in_process, True, seconds)
        ROWS.insert(
            mark,
            (
                f"lockstep, {name}, with bag record: x real time",
                f"{recorded:.2f}",
                f"without {bare:.2f}",
                f"{recorded / bare:.2f}",
            ),
        )


def first_start(prefix: Path, env: dict, out: Path) -> tuple[float, str]:
    """Seconds from starting the simulator and the inverse-dynamics node of an install to the first
    platform/pose, and the simulator's kernel report."""
    from geometry_msgs.msg import PoseStamped

    from stewart_ros import processes
    from stewart_ros.ros.session import Session
    from stewart_ros.ros.topics import STATE_QOS

    session = Session(f"bench_first_start_{out.name}", environment=env)
    poses = []
    session.node.create_subscription(PoseStamped, "platform/pose", lambda m: poses.append(time.monotonic()), STATE_QOS)
    started = time.monotonic()
    nodes = [
        processes.start_process([str(prefix / "lib" / "stewart_ros" / name)], out / f"{name}.log", env)
        for name in ("simulator", "inverse_dynamics")
    ]
    try:
        session.spin_until(lambda: bool(poses), 300)
    finally:
        processes.stop_processes(nodes)
        session.close()
    report = re.search(r"numba kernels: [^\n]*", (out / "simulator.log").read_text())
    return (poses[0] - started if poses else float("nan")), (report[0][:90] if report else "")


def bench_build() -> None:
    """A fresh colcon workspace built twice, with the kernels compiled at build time and without
    (STEWART_ROS_BUILD_KERNELS=0), and the first start of each."""
    site = f"lib/python{sys.version_info[0]}.{sys.version_info[1]}/site-packages"
    results = {}
    for label, kernels in (("kernels built", "1"), ("kernels not built", "0")):
        workspace = OUT / f"colcon_{kernels}"
        shutil.rmtree(workspace, ignore_errors=True)
        shutil.copytree(
            REPO,
            workspace / "src" / "stewart_ros",
            ignore=shutil.ignore_patterns(
                ".git",
                ".venv",
                "build",
                "install",
                "log",
                "out",
                ".test_artifacts",
                ".pytest_cache",
                "__pycache__",
                "*.egg-info",
                "node_modules",
            ),
        )
        env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH", "NUMBA_CACHE_DIR")}
        env.update(COLCON_HOME=str(workspace / "colcon_home"), STEWART_ROS_BUILD_KERNELS=kernels)
        started = time.monotonic()
        subprocess.run(
            [BIN / "colcon", "build"],
            cwd=workspace,
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        build = time.monotonic() - started
        prefix = workspace / "install" / "stewart_ros"
        run_env = environment(f"first_start_{kernels}")
        run_env.update(AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(prefix / site))
        results[label] = (build, *first_start(prefix, run_env, OUT / f"first_start_{kernels}"))
    (build_with, start_with, report_with), (build_without, start_without, report_without) = results.values()
    ROWS.append(
        (
            "colcon build, fresh workspace, kernels compiled into the install",
            f"{build_with:.1f} s",
            f"without {build_without:.1f} s",
            f"+{build_with - build_without:.1f} s",
        )
    )
    ROWS.append(
        (
            "first platform/pose after starting the nodes of that install",
            f"{start_with:.2f} s",
            f"without {start_without:.2f} s",
            f"{start_with / start_without:.2f}",
        )
    )
    ROWS.append((f"  simulator: {report_with}", "", "", ""))
    ROWS.append((f"  without: {report_without}", "", "", ""))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=9.0, help="s recorded, and of each lockstep window")
    parser.add_argument("--only", choices=("build", "help", "bags", "lockstep"), help="one section")
    args = parser.parse_args()
    started = time.strftime("%Y-%m-%d %H:%M")
    print(f"bench_bags, {started}, {load()}")
    if args.only in (None, "build"):
        bench_build()
    if args.only in (None, "help"):
        bench_help()
    if args.only in (None, "bags"):
        bench_record_and_play(args.seconds)
    if args.only in (None, "lockstep"):
        bench_lockstep(args.seconds)
    width = max(len(r[0]) for r in ROWS)
    print(f"\n{'figure':{width}}  {'measured':>10}  {'floor or peer':28}  ratio")
    for figure, value, floor, ratio in ROWS:
        print(f"{figure:{width}}  {value:>10}  {floor:28}  {ratio}")
    print(f"\n{time.strftime('%Y-%m-%d %H:%M')}, {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
