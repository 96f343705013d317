"""The 1 kHz control loop's cost against its physics, all measured in this run: prints figures and
ratios, asserts nothing.

    .venv/bin/python bench/bench_loop.py [--seconds S] [--only inprocess,twonode,realtime] [--domain-base 171]

Floor: one RK4 step (stewart_ros.model.integrators.rk4_step) + one inverse-dynamics evaluation
(stewart_ros.model.dynamics.inverse_dynamics), best of several rounds, in this process.
Overhead ratio R = CPU seconds of the loop's processes per simulated millisecond / floor.

* inprocess: the simulator with controller: computed_torque in lockstep, holding the platform, with no
  subscriber, then with an observer process subscribed to every state topic (R counts the simulator;
  the observer's own CPU is printed beside it). Targets R <= 1.5 and <= 3.
* twonode: simulator (lockstep) + inverse_dynamics (trigger: state) over DDS. Target R <= 6.
* realtime: simulator with controller: computed_torque in realtime for --seconds, with rerun_viz
  (saving an .rrd) and a 1 kHz observer, the paper's Section IV example: real-time factor
  (1.00 +- 0.01) and tracking (<= 0.5 mm, <= 0.1 deg).

Each section runs its nodes as processes with a ROS_DOMAIN_ID of its own and logs under
out/bench_loop/.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time
from pathlib import Path

import numpy as np

from stewart_ros.processes import start_node, start_process, stop_processes
from stewart_ros.ros.session import Session

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "bench_loop"
ROWS: list[tuple[str, str, str, str]] = []  # figure, value, floor or target, verdict

# A process that takes every message of the topics it is given (sys.argv[1]: "state" or "all"), as
# `ros2 topic echo`, a monitor or a recorder would: rclpy messages, reliable, depth 100.
OBSERVER = r"""
import sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from rosgraph_msgs.msg import Clock
rclpy.init()
node = rclpy.create_node("observer")
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
counts = {}
def counter(topic):
    def on_message(message):
        counts[topic] = counts.get(topic, 0) + 1
    return on_message
topics = [("platform/pose", PoseStamped), ("platform/twist", TwistStamped), ("joint_states", JointState),
          ("platform/odom", Odometry), ("/clock", Clock)]
if sys.argv[1] == "all":
    topics += [("leg_forces", Float64MultiArray), ("platform/desired_pose", PoseStamped),
               ("platform/desired_twist", TwistStamped)]
for topic, kind in topics:
    node.create_subscription(kind, topic, counter(topic), qos)
try:
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
except KeyboardInterrupt:
    pass
print(counts, flush=True)
"""


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f}"


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def best_of(function, repeats: int = 2000, rounds: int = 7) -> float:
    function()
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def floor_seconds() -> tuple[float, float]:
    """(one RK4 step, one inverse-dynamics evaluation), s, on the Section IV motion at t = 0.5 s."""
    from stewart_ros.model.dynamics import inverse_dynamics
    from stewart_ros.model.integrators import rk4_step
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.trajectories import PaperSectionIV

    platform = paper_platform()
    sample = PaperSectionIV(platform.home_position)(0.5)
    state = PlatformState(sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    tau = inverse_dynamics(platform, *sample)
    return best_of(lambda: rk4_step(platform, state, 0.0, 1e-3, lambda t: tau)), best_of(
        lambda: inverse_dynamics(platform, *sample)
    )


class Graph(Session):
    """rclpy in this process, reading /diagnostics."""

    def __init__(self, domain: int):
        from diagnostic_msgs.msg import DiagnosticArray

        super().__init__("bench_loop", environment={"ROS_DOMAIN_ID": str(domain)})
        self.status: dict[str, dict] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)

    def _on_diagnostics(self, message) -> None:
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            values["_received"] = time.monotonic()
            # When it was published (the node's wall clock): delivery can lag by seconds under load.
            values["_stamp"] = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
            self.status[status.name] = values

    def spin_until(self, predicate, timeout: float):
        """predicate()'s first true value; RuntimeError after timeout s."""
        found = []

        def holds() -> bool:
            found.append(predicate())
            return bool(found[-1])

        if not super().spin_until(holds, timeout):
            raise RuntimeError("timed out")
        return found[-1]

    def fresh_status(self, name: str, timeout: float = 30.0) -> dict:
        """A status of `name` received after now."""
        since = time.monotonic()
        return self.spin_until(lambda: (s := self.status.get(name)) and s["_received"] > since and s, timeout)


