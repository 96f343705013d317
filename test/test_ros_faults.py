"""Faults (issue 5, "Reliability"): a dying controller, a restarted simulator, a command flood, a lossy
link, a short outage, a trajectory through a singularity and a bag recorder stopped mid-flow. Each
must give a clear, logged, observable reaction, and the loop must go on. Real node processes over
real DDS.

The realtime loop of these tests: the simulator in realtime mode (physics at 1 kHz, states and
/clock at 500 Hz to spare the shared 2-core machine) and inverse_dynamics with ``use_sim_time`` and
``trigger: timer`` at 500 Hz, holding the platform at home by computed torque. Timing is asserted in
simulation time where the contract defines it (command_timeout), otherwise only through generous
wall-clock timeouts; the figures are printed (``pytest -s``).

The lossy link: with root and iproute2, the controller runs in a network namespace of its own and
packets are dropped on the veth pair (this kernel has no netem: a BPF classifier drops them);
otherwise that test is skipped with the reason. A relay in this process (the shim) drops and delays
whole commands instead; it runs everywhere.

The stopped bag recorder: test/test_bags.py already closes a bag with SIGINT after a real run and
with SIGTERM after 2000 acknowledged messages (none lost); the case here is the one it leaves out,
the signal arriving while messages are still flowing. STEWART_FLOOD_SECONDS shortens the flood.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_ros.model.platform import default_platform_path, paper_platform
from stewart_ros.model.rotations import exp_so3
from stewart_ros.ros import conversions

import reference
from ros_helpers import (
    BIN,
    COMMANDS,
    LATCHED,
    STARTUP_TIMEOUT,
    WARN,
    NodeProcess,
    RosSession,
    TopicLog,
    child_environment,
    node_command,
    pose_arrays,
    stamp_ns,
    statuses,
    wait_for_status,
    wait_until,
)

SIM_STATUS = "simulator: state"
ID_STATUS = "inverse_dynamics: controller"
VIZ_STATUS = "rerun_viz: logging"
MS = 1_000_000  # ns
PUBLISH_RATE = 500.0  # Hz, the simulator's states and /clock
# Half speed: these tests are about what a fault does (stale commands, restarts, lost links), not about
# whether the machine holds a 1 kHz loop in real time (bench/bench_loop.py measures that). At full
# speed, on two cores shared with a browser or another test run, the timer-driven controller fell to
# 200 of its 500 commands a second and the loop, already behind, lost the platform; at half speed it
# has twice the wall time per step. Simulation-time figures (command_timeout, stamps) do not change.
REAL_TIME_FACTOR = 0.5
REALTIME = {"mode": "realtime", "publish_rate": PUBLISH_RATE, "real_time_factor": REAL_TIME_FACTOR}
CONTROLLER = {"use_sim_time": True, "trigger": "timer", "rate": PUBLISH_RATE}
COMMAND_TIMEOUT = 0.1  # s, the simulator's default
TRACKING = 0.5e-3  # m: "tracks" = this close to the held pose for TRACKED consecutive states
TRACKED = 250  # states, 0.5 s of simulation time at 500 Hz
# m: "holds the platform" under lost or dropped commands. Best-effort leg_forces are replaced by the
# next one 2 ms later and the simulator holds the last: at 20 % loss, a stale command (50 lost in a
# row) has odds of 0.2^50, and a held 2 ms-old command moves the platform by micrometres.
HELD = 1e-3
RECOVERY_TIMEOUT = 120.0  # s of wall time: a node process start (imports, numba cache) on a loaded machine


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


# -- helpers ---------------------------------------------------------------------------------------


class Observer:
    """The test's view of the loop: the simulator's state and every node's diagnostics."""

    def __init__(self, ros: RosSession, name: str = "fault_observer"):
        self.ros = ros
        self.node = ros.node(name)
        self.joints = TopicLog(self.node, JointState, "joint_states")
        self.poses = TopicLog(self.node, PoseStamped, "platform/pose")
        self.diagnostics = TopicLog(self.node, DiagnosticArray, "/diagnostics")

    def start(self) -> None:
        self.ros.add(self.node)

    def wait(self, predicate, timeout: float, what: str, alive: list[NodeProcess] = ()):
        """Poll predicate; fail at once (with the logs) when one of `alive` exits."""

        def check():
            for process in alive:
                if not process.running():
                    raise AssertionError(f"{process.command[2] if len(process.command) > 2 else process.command} "
                                         f"exited with {process.popen.returncode} while waiting for {what}:\n"
                                         f"{process.describe()}")  # fmt: skip
            return predicate()

        try:
            return self.ros.wait_until(check, timeout, what)
        except AssertionError as error:
            if "timed out" in str(error):
                logs = "\n\n".join(p.describe() for p in alive)
                raise AssertionError(f"{error}\n{logs}") from None
            raise

    def tracking_index(self, target, start: int, timeout: float, alive=(), tolerance: float = TRACKING,
                       count: int = TRACKED) -> int:  # fmt: skip
        """Index of the state that completes `count` consecutive states within `tolerance` of
        `target` (position, m), from index `start` on."""
        found = {}

        def predicate():
            messages = self.poses.snapshot()
            run = found.get("run", 0)
            for index in range(found.get("next", start), len(messages)):
                error = np.linalg.norm(pose_arrays(messages[index])[0] - target)
                run = run + 1 if error <= tolerance else 0
                if run >= count:
                    found["index"] = index
                    return True
            found["next"], found["run"] = len(messages), run
            return False

        self.wait(predicate, timeout, f"{count} consecutive states within {tolerance * 1e3:g} mm of "
                  f"{np.round(np.asarray(target) * 1e3, 3).tolist()} mm", alive)  # fmt: skip
        return found["index"]

    def status_values(self, name: str, start: int = 0) -> list:
        return statuses(self.diagnostics, name, start)


def wait_for_loop(observer: Observer, alive, target) -> int:
    """The realtime loop is up (the simulator has left its start-up hold) and the platform settled
    at `target`; the index of the state that completes the settling."""
    observer.wait(lambda: any(s.values.get("holding") == "False" for s in observer.status_values(SIM_STATUS)),
                  RECOVERY_TIMEOUT, "the simulator released by a first command", alive)  # fmt: skip
    return observer.tracking_index(target, 0, RECOVERY_TIMEOUT, alive)


def position_errors(messages, target) -> np.ndarray:
    return np.array([np.linalg.norm(pose_arrays(m)[0] - target) for m in messages])


def effort(message) -> tuple:
    return tuple(message.effort)


def log_text(process: NodeProcess) -> str:
    """The process's output so far (also after NodeProcess.stop, which closes the log)."""
    try:
        return process.log_path.read_text(errors="replace")
    except OSError:
        return ""


def assert_no_traceback(*processes: NodeProcess) -> None:
    for process in processes:
        assert "Traceback" not in log_text(process), f"{' '.join(process.command)}\n{log_text(process)[-4000:]}"


# -- a dying controller ----------------------------------------------------------------------------


