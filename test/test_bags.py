"""Tests of ``stewart-ros bag``: record, play, to-rrd and report.

A real run (the simulator in lockstep, inverse_dynamics and trajectory_publisher section4, each its
own process over DDS) is recorded by ``bag record`` as a subprocess and stopped with SIGINT. The
bag must then read the same through ``rosbags`` and through the independent ``mcap`` + ``mcap_ros2``
readers, carry the metadata.yaml fields rosbag2 Jazzy writes, and hold every state the test's own
monitor node saw. A probe publishes a known number of messages reliably, waits for them to be
acknowledged and SIGTERMs the recorder: none may be missing. Played back with ``bag play`` and
recorded again, the messages must come back byte for byte, in order, with the recorded timing.
``to-rrd`` must give a Rerun recording whose sim_time stamps are the message stamps; ``report`` a
table that agrees with an independent computation, and PNGs. Bad bags fail with exit code 2, a
message naming the bag, and no output.

ROS_DOMAIN_ID comes from conftest (one per test run).
"""

import dataclasses
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from stewart_ros import processes
from stewart_ros.apps import cli
from stewart_ros.ros.session import Session, acknowledged
from stewart_ros.ros.stamps import stamp_to_ns
from stewart_ros.ros.topics import STATE_QOS, TRAJECTORY_QOS

BAG = [sys.executable, "-m", "stewart_ros.apps.cli", "bag"]
SIM_SECONDS = 0.6  # of the Section IV motion (1 s): enough for every check, and the file stays quick
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Round trip (play + record again) against the original recording, after removing the constant
# offset. Measured on a 2-core machine: 0.3 ms median, 11 ms worst when idle; 0.4-2.4 ms median,
# 50 ms at 90 %, 0.3-1.2 s worst (the processes descheduled) at a load of 8-9 (other test runs).
TIMING_MEDIAN_MS = 5.0
TIMING_MAX_MS = 3000.0


# -- helpers -----------------------------------------------------------------------------------


def environment(folder: Path) -> dict:
    return processes.ros_environment(folder / "ros_log")  # keeps conftest's ROS_DOMAIN_ID