def environment(domain: int, section: str) -> tuple[dict, Path]:
    log_dir = OUT / section
    (log_dir / "ros_log").mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(log_dir / "ros_log"),
        PYTHONUNBUFFERED="1",
    )
    return env, log_dir


def measure_window(graph: Graph, status_name: str, pids: list[int], seconds: float) -> tuple[float, list[float]]:
    """(simulated s advanced, CPU s of each pid) over `seconds` of wall time."""
    first = graph.fresh_status(status_name)
    cpu0 = [cpu_seconds(pid) for pid in pids]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        graph.executor.spin_once(timeout_sec=0.05)
    last = graph.fresh_status(status_name)
    cpu1 = [cpu_seconds(pid) for pid in pids]
    return float(last["sim_time"]) - float(first["sim_time"]), [b - a for a, b in zip(cpu0, cpu1)]


def row(figure: str, value: str, reference: str = "", verdict: str = "") -> None:
    ROWS.append((figure, value, reference, verdict))
    print(f"  {figure}: {value}  {reference}  {verdict}", flush=True)


def inprocess(domain: int, seconds: float, floor: float) -> None:
    env, log_dir = environment(domain, "inprocess")
    graph = Graph(domain)
    processes = []
    try:
        simulator = start_node(
            "simulator", {"mode": "lockstep", "controller": "computed_torque"}, log_dir / "simulator.log", env
        )
        processes.append(simulator)
        graph.fresh_status("simulator: state", timeout=120.0)
        time.sleep(1.0)
        sim_s, (cpu,) = measure_window(graph, "simulator: state", [simulator.pid], seconds)
        ratio = cpu / (sim_s * 1e3) / floor
        row(
            "in-process lockstep, no subscriber: CPU per simulated ms",
            f"{cpu / (sim_s * 1e3) * 1e6:.1f} us",
            f"floor {floor * 1e6:.1f} us",
            f"R = {ratio:.2f} (target <= 1.5: {'met' if ratio <= 1.5 else 'MISSED'})",
        )
        row("in-process lockstep, no subscriber: speed", f"{sim_s / seconds:.2f} x real time")
        for topics, target in (("state", 3.0), ("all", None)):
            observer = start_process([sys.executable, "-c", OBSERVER, topics], log_dir / f"observer_{topics}.log", env)
            processes.append(observer)
            graph.spin_until(lambda: graph.node.count_subscribers("joint_states") >= 1, 60.0)
            time.sleep(3.0)  # discovery of every topic
            what = (
                "every state topic (pose, twist, joint_states, odom, /clock)"
                if topics == "state"
                else "every topic, commands and desired motion too"
            )
            # Two windows: a reliable reader that cannot keep up (a Python observer of a loop that runs
            # many times faster than real time) costs the writer more once its backlog has built up.
            for window in ("first", "second"):
                sim_s, (cpu, cpu_observer) = measure_window(
                    graph, "simulator: state", [simulator.pid, observer.pid], seconds
                )
                ratio = cpu / (sim_s * 1e3) / floor
                both = (cpu + cpu_observer) / (sim_s * 1e3) / floor
                verdict = f"R = {ratio:.2f}" + (
                    f" (target <= {target:g}: {'met' if ratio <= target else 'MISSED'})" if target else ""
                )
                row(
                    f"in-process lockstep, an observer of {what}, {window} {seconds:g} s: simulator CPU per simulated ms",
                    f"{cpu / (sim_s * 1e3) * 1e6:.1f} us",
                    f"floor {floor * 1e6:.1f} us",
                    f"{verdict}; with the observer's own CPU R = {both:.2f}",
                )
                row(
                    f"  step us ({breakdown(graph.status.get('simulator: state', {}))}); speed",
                    f"{sim_s / seconds:.2f} x real time",
                )
            stop_processes([observer])
            graph.spin_until(lambda: graph.node.count_subscribers("joint_states") == 0, 60.0)
    finally:
        stop_processes(processes)
        graph.close()