def test_killed_controller_zeroes_forces_reports_stale_and_a_new_one_takes_over(ros, processes, platform):
    home = platform.home_position
    observer = Observer(ros)
    observer.start()
    simulator = processes.start("simulator", REALTIME)
    controller = processes.start("inverse_dynamics", CONTROLLER, tag="inverse_dynamics_1")
    wait_for_loop(observer, [simulator, controller], home)

    kill_joint, kill_diag = len(observer.joints), len(observer.diagnostics)
    kill_wall = time.monotonic()
    controller.popen.kill()  # SIGKILL: no goodbye, no last command
    assert controller.popen.wait(10.0) == -signal.SIGKILL

    # Zero forces once the last command is older than command_timeout (simulation time).
    zero_index, zero = observer.joints.find(lambda m: not any(m.effort), RECOVERY_TIMEOUT, kill_joint,
                                            "zero forces after the controller died")  # fmt: skip
    zero_wall = observer.joints.arrivals[zero_index]
    history = observer.joints.snapshot(0)[: zero_index]
    status = wait_for_status(observer.diagnostics, SIM_STATUS, lambda s: s.values.get("stale_commands") == "True",
                             30.0, kill_diag, "reporting the stale command")  # fmt: skip
    assert status.level == WARN and "stale" in status.message, status
    # When the last command arrived, by the simulator's clock. The states cannot tell: a held command
    # and a new one of the same value (a timer-driven controller that got no new state) look alike.
    last_command_ns = round(float(status.values["last_command_time"]) * 1e9)
    period = 1.0 / PUBLISH_RATE
    # Held until the last state with forces, zero from the first without: bounds that states the
    # observer misses can only widen. (Once the first zero state seen came 214 ms after the command,
    # 1 s of wall time after the kill: a late zero or missed states, that check could not tell.)
    held = [m for m in history if any(m.effort)]
    held_at_least = (stamp_ns(held[-1].header.stamp) - last_command_ns) * 1e-9
    held_at_most = (stamp_ns(zero.header.stamp) - last_command_ns) * 1e-9
    print(f"\ncontroller SIGKILLed: last command held {held_at_least * 1e3:.1f}..{held_at_most * 1e3:.1f} ms of "
          f"simulation time, then zero forces ({(zero_wall - kill_wall) * 1e3:.0f} ms of wall time after the kill)")
    assert held_at_least <= COMMAND_TIMEOUT + period, held_at_least  # not held beyond the timeout
    assert held_at_most >= COMMAND_TIMEOUT, held_at_most  # not zeroed before it
    # The states before agree: the last command (or one of equal value) was applied until then.
    last = [m for m in history if stamp_ns(m.header.stamp) > last_command_ns]
    assert last and all(effort(m) == effort(last[0]) and any(m.effort) for m in last)
    wait_until(lambda: "leg_forces stale" in simulator.output(), 30.0, "the simulator's stale warning in its log")

    # Without forces the platform falls onto its end stops; the simulator goes on (no fault).
    fallen = observer.wait(lambda: [s for s in observer.status_values(SIM_STATUS, kill_diag)
                                    if s.values.get("legs_at_limit", "none") != "none"], 30.0,
                           "the platform resting on its end stops", [simulator])  # fmt: skip
    lowest = min(pose_arrays(m)[0][2] for m in observer.poses.snapshot(0)[-200:])
    print(f"platform fell to z = {lowest * 1e3:.1f} mm (home {home[2] * 1e3:.1f} mm); simulator: "
          f"{fallen[0].message!r}")

    restart_joint, restart_diag, restart_pose = len(observer.joints), len(observer.diagnostics), len(observer.poses)
    restart_wall = time.monotonic()
    replacement = processes.start("inverse_dynamics", CONTROLLER, tag="inverse_dynamics_2")
    fresh_index, _ = observer.joints.find(lambda m: any(m.effort), RECOVERY_TIMEOUT, restart_joint,
                                          "forces from the new controller")  # fmt: skip
    fresh_wall = observer.joints.arrivals[fresh_index]
    status = wait_for_status(observer.diagnostics, SIM_STATUS, lambda s: s.values.get("stale_commands") == "False",
                             RECOVERY_TIMEOUT, restart_diag, "commands fresh again")  # fmt: skip
    tracked = observer.tracking_index(home, restart_pose, RECOVERY_TIMEOUT, [simulator, replacement])
    settle = (stamp_ns(observer.poses.snapshot(tracked)[0].header.stamp)
              - stamp_ns(observer.joints.snapshot(fresh_index)[0].header.stamp)) * 1e-9  # fmt: skip
    print(f"new controller: first command {fresh_wall - restart_wall:.2f} s (wall) after its start, back within "
          f"{TRACKING * 1e3:g} mm of home for {TRACKED} states {settle:.2f} s (simulation time) after its first "
          f"command; simulator status {status.message!r}")
    assert simulator.running() and replacement.running()
    assert not [s for s in observer.status_values(SIM_STATUS) if s.level > WARN], "the simulator faulted"
    assert "leg_forces fresh again" in simulator.output()
    assert_no_traceback(simulator, replacement)


# -- a restarted simulator -------------------------------------------------------------------------


def rrd_translations(rrd: Path) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns, platform translations) logged by rerun_viz, in file order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    times, translations = [], []
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static or chunk.entity_path != "/world/platform":
            continue
        batch = chunk.to_record_batch()
        if "Transform3D:translation" not in batch.schema.names:
            continue
        times += batch.column("sim_time").cast(pa.int64()).to_pylist()
        translations += [t[0] for t in batch.column("Transform3D:translation").to_pylist()]
    return np.array(times, dtype=np.int64), np.array(translations, dtype=float).reshape(-1, 3)


FIRST_RUN = 15_000 * MS  # simulation time of the first simulator's run


