"""Faults of the nodes (issue 5, "Reliability"): a dying controller, a restarted simulator, a command
flood, a short outage and a trajectory through a singularity. Each must give a clear, logged,
observable reaction, and the loop must go on. Real node processes over real DDS.

The realtime loop of these tests (test/support/faults.py): the simulator in realtime mode (physics
at 1 kHz, states and /clock at 500 Hz to spare the shared 2-core machine) and inverse_dynamics with
``use_sim_time`` and ``trigger: timer`` at 500 Hz, holding the platform at home by computed torque.
Timing is asserted in simulation time where the contract defines it (command_timeout), otherwise only
through generous wall-clock timeouts; the figures are printed (``pytest -s``).
STEWART_FLOOD_SECONDS shortens the flood.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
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
    TopicLog,
    child_environment,
    pose_arrays,
    stamp_ns,
    wait_for_status,
    wait_until,
)
from support.faults import (
    COMMAND_TIMEOUT,
    CONTROLLER,
    ID_STATUS,
    MS,
    PUBLISH_RATE,
    REAL_TIME_FACTOR,
    REALTIME,
    RECOVERY_TIMEOUT,
    SIM_STATUS,
    TRACKED,
    TRACKING,
    VIZ_STATUS,
    Observer,
    assert_no_traceback,
    effort,
    wait_for_loop,
)


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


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
    zero_index, zero = observer.find(
        observer.joints,
        lambda m: not any(m.effort),
        RECOVERY_TIMEOUT,
        kill_joint,
        "zero forces after the controller died",
        [simulator],
    )
    zero_wall = observer.joints.arrivals[zero_index]
    history = observer.joints.snapshot(0)[:zero_index]
    status = wait_for_status(
        observer.diagnostics,
        SIM_STATUS,
        lambda s: s.values.get("stale_commands") == "True",
        30.0,
        kill_diag,
        "reporting the stale command",
    )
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
    print(
        f"\ncontroller SIGKILLed: last command held {held_at_least * 1e3:.1f}..{held_at_most * 1e3:.1f} ms of "
        f"simulation time, then zero forces ({(zero_wall - kill_wall) * 1e3:.0f} ms of wall time after the kill)"
    )
    assert held_at_least <= COMMAND_TIMEOUT + period, held_at_least  # not held beyond the timeout
    assert held_at_most >= COMMAND_TIMEOUT, held_at_most  # not zeroed before it
    # The states before agree: the last command (or one of equal value) was applied until then.
    last = [m for m in history if stamp_ns(m.header.stamp) > last_command_ns]
    assert last and all(effort(m) == effort(last[0]) and any(m.effort) for m in last)
    wait_until(lambda: "leg_forces stale" in simulator.output(), 30.0, "the simulator's stale warning in its log")

    # Without forces the platform falls onto its end stops; the simulator goes on (no fault).
    fallen = observer.wait(
        lambda: [
            s for s in observer.status_values(SIM_STATUS, kill_diag) if s.values.get("legs_at_limit", "none") != "none"
        ],
        30.0,
        "the platform resting on its end stops",
        [simulator],
    )
    lowest = min(pose_arrays(m)[0][2] for m in observer.poses.snapshot(0)[-200:])
    print(f"platform fell to z = {lowest * 1e3:.1f} mm (home {home[2] * 1e3:.1f} mm); simulator: {fallen[0].message!r}")

    restart_joint, restart_diag, restart_pose = len(observer.joints), len(observer.diagnostics), len(observer.poses)
    restart_wall = time.monotonic()
    replacement = processes.start("inverse_dynamics", CONTROLLER, tag="inverse_dynamics_2")
    fresh_index, _ = observer.find(
        observer.joints,
        lambda m: any(m.effort),
        RECOVERY_TIMEOUT,
        restart_joint,
        "forces from the new controller",
        [simulator, replacement],
    )
    fresh_wall = observer.joints.arrivals[fresh_index]
    status = wait_for_status(
        observer.diagnostics,
        SIM_STATUS,
        lambda s: s.values.get("stale_commands") == "False",
        RECOVERY_TIMEOUT,
        restart_diag,
        "commands fresh again",
    )
    tracked = observer.tracking_index(home, restart_pose, RECOVERY_TIMEOUT, [simulator, replacement])
    settle = (
        stamp_ns(observer.poses.snapshot(tracked)[0].header.stamp)
        - stamp_ns(observer.joints.snapshot(fresh_index)[0].header.stamp)
    ) * 1e-9
    print(
        f"new controller: first command {fresh_wall - restart_wall:.2f} s (wall) after its start, back within "
        f"{TRACKING * 1e3:g} mm of home for {TRACKED} states {settle:.2f} s (simulation time) after its first "
        f"command; simulator status {status.message!r}"
    )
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


def test_restarted_simulator_is_controlled_again_without_restarting_the_other_nodes(ros, processes, platform, tmp_path):
    """SIGINT the simulator and start a new one (whose clock starts again at 0, with the platform 5 mm
    above home): inverse_dynamics and rerun_viz notice the time jump, say so and go on; the new run is
    controlled (commands again, the platform pulled back to the held pose, home)."""
    home = platform.home_position
    offset = np.array([0.0, 0.0, 0.005])
    rrd = tmp_path / "restart.rrd"
    observer = Observer(ros)
    observer.start()
    controller = processes.start("inverse_dynamics", CONTROLLER)
    viz = processes.start(
        "rerun_viz", {"output": "save", "rrd_path": str(rrd), "max_rate": 100.0}, executable=BIN / "rerun_viz"
    )
    first = processes.start("simulator", REALTIME, tag="simulator_1")
    wait_for_loop(observer, [first, controller, viz], home)
    # rerun_viz is the slowest to start (it imports rerun): 2 s more of the first run once it listens.
    # (It takes the simulator's viewers' stream, stewart_ros.ros.viewer_stream.)
    observer.wait(
        lambda: observer.node.count_subscribers("viewer/joint_states") >= 1,
        RECOVERY_TIMEOUT,
        "rerun_viz subscribed",
        [first, controller, viz],
    )
    start = len(observer.poses)
    # And at least FIRST_RUN: rerun_viz sees the time jump only if it discovers the new simulator before
    # that one's clock passes the first run's last stamp. Under the full suite it once took over 4 s.
    end_of_first = max(stamp_ns(observer.poses.latest().header.stamp) + 2_000 * MS, FIRST_RUN)
    observer.poses.wait_for(
        lambda m: stamp_ns(m.header.stamp) >= end_of_first, RECOVERY_TIMEOUT, start, "2 s more of the first run"
    )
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
        second = processes.start(
            "simulator", dict(REALTIME, initial_position=(home + offset).tolist()), tag="simulator_2"
        )
        alive = [second, controller, viz]
        # The new run's poses are those whose clock started again (stamps before the first run's last).
        observer.wait(
            lambda: [m for m in observer.poses.snapshot(restart_pose) if stamp_ns(m.header.stamp) < first_last],
            RECOVERY_TIMEOUT,
            "a pose of the new simulator",
            alive,
        )
        wait_for_status(
            observer.diagnostics,
            VIZ_STATUS,
            lambda s: (
                int(s.values["time_jumps"]) > viz_jumps
                and s.values["last_logged_stamp"] != "none"
                and float(s.values["last_logged_stamp"]) * 1e9 < first_last
            ),
            RECOVERY_TIMEOUT,
            restart_diag,
            "rerun_viz logging the new run",
        )
    finally:
        controller.popen.send_signal(signal.SIGCONT)
    observer.wait(
        lambda: [s for s in observer.status_values(SIM_STATUS, restart_diag) if s.values.get("holding") == "False"],
        RECOVERY_TIMEOUT,
        "the new simulator released by a command",
        alive,
    )
    tracked = observer.tracking_index(home, restart_pose, RECOVERY_TIMEOUT, alive)
    second_poses = [m for m in observer.poses.snapshot(restart_pose) if stamp_ns(m.header.stamp) < first_last]
    start_error = np.linalg.norm(pose_arrays(second_poses[0])[0] - home)
    tracked_stamp = stamp_ns(observer.poses.snapshot(tracked)[0].header.stamp)
    print(
        f"\nsimulator restarted (first run ended at t = {first_last * 1e-9:.3f} s, SIGINT exit {code} in "
        f"{seconds:.2f} s); the new one started {start_error * 1e3:.2f} mm from home, back within "
        f"{TRACKING * 1e3:g} mm for {TRACKED} states at t = {tracked_stamp * 1e-9:.3f} s, "
        f"{observer.poses.arrivals[tracked] - restart_wall:.1f} s (wall) after its start"
    )
    assert start_error >= 4e-3  # the platform did start where the new simulator put it

    controller_status = wait_for_status(
        observer.diagnostics,
        ID_STATUS,
        lambda s: True,
        RECOVERY_TIMEOUT,
        restart_diag,
        "the controller's diagnostics on the new clock",
    )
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
    print(
        f"rerun_viz .rrd: {times.size} platform poses, {back.size} jump(s) back in sim_time, {lifted.sum()} "
        f"logged poses more than 2 mm above home (the second run's start)"
    )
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

    done = subprocess.run(
        [sys.executable, "-c", FLOOD_SCRIPT, str(rate), str(seconds)],
        capture_output=True,
        text=True,
        timeout=seconds + 120,
        env=child_environment(),
    )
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
    entries = [
        (array, status)
        for array, a in zip(arrays, arrivals)
        if start <= a <= end
        for status in array.status
        if status.name == SIM_STATUS
    ]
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
    return dict(
        rtf=rtf,
        per_second=per_second,
        states=int(inside.sum()),
        state_rate=inside.sum() / (end - start),
        states_per_second=per_wall_second.tolist(),
        sim_span=(stamps[-1] - stamps[0]) * 1e-9 if stamps.size else 0.0,
        missing=int(np.sum(np.maximum(np.round(np.diff(stamps) / MS) - 1, 0))) if stamps.size > 1 else 0,
        commands=(received[-1] - received[0]) if len(received) >= 2 else 0,
        cpu=cpu_seconds / (end - start),
        load=os.getloadavg()[0],
    )


def test_command_flood_at_10_khz_leaves_the_simulator_running(ros, processes, tmp_path):
    """A 10 kHz flood of valid commands: the simulator keeps stepping (at least half the real-time
    factor it keeps under a 1 kHz stream: a bound on stalling, not a measure of real time, which
    bench/ measures), keeps publishing its state, takes the commands and refuses none, and never
    faults (README, "Tests")."""
    import psutil

    observer = Observer(ros)
    observer.start()
    simulator = processes.start(
        "simulator",
        {
            "mode": "realtime",
            "real_time_factor": REAL_TIME_FACTOR,
            "platform_file": str(zero_gravity_platform(tmp_path)),
        },
    )
    observer.wait(
        lambda: len(observer.joints) > 100 and observer.status_values(SIM_STATUS),
        STARTUP_TIMEOUT,
        "the simulator publishing",
        [simulator],
    )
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

    print(
        f"\ncommand flood ({FLOOD_SECONDS:g} s per phase; simulator realtime, physics 1 kHz, states 1 kHz; "
        f"zero-gravity platform, no controller):"
    )
    for label, r in results.items():
        print(
            f"  {label:8s}: {r['sent']} leg_forces sent at {r['rate']:.0f}/s, {r['commands']} counted by the "
            f"simulator; RTF {r['rtf']:.3f} (per second {min(r['per_second'], default=float('nan')):.3f}.."
            f"{max(r['per_second'], default=float('nan')):.3f}); states received here {r['state_rate']:.0f}/s "
            f"({r['states']} covering {r['sim_span']:.2f} s simulated, {r['missing']} missing, per wall second "
            f"min {min(r['states_per_second'])}); simulator CPU <= {r['cpu'] * 100:.0f}%; load {r['load']:.1f}"
        )
    ratio = results["flood"]["rtf"] / results["baseline"]["rtf"]
    print(
        f"  RTF flood / baseline = {ratio:.3f}; simulator at the end: {final.message!r}, "
        f"{final.values['commands_received']} commands received, {final.values['commands_rejected']} rejected"
    )
    assert simulator.running(), simulator.describe()
    assert results["flood"]["states"] > 0, "no state published during the flood"
    assert ratio >= 0.5, results
    assert results["flood"]["commands"] > results["baseline"]["commands"] > 0, results  # taken, more under the flood
    assert final.values["commands_rejected"] == "0", final.values
    assert not [s for s in observer.status_values(SIM_STATUS) if s.level == 2], "the simulator faulted"
    assert_no_traceback(simulator)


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
    simulator = processes.start(
        "simulator", {"mode": "realtime", "publish_rate": 200.0, "platform_file": str(zero_gravity_platform(tmp_path))}
    )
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
        observer.wait(
            lambda: any(
                s.values.get("holding") == "False" and s.values.get("stale_commands") == "False"
                for s in observer.status_values(SIM_STATUS)
            ),
            STARTUP_TIMEOUT,
            "the simulator running on fresh commands",
            [simulator],
        )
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
            observer.diagnostics.wait_for(
                lambda a: any(s.name == SIM_STATUS for s in a.status), 10.0, len(observer.diagnostics)
            )
            joints, arrivals = logged(observer.joints)
            zero = [a for m, a in zip(joints[joint:], arrivals[joint:]) if not any(m.effort)]
            if not zero:
                verdicts.append("no stale episode (commands kept coming?)")
                continue
            window = (zero[0] - 0.03, zero[-1] + 0.03)  # the episode as seen here, with some slack
            arrays, _ = logged(observer.diagnostics)
            published = [
                (stamp_ns(a.header.stamp) * 1e-9 - offset, {kv.key: kv.value for kv in s.values})
                for a in arrays[count:]
                for s in a.status
                if s.name == SIM_STATUS
            ]
            inside = [(t, v) for t, v in published if window[0] <= t <= window[1]]
            on_grid = [t for t, _ in inside if abs(((t - tick + 0.5) % 1.0) - 0.5) < 0.1]
            reported = [t for t, v in inside if v.get("stale_commands") == "True"]
            print(
                f"attempt {attempt + 1}: zero forces for {(zero[-1] - zero[0]) * 1e3:.0f} ms (as received here), "
                f"from {zero[0] - tick:.3f} s after the periodic status; statuses inside: {len(inside)} "
                f"({len(on_grid)} on the 1 s grid), reporting stale: {len(reported)}"
            )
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
    observer.wait(
        lambda: trajectories.get_subscription_count() and forces.latest() is not None,
        STARTUP_TIMEOUT,
        "the controller publishing",
        [controller],
    )
    sample = path(np.array([0.0, 0.5]))
    start = len(forces)
    trajectories.publish(conversions.trajectory_message([0, 500 * MS], sample))
    status = wait_for_status(
        observer.diagnostics,
        ID_STATUS,
        lambda s: int(s.values["trajectories_received"]) + int(s.values["trajectories_rejected"]) >= 1,
        30.0,
        what="the trajectory taken",
    )
    # As long as the refused motion would have lasted, at 1 kHz.
    wait_until(lambda: len(forces) - start >= 500 or not controller.running(), 30.0, "0.5 s of commands")
    commanded = np.array([m.data for m in forces.snapshot(start)])
    peak = np.abs(commanded).max()
    print(
        f"\ntrajectory 80 -> 100 deg about z (cond(J) {ends.round(0).tolist()} at the points, "
        f"{jacobian_condition(jacobian(inverse_kinematics(platform, middle.position, middle.rotation))):.3g} in the "
        f"middle): received {status.values['trajectories_received']}, rejected "
        f"{status.values['trajectories_rejected']}; largest commanded leg force {peak:.3g} N "
        f"(max_force {platform.max_force:g} N); status {status.message!r}"
    )
    assert controller.running(), controller.describe()
    assert status.values["trajectories_rejected"] == "1" and status.values["trajectories_received"] == "0", status
    assert status.level == WARN and "singular" in status.values["last_error"], status
    # Refused, the motion never starts: every command is the holding force at the hold pose (home),
    # here from the platform file alone (test/reference.py), no trace of the path towards the singularity.
    np.testing.assert_allclose(
        commanded, np.tile(reference.holding_forces(home), (len(commanded), 1)), rtol=0, atol=1e-6
    )