def breakdown(status: dict) -> str:
    keys = ("decode", "compute", "encode", "publish")
    return ", ".join(f"{k} {status.get(f'step_us_{k}', '?')}" for k in keys)


def twonode(domain: int, seconds: float, floor: float, executor: str) -> float:
    """Lockstep over DDS with the nodes on `executor`; returns simulated s per wall s."""
    env, log_dir = environment(domain, f"twonode_{executor}")
    env["STEWART_ROS_EXECUTOR"] = executor
    graph = Graph(domain)
    processes = []
    try:
        controller = start_node("inverse_dynamics", {"trigger": "state"}, log_dir / "inverse_dynamics.log", env)
        simulator = start_node("simulator", {"mode": "lockstep"}, log_dir / "simulator.log", env)
        processes += [controller, simulator]
        graph.spin_until(lambda: (s := graph.status.get("simulator: state")) and float(s["sim_time"]) > 0.5, 180.0)
        sim_s, (cpu_sim, cpu_ctl) = measure_window(graph, "simulator: state", [simulator.pid, controller.pid], seconds)
        per_ms = lambda cpu: cpu / (sim_s * 1e3) * 1e6  # noqa: E731 (us per simulated ms)
        ratio = (cpu_sim + cpu_ctl) / (sim_s * 1e3) / floor
        row(
            f"two-node lockstep ({executor} executor): CPU per simulated ms, simulator + controller",
            f"{per_ms(cpu_sim + cpu_ctl):.0f} us ({per_ms(cpu_sim):.0f} + {per_ms(cpu_ctl):.0f})",
            f"floor {floor * 1e6:.1f} us",
            f"R = {ratio:.1f} (target <= 6: {'met' if ratio <= 6 else 'MISSED'})",
        )
        for name, status_name, cpu in (
            ("simulator", "simulator: state", cpu_sim),
            ("controller", "inverse_dynamics: controller", cpu_ctl),
        ):
            status = graph.status.get(status_name, {})
            inside = sum(float(status.get(f"step_us_{k}", "nan")) for k in ("decode", "compute", "encode", "publish"))
            row(f"  {name} per step, us", breakdown(status), f"executor, take and the rest {per_ms(cpu) - inside:.0f}")
        speed = sim_s / seconds
        row(f"two-node lockstep ({executor} executor): speed", f"{speed:.2f} x real time")
        return speed
    finally:
        stop_processes(processes)
        graph.close()