def test_restarted_simulator_is_controlled_again_without_restarting_the_other_nodes(ros, processes, platform,
                                                                                   tmp_path):  # fmt: skip
    """SIGINT the simulator and start a new one (whose clock starts again at 0, with the platform 5 mm
    above home): inverse_dynamics and rerun_viz notice the time jump, say so and go on; the new run is
    controlled (commands again, the platform pulled back to the held pose, home)."""
    home = platform.home_position
    offset = np.array([0.0, 0.0, 0.005])
    rrd = tmp_path / "restart.rrd"
    observer = Observer(ros)
    observer.start()
    controller = processes.start("inverse_dynamics", CONTROLLER)
    viz = processes.start("rerun_viz", {"output": "save", "rrd_path": str(rrd), "max_rate": 100.0},
                          executable=BIN / "rerun_viz")  # fmt: skip
    first = processes.start("simulator", REALTIME, tag="simulator_1")
    wait_for_loop(observer, [first, controller, viz], home)
    # rerun_viz is the slowest to start (it imports rerun): 2 s more of the first run once it listens.
    # (It takes the simulator's viewers' stream, stewart_ros.ros.viewer_stream.)
    observer.wait(lambda: observer.node.count_subscribers("viewer/joint_states") >= 1, RECOVERY_TIMEOUT,
                  "rerun_viz subscribed", [first, controller, viz])
    start = len(observer.poses)
    # And at least FIRST_RUN: rerun_viz sees the time jump only if it discovers the new simulator before
    # that one's clock passes the first run's last stamp. Under the full suite it once took over 4 s.
    end_of_first = max(stamp_ns(observer.poses.latest().header.stamp) + 2_000 * MS, FIRST_RUN)
    observer.poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= end_of_first, RECOVERY_TIMEOUT, start,
                            "2 s more of the first run")  # fmt: skip
    code, seconds = first.signal_and_wait(signal.SIGINT)
    assert code == 0, first.describe()
    first_last = stamp_ns(observer.poses.latest().header.stamp)

    restart_pose, restart_diag = len(observer.poses), len(observer.diagnostics)
    viz_jumps = int(observer.status_values(VIZ_STATUS)[-1].values["time_jumps"])
    # DDS discovery of a new participant takes 0-3 s here, and the simulator publishes nothing to a
    # reader it has not yet matched. The controller is paused while the new simulator starts, so the
    # platform stays in its start-up hold at the offset until the observer and rerun_viz have seen it
    # there; then the controller resumes and must take over the new run.
    controller.popen.send_signal(signal.SIGSTOP)
    try:
        restart_wall = time.monotonic()
        second = processes.start("simulator", dict(REALTIME, initial_position=(home + offset).tolist()),
                                 tag="simulator_2")  # fmt: skip
        alive = [second, controller, viz]
        # The new run's poses are those whose clock started again (stamps before the first run's last).
        observer.wait(lambda: [m for m in observer.poses.snapshot(restart_pose) if stamp_ns(m.header.stamp) < first_last],
                      RECOVERY_TIMEOUT, "a pose of the new simulator", alive)  # fmt: skip
        wait_for_status(observer.diagnostics, VIZ_STATUS,
                        lambda s: int(s.values["time_jumps"]) > viz_jumps and s.values["last_logged_stamp"] != "none"
                        and float(s.values["last_logged_stamp"]) * 1e9 < first_last, RECOVERY_TIMEOUT, restart_diag,
                        "rerun_viz logging the new run")  # fmt: skip
    finally:
        controller.popen.send_signal(signal.SIGCONT)
    observer.wait(lambda: [s for s in observer.status_values(SIM_STATUS, restart_diag)
                            if s.values.get("holding") == "False"], RECOVERY_TIMEOUT,
                  "the new simulator released by a command", alive)  # fmt: skip
    tracked = observer.tracking_index(home, restart_pose, RECOVERY_TIMEOUT, alive)
    second_poses = [m for m in observer.poses.snapshot(restart_pose) if stamp_ns(m.header.stamp) < first_last]
    start_error = np.linalg.norm(pose_arrays(second_poses[0])[0] - home)
    tracked_stamp = stamp_ns(observer.poses.snapshot(tracked)[0].header.stamp)
    print(f"\nsimulator restarted (first run ended at t = {first_last * 1e-9:.3f} s, SIGINT exit {code} in "
          f"{seconds:.2f} s); the new one started {start_error * 1e3:.2f} mm from home, back within "
          f"{TRACKING * 1e3:g} mm for {TRACKED} states at t = {tracked_stamp * 1e-9:.3f} s, "
          f"{observer.poses.arrivals[tracked] - restart_wall:.1f} s (wall) after its start")
    assert start_error >= 4e-3  # the platform did start where the new simulator put it

    controller_status = wait_for_status(observer.diagnostics, ID_STATUS, lambda s: True, RECOVERY_TIMEOUT,
                                        restart_diag, "the controller's diagnostics on the new clock")  # fmt: skip
    assert int(controller_status.values["commands_published"]) > 0 and controller_status.values["mode"] == "hold"
    wait_until(lambda: "time jumped back" in controller.output(), 30.0, "inverse_dynamics logging the time jump")
    wait_until(lambda: "time jumped back" in viz.output(), 30.0, "rerun_viz logging the time jump")
    print(f"inverse_dynamics: {[l for l in controller.output().splitlines() if 'jumped' in l][0].strip()}")
    print(f"rerun_viz: {[l for l in viz.output().splitlines() if 'jumped' in l][0].strip()}")

    assert controller.running() and viz.running()
    assert viz.stop() == 0, viz.describe()
    times, translations = rrd_translations(rrd)
    assert times.size, "rerun_viz logged nothing"
    back = np.flatnonzero(np.diff(times) < 0)
    lifted = translations[:, 2] > home[2] + 2e-3
    print(f"rerun_viz .rrd: {times.size} platform poses, {back.size} jump(s) back in sim_time, {lifted.sum()} "
          f"logged poses more than 2 mm above home (the second run's start)")
    assert lifted.any(), "the .rrd has nothing of the second run's start"
    assert back.size >= 1, "the .rrd's sim_time never goes back: the second run is missing"
    assert_no_traceback(second, controller, viz)


# -- a command flood -------------------------------------------------------------------------------

FLOOD_SECONDS = float(os.environ.get("STEWART_FLOOD_SECONDS", "10"))
FLOOD_SCRIPT = textwrap.dedent("""
    # A leg_forces publisher at a fixed rate (catching up in bursts when late), in its own process so
    # that it does not share the test's GIL. Prints its publishing window (CLOCK_MONOTONIC) as JSON.
    import json, sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    rate, seconds = float(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("flood")
    publisher = node.create_publisher(Float64MultiArray, "leg_forces",
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 60.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    messages = [Float64MultiArray(data=[v, -v, v, -v, v, -v]) for v in (1e-3, -1e-3)]  # no net push
    # Its acknowledgement: the simulator's side has matched too (each side discovers the other on its own).
    publisher.publish(messages[1])
    publisher.wait_for_all_acked(Duration(seconds=60.0))
    sent, start = 0, time.monotonic()
    while True:
        elapsed = time.monotonic() - start
        if elapsed >= seconds:
            break
        due = min(int(elapsed * rate) + 1, int(seconds * rate))
        while sent < due:
            publisher.publish(messages[sent % 2])
            sent += 1
        ahead = sent / rate - (time.monotonic() - start)
        if ahead > 0.002:
            time.sleep(ahead - 0.001)
    end = time.monotonic()
    print(json.dumps({"sent": sent, "start": start, "end": end, "rate": sent / (end - start)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
""")


def zero_gravity_platform(folder: Path) -> Path:
    """The paper platform without gravity: under the flood's tiny alternating forces it stays at home,
    so the simulator does the same physics in both phases with no controller."""
    data = yaml.safe_load(default_platform_path().read_text())
    data["platform"]["gravity"] = [0.0, 0.0, 0.0]
    path = folder / "zero_gravity_platform.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run_publisher(rate: float, seconds: float, log: Path) -> dict:
    import json

    done = subprocess.run([sys.executable, "-c", FLOOD_SCRIPT, str(rate), str(seconds)], capture_output=True,
                          text=True, timeout=seconds + 120, env=child_environment())  # fmt: skip
    log.write_text(done.stdout + done.stderr)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def logged(log: TopicLog) -> tuple[list, np.ndarray]:
    """(messages, arrival times) of a TopicLog, consistent with each other."""
    messages = log.snapshot()
    return messages, np.array(log.arrivals[: len(messages)])


