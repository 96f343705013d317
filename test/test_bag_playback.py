"""A recorded bag played back into live nodes (``stewart-ros bag play``), with real processes and DDS.

One lockstep run of the paper's Section IV example is recorded to a bag (demo.run_closed_loop with
bag=...). Then:

* Only its ``/platform/trajectory`` is played into a fresh simulator (lockstep) and inverse-dynamics
  node (trigger state, wait_for_trajectory), with no trajectory_publisher: lockstep is
  deterministic, so the new run's poses are the recorded ones at the same stamps, over the whole
  example.
* The demo records on the simulation clock: the bag spans the simulated run.
* The whole run is played with ``--clock`` into rerun_viz (use_sim_time): its .rrd holds the
  platform, the legs and the leg-length plot on the recorded message stamps.
* Played with ``--loop`` for two passes into inverse_dynamics (use_sim_time, trigger timer) and
  rerun_viz, time jumps back at each pass: both nodes say so, keep running and exit 0 on SIGINT.

ROS_DOMAIN_ID comes from conftest (one per test run).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from stewart_ros.apps import demo
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.ros.conversions import quaternion_xyzw_to_matrix

from ros_helpers import (
    BIN,
    DEEP,
    NodeProcess,
    Processes,
    RosSession,
    TopicLog,
    run_command,
    stamp_ns,
    wait_for_graph,
    wait_for_status,
    wait_until,
)

PLAY = [str(BIN / "stewart-ros"), "bag", "play"]
LOCKSTEP = {"mode": "lockstep", "control_period": 0.001, "physics_step": 0.001}
CONTROLLER = {"trigger": "state", "kp": 2500.0, "kd": 100.0, "wait_for_trajectory": True}
TOLERANCE_M = 1e-12  # lockstep is deterministic: the same poses, to rounding at most


# -- the recorded run ----------------------------------------------------------------------------


def read_poses(bag: Path, topic: str = "/platform/pose") -> dict[int, tuple[tuple, tuple]]:
    """stamp ns -> ((x, y, z), (qx, qy, qz, qw)) of a PoseStamped topic in a bag; a re-sent state
    (the lockstep start-up handshake) must carry the same pose as its first copy."""
    from rosbags.rosbag2 import Reader

    from stewart_ros.bags import typestore

    store, poses = typestore(), {}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, _, data in reader.messages(connections=connections):
            message = store.deserialize_cdr(data, connection.msgtype)
            p, o = message.pose.position, message.pose.orientation
            pose = ((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
            key = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            assert poses.setdefault(key, pose) == pose, f"two poses at stamp {key} in {bag}"
    return poses


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("recorded")
    result = demo.run_closed_loop(paper_platform(), out, 2500.0, 100.0, "recorded", "rec", bag=out / "bag")
    assert result.exit_codes == [0, 0, 0, 0], result.failures()
    poses = read_poses(out / "bag")
    end_ns = round(result.times[-1] * 1e9)
    # The state topics are keep-last 100 on the publisher's side: a subscriber that falls further
    # behind loses some. The bag (the recorder's deep queue) is the oracle of what was run and holds
    # nearly every 1 ms state; the demo's own monitor, a Python subscriber in this process beside four
    # busy node processes, saw 86 % of them on one loaded CI run, so only its last stamp is used.
    example = range(0, end_ns + 1, 1_000_000)
    assert len(set(example) & set(poses)) >= 0.9 * len(example), sorted(set(example) - set(poses))[:20]
    assert 0 in poses and max(poses) >= end_ns
    return result, out / "bag", poses


def test_the_demo_records_on_the_simulation_clock(recorded):
    """`bag record --use-sim-time` (the demo's): a state's bag time is the /clock time it was received
    at, about its own stamp, and the bag spans the simulated run rather than the wall time it took."""
    from rosbags.rosbag2 import Reader

    from stewart_ros.bags import typestore

    result, bag, _ = recorded
    differences, times = [], []
    with Reader(bag) as reader:
        for connection, timestamp, data in reader.messages():
            times.append(timestamp)
            if connection.topic == "/platform/pose":
                stamp = typestore().deserialize_cdr(data, connection.msgtype).header.stamp
                differences.append(timestamp - (stamp.sec * 1_000_000_000 + stamp.nanosec))
    differences = np.array(differences)
    print(
        f"\nbag time - stamp of the poses: median {np.median(differences) * 1e-6:.3f} ms, "
        f"range {differences.min() * 1e-6:.3f} .. {differences.max() * 1e-6:.3f} ms; bag {min(times) * 1e-9:.3f} "
        f".. {max(times) * 1e-9:.3f} s"
    )
    assert abs(np.median(differences)) <= 2_000_000
    assert min(times) >= 0 and max(times) <= result.times[-1] * 1e9 + 2e9


def pose_arrays(poses: dict, stamps) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([poses[s][0] for s in stamps], dtype=float), np.array([poses[s][1] for s in stamps], dtype=float))


def node_processes(tmp_path: Path) -> Processes:
    return Processes(tmp_path / "logs")


def start(processes: Processes, name: str, parameters: dict, tag: str = ""):
    return processes.start(name, parameters, executable=BIN / name, tag=tag)


def stop_all(processes: Processes) -> list[int]:
    """SIGINT each node (its own pid); the exit codes (a node that does not stop is killed: -9)."""
    return [process.stop(timeout=15.0) for process in processes.started]


# -- 1. the trajectory alone reproduces the run ---------------------------------------------------


@pytest.fixture(scope="module")
def replayed(recorded, tmp_path_factory):
    """The recorded trajectory, alone, played into a fresh lockstep simulator and controller:
    stamp -> pose of the new run, and the leg_forces it sent."""
    result, bag, _ = recorded
    end_ns = round(result.times[-1] * 1e9)
    tmp_path = tmp_path_factory.mktemp("replay")
    session = RosSession()
    processes = node_processes(tmp_path)
    try:
        node = session.node("playback_monitor")
        poses = TopicLog(node, PoseStamped, "platform/pose", DEEP)
        forces = TopicLog(node, Float64MultiArray, "leg_forces", DEEP)
        session.add(node)
        start(processes, "inverse_dynamics", CONTROLLER)
        start(processes, "simulator", LOCKSTEP)
        wait_for_graph(
            node,
            lambda n: (
                n.count_publishers("platform/pose") >= 1
                and n.count_subscribers("platform/pose") >= 1  # this monitor
                and n.count_subscribers("platform/odom") >= 1  # the controller
                and n.count_subscribers("platform/trajectory") >= 1
                and n.count_publishers("leg_forces") >= 1
            ),
            "the simulator and the controller",
            processes,
        )
        poses.wait_for(timeout=60.0, what="the first state")
        time.sleep(0.5)  # half a second without a trajectory (the player below waits for its own matches)
        # No trajectory, no motion: the lockstep simulation waits at t = 0.
        assert {stamp_ns(m.header.stamp) for m in poses.snapshot()} == {0}
        code, stdout, stderr, _ = run_command(
            [*PLAY, bag, "--topics", "/platform/trajectory", "--wait-for-subscribers", "30"], timeout=90.0
        )
        assert code == 0, stdout + stderr
        assert "playing 1 messages on 1 topics" in stdout, stdout
        poses.wait_for(
            lambda m: stamp_ns(m.header.stamp) >= end_ns, timeout=240.0, what=f"the state at {end_ns * 1e-9:g} s"
        )
        codes = stop_all(processes)
    finally:
        processes.close()
        session.close()
    assert codes == [0, 0], processes.describe()
    new = {}
    for message in poses.snapshot():
        p, o = message.pose.position, message.pose.orientation
        pose = ((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
        assert new.setdefault(stamp_ns(message.header.stamp), pose) == pose
    return new, [tuple(m.data) for m in forces.snapshot()]


def compared_stamps(recorded, replayed) -> list[int]:
    result, _, original = recorded
    end_ns = round(result.times[-1] * 1e9)
    example = range(0, end_ns + 1, 1_000_000)
    stamps = sorted(set(original) & set(replayed[0]) & set(example))
    assert len(stamps) >= 0.8 * len(example), (len(stamps), sorted(set(example) - set(replayed[0]))[:20])
    assert stamps[0] == 0 and stamps[-1] >= end_ns - 20_000_000, (stamps[:3], stamps[-3:])
    return stamps


def test_the_recorded_trajectory_alone_replays_the_run(recorded, replayed):
    result, _, original = recorded
    stamps = compared_stamps(recorded, replayed)
    old_position, old_quaternion = pose_arrays(original, stamps)
    new_position, new_quaternion = pose_arrays(replayed[0], stamps)
    position_difference = np.abs(new_position - old_position).max()
    quaternion_difference = np.abs(new_quaternion - old_quaternion).max()
    identical = sum(original[s] == replayed[0][s] for s in stamps)
    print(
        f"\n{len(stamps)} states over {stamps[-1] * 1e-9:g} s: {identical} bit-identical; max difference "
        f"{position_difference:.3g} m, {quaternion_difference:.3g} in the quaternion"
    )
    assert np.ptp(old_position[:, 2]) > 0.01  # the platform did move (the example, not a hold at home)
    # The same motion to a micrometre (it spans centimetres). Bit for bit: see the test below.
    assert position_difference <= 1e-6 and quaternion_difference <= 1e-6
    # The states the original run's monitor saw (some the bag may lack): the tracking errors agree.
    monitored = np.round(result.times * 1e9).astype(np.int64)
    seen = np.isin(monitored, list(replayed[0]))
    assert seen.mean() >= 0.8, seen.mean()
    position, quaternion = pose_arrays(replayed[0], monitored[seen].tolist())
    desired = PaperSectionIV(paper_platform().home_position)(monitored[seen] * 1e-9)
    position_error = np.linalg.norm(position - desired.position, axis=1)
    rotations = np.array([quaternion_xyzw_to_matrix(q) for q in quaternion])
    orientation_error = rotation_angle_between(desired.rotation, rotations)
    np.testing.assert_allclose(position_error, result.position_error[seen], rtol=0, atol=1e-6)
    np.testing.assert_allclose(orientation_error, result.orientation_error[seen], rtol=0, atol=1e-5)


def test_the_replay_is_bit_identical_one_command_per_state(recorded, replayed):
    _, _, original = recorded
    stamps = compared_stamps(recorded, replayed)
    new, forces = replayed
    # Command k answers the state at k ms. The nodes run on past the compared window while they are
    # stopped, holding the last pose: there the loop reaches a fixed point of the floating-point state,
    # and equal commands are right.
    forces = forces[: stamps[-1] // 1_000_000 + 1]
    repeated = [k for k in range(1, len(forces)) if forces[k] == forces[k - 1]]
    old_position, old_quaternion = pose_arrays(original, stamps)
    new_position, new_quaternion = pose_arrays(new, stamps)
    differing = [s for s in stamps if np.abs(np.subtract(original[s][0], new[s][0])).max() > TOLERANCE_M]
    assert not repeated, f"leg_forces messages {repeated[:10]} repeat the one before (one state answered twice)"
    assert not differing, (
        f"{len(differing)} of {len(stamps)} states differ by more than {TOLERANCE_M} m, from "
        f"{differing[0] * 1e-9:g} s on; max {np.abs(new_position - old_position).max():.3g} m"
    )
    assert np.abs(new_quaternion - old_quaternion).max() <= TOLERANCE_M


# -- 2. the run played into rerun_viz, once with --clock and then looped ---------------------------


def rrd_times(rrd: Path) -> tuple[dict[str, list[int]], dict[str, list]]:
    """entity path -> sim_time ns of its temporal rows; and /world/platform's translations by row."""
    from rerun.chunk import RrdReader

    times, translations = {}, []
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static:
            continue
        assert chunk.timeline_names == ["sim_time"], chunk.timeline_names
        batch = chunk.to_record_batch()
        column = batch.column("sim_time").cast(pa.int64()).to_pylist()
        times.setdefault(chunk.entity_path, []).extend(column)
        if chunk.entity_path == "/world/platform" and "Transform3D:translation" in batch.schema.names:
            translations.extend(zip(column, batch.column("Transform3D:translation").to_pylist()))
    return times, translations


def rerun_parameters(rrd: Path) -> dict:
    return {"output": "save", "rrd_path": str(rrd), "use_sim_time": True}


def test_played_with_the_clock_rerun_viz_shows_the_run(recorded, tmp_path):
    _, bag, original = recorded
    rrd = tmp_path / "played.rrd"
    session = RosSession()
    processes = node_processes(tmp_path)
    try:
        node = session.node("playback_probe")
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        session.add(node)
        viz = start(processes, "rerun_viz", rerun_parameters(rrd))
        wait_for_graph(
            node,
            lambda n: all(
                n.count_subscribers(t) >= 1
                for t in ("platform/pose", "joint_states", "platform/desired_pose", "/clock")
            ),
            "rerun_viz",
            processes,
        )
        # The player waits for its subscribers to match (--wait-for-subscribers), each side of each topic.
        code, stdout, stderr, _ = run_command(
            [
                *PLAY,
                bag,
                "--clock",
                "--topics",
                "platform/pose",
                "joint_states",
                "platform/desired_pose",
                "/clock",
                "--wait-for-subscribers",
                "30",
            ],
            timeout=120.0,
        )
        assert code == 0, stdout + stderr
        assert "played 1 pass(es)" in stdout, stdout
        # The player waited for the acknowledgements (the messages are in rerun_viz's queue); rerun_viz
        # says when it has logged up to the end (it logs a state at most every 10 ms of the run).
        end = max(original) - 20_000_000
        wait_for_status(
            diagnostics,
            "rerun_viz: logging",
            lambda s: (
                s.values.get("last_logged_stamp", "none") != "none"
                and round(float(s.values["last_logged_stamp"]) * 1e9) >= end
            ),
            60.0,
            what="logged to the end",
        )
        assert viz.running(), viz.describe()
        exit_code, _ = viz.signal_and_wait(signal.SIGINT, timeout=20.0)
        assert exit_code == 0, viz.describe()
    finally:
        processes.close()
        session.close()
    assert "time jumped back" not in viz.log_path.read_text()
    times, translations = rrd_times(rrd)
    assert {"/world/platform", "/world/legs", "/plots/leg_lengths"} <= set(times), sorted(times)
    pose_stamps = sorted(original)
    last = pose_stamps[-1]
    logged = sorted(set(times["/world/platform"]))
    # The timeline is the recorded stamps (no wall clock, no /clock time): a subset of the poses,
    # at most max_rate (100 Hz of simulation time), over the whole run.
    for entity in ("/world/platform", "/world/legs", "/plots/leg_lengths"):
        assert set(times[entity]) <= set(pose_stamps), entity
        assert sorted(set(times[entity])) == logged, entity
    assert logged[0] <= 20_000_000 and logged[-1] >= 0.9 * last, (logged[:3], logged[-3:], last)
    assert len(logged) >= 0.5 * last / 10_000_000, len(logged)
    assert np.all(np.diff(logged) >= 10_000_000 - 1)
    # The platform drawn at a stamp is where the bag says it was (Rerun stores float32).
    for stamp, translation in translations:
        np.testing.assert_allclose(np.ravel(translation), original[stamp][0], atol=1e-6)
    print(
        f"\nrerun_viz logged {len(logged)} states from {logged[0] * 1e-9:g} to {logged[-1] * 1e-9:g} s "
        f"(bag: {len(pose_stamps)} pose stamps up to {last * 1e-9:g} s)"
    )


def jumps_back(clocks: TopicLog) -> int:
    times = [stamp_ns(m.clock) for m in clocks.snapshot()]
    return int(np.sum(np.diff(times) < 0)) if len(times) > 1 else 0


def test_a_looped_bag_makes_the_nodes_say_time_jumped_back_and_carry_on(recorded, tmp_path):
    _, bag, _ = recorded
    session = RosSession()
    processes = node_processes(tmp_path)
    player = None
    try:
        node = session.node("loop_probe")
        clocks = TopicLog(node, Clock, "/clock", QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
        session.add(node)
        controller = start(processes, "inverse_dynamics", {"trigger": "timer", "use_sim_time": True})
        viz = start(processes, "rerun_viz", rerun_parameters(tmp_path / "looped.rrd"))
        wait_for_graph(
            node,
            lambda n: (
                n.count_subscribers("platform/pose") >= 1  # rerun_viz
                and n.count_subscribers("platform/odom") >= 1  # the controller
                and n.count_subscribers("joint_states") >= 1
                and n.count_subscribers("/clock") >= 3
                and n.count_subscribers("platform/trajectory") >= 1
            ),
            "inverse_dynamics and rerun_viz",
            processes,
        )
        # Twice as fast: two passes of the bag (1.2 s of simulated time).
        player = NodeProcess(
            [
                *PLAY,
                str(bag),
                "--clock",
                "--loop",
                "--rate",
                "2",
                "--topics",
                "platform/pose",
                "platform/twist",
                "joint_states",
                "platform/trajectory",
                "--wait-for-subscribers",
                "30",
            ],
            tmp_path / "logs" / "player.log",
        )
        # Two whole passes: the clock has gone back to the start twice.
        wait_until(lambda: jumps_back(clocks) >= 2 or not player.running(), 120.0, "two loops of the bag")
        assert player.running(), player.describe()
        for process in (controller, viz):
            wait_until(
                lambda: "time jumped back" in process.log_path.read_text() or not process.running(),
                30.0,
                f'"time jumped back" from {process.command[0]}',
            )
            assert process.running(), process.describe()
        player_code, _ = player.signal_and_wait(signal.SIGINT, timeout=20.0)
        codes = [process.signal_and_wait(signal.SIGINT, timeout=20.0)[0] for process in (controller, viz)]
    finally:
        if player is not None:
            player.stop()
        processes.close()
        session.close()
    assert player_code == 0 and "stopped by SIGINT" in player.log_path.read_text(), player.describe()
    assert codes == [0, 0], processes.describe()
    for process in (controller, viz):
        said = process.log_path.read_text().count("time jumped back")
        print(f'\n{process.command[0]}: said "time jumped back" {said} time(s)')
        assert said >= 1, process.describe()