def rcl_floor(domain: int, floor: float) -> float | None:
    """The bare exchange of one state and one command with no executor and no computation (bench/
    rcl_floor.py, the loop's message pattern): the fastest a two-process lockstep goes; x real time."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import rcl_floor as floor_script

    found = floor_script.measure(2000, domain)
    if found is None:
        row("bare rcl exchange (state + command, no executor)", "did not run")
        return None
    median, p90, cpu = found
    row(
        "bare rcl exchange (state + command, no executor): round trip",
        f"median {median * 1e6:.0f} us, p90 {p90 * 1e6:.0f} us",
        f"at most {1e-3 / median:.2f} x real time",
    )
    # What two processes spend per step on the exchange alone, in units of the floor: the least R
    # a two-node loop can reach with these messages, this middleware and rclpy.
    row(
        "bare rcl exchange: CPU per round trip, both processes",
        f"{cpu * 1e6:.0f} us",
        f"floor {floor * 1e6:.1f} us",
        f"R of the exchange alone = {cpu / floor:.1f}",
    )
    return 1e-3 / median


def realtime(domain: int, seconds: float, floor: float, two_node: bool = False) -> None:
    """60 s (seconds) of the realtime loop with rerun_viz and a 1 kHz observer: the simulator with its
    in-process controller, or (two_node) the simulator and inverse_dynamics with their default
    parameters, as `ros2 run` starts them: the real-time factor, the CPU and the tracking of Section IV."""
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.trajectories import PaperSectionIV

    shape = "two nodes" if two_node else "in-process"
    env, log_dir = environment(domain, "realtime_two_node" if two_node else "realtime")
    graph = Graph(domain)
    processes = []
    try:
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        poses: list[tuple[int, np.ndarray, np.ndarray]] = []

        def on_pose(message):
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            p, o = message.pose.position, message.pose.orientation
            poses.append((stamp, np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))

        graph.node.create_subscription(
            PoseStamped, "platform/pose", on_pose, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        )
        if two_node:
            controller = start_node("inverse_dynamics", {}, log_dir / "inverse_dynamics.log", env)
            simulator = start_node("simulator", {}, log_dir / "simulator.log", env)
        else:
            simulator = start_node(
                "simulator", {"mode": "realtime", "controller": "computed_torque"}, log_dir / "simulator.log", env
            )
        viz = start_node(
            "rerun_viz", {"output": "save", "rrd_path": str(log_dir / "run.rrd")}, log_dir / "rerun_viz.log", env
        )
        observer = start_process([sys.executable, "-c", OBSERVER, "state"], log_dir / "observer.log", env)
        processes += [simulator, viz, observer] + ([controller] if two_node else [])
        graph.fresh_status("simulator: state", timeout=120.0)
        # rerun_viz takes the viewers' stream (the desired motion's from the controller); the 1 kHz pose
        # goes to the observer and this process.
        graph.spin_until(
            lambda: (
                graph.node.count_subscribers("viewer/platform/desired_pose") >= 1
                and graph.node.count_subscribers("platform/pose") >= 2
            ),
            60.0,
        )
        time.sleep(2.0)
        publisher = start_node(
            "trajectory_publisher",
            {"trajectory": "section4", "stamp_zero": False, "use_sim_time": True, "start_delay": 1.0},
            log_dir / "trajectory_publisher.log",
            env,
        )
        processes.append(publisher)
        pids = [simulator.pid, viz.pid, observer.pid] + ([controller.pid] if two_node else [])
        first = graph.fresh_status("simulator: state")
        cpu0, wall0 = [cpu_seconds(pid) for pid in pids], time.monotonic()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            graph.executor.spin_once(timeout_sec=0.05)
        last = graph.fresh_status("simulator: state")
        wall = last["_stamp"] - first["_stamp"]
        rtf = (float(last["sim_time"]) - float(first["sim_time"])) / wall
        cpu = [cpu_seconds(pid) - c for pid, c in zip(pids, cpu0)]
        row(
            f"realtime {shape}, {seconds:.0f} s, with rerun_viz and a 1 kHz observer: real-time factor",
            f"{rtf:.4f}",
            "target 1.00 +- 0.01",
            "met" if abs(rtf - 1) <= 0.01 else "MISSED",
        )
        row(
            "  CPU share (simulator, rerun_viz, observer" + (", controller)" if two_node else ")"),
            ", ".join(f"{c / (time.monotonic() - wall0):.0%}" for c in cpu),
        )
        simulated_ms = (float(last["sim_time"]) - float(first["sim_time"])) * 1e3
        row(
            "  simulator CPU per simulated ms (states at 1 kHz to the observer and this process, at 100 Hz to rerun_viz)",
            f"{cpu[0] / simulated_ms * 1e6:.1f} us",
            f"floor {floor * 1e6:.1f} us",
            f"R = {cpu[0] / simulated_ms / floor:.2f}",
        )
        home = paper_platform().home_position
        motion = PaperSectionIV(home)
        stamps = np.array([p[0] for p in poses])
        # The motion's start on the simulation clock: the first state 0.1 mm above home, less the time the
        # desired motion takes to rise that far (bisection). A threshold at the start itself would take
        # the controller's settling at home (micrometres) for the motion.
        trajectory_start = None
        for stamp, position, _ in poses:
            rise = position[2] - home[2]
            if rise > 1e-4:
                low, high = 0.0, 1.0
                for _ in range(60):
                    middle = 0.5 * (low + high)
                    low, high = (middle, high) if motion(middle).position[2] - home[2] < rise else (low, middle)
                trajectory_start = stamp - low * 1e9
                break
        if trajectory_start is None or not len(stamps):
            row(f"realtime {shape} tracking", "the motion was not seen", "", "MISSED")
            return
        errors, angles = [], []
        from scipy.spatial.transform import Rotation

        for stamp, position, quaternion in poses:
            t = (stamp - trajectory_start) * 1e-9
            if 0 <= t <= 1.0:
                desired = motion(t)
                errors.append(np.linalg.norm(position - desired.position))
                relative = Rotation.from_matrix(desired.rotation).inv() * Rotation.from_quat(quaternion)
                angles.append(np.degrees(relative.magnitude()))
        worst, worst_angle = max(errors) * 1e3, max(angles)
        row(
            f"realtime {shape}, Section IV: max tracking error",
            f"{worst:.3f} mm, {worst_angle:.4f} deg",
            "target <= 0.5 mm, <= 0.1 deg",
            "met" if worst <= 0.5 and worst_angle <= 0.1 else "MISSED",
        )
    finally:
        stop_processes(processes)
        graph.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds per measurement window")
    parser.add_argument("--realtime-seconds", type=float, default=60.0)
    parser.add_argument("--only", default="inprocess,twonode,realtime,realtime-two-node")
    parser.add_argument("--domain-base", type=int, default=171)
    args = parser.parse_args()
    sections = set(args.only.split(","))
    rk4, inverse = floor_seconds()
    floor = rk4 + inverse
    print(
        f"bench_loop {datetime.datetime.now().isoformat(timespec='seconds')}, load average {load()} on "
        f"{os.cpu_count()} cores"
    )
    row(
        "floor: one RK4 step + one inverse-dynamics evaluation",
        f"{floor * 1e6:.1f} us",
        f"({rk4 * 1e6:.1f} + {inverse * 1e6:.1f} us)",
    )
    if "inprocess" in sections:
        inprocess(args.domain_base, args.seconds, floor)
    if "twonode" in sections:
        fastest = rcl_floor(args.domain_base + 5, floor)
        speeds = {
            executor: twonode(args.domain_base + 1 + k, args.seconds, floor, executor)
            for k, executor in enumerate(("single", "events"))
        }
        if fastest:
            for executor, speed in speeds.items():
                ratio = speed / fastest
                row(
                    f"two-node lockstep ({executor}) against the bare exchange",
                    f"{ratio:.2f}",
                    "target >= 0.8",
                    "met" if ratio >= 0.8 else "MISSED",
                )
    if "realtime" in sections:
        realtime(args.domain_base + 2, args.realtime_seconds, floor)
    if "realtime-two-node" in sections:
        realtime(args.domain_base + 3, args.realtime_seconds, floor, two_node=True)
    rk4_again, inverse_again = floor_seconds()
    print(f"\nfloor measured again at the end: {(rk4_again + inverse_again) * 1e6:.1f} us; load average {load()}")
    width = max(len(r[0]) for r in ROWS)
    print(f"\n{'figure':{width}s}  value")
    for figure, value, reference, verdict in ROWS:
        print(f"{figure:{width}s}  {value}  {reference}  {verdict}")


if __name__ == "__main__":
    main()