def phase_figures(observer: Observer, window: dict, cpu_seconds: float) -> dict:
    """What the simulator did while one publisher ran: RTF from /diagnostics (simulated time over the
    simulator's own wall clock, between its first and last status in the window; and the per-second
    values it measured), states received here per wall second and gaps in their stamps."""
    start, end = window["start"], window["end"]
    arrays, arrivals = logged(observer.diagnostics)
    entries = [(array, status) for array, a in zip(arrays, arrivals) if start <= a <= end
               for status in array.status if status.name == SIM_STATUS]  # fmt: skip
    values = [{kv.key: kv.value for kv in status.values} for _, status in entries]
    rtf = float("nan")
    if len(entries) >= 2:
        walls = [stamp_ns(array.header.stamp) * 1e-9 for array, _ in entries]
        rtf = (float(values[-1]["sim_time"]) - float(values[0]["sim_time"])) / (walls[-1] - walls[0])
    per_second = [float(v["real_time_factor"]) for v in values[1:]]  # the first may straddle the start
    joints, arrivals = logged(observer.joints)
    inside = (arrivals >= start) & (arrivals <= end)
    stamps = np.array([stamp_ns(m.header.stamp) for m, keep in zip(joints, inside) if keep], dtype=np.int64)
    per_wall_second = np.bincount(np.floor(arrivals[inside] - start).astype(int), minlength=int(math.ceil(end - start)))
    received = [int(v["commands_received"]) for v in values]
    return dict(rtf=rtf, per_second=per_second, states=int(inside.sum()), state_rate=inside.sum() / (end - start),
                states_per_second=per_wall_second.tolist(), sim_span=(stamps[-1] - stamps[0]) * 1e-9 if stamps.size else 0.0,
                missing=int(np.sum(np.maximum(np.round(np.diff(stamps) / MS) - 1, 0))) if stamps.size > 1 else 0,
                commands=(received[-1] - received[0]) if len(received) >= 2 else 0,
                cpu=cpu_seconds / (end - start), load=os.getloadavg()[0])  # fmt: skip


def test_command_flood_at_10_khz_leaves_the_simulator_running(ros, processes, tmp_path):
    """A 10 kHz flood of valid commands: the simulator keeps stepping (at least half the real-time
    factor it keeps under a 1 kHz stream: a bound on stalling, not a measure of real time, which
    bench/ measures), keeps publishing its state, takes the commands and refuses none, and never
    faults (README, "Tests")."""
    import psutil

    observer = Observer(ros)
    observer.start()
    simulator = processes.start("simulator", {"mode": "realtime", "real_time_factor": REAL_TIME_FACTOR,
                                              "platform_file": str(zero_gravity_platform(tmp_path))})  # fmt: skip
    observer.wait(lambda: len(observer.joints) > 100 and observer.status_values(SIM_STATUS), STARTUP_TIMEOUT,
                  "the simulator publishing", [simulator])  # fmt: skip
    process = psutil.Process(simulator.pid)
    results = {}
    for label, rate in (("baseline", 1000.0), ("flood", 10000.0)):
        cpu0 = sum(process.cpu_times()[:2])
        window = run_publisher(rate, FLOOD_SECONDS, tmp_path / f"{label}.log")
        cpu = sum(process.cpu_times()[:2]) - cpu0  # includes the publisher's start-up wait: an upper bound
        assert simulator.running(), simulator.describe()
        results[label] = dict(window, **phase_figures(observer, window, cpu))
    after = len(observer.joints)
    observer.joints.wait_count(after + 100, timeout=30.0)  # still publishing after the flood
    final = observer.status_values(SIM_STATUS)[-1]

    print(f"\ncommand flood ({FLOOD_SECONDS:g} s per phase; simulator realtime, physics 1 kHz, states 1 kHz; "
          f"zero-gravity platform, no controller):")
    for label, r in results.items():
        print(f"  {label:8s}: {r['sent']} leg_forces sent at {r['rate']:.0f}/s, {r['commands']} counted by the "
              f"simulator; RTF {r['rtf']:.3f} (per second {min(r['per_second'], default=float('nan')):.3f}.."
              f"{max(r['per_second'], default=float('nan')):.3f}); states received here {r['state_rate']:.0f}/s "
              f"({r['states']} covering {r['sim_span']:.2f} s simulated, {r['missing']} missing, per wall second "
              f"min {min(r['states_per_second'])}); simulator CPU <= {r['cpu'] * 100:.0f}%; load {r['load']:.1f}")
    ratio = results["flood"]["rtf"] / results["baseline"]["rtf"]
    print(f"  RTF flood / baseline = {ratio:.3f}; simulator at the end: {final.message!r}, "
          f"{final.values['commands_received']} commands received, {final.values['commands_rejected']} rejected")
    assert simulator.running(), simulator.describe()
    assert results["flood"]["states"] > 0, "no state published during the flood"
    assert ratio >= 0.5, results
    assert results["flood"]["commands"] > results["baseline"]["commands"] > 0, results  # taken, more under the flood
    assert final.values["commands_rejected"] == "0", final.values
    assert not [s for s in observer.status_values(SIM_STATUS) if s.level == 2], "the simulator faulted"
    assert_no_traceback(simulator)


# -- a lossy link ----------------------------------------------------------------------------------


def _run(*command: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(command), capture_output=True, text=True, timeout=30)