def wait_for_text(path: Path, text: str, process: subprocess.Popen, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        if process.poll() is not None:
            pytest.fail(f"{process.args} exited with {process.returncode}:\n{path.read_text()}")
        time.sleep(0.05)
    process.kill()
    pytest.fail(f"no {text!r} from {process.args} within {timeout} s:\n{path.read_text()}")


def start_recorder(out: Path, *args, log: Path, env: dict) -> subprocess.Popen:
    """`bag record` as its own process, returned once its subscriptions exist."""
    process = subprocess.Popen(
        [*BAG, "record", "-o", str(out), *map(str, args)],
        stdout=open(log, "w"),
        stderr=subprocess.STDOUT,
        env=env,
        preexec_fn=processes.die_with_parent,
    )
    wait_for_text(log, "recording to", process)
    return process


def stop(process: subprocess.Popen, signum=signal.SIGINT, timeout: float = 20.0) -> int:
    process.send_signal(signum)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        pytest.fail(f"{process.args} did not stop within {timeout} s of {signal.Signals(signum).name}")


def run_main(capsys, *args):
    """cli.main in-process: (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def read_rosbags(bag: Path) -> dict:
    """topic -> [(bag time ns, bytes)] through rosbags' own Reader."""
    from rosbags.rosbag2 import Reader

    messages = {}
    with Reader(bag) as reader:
        for connection, timestamp, data in reader.messages():
            messages.setdefault(connection.topic, []).append((timestamp, bytes(data)))
    return messages


def read_mcap(bag: Path):
    """(header, summary, topic -> [(log time ns, bytes, decoded)]) through mcap + mcap_ros2."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1, files
    messages = {}
    with open(files[0], "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages.setdefault(channel.topic, []).append((message.log_time, bytes(message.data), decoded))
    return header, summary, messages


def same_message(a, b) -> bool:
    """A rosbags message (dataclass) and an mcap_ros2 one: every field equal."""
    if dataclasses.is_dataclass(a):  # rosbags lists the constants (DiagnosticStatus.OK) as fields too
        names = [f.name for f in dataclasses.fields(a) if f.name != "__msgtype__" and not f.name.isupper()]
        return names == list(b.__slots__) and all(same_message(getattr(a, n), getattr(b, n)) for n in names)
    if isinstance(a, (np.ndarray, list, tuple)):
        return len(a) == len(b) and all(same_message(x, y) for x, y in zip(a, b))
    return a == b


def stamp(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def unique_stamps(decoded_messages) -> np.ndarray:
    return np.array(sorted({stamp(m) for m in decoded_messages}), dtype=np.int64)


# -- the recorded run ----------------------------------------------------------------------------


@dataclasses.dataclass
class RealRun:
    bag: Path
    sim_time_bag: Path
    monitor_pose_stamps: list
    exit_codes: tuple
    log: str


@pytest.fixture(scope="module")
def real_run(tmp_path_factory) -> RealRun:
    out = tmp_path_factory.mktemp("real_run")
    env = environment(out)
    bag, sim_time_bag = out / "run", out / "run_sim_time"
    recorder = start_recorder(bag, log=out / "record.log", env=env)
    sim_recorder = start_recorder(
        sim_time_bag, "platform/pose", "/clock", "--use-sim-time", log=out / "record_sim_time.log", env=env
    )
    monitor = Session("bag_test_monitor")
    poses = []
    monitor.node.create_subscription(
        PoseStamped, "platform/pose", lambda m: poses.append(stamp_to_ns(m.header.stamp)), STATE_QOS
    )
    nodes = []
    try:
        nodes.append(
            processes.start_node(
                "inverse_dynamics", {"trigger": "state", "wait_for_trajectory": True}, out / "inverse_dynamics.log", env
            )
        )
        nodes.append(processes.start_node("simulator", {"mode": "lockstep"}, out / "simulator.log", env))
        assert monitor.spin_until(lambda: monitor.node.count_publishers("platform/pose") > 0, 60), "no simulator"
        # Discovery of a new participant takes 0-3 s here and is not simultaneous on both sides: a
        # recorder that the simulator has not matched yet misses its states. The simulator re-sends
        # its start state (lockstep, every 0.2 s) until the trajectory comes.
        monitor.spin_until(lambda: False, 3.0)
        nodes.append(
            processes.start_node(
                "trajectory_publisher", {"trajectory": "section4"}, out / "trajectory_publisher.log", env
            )
        )
        assert monitor.spin_until(lambda: poses and poses[-1] >= SIM_SECONDS * 1e9, 120), (
            f"the closed loop did not run (last stamp {poses[-1:]}); logs in {out}"
        )
        # The trajectory publisher's latched message reaches the recorder once those two have
        # discovered each other, which on a loaded machine can be after the short run has ended.
        wait_for_text(out / "record.log", "first message on /platform/trajectory", recorder)
    finally:
        processes.stop_processes(nodes)
        monitor.close()
    codes = (stop(recorder), stop(sim_recorder))
    return RealRun(bag, sim_time_bag, poses, codes, (out / "record.log").read_text())


def test_sigint_closes_a_bag_that_rosbags_and_mcap_read_alike(real_run):
    assert real_run.exit_codes == (0, 0), real_run.log
    assert "stopped by SIGINT" in real_run.log
    by_rosbags = read_rosbags(real_run.bag)
    header, summary, by_mcap = read_mcap(real_run.bag)
    assert header.profile == "ros2"
    assert (
        set(by_rosbags)
        == set(by_mcap)
        >= {
            "/platform/pose",
            "/platform/twist",
            "/joint_states",
            "/leg_forces",
            "/platform/desired_pose",
            "/platform/desired_twist",
            "/clock",
            "/platform/trajectory",
            "/diagnostics",
        }
    )
    from stewart_ros.bags import typestore

    for topic, messages in by_rosbags.items():
        assert [(t, data) for t, data, _ in by_mcap[topic]] == messages, topic
        msgtype = next(c.schema_id for c in summary.channels.values() if c.topic == topic)
        msgtype = summary.schemas[msgtype].name
        for _, data, decoded in by_mcap[topic]:
            assert same_message(typestore().deserialize_cdr(data, msgtype), decoded), topic
    assert summary.statistics.message_count == sum(map(len, by_rosbags.values()))
    # Every state the monitor saw from the bag's first on is in the bag (the recorder was stopped
    # after the nodes). Before it: a state published before the simulator had matched the recorder
    # never reached it (volatile QoS).
    bag_stamps = {stamp(m) for _, _, m in by_mcap["/platform/pose"]}
    assert {s for s in real_run.monitor_pose_stamps if s >= min(bag_stamps)} <= bag_stamps
    assert min(bag_stamps) < 1e9  # the recorder was there for all but the start
    assert max(bag_stamps) >= SIM_SECONDS * 1e9
    # The trajectory, published once (transient local), and one command per state.
    (trajectory,) = [m for _, _, m in by_mcap["/platform/trajectory"]]
    assert trajectory.joint_names == ["platform"] and len(trajectory.points) == 1001
    assert len(by_mcap["/leg_forces"]) >= SIM_SECONDS * 1000
    # Bag time = receive time on the system clock: near now, in receive order on a topic with one
    # publisher (/diagnostics has three, whose samples need not be taken in reception order).
    for topic, messages in by_rosbags.items():
        times = np.array([t for t, _ in messages])
        assert topic == "/diagnostics" or np.all(np.diff(times) >= 0), topic
        assert abs(times[-1] - time.time_ns()) < 600e9


def test_every_chunk_carries_its_checksum(real_run):
    """rosbags writes no chunk checksums; the recorder adds them (as rosbag2's writer does), so damage
    inside a chunk is an error for every reader instead of plausible messages."""
    import zlib

    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    for bag in (real_run.bag, real_run.sim_time_bag):
        with open(next(bag.glob("*.mcap")), "rb") as stream:
            chunks = [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]
        assert chunks, bag
        for chunk in chunks:
            assert chunk.compression == "" and chunk.uncompressed_crc != 0, (bag, chunk.compression)
            assert chunk.uncompressed_crc == zlib.crc32(chunk.data), bag


def test_use_sim_time_stamps_with_the_simulation_clock(real_run):
    messages = read_mcap(real_run.sim_time_bag)[2]
    assert set(messages) == {"/platform/pose", "/clock"}
    # The bag time is the recorder's sim clock at the callback (as rosbag2's node->now()). Its time
    # source keeps only the latest /clock, so while the recorder works off a backlog (a stall of the
    # machine) the bag time runs ahead of the stamps; otherwise it is the stamp, to a step or two.
    for topic, message_stamp in (("/clock", lambda m: stamp_to_ns(m.clock)), ("/platform/pose", stamp)):
        difference = np.array([t - message_stamp(m) for t, _, m in messages[topic]])
        print(
            f"\n{topic}: bag time - stamp: median {np.median(difference) * 1e-6:.3f} ms, 75% within "
            f"{np.percentile(np.abs(difference), 75) * 1e-6:.3f} ms, range {difference.min() * 1e-6:.3f} .. "
            f"{difference.max() * 1e-6:.3f} ms"
        )
        assert abs(np.median(difference)) <= 1_000_000, topic
        assert np.percentile(np.abs(difference), 75) <= 2_000_000, topic
        assert np.all(difference >= -20_000_000) and np.all(difference <= SIM_SECONDS * 1e9), topic


def test_metadata_yaml_has_the_rosbag2_jazzy_fields(real_run):
    from stewart_ros.bags import typestore

    info = yaml.safe_load((real_run.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert [(real_run.bag / p).is_file() for p in info["relative_file_paths"]] == [True]
    messages = read_rosbags(real_run.bag)
    times = [t for topic in messages.values() for t, _ in topic]
    assert info["message_count"] == len(times) == info["files"][0]["message_count"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == set(messages)
    infinite = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE, as rosbag2 writes it
    for name, entry in topics.items():
        meta = entry["topic_metadata"]
        assert entry["message_count"] == len(messages[name])
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == typestore().hash_rihs01(meta["type"])
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", meta["type_description_hash"])
        # One per publisher known at the topic's first message (/diagnostics has one per node).
        offers = meta["offered_qos_profiles"]
        assert 1 <= len(offers) <= (3 if name == "/diagnostics" else 1), offers
        offer = offers[0]
        assert set(offer) == {
            "history",
            "depth",
            "reliability",
            "durability",
            "deadline",
            "lifespan",
            "liveliness",
            "liveliness_lease_duration",
            "avoid_ros_namespace_conventions",
        }
        assert offer["reliability"] == "reliable"
        assert offer["durability"] == ("transient_local" if name == "/platform/trajectory" else "volatile")
        assert offer["liveliness"] == "automatic" and offer["deadline"] == infinite == offer["lifespan"]
    # The MCAP channels carry the same QoS (rosbag2's mcap plugin reads it from there).
    _, summary, _ = read_mcap(real_run.bag)
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert (
            yaml.safe_load(channel.metadata["offered_qos_profiles"])
            == topics[channel.topic]["topic_metadata"]["offered_qos_profiles"]
        )
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}


def info_fields(text: str) -> tuple[dict, dict]:
    """`bag info`'s "Field: value" lines, and its topic rows as topic -> {Type, Count, ...}."""
    fields, topics = {}, {}
    for line in text.splitlines():
        row = line.split("Topic information: ", 1)[-1].strip()
        if row.startswith("Topic: "):
            cells = dict(cell.split(": ", 1) for cell in row.split(" | "))
            topics[cells.pop("Topic")] = cells
        elif ": " in line:
            key, value = line.split(":", 1)
            fields[key] = value.strip()
    return fields, topics


def test_bag_info_prints_what_ros2_bag_info_does(real_run, capsys):
    for bag in (real_run.bag, real_run.sim_time_bag):
        code, stdout, stderr = run_main(capsys, "bag", "info", bag)
        assert code == 0, stderr
        fields, topics = info_fields(stdout)
        _, summary, messages = read_mcap(bag)
        times = [t for topic in messages.values() for t, _, _ in topic]
        start, end = min(times), max(times)
        (mcap,) = bag.glob("*.mcap")
        assert fields["Files"] == mcap.name and fields["Storage id"] == "mcap"
        assert fields["ROS Distro"] == "jazzy"  # the messages' distribution, as rosbag2 writes it
        size = mcap.stat().st_size
        assert fields["Bag size"] == (f"{size / 1024:.1f} KiB" if size < 1024**2 else f"{size / 1024**2:.1f} MiB")
        assert fields["Messages"] == str(len(times))
        assert fields["Duration"] == f"{(end - start) // 10**9}.{(end - start) % 10**9:09d}s"
        assert fields["Start"].endswith(f"({start // 10**9}.{start % 10**9:09d})")
        assert fields["End"].endswith(f"({end // 10**9}.{end % 10**9:09d})")
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == set(messages) == set(channels)
        for name, row in topics.items():
            offers = yaml.safe_load(channels[name].metadata["offered_qos_profiles"])  # one per publisher
            assert row == {
                "Type": summary.schemas[channels[name].schema_id].name,
                "Count": str(len(messages[name])),
                "Serialization Format": "cdr",
                "QoS": "; ".join(f"{o['reliability']}, {o['durability']}" for o in offers),
            }, name
    # The --use-sim-time bag spans the simulated run from t = 0 (the sim clock), not the wall time it
    # took; the other one starts at the system time of the recording.
    sim = info_fields(run_main(capsys, "bag", "info", real_run.sim_time_bag)[1])[0]
    sim_start, sim_duration = float(sim["Start"].split("(")[1].rstrip(")")), float(sim["Duration"].rstrip("s"))
    assert 0 <= sim_start < 0.1 and SIM_SECONDS <= sim_start + sim_duration < SIM_SECONDS + 2.0, sim
    assert sim["Start"].startswith("simulation time ") and "1970" not in sim["End"], sim  # not a date in 1970
    wall = info_fields(run_main(capsys, "bag", "info", real_run.bag)[1])[0]
    assert abs(float(wall["Start"].split("(")[1].rstrip(")")) - time.time()) < 600


def trajectory_message(points: int) -> MultiDOFJointTrajectory:
    message = MultiDOFJointTrajectory(joint_names=["platform"])
    for k in range(points):
        point = MultiDOFJointTrajectoryPoint()
        point.time_from_start.nanosec = k * 1_000_000
        message.points.append(point)
    return message


def test_sigterm_leaves_a_complete_bag_without_losing_a_received_message(tmp_path):
    env = environment(tmp_path)
    bag = tmp_path / "probe"
    probe = Session("bag_test_probe")
    try:
        # Published before the recorder exists: transient local must still bring it in.
        latched = probe.node.create_publisher(MultiDOFJointTrajectory, "platform/trajectory", TRAJECTORY_QOS)
        latched.publish(trajectory_message(3))
        commands = probe.node.create_publisher(
            Float64MultiArray,
            "leg_forces",
            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
        )
        extra = probe.node.create_publisher(String, "bag_test/extra", 10)  # outside the contract
        recorder = start_recorder(
            bag, "leg_forces", "platform/trajectory", "bag_test/extra", log=tmp_path / "log", env=env
        )
        assert probe.spin_until(lambda: commands.get_subscription_count() and extra.get_subscription_count(), 20), (
            tmp_path / "log"
        ).read_text()
        count = 2000
        for k in range(count):
            commands.publish(Float64MultiArray(data=[float(k)] * 6))
            if k % 100 == 0:
                extra.publish(String(data=str(k)))
            if k == 0:  # both ends of each topic matched: extra keeps only its last 10 messages
                assert acknowledged(commands, 20.0) and acknowledged(extra, 20.0)
        assert commands.wait_for_all_acked(Duration(seconds=20))
        assert extra.wait_for_all_acked(Duration(seconds=5))
        type_hash = str(probe.node.get_publishers_info_by_topic("leg_forces")[0].topic_type_hash)
        # Acknowledged = in the recorder's middleware queue, not necessarily written yet.
        assert stop(recorder, signal.SIGTERM) == 0
    finally:
        probe.close()
    log = (tmp_path / "log").read_text()
    assert "stopped by SIGTERM" in log and f"/leg_forces: {count} messages" in log, log
    _, _, messages = read_mcap(bag)
    assert [m.data[0] for _, _, m in messages["/leg_forces"]] == list(map(float, range(count)))
    assert [m.data for _, _, m in messages["/bag_test/extra"]] == [str(k) for k in range(0, count, 100)]
    assert [len(m.points) for _, _, m in messages["/platform/trajectory"]] == [3]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"] for t in info["topics_with_message_count"]}
    assert topics["/leg_forces"]["type_description_hash"] == type_hash  # what ROS itself reports
    assert topics["/bag_test/extra"]["type"] == "std_msgs/msg/String"
    assert topics["/platform/trajectory"]["offered_qos_profiles"][0]["durability"] == "transient_local"


def test_record_stops_soon_after_sigint_while_a_topic_goes_on(tmp_path):
    """A 1 kHz topic goes on publishing: the recorder takes what it had received before the signal,
    writes the bag and exits, instead of draining until it is quiet (it never is) or 5 s have passed
    (what it did). Exact figures: bench/bench_bags.py."""
    import threading

    env = environment(tmp_path)
    bag, log = tmp_path / "ongoing", tmp_path / "log"
    probe = Session("bag_stop_probe")
    running = threading.Event()
    try:
        publisher = probe.node.create_publisher(Float64MultiArray, "leg_forces", QoSProfile(depth=1000))

        def publish() -> None:
            k = 0
            while not running.is_set():
                publisher.publish(Float64MultiArray(data=[float(k)] * 6))
                k += 1
                time.sleep(0.001)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        recorder = start_recorder(bag, "leg_forces", log=log, env=env)
        wait_for_text(log, "first message on /leg_forces", recorder)
        time.sleep(1.0)
        signalled = time.monotonic()
        code = stop(recorder)
        stop_s = time.monotonic() - signalled
    finally:
        running.set()
        thread.join()
        probe.close()
    print(f"\nbag record exited {stop_s:.2f} s after SIGINT while leg_forces went on at ~1 kHz")
    assert code == 0 and "stopped by SIGINT" in log.read_text(), log.read_text()
    values = [m.data[0] for _, _, m in read_mcap(bag)[2]["/leg_forces"]]
    assert len(values) > 200 and values == sorted(values) and len(set(values)) == len(values)
    assert stop_s < 3.0, log.read_text()


def test_record_refuses_an_existing_output_and_leaves_nothing_for_a_bad_topic(tmp_path):
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "keep").write_text("mine")
    result = subprocess.run([*BAG, "record", "-o", str(existing)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and f"{existing}: exists already" in result.stderr
    assert [p.name for p in existing.iterdir()] == ["keep"]
    bad = tmp_path / "bad"
    result = subprocess.run(
        [*BAG, "record", "-o", str(bad), "leg_forces", "bad topic!"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2 and "topic 'bad topic!': not a valid topic name" in result.stderr
    assert not bad.exists()
    result = subprocess.run(
        [*BAG, "record", "-o", str(bad), "-a", "leg_forces"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2 and "topics or --all, not both" in result.stderr
    assert not bad.exists()


def test_record_without_an_output_names_the_bag_as_rosbag2_does(tmp_path, monkeypatch, capsys):
    from stewart_ros.ros import bag_recorder

    calls = []
    monkeypatch.setattr(
        bag_recorder, "record", lambda out, topics, **options: calls.append((out, topics, options)) or 0
    )
    monkeypatch.chdir(tmp_path)
    before = time.time()
    code, _, stderr = run_main(capsys, "bag", "record", "-a", "--use-sim-time")
    assert code == 0, stderr
    ((out, topics, options),) = calls
    assert topics == [] and options["every_topic"] and options["use_sim_time"]
    # rosbag2_YYYY_MM_DD-HH_MM_SS of the local time, within the second the command ran.
    assert any(out == time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(t)) for t in (before, time.time()))


def test_record_all_takes_every_published_topic_but_hidden_ones(tmp_path):
    env = environment(tmp_path)
    bag = tmp_path / "everything"
    probe = Session("bag_test_everything")
    try:
        visible = probe.node.create_publisher(
            String, "bag_test/visible", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        )
        hidden = probe.node.create_publisher(String, "bag_test/_hidden", 10)
        recorder = start_recorder(bag, "-a", log=tmp_path / "log", env=env)
        assert probe.spin_until(lambda: visible.get_subscription_count() > 0, 30), (tmp_path / "log").read_text()
        for k in range(5):
            visible.publish(String(data=str(k)))
            hidden.publish(String(data=str(k)))
        assert visible.wait_for_all_acked(Duration(seconds=10))
        subscribed_to_hidden = hidden.get_subscription_count() > 0
        assert stop(recorder) == 0
    finally:
        probe.close()
    _, _, messages = read_mcap(bag)
    assert [m.data for _, _, m in messages["/bag_test/visible"]] == ["0", "1", "2", "3", "4"]
    assert "/bag_test/_hidden" not in messages and not subscribed_to_hidden


@pytest.mark.parametrize("failure", ["first write", "sixth write", "sixth write and close"])
def test_a_failing_recording_never_leaves_a_half_written_bag(tmp_path, monkeypatch, failure):
    """In-process, with the bag writer made to fail (a full disk): before the first message there is
    no bag at all; after it, the bag is closed with what was written; a bag that cannot be closed is
    moved aside to OUT.incomplete."""
    import threading

    from rosbags.rosbag2 import Writer

    from stewart_ros.bags import BagFailure
    from stewart_ros.ros.bag_recorder import record

    written = [0]
    write, limit = Writer.write, 0 if failure == "first write" else 5

    def failing_write(self, connection, timestamp, data):
        if written[0] >= limit:
            raise OSError(28, "No space left on device")
        written[0] += 1
        return write(self, connection, timestamp, data)

    def failing_close(self):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Writer, "write", failing_write)
    if failure.endswith("close"):
        monkeypatch.setattr(Writer, "close", failing_close)
    probe = Session("bag_test_feeder")
    publisher = probe.node.create_publisher(Float64MultiArray, "leg_forces", 100)
    done = threading.Event()

    def feed():
        k = 0
        while not done.wait(0.01):
            publisher.publish(Float64MultiArray(data=[float(k)] * 6))
            k += 1

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    out = tmp_path / "bag"
    try:
        with pytest.raises(BagFailure) as raised:
            record(out, ["leg_forces"], say=lambda text: None)
    finally:
        done.set()
        feeder.join()
        probe.close()
    message = str(raised.value)
    assert message.startswith(f"{out}: ") and "No space left on device" in message
    if failure == "first write":
        assert not out.exists() and "no bag was kept" in message
    elif failure == "sixth write":
        assert "the bag holds what was received before" in message
        _, _, messages = read_mcap(out)
        values = [m.data[0] for _, _, m in messages["/leg_forces"]]
        assert len(values) == 5 and values == sorted(values)
    else:
        incomplete = tmp_path / "bag.incomplete"
        assert not out.exists() and incomplete.is_dir() and str(incomplete) in message
    assert {p.name for p in tmp_path.iterdir()} <= {"bag", "bag.incomplete"}  # nothing else, no temporaries


# -- play ------------------------------------------------------------------------------------------


def test_played_back_bag_records_to_the_same_messages_and_timing(real_run, tmp_path):
    env = environment(tmp_path)
    again = tmp_path / "again"
    recorder = start_recorder(again, log=tmp_path / "record.log", env=env)
    player = subprocess.run(
        [*BAG, "play", str(real_run.bag), "--wait-for-subscribers", "20"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert player.returncode == 0, player.stderr
    assert stop(recorder) == 0
    original, played = read_rosbags(real_run.bag), read_rosbags(again)
    assert set(played) == set(original)
    offsets = []
    for topic, messages in original.items():
        assert [data for _, data in played[topic]] == [data for _, data in messages], topic
        offsets += [b - a for (a, _), (b, _) in zip(messages, played[topic])]
    # Each message's time in the new bag minus its time in the original: a constant (the start of the
    # playback) and the timing error of playing and recording again.
    error_ms = np.abs(np.array(offsets) - np.median(offsets)) * 1e-6
    print(
        f"\nround-trip timing: median {np.median(error_ms):.3f} ms, 90% {np.percentile(error_ms, 90):.3f} ms, "
        f"99% {np.percentile(error_ms, 99):.3f} ms, max {error_ms.max():.3f} ms over {error_ms.size} messages"
    )
    assert np.median(error_ms) < TIMING_MEDIAN_MS and error_ms.max() < TIMING_MAX_MS
    # The QoS of the replayed topics is the recorded one (transient local stays transient local).
    info = yaml.safe_load((again / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    durability = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]["durability"]
        for t in info["topics_with_message_count"]
    }
    assert durability["/platform/trajectory"] == "transient_local" and durability["/platform/pose"] == "volatile"


def test_the_player_keeps_a_second_of_each_topic_for_a_reliable_subscriber_that_falls_behind():
    """A played topic's depth is its densest second of playback (at least 100), so a recorder or a
    viewer that stalls for most of a second loses nothing; transient local keeps the latest only."""
    from rosbags.interfaces import QosDurability, QosReliability

    from stewart_ros.ros.bag_qos import densest_second, playback_qos

    kilohertz = np.arange(3000) * 1_000_000  # 3 s at 1 kHz
    assert densest_second(kilohertz) == 1000
    assert densest_second(kilohertz, rate=2.0) == 2000  # two seconds of bag time in one of playback
    assert densest_second(kilohertz, rate=0.5) == 500
    burst = np.sort(np.concatenate([np.arange(10) * 1_000_000_000, 5_000_000_000 + np.arange(300)]))
    assert densest_second(burst) == 301  # the 300 at 5 s and the one of that whole second
    assert densest_second([]) == 0

    def offer(reliability, durability):
        return type("Offer", (), {"reliability": reliability, "durability": durability})()

    stream = [offer(QosReliability.RELIABLE, QosDurability.VOLATILE)]
    latched = [offer(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)]
    assert playback_qos(stream, 1000).depth == 1000
    assert playback_qos(stream, 3).depth == 100
    assert playback_qos(latched, 1000).depth == 1


def write_pose_bag(
    path: Path,
    count: int,
    spacing_ns: int,
    start_ns: int = 5_000_000_000,
    topics: tuple[str, ...] = ("/platform/pose",),
) -> None:
    """A small bag written with rosbags directly: count poses on each topic, x = index, stamp = bag time."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer

    from stewart_ros.bags import typestore

    store = typestore()
    types = store.types
    infinite = QosTime(9223372036, 854775807)
    qos = Qos(
        QosHistory.UNKNOWN,
        0,
        QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = [
            writer.add_connection(topic, "geometry_msgs/msg/PoseStamped", typestore=store, offered_qos_profiles=[qos])
            for topic in topics
        ]
        for k in range(count):
            t = start_ns + k * spacing_ns
            message = types["geometry_msgs/msg/PoseStamped"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](*divmod(t, 10**9)), frame_id="base"
                ),
                pose=types["geometry_msgs/msg/Pose"](
                    position=types["geometry_msgs/msg/Point"](x=float(k), y=0.0, z=0.0),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                ),
            )
            for connection in connections:
                writer.write(connection, t, store.serialize_cdr(message, "geometry_msgs/msg/PoseStamped"))


def test_play_loops_at_the_rate_from_the_start_offset_and_publishes_the_clock(tmp_path):
    env = environment(tmp_path)
    bag = tmp_path / "poses"
    count, spacing, start, skipped = 20, 10_000_000, 5_000_000_000, 5
    write_pose_bag(bag, count, spacing, start)
    played = count - skipped
    probe = Session("bag_test_listener")
    poses, clocks = [], []
    try:
        # Deep queues and the middleware's reception times: a busy test process must neither drop
        # messages nor blur their timing.
        probe.node.create_subscription(
            PoseStamped,
            "platform/pose",
            lambda m, info: poses.append((info["received_timestamp"], m.pose.position.x)),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        probe.node.create_subscription(
            Clock,
            "/clock",
            lambda m: clocks.append(stamp_to_ns(m.clock)),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        # rosbag2's short options; the offset skips the first five messages of every pass.
        player = subprocess.Popen(
            [
                *BAG,
                "play",
                str(bag),
                "--clock",
                "-r",
                "2",
                "-l",
                "--start-offset",
                str(skipped * spacing * 1e-9),
                "--wait-for-subscribers",
                "20",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert probe.spin_until(lambda: len(poses) >= 3 * played, 30), (len(poses), player.poll())
        assert stop(player) == 0
        stdout, _ = player.communicate()
    finally:
        probe.close()
    assert "stopped by SIGINT" in stdout
    values = [x for _, x in poses]
    assert values[: 3 * played] == [float(k) for k in range(skipped, count)] * 3  # every pass in order, nothing lost
    arrivals = np.array([w for w, _ in poses[: 3 * played]]).reshape(3, played)
    steps_ms = np.diff(arrivals, axis=1) * 1e-6
    assert abs(np.median(steps_ms) - spacing * 1e-6 / 2) < 1.0, steps_ms  # rate 2: half the recorded spacing
    clocks = np.array(clocks)
    first, last = start + skipped * spacing, start + (count - 1) * spacing
    assert np.all((clocks >= first) & (clocks <= last))
    jumps = np.flatnonzero(np.diff(clocks) < 0)
    assert len(jumps) >= 2  # back to the offset at each loop, monotonic in between
    first_pass = clocks[: jumps[0] + 1]
    assert np.all(np.diff(first_pass) >= 0) and first_pass[0] == first and first_pass[-1] == last
    # --clock alone is 40 Hz of wall time (rosbag2's default): ticks at 0, 25 and 50 ms of the 70 ms
    # pass, and one before each message.
    assert played + 2 <= len(first_pass) <= played + 6, len(first_pass) - played


def test_play_keeps_the_bags_pace_and_leaves_once_the_last_messages_are_acknowledged(tmp_path):
    """4 topics at 1 kHz for 3 s into a reliable keep-all subscriber (as a recorder's): every message,
    at the bag's pace (exact figures: bench/bench_bags.py), and the player gone soon after the last
    one. Fast DDS has such a reader acknowledge in answer to the writer's heartbeat (every 3 s by
    default): waiting for that per topic kept the player up to 2 s a topic after the end."""
    env = environment(tmp_path)
    bag = tmp_path / "poses"
    topics = tuple(f"/pace/pose_{k}" for k in range(4))
    count, spacing = 3000, 1_000_000
    write_pose_bag(bag, count, spacing, topics=topics)
    probe = Session("bag_pace_listener")
    received = {topic: [] for topic in topics}
    try:
        for topic in topics:
            probe.node.create_subscription(
                PoseStamped,
                topic,
                lambda m, info, topic=topic: received[topic].append((info["received_timestamp"], m.pose.position.x)),
                QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=5000, reliability=ReliabilityPolicy.RELIABLE),
            )
        player = subprocess.Popen(
            [*BAG, "play", str(bag), "--wait-for-subscribers", "30"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        exited = []

        def done() -> bool:
            if not exited and player.poll() is not None:
                exited.append(time.time_ns())
            return bool(exited) and all(len(messages) == count for messages in received.values())

        probe.spin_until(done, 120)  # the probe may take the messages later than they arrived
        probe.spin_until(lambda: player.poll() is not None, 30)
        stdout, stderr = player.communicate(timeout=30)
        exited = exited[0] if exited else time.time_ns()
    finally:
        probe.close()
    assert player.returncode == 0, stderr
    for topic, messages in received.items():
        assert [x for _, x in messages] == [float(k) for k in range(count)], topic  # all, in order
    arrivals = np.array([w for messages in received.values() for w, _ in messages])
    span_s, tail_s = (arrivals.max() - arrivals.min()) * 1e-9, (exited - arrivals.max()) * 1e-9
    bag_s = (count - 1) * spacing * 1e-9
    print(
        f"\n{stdout.strip()}\narrivals over {span_s:.3f} s for {bag_s:.3f} s of bag; "
        f"the player exited {tail_s:.3f} s after the last"
    )
    assert 0.99 * bag_s <= span_s <= 1.5 * bag_s  # not faster than the bag; on a loaded day, not much slower
    assert tail_s < 2.0  # with 3 s heartbeats: 2 s at most per topic, typically several seconds for four


def test_play_refuses_a_start_offset_past_the_end(tmp_path, capsys):
    bag = tmp_path / "poses"
    write_pose_bag(bag, 3, 10_000_000)
    code, _, stderr = run_main(capsys, "bag", "play", bag, "--start-offset", "0.5")
    assert code == 2 and stderr.startswith(f"error: {bag}: --start-offset 0.5 s is past the end of the bag"), stderr
    code, _, stderr = run_main(capsys, "bag", "play", bag, "--start-offset", "-1")
    assert code == 2 and "--start-offset must be" in stderr, stderr


# -- offline: to-rrd and report ----------------------------------------------------------------------


def test_to_rrd_logs_the_run_on_the_message_stamps(real_run, tmp_path, capsys):
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out = tmp_path / "run.rrd"
    code, stdout, stderr = run_main(capsys, "bag", "to-rrd", real_run.bag, out)
    assert code == 0, stderr
    stages = re.findall(r"^\[ *\d+\.\d s\] (.*)$", stdout, flags=re.MULTILINE)
    assert [s.split()[0] for s in stages] == ["read", "logged", "compacted"], stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no temporary left
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    static, times, chunks = set(), {}, {}
    for chunk in reader.stream():
        chunks[chunk.entity_path] = chunks.get(chunk.entity_path, 0) + 1
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        assert chunk.timeline_names == ["sim_time"]  # no wall-clock log_time
        column = chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist()
        times.setdefault(chunk.entity_path, []).extend(column)
    assert {
        "/world",
        "/world/base/plate",
        "/world/base/hinges",
        "/world/platform/plate",
        "/world/platform/hinges",
    } <= static
    _, _, messages = read_mcap(real_run.bag)
    poses = unique_stamps(m for _, _, m in messages["/platform/pose"])
    joints = unique_stamps(m for _, _, m in messages["/joint_states"])
    desired = unique_stamps(m for _, _, m in messages["/platform/desired_pose"])
    twists = unique_stamps(m for _, _, m in messages["/platform/twist"])
    desired_twists = unique_stamps(m for _, _, m in messages["/platform/desired_twist"])
    joint_efforts = {stamp(m): tuple(m.effort) for _, _, m in messages["/joint_states"]}
    commands = {tuple(m.data) for _, _, m in messages["/leg_forces"]}
    # Forces come from joint_states (a pose without one has no arrows); leg lengths from joint_states
    # or, for a pose without one, from the pose's inverse kinematics.
    expected = {
        "/world/platform": poses,
        "/world/legs": poses,
        "/world/legs/force": np.intersect1d(poses, joints),
        "/plots/leg_lengths": np.union1d(poses, joints),
        "/plots/leg_forces": joints,
        "/world/desired": desired,
        "/plots/tracking_error/position": np.intersect1d(poses, desired),
        "/plots/tracking_error/orientation": np.intersect1d(poses, desired),
        # The paths so far, logged every 10th sample (stewart_ros.viz.paths.PathTrail).
        "/world/paths/actual": poses[::10],
        "/world/paths/desired": desired[::10],
        "/plots/pose/position": poses,
        "/plots/pose/orientation": poses,
        "/plots/velocity/linear/actual": twists,
        "/plots/velocity/angular/actual": twists,
        "/plots/velocity/linear/desired": desired_twists,
        "/plots/velocity/angular/desired": desired_twists,
        # In lockstep the joint state at t reports the command applied over (t - 1 ms, t]: a
        # command is placed at the start of its step, the stamp of the state it answers, when
        # the bag holds it (a recorder on a loaded machine can lose some).
        "/plots/leg_force_commands": np.array(
            sorted(t - 1_000_000 for t in joints[1:] if joint_efforts[t] in commands), dtype=np.int64
        ),
        # The force scale of the whole bag, said once: with the first state that has forces.
        "/world/legend": np.intersect1d(poses, joints)[:1],
    }
    assert set(times) == set(expected)
    for entity, stamps in expected.items():
        assert sorted(times[entity]) == stamps.tolist(), entity
    # Compacted: a few chunks per entity, not one per logged state (hundreds here).
    assert len(poses) > 100 and max(chunks.values()) <= 4, sorted(chunks.items(), key=lambda kv: -kv[1])[:5]


def quaternion_angle_deg(a, b) -> float:
    """Angle between two orientations (x, y, z, w quaternions), written independently of the model."""
    dot = abs(sum(x * y for x, y in zip(a, b))) / math.sqrt(sum(x * x for x in a) * sum(y * y for y in b))
    return math.degrees(2 * math.acos(min(1.0, dot)))


def test_report_prints_the_tracking_error_and_writes_plots(real_run, tmp_path, capsys):
    out = tmp_path / "report"
    code, stdout, stderr = run_main(capsys, "bag", "report", real_run.bag, "-o", out)
    assert code == 0, stderr
    _, _, messages = read_mcap(real_run.bag)

    def by_stamp(topic):
        table = {}
        for _, _, m in messages[topic]:
            p, o = m.pose.position, m.pose.orientation
            table.setdefault(stamp(m), ((p.x, p.y, p.z), (o.x, o.y, o.z, o.w)))
        return table

    actual, desired = by_stamp("/platform/pose"), by_stamp("/platform/desired_pose")
    common = sorted(set(actual) & set(desired))
    position_mm = [1e3 * math.dist(actual[s][0], desired[s][0]) for s in common]
    angle_deg = [quaternion_angle_deg(actual[s][1], desired[s][1]) for s in common]
    match = re.search(r"(\d+) stamps matched", stdout)
    assert match and int(match.group(1)) == len(common), stdout
    numbers = lambda line: [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?", line)]  # noqa: E731
    position_line = next(line for line in stdout.splitlines() if line.strip().startswith("position"))
    orientation_line = next(line for line in stdout.splitlines() if line.strip().startswith("orientation"))
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v))  # noqa: E731
    assert numbers(position_line) == pytest.approx([max(position_mm), rms(position_mm)], rel=1e-3)
    # acos loses digits near 0: the independent angle is good to ~1e-6 deg.
    assert numbers(orientation_line) == pytest.approx([max(angle_deg), rms(angle_deg)], rel=1e-3, abs=2e-6)
    efforts = np.array([m.effort for _, _, m in messages["/joint_states"]])
    for leg in range(6):
        line = next(line for line in stdout.splitlines() if re.match(rf"\s+{leg + 1}\s", line))
        low, high = numbers(line)[1:3]
        assert (low, high) == pytest.approx((efforts[:, leg].min(), efforts[:, leg].max()), abs=1e-4)
    files = sorted(p.name for p in out.iterdir())
    assert files == ["leg_forces.png", "overview.png", "pose.png", "tracking_error.png"]
    for name in files:
        assert (out / name).read_bytes()[:8] == PNG_SIGNATURE


# -- bad input ---------------------------------------------------------------------------------------


def bad_bag(kind: str, good: Path, folder: Path) -> Path:
    path = folder / kind
    if kind == "missing":
        return path
    if kind == "not_a_bag":
        path.mkdir()
        (path / "notes.txt").write_text("hello")
        return path
    shutil.copytree(good, path)
    mcap = next(path.glob("*.mcap"))
    if kind == "bad_metadata":
        (path / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    elif kind == "truncated":
        os.truncate(mcap, mcap.stat().st_size // 2)
    elif kind == "garbage_inside":  # the structure survives, chunks do not
        data = bytearray(mcap.read_bytes())
        third = len(data) // 3
        data[third : third + 20000] = np.random.default_rng(1).integers(0, 256, 20000, dtype=np.uint8).tobytes()
        mcap.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("kind", ["missing", "not_a_bag", "bad_metadata", "truncated", "garbage_inside"])
def test_bad_bags_fail_naming_the_bag_and_write_nothing(real_run, tmp_path, capsys, kind):
    bag = bad_bag(kind, real_run.bag, tmp_path)
    outputs = tmp_path / "outputs"
    outputs.mkdir()
    for command in (["to-rrd", bag, outputs / "run.rrd"], ["report", bag, "-o", outputs / "report"], ["play", bag]):
        code, stdout, stderr = run_main(capsys, "bag", *command)
        assert code == 2, (command, stdout, stderr)
        assert stderr.startswith(f"error: {bag}: "), stderr
        assert list(outputs.iterdir()) == [], command