class LossyLink:
    """The controller in a network namespace of its own, joined to the root namespace (the simulator
    and this test) by a veth pair; packet loss on both ends of the pair.

    Loss: this kernel has no netem (nor gact), so each end gets an htb root qdisc whose default class
    passes everything, and a classic-BPF classifier that sends a random share of the packets (the BPF
    random number, ``ld rand``) to a class whose pfifo holds none: those are dropped. A fixed delay
    cannot be made without netem; the shim test below adds one in user space instead.
    """

    def __init__(self):
        tag = os.getpid() % 10000
        self.namespace = f"stewart_ctl_{tag}"
        self.root_device, self.ns_device = f"stwr{tag}", f"stwc{tag}"
        subnet = 1 + os.getpid() % 250
        self.root_address, self.ns_address = f"10.231.{subnet}.1", f"10.231.{subnet}.2"
        self.loss = {self.root_device: 0.0, self.ns_device: 0.0}

    @staticmethod
    def unavailable() -> str | None:
        """Why the link cannot be made here, or None."""
        if shutil.which("ip") is None or shutil.which("tc") is None:
            return "needs iproute2 (ip, tc)"
        if os.geteuid() != 0:
            return "needs root for network namespaces"
        probe = f"stewart_probe_{os.getpid()}"
        done = _run("ip", "netns", "add", probe)
        if done.returncode != 0:
            return f"ip netns add failed: {done.stderr.strip()}"
        try:
            link = LossyLink()
            link.namespace, link.root_device, link.ns_device = probe, f"stwpr{os.getpid() % 10000}", f"stwpc{os.getpid() % 10000}"
            try:
                link._create()
                link.set_loss(20.0)
            except AssertionError as error:
                return f"cannot shape the veth pair: {error}"
            finally:
                _run("ip", "link", "del", link.root_device)
        finally:
            _run("ip", "netns", "del", probe)
        return None

    def _in_ns(self, *command: str) -> list[str]:
        return ["ip", "netns", "exec", self.namespace, *command]

    def _check(self, command: list[str]) -> None:
        done = _run(*command)
        assert done.returncode == 0, f"{' '.join(command)}: {done.stderr.strip()}"

    def _create(self) -> None:
        if _run("ip", "netns", "list").stdout.find(self.namespace) < 0:
            self._check(["ip", "netns", "add", self.namespace])
        self._check(["ip", "link", "add", self.root_device, "type", "veth", "peer", "name", self.ns_device])
        self._check(["ip", "link", "set", self.ns_device, "netns", self.namespace])
        self._check(["ip", "addr", "add", f"{self.root_address}/24", "dev", self.root_device])
        self._check(["ip", "link", "set", self.root_device, "up"])
        self._check(self._in_ns("ip", "addr", "add", f"{self.ns_address}/24", "dev", self.ns_device))
        self._check(self._in_ns("ip", "link", "set", self.ns_device, "up"))
        self._check(self._in_ns("ip", "link", "set", "lo", "up"))
        for device, wrap in ((self.root_device, list), (self.ns_device, lambda c: self._in_ns(*c))):
            for command in (["tc", "qdisc", "add", "dev", device, "root", "handle", "1:", "htb", "default", "10"],
                            ["tc", "class", "add", "dev", device, "parent", "1:", "classid", "1:10", "htb", "rate", "10gbit"],
                            ["tc", "class", "add", "dev", device, "parent", "1:", "classid", "1:20", "htb", "rate", "8bit"],
                            ["tc", "qdisc", "add", "dev", device, "parent", "1:20", "handle", "20:", "pfifo", "limit", "0"]):  # fmt: skip
                self._check(wrap(command))

    def __enter__(self) -> "LossyLink":
        self._create()
        return self

    def __exit__(self, *exc) -> None:
        _run("ip", "link", "del", self.root_device)  # both ends
        _run("ip", "netns", "del", self.namespace)

    def set_loss(self, percent: float) -> None:
        """Drop `percent` % of the packets in each direction (0 and 100 exactly)."""
        for device in (self.root_device, self.ns_device):
            wrap = (lambda c: c) if device == self.root_device else (lambda c: self._in_ns(*c))
            _run(*wrap(["tc", "filter", "del", "dev", device, "parent", "1:", "prio", "1"]))
            if percent > 0:
                # A = random u32; A > threshold: the drop class (-1 = the filter's flowid), else no match.
                threshold = min(int((1 - percent / 100) * 2**32), 2**32 - 1)
                code = "1,6 0 0 4294967295" if percent >= 100 else \
                    f"4,32 0 0 4294963256,37 0 1 {threshold},6 0 0 4294967295,6 0 0 0"  # fmt: skip
                self._check(wrap(["tc", "filter", "add", "dev", device, "parent", "1:", "prio", "1", "bpf",
                                  "bytecode", code, "flowid", "1:20"]))  # fmt: skip
            self.loss[device] = percent

    def dropped(self) -> dict[str, tuple[int, int]]:
        """Per device: (packets passed, packets dropped) so far."""
        counts = {}
        for device in (self.root_device, self.ns_device):
            command = ["tc", "-s", "class", "show", "dev", device]
            text = _run(*(command if device == self.root_device else self._in_ns(*command))).stdout
            passed = dropped = 0
            for block in text.split("class htb ")[1:]:
                sent = int(block.split(" pkt")[0].rsplit(" ", 1)[-1])
                drop = int(block.split("dropped ")[1].split(",")[0])
                if block.startswith("1:10"):
                    passed += sent
                elif block.startswith("1:20"):
                    dropped += drop + sent
            counts[device] = (passed, dropped)
        return counts

    def node(self, name: str, parameters: dict, log_path: Path) -> NodeProcess:
        """A node process inside the namespace; it finds the root side by a static peer."""
        env = child_environment(ROS_STATIC_PEERS=self.root_address)
        return NodeProcess(self._in_ns(*node_command(name, parameters)), log_path, env)

    def root_environment(self) -> dict:
        return child_environment(ROS_STATIC_PEERS=self.ns_address)


@pytest.fixture(scope="module")
def netns():
    """Network namespaces and tc here, or the test fails saying why (conftest.require); looked at
    once, when the first lossy-link test starts, not at import."""
    from conftest import require

    require("netns", LossyLink.unavailable() if sys.platform.startswith("linux") else "Linux only")
LOSSY_SECONDS = 5.0  # s of wall time at 20 % loss
# s of 100 % loss: longer than the 1 s period of /diagnostics, which is all the simulator publishes
# (test_short_outage_... below is the short case, reported only by a status at the change of level).
OUTAGE = 1.5


def stale_runs(joints: list, start: int = 0) -> list[tuple[int, int]]:
    """(first stamp, last stamp) of each run of zero-force states (stale commands) from index start."""
    runs, begin, previous = [], None, None
    for message in joints[start:]:
        stamp = stamp_ns(message.header.stamp)
        if not any(message.effort):
            begin = stamp if begin is None else begin
        elif begin is not None:
            runs.append((begin, previous))
            begin = None
        previous = stamp
    if begin is not None:
        runs.append((begin, previous))
    return runs


# A stale episode needs 50 best-effort commands lost in a row (command_timeout at PUBLISH_RATE): loss
# alone makes none (odds 0.2^50 at 20 %). A reliable reader's head-of-line blocking, the defect the
# best-effort subscriptions avoid (one lost packet holds every later command back until the writer's
# next heartbeat, 100-300 ms), makes one per lost packet: dozens in a phase. A process stalled on these
# shared cores can make one (seen once in a dozen clean-clone runs, a 136 ms gap); so one is allowed,
# and the platform must be held everywhere else.
STALLS_ALLOWED = 1
STALL_RECOVERY_NS = 500 * MS  # simulation time after a stall's end before the platform is held again


def assert_held_through(phase: dict, what: str) -> None:
    """At most STALLS_ALLOWED stale episodes in the phase, and within HELD of the target at every
    state outside them (from command_timeout before each to STALL_RECOVERY_NS after it)."""
    stale, stamps, errors = phase["stale"], phase["stamps"], phase["errors"]
    assert len(stale) <= STALLS_ALLOWED, f"stale episodes {what}: {episodes_ms(stale)} ms"
    outside = np.ones(errors.size, dtype=bool)
    for begin, end in stale:
        outside &= (stamps < begin - round(COMMAND_TIMEOUT * 1e9)) | (stamps > end + STALL_RECOVERY_NS)
    assert outside.sum() >= 0.5 * errors.size, (outside.sum(), errors.size, episodes_ms(stale))
    assert errors[outside].max() <= HELD, (errors[outside].max(), episodes_ms(stale))


def episodes_ms(runs) -> list[int]:
    return [round((b - a) * 1e-6) for a, b in runs]


class LinkPhases:
    """What the observer saw while the link was in one state: states, tracking error, stale episodes."""

    def __init__(self, observer: Observer, target):
        self.observer, self.target = observer, target
        self.phases: list[dict] = []

    def run(self, label: str, seconds: float, alive, set_link) -> dict:
        joint, pose, diag = len(self.observer.joints), len(self.observer.poses), len(self.observer.diagnostics)
        set_link()
        until = time.monotonic() + seconds
        self.observer.wait(lambda: time.monotonic() >= until, seconds + 30.0, f"{seconds:g} s of {label}", alive)
        poses = self.observer.poses.snapshot(pose)
        errors = position_errors(poses, self.target)
        stale = [s for s in self.observer.status_values(SIM_STATUS, diag) if s.values.get("stale_commands") == "True"]
        phase = dict(label=label, joint=joint, pose=pose, diag=diag, errors=errors,
                     stamps=np.array([stamp_ns(m.header.stamp) for m in poses], dtype=np.int64),
                     stale=stale_runs(self.observer.joints.snapshot(), joint), stale_statuses=stale)  # fmt: skip
        self.phases.append(phase)
        return phase

    def text(self) -> str:
        lines = []
        for p in self.phases:
            e = p["errors"]
            lines.append(f"  {p['label']:34s}: {e.size} states, position error median {np.median(e) * 1e3:.3f} mm, "
                         f"max {e.max() * 1e3:.2f} mm; {len(p['stale'])} stale episode(s) "
                         f"{episodes_ms(p['stale'])[:12]} ms (simulation time); {len(p['stale_statuses'])} "
                         f"status(es) reporting stale_commands")  # fmt: skip
        return "\n".join(lines)


def test_lossy_link_between_namespaces_outage_reported_and_tracking_recovers(netns, ros, processes, platform, tmp_path):
    """The controller in its own network namespace: 20 % packet loss each way, then an outage, then a
    clean link. No crash; the outage is reported (zero forces, the log, /diagnostics); the platform is
    back under control once the link is."""
    home = platform.home_position
    observer = Observer(ros)
    observer.start()
    with LossyLink() as link:
        simulator = NodeProcess(node_command("simulator", REALTIME), tmp_path / "simulator.log", link.root_environment())
        controller = link.node("inverse_dynamics", CONTROLLER, tmp_path / "inverse_dynamics.log")
        processes.started += [simulator, controller]
        alive = [simulator, controller]
        wait_for_loop(observer, alive, home)
        phases = LinkPhases(observer, home)
        lossy_phase = phases.run("20% packet loss each way", LOSSY_SECONDS, alive, lambda: link.set_loss(20.0))
        lossy_counts = link.dropped()
        outage = phases.run(f"outage ({OUTAGE:g} s of 100% loss)", OUTAGE, alive, lambda: link.set_loss(100.0))
        link.set_loss(0.0)
        restored = len(observer.poses)
        restored_wall = time.monotonic()
        tracked = observer.tracking_index(home, restored, RECOVERY_TIMEOUT, alive)
        after = observer.joints.snapshot(outage["joint"])
        outage_stale = stale_runs(after)
        status = wait_for_status(observer.diagnostics, SIM_STATUS, lambda s: s.values.get("stale_commands") == "True",
                                 30.0, outage["diag"], "a status reporting the outage's stale commands")  # fmt: skip
    assert all(p.running() for p in alive), "\n".join(p.describe() for p in alive)

    def loss_text(counts):
        return ", ".join(f"{'to the controller' if d == link.root_device else 'to the simulator'} "
                         f"{dropped / max(passed + dropped, 1) * 100:.1f}% of {passed + dropped} packets"
                         for d, (passed, dropped) in counts.items())  # fmt: skip

    print("\nlossy link between network namespaces (loss by a BPF classifier; no added delay: no netem in this kernel):")
    print(phases.text())
    print(f"  20% phase, measured loss: {loss_text(lossy_counts)}")
    print(f"  outage: stale episodes from its start {episodes_ms(outage_stale)[:5]} ms; reported as {status.message!r}; "
          f"link clean again: within {TRACKING * 1e3:g} mm for {TRACKED} states after "
          f"{observer.poses.arrivals[tracked] - restored_wall:.1f} s (wall)")
    # The loss was real in both directions (the classifier dropped 13-15 % of what it saw at a setting
    # of 20 %: it also sees discovery and heartbeat traffic), and the platform held through it.
    for device, (passed, dropped) in lossy_counts.items():
        assert passed + dropped >= 500 and dropped >= 0.05 * (passed + dropped), (device, passed, dropped)
    assert_held_through(lossy_phase, "at 20 % loss")
    assert outage_stale, "the outage left no zero-force (stale) state"
    assert status.level == WARN and "stale" in status.message, status
    assert "leg_forces stale" in simulator.output() and "leg_forces fresh again" in simulator.output()
    assert_no_traceback(simulator, controller)


def test_loop_holds_the_platform_with_1_percent_packet_loss(netns, ros, processes, platform, tmp_path):
    """1 % of the packets lost each way: the realtime simulator's leg_forces and the timer-driven
    controller's state are best effort (msg_docs, QoS), so a lost sample is replaced by the next one
    and no command goes stale; under reliable in-order delivery one loss held the topic back for
    100-300 ms, and the platform fell onto its end stops."""
    home = platform.home_position
    observer = Observer(ros)
    observer.start()
    with LossyLink() as link:
        simulator = NodeProcess(node_command("simulator", REALTIME), tmp_path / "simulator.log", link.root_environment())
        controller = link.node("inverse_dynamics", CONTROLLER, tmp_path / "inverse_dynamics.log")
        processes.started += [simulator, controller]
        wait_for_loop(observer, [simulator, controller], home)
        phases = LinkPhases(observer, home)
        phase = phases.run("1% packet loss each way", LOSSY_SECONDS, [simulator, controller], lambda: link.set_loss(1.0))
    print(f"\n{phases.text()}")
    assert_held_through(phase, "at 1 % loss")


class CommandRelay:
    """The shim of a lossy link (test/lossy_relay.py, a process of its own): the controller publishes on
    controller/leg_forces (remapped), and the relay forwards each command to leg_forces after `delay`
    s, or drops it with probability `drop` (seeded). In this process, beside the observer taking 500
    states a second, its forwarding stalled on a loaded machine by tens of ms, which on top of the
    5 ms delay made the loop unstable: a fault of the test, not of the nodes."""

    def __init__(self, log_path: Path, seed: int = 5):
        self.log = open(log_path, "w")
        self.popen = subprocess.Popen([sys.executable, str(Path(__file__).with_name("lossy_relay.py")), str(seed)],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                      env=child_environment())  # fmt: skip
        assert self._reply(60.0) == "ready", "the relay did not start"

    def _reply(self, timeout: float) -> str:
        import select

        ready, _, _ = select.select([self.popen.stdout], [], [], timeout)
        assert ready, f"the relay did not answer within {timeout:g} s"
        return self.popen.stdout.readline().strip()

    def _ask(self, line: str) -> str:
        self.popen.stdin.write(line + "\n")
        self.popen.stdin.flush()
        return self._reply(10.0)

    def set(self, drop: float, delay: float) -> None:
        assert self._ask(f"set {drop!r} {delay!r}") == "ok"

    @property
    def counts(self) -> dict:
        return json.loads(self._ask("counts"))

    def close(self) -> None:
        if self.popen.poll() is None:
            try:
                self.popen.stdin.write("quit\n")
                self.popen.stdin.flush()
                self.popen.wait(10.0)
            except (OSError, subprocess.TimeoutExpired):
                self.popen.kill()
                self.popen.wait(5.0)
        self.log.close()


def test_lossy_link_shim_outage_reported_and_tracking_recovers(ros, processes, platform):
    """The same faults at the application level: commands dropped (20 %, no resending) and delayed
    5 ms by a relay in this process, then an outage. Unlike packet loss under reliable DDS, a dropped
    command is simply replaced by the next one 2 ms later (the simulator holds the last)."""
    home = platform.home_position
    observer = Observer(ros)
    observer.start()
    relay = CommandRelay(processes.log_dir / "lossy_relay.log")
    try:
        simulator = processes.start("simulator", REALTIME)
        controller = processes.start("inverse_dynamics", CONTROLLER, ["-r", "leg_forces:=controller/leg_forces"])
        alive = [simulator, controller]
        wait_for_loop(observer, alive, home)
        phases = LinkPhases(observer, home)

        def lossy():
            relay.set(0.2, 0.005)

        def cut():
            relay.set(1.0, 0.005)

        lossy_phase = phases.run("20% commands dropped, 5 ms delay", LOSSY_SECONDS, alive, lossy)
        counts = dict(relay.counts)
        outage = phases.run(f"outage ({OUTAGE:g} s, every command dropped)", OUTAGE, alive, cut)
        restored, restored_wall = len(observer.poses), time.monotonic()
        lossy()
        tracked = observer.tracking_index(home, restored, RECOVERY_TIMEOUT, alive)
        recovery = observer.poses.arrivals[tracked] - restored_wall
        status = wait_for_status(observer.diagnostics, SIM_STATUS, lambda s: s.values.get("stale_commands") == "True",
                                 30.0, outage["diag"], "a status reporting the outage's stale commands")  # fmt: skip
        outage_stale = stale_runs(observer.joints.snapshot(), outage["joint"])
    finally:
        relay.close()
    print(f"\nlossy link shim (relay process): {counts['received']} commands, {counts['dropped']} dropped "
          f"({counts['dropped'] / max(counts['received'], 1) * 100:.1f}%) in the 20% phase")
    print(phases.text())
    print(f"  outage: stale episodes from its start {episodes_ms(outage_stale)[:5]} ms; reported as {status.message!r}; "
          f"back within {TRACKING * 1e3:g} mm for {TRACKED} states (20% drops, 5 ms delay) {recovery:.1f} s (wall) "
          f"after the link came back")
    assert counts["received"] >= 500 and 0.1 <= counts["dropped"] / counts["received"] <= 0.3, counts  # 20 %, seeded
    assert_held_through(lossy_phase, "at 20 % drops")
    assert all(p.running() for p in alive), "\n".join(p.describe() for p in alive)
    assert outage_stale, "the outage left no zero-force (stale) state"
    assert status.level == WARN and "stale" in status.message, status
    assert "leg_forces stale" in simulator.output() and "leg_forces fresh again" in simulator.output()
    assert_no_traceback(simulator, controller)


# -- a short outage and the periodic diagnostics -----------------------------------------------------


def test_short_outage_between_two_periodic_statuses_is_reported(ros, processes, tmp_path):
    """A loss of commands too short for the once-a-second status: commands from this process at 200 Hz,
    paused for 0.3 s starting 0.2 s after a periodic status, so the next periodic one comes after they
    are back. The zero-force episode (~0.2 s) must still be reported: the contract publishes a change
    of level at once. An attempt in which a status of the 1 s grid fell inside the episode proves
    nothing (a periodic status was lucky) and is repeated."""
    observer = Observer(ros)
    publisher = observer.node.create_publisher(Float64MultiArray, "leg_forces", COMMANDS)
    observer.start()
    simulator = processes.start("simulator", {"mode": "realtime", "publish_rate": 200.0,
                                              "platform_file": str(zero_gravity_platform(tmp_path))})  # fmt: skip
    import threading

    paused = threading.Event()
    stop = threading.Event()

    def send():
        k = 0
        while not stop.is_set():
            if not paused.is_set():
                v = 1e-3 if k % 2 else -1e-3
                publisher.publish(Float64MultiArray(data=[v, -v, v, -v, v, -v]))
                k += 1
            time.sleep(0.005)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    offset = time.time() - time.monotonic()  # the statuses are stamped with the simulator's system clock
    verdicts = []
    try:
        observer.wait(lambda: any(s.values.get("holding") == "False" and s.values.get("stale_commands") == "False"
                                  for s in observer.status_values(SIM_STATUS)), STARTUP_TIMEOUT,
                      "the simulator running on fresh commands", [simulator])  # fmt: skip
        for attempt in range(3):
            count = len(observer.diagnostics)
            array = observer.diagnostics.wait_for(lambda a: any(s.name == SIM_STATUS for s in a.status), 10.0, count)
            tick = stamp_ns(array.header.stamp) * 1e-9 - offset  # a periodic status, in this clock
            joint = len(observer.joints)
            wait_until(lambda: time.monotonic() >= tick + 0.2, 5.0, "0.2 s after the status")
            paused.set()
            time.sleep(0.3)
            paused.clear()
            end_index = len(observer.diagnostics)
            observer.diagnostics.wait_for(lambda a: any(s.name == SIM_STATUS for s in a.status), 10.0, end_index)
            observer.diagnostics.wait_for(lambda a: any(s.name == SIM_STATUS for s in a.status), 10.0,
                                          len(observer.diagnostics))  # fmt: skip
            joints, arrivals = logged(observer.joints)
            zero = [a for m, a in zip(joints[joint:], arrivals[joint:]) if not any(m.effort)]
            if not zero:
                verdicts.append("no stale episode (commands kept coming?)")
                continue
            window = (zero[0] - 0.03, zero[-1] + 0.03)  # the episode as seen here, with some slack
            arrays, _ = logged(observer.diagnostics)
            published = [(stamp_ns(a.header.stamp) * 1e-9 - offset, {kv.key: kv.value for kv in s.values})
                         for a in arrays[count:] for s in a.status if s.name == SIM_STATUS]  # fmt: skip
            inside = [(t, v) for t, v in published if window[0] <= t <= window[1]]
            on_grid = [t for t, _ in inside if abs(((t - tick + 0.5) % 1.0) - 0.5) < 0.1]
            reported = [t for t, v in inside if v.get("stale_commands") == "True"]
            print(f"attempt {attempt + 1}: zero forces for {(zero[-1] - zero[0]) * 1e3:.0f} ms (as received here), "
                  f"from {zero[0] - tick:.3f} s after the periodic status; statuses inside: {len(inside)} "
                  f"({len(on_grid)} on the 1 s grid), reporting stale: {len(reported)}")
            if on_grid:
                verdicts.append("a periodic status fell inside the episode: inconclusive")
                continue
            verdicts.append("reported" if reported else "not reported")
            break
    finally:
        stop.set()
        sender.join(5.0)
    print(f"short outage: {verdicts}")
    assert verdicts[-1] == "reported", verdicts


# -- a trajectory through a singularity -------------------------------------------------------------


def yaw_rotation(degrees: float) -> np.ndarray:
    return exp_so3(np.array([0.0, 0.0, np.radians(degrees)]))


def test_trajectory_through_a_singularity_is_rejected(ros, processes, platform):
    from stewart_ros.model.kinematics import inverse_kinematics, jacobian, jacobian_condition
    from stewart_ros.model.trajectories import SampledTrajectory

    home = platform.home_position
    rotations = np.array([yaw_rotation(80.0), yaw_rotation(100.0)])
    ends = jacobian_condition(jacobian(inverse_kinematics(platform, np.array([home, home]), rotations)))
    assert np.all(ends <= 500.0), ends  # each point alone is acceptable
    path = SampledTrajectory(np.array([0.0, 0.5]), np.array([home, home]), rotations)
    middle = path(0.25)
    assert jacobian_condition(jacobian(inverse_kinematics(platform, middle.position, middle.rotation))) > 1e6

    observer = Observer(ros)
    forces = TopicLog(observer.node, Float64MultiArray, "leg_forces", COMMANDS)
    trajectories = observer.node.create_publisher(MultiDOFJointTrajectory, "platform/trajectory", LATCHED)
    observer.start()
    # Alone, on the wall clock (no simulator): the trajectory starts on receipt; at 1 kHz the node
    # samples the path 250 times on the way to the singular pose.
    controller = processes.start("inverse_dynamics", {"trigger": "timer", "rate": 1000.0})
    observer.wait(lambda: trajectories.get_subscription_count() and forces.latest() is not None, STARTUP_TIMEOUT,
                  "the controller publishing", [controller])  # fmt: skip
    sample = path(np.array([0.0, 0.5]))
    start = len(forces)
    trajectories.publish(conversions.trajectory_message([0, 500 * MS], sample))
    status = wait_for_status(observer.diagnostics, ID_STATUS, lambda s: int(s.values["trajectories_received"])
                             + int(s.values["trajectories_rejected"]) >= 1, 30.0,
                             what="the trajectory taken")  # fmt: skip
    # As long as the refused motion would have lasted, at 1 kHz.
    wait_until(lambda: len(forces) - start >= 500 or not controller.running(), 30.0, "0.5 s of commands")
    commanded = np.array([m.data for m in forces.snapshot(start)])
    peak = np.abs(commanded).max()
    print(f"\ntrajectory 80 -> 100 deg about z (cond(J) {ends.round(0).tolist()} at the points, "
          f"{jacobian_condition(jacobian(inverse_kinematics(platform, middle.position, middle.rotation))):.3g} in the "
          f"middle): received {status.values['trajectories_received']}, rejected "
          f"{status.values['trajectories_rejected']}; largest commanded leg force {peak:.3g} N "
          f"(max_force {platform.max_force:g} N); status {status.message!r}")
    assert controller.running(), controller.describe()
    assert status.values["trajectories_rejected"] == "1" and status.values["trajectories_received"] == "0", status
    assert status.level == WARN and "singular" in status.values["last_error"], status
    # Refused, the motion never starts: every command is the holding force at the hold pose (home),
    # here from the platform file alone (test/reference.py), no trace of the path towards the singularity.
    np.testing.assert_allclose(commanded, np.tile(reference.holding_forces(home), (len(commanded), 1)), rtol=0, atol=1e-6)


# -- a recorder killed while messages flow -------------------------------------------------------


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_bag_record_stopped_while_messages_flow_keeps_every_received_message(ros, tmp_path, signum):
    """leg_forces numbered 0, 1, 2, ... at ~1 kHz from this process (reliable, keep all), and still
    flowing when the recorder gets the signal and until it has exited. The bag must be readable and
    hold exactly the messages the recorder says it received, consecutive, none missing. (test_bags.py
    covers the stop after a run and after every message was acknowledged.)"""
    import threading

    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Reader

    from stewart_ros.bags import typestore

    node = ros.node("bag_flow")
    publisher = node.create_publisher(Float64MultiArray, "leg_forces",
                                      QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    ros.add(node)
    bag, log = tmp_path / "flow", tmp_path / "record.log"
    recorder = NodeProcess([str(BIN / "stewart-ros"), "bag", "record", "-o", str(bag), "leg_forces"], log)
    try:
        wait_until(lambda: "recording to" in recorder.output() or not recorder.running(), STARTUP_TIMEOUT,
                   "the recorder")  # fmt: skip
        # Matched on this side; KEEP_ALL and reliable: what goes out before the recorder's side has
        # matched is repaired once it has.
        ros.wait_until(lambda: publisher.get_subscription_count() >= 1, STARTUP_TIMEOUT, "the recorder subscribed")
        sent = {"n": 0}
        stop = threading.Event()

        def flow():
            while not stop.is_set():
                publisher.publish(Float64MultiArray(data=[float(sent["n"])] * 6))
                sent["n"] += 1
                time.sleep(0.001)

        thread = threading.Thread(target=flow, daemon=True)
        thread.start()
        try:
            wait_until(lambda: sent["n"] >= 1500, 60.0, "1500 messages sent")
            at_signal = sent["n"]
            code, seconds = recorder.signal_and_wait(signum, timeout=30.0)
        finally:
            stop.set()
            thread.join(5.0)
    finally:
        recorder.stop()
    output = log.read_text()
    assert code == 0, output
    assert f"stopped by {signum.name}" in output, output
    logged_count = int(output.split("/leg_forces: ")[1].split(" messages")[0])
    store = typestore()
    with Reader(bag) as reader:
        values = [store.deserialize_cdr(data, connection.msgtype).data[0]
                  for connection, _, data in reader.messages()]  # fmt: skip
    print(f"\nbag record {signum.name} while {at_signal} messages had been sent at ~1 kHz: exited {code} after "
          f"{seconds:.2f} s; {sent['n']} sent in all, {logged_count} received and {len(values)} in the bag")
    assert len(values) == logged_count > 0
    # From the first one the recorder got (one sent before it had matched this node is lost on the
    # way, not by the recorder) to the last, none missing.
    assert values == [values[0] + k for k in range(len(values))], "the bag is not consecutive: a message went missing"
    assert len(values) >= at_signal * 0.9  # what came before the signal is in (most of it: delivery lags a little)
