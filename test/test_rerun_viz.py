"""The main command's recorded run (`stewart-ros demo`, feedback run only): it prints its stages,
rerun_viz's .rrd holds what the run did, a real browser shows the whole of it, and the demo says
where its files are; and what rerun_viz misses under load, it counts."""

from __future__ import annotations

import contextlib
import io
import re
import time

import numpy as np
import pyarrow as pa
import pytest
from PIL import Image

from stewart_ros.apps import demo
from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.rotations import matrix_to_euler, quaternion_to_matrix
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.viz import batching, scene, screenshot


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """`stewart-ros demo --no-feedforward` in this process: its output, and what run_demo returned."""
    from stewart_ros.apps import cli

    out = tmp_path_factory.mktemp("demo")
    returned, servers = [], []

    def run_demo(*args, **kwargs):
        returned.append(real_run_demo(*args, **kwargs))
        return returned[-1]

    def stop_rerun_server(server):
        servers.append(_process_tree(server.pid))  # as it runs, before it is told to stop
        real_stop_rerun_server(server)

    real_run_demo, real_stop_rerun_server, printed = demo.run_demo, screenshot.stop_rerun_server, io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(printed):
        patch.setattr(demo, "run_demo", run_demo)
        patch.setattr(screenshot, "stop_rerun_server", stop_rerun_server)
        code = cli.main(["demo", "-o", str(out), "--no-feedforward"])
    ((results, files),) = returned
    assert len(results) == 1 and results[0].exit_codes == [0, 0, 0, 0, 0], results[0].failures()
    assert code == 0, (files.problems, printed.getvalue()[-3000:])
    return results[0], files, servers, printed.getvalue()


@pytest.fixture(scope="module")
def run(demo_run):
    result, files, *_ = demo_run
    return result, files.rrd


def _bag_pose_stamps(bag) -> set[int]:
    """The stamps (ns) of the platform/pose messages in the demo's bag, read by rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store, stamps = get_typestore(Stores.ROS2_JAZZY), set()
    with Reader(bag) as reader:
        for connection, _, data in reader.messages([c for c in reader.connections if c.topic == "/platform/pose"]):
            stamp = store.deserialize_cdr(data, connection.msgtype).header.stamp
            stamps.add(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return stamps


def _bag_applied_forces(bag) -> dict[int, tuple]:
    """stamp (ns) -> the efforts (the forces applied over the step before it) of the /joint_states in
    the demo's bag, read by rosbags: the recorder's deep queue holds nearly every state, where the
    demo's monitor in this process missed a quarter of them on a loaded machine."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store, applied = get_typestore(Stores.ROS2_JAZZY), {}
    with Reader(bag) as reader:
        for connection, _, data in reader.messages([c for c in reader.connections if c.topic == "/joint_states"]):
            message = store.deserialize_cdr(data, connection.msgtype)
            applied[message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec] = tuple(message.effort)
    return applied


def test_demo_prints_its_stages_as_it_goes(demo_run):
    """A line per stage, with the seconds since the start, in the order the demo runs them."""
    *_, printed = demo_run
    stages = [(float(m.group(1)), m.group(2)) for m in re.finditer(r"^\[ *(\d+\.\d) s\] (.*)$", printed, re.MULTILINE)]
    expected = [
        "starting the nodes, rerun_viz and a bag recorder",
        "nodes up; publishing the trajectory",
        "reached t = ",
        "nodes stopped, exit codes [0, 0, 0, 0, 0]",
        "Rerun recording compacted",
        "screenshot: opening the recording",
        "screenshot taken",
        "overview figure written",
    ]
    found = []
    for fragment in expected:
        found.append(next(k for k, (_, text) in enumerate(stages) if fragment in text))
    assert found == sorted(found), stages
    seconds = [t for t, _ in stages]
    assert seconds == sorted(seconds) and seconds[-1] > seconds[0], stages
    # The summary follows the stages.
    assert printed.index("Paper Section IV over ROS 2") > printed.index("overview figure written")


def _columns(rrd):
    """entity path -> (sim_time ns, values of its one data column) over all temporal chunks."""
    from rerun.chunk import RrdReader

    data, static = {}, set()
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        assert chunk.timeline_names == ["sim_time"], chunk.timeline_names  # stamps only, no wall clock
        batch = chunk.to_record_batch()
        times = batch.column("sim_time").cast(pa.int64()).to_pylist()
        for name in batch.schema.names:
            if ":" in name:
                data.setdefault((chunk.entity_path, name), ([], []))
                data[(chunk.entity_path, name)][0].extend(times)
                data[(chunk.entity_path, name)][1].extend(batch.column(name).to_pylist())
    return data, static


def test_rrd_holds_the_run(demo_run):
    result, files, *_ = demo_run
    rrd = files.rrd
    data, static = _columns(rrd)
    assert {"/world/base/plate", "/world/base/hinges", "/world/platform/plate"} <= static
    entities = {entity for entity, _ in data}
    assert {
        "/world/platform",
        "/world/legs",
        "/world/legs/force",
        "/plots/leg_lengths",
        "/plots/leg_forces",
        "/world/desired",
        "/plots/tracking_error/position",
        "/world/paths/actual",
        "/world/paths/desired",
        "/plots/pose/position",
        "/plots/pose/orientation",
        "/plots/leg_force_commands",
        "/plots/velocity/linear/actual",
        "/plots/velocity/angular/actual",
        "/plots/velocity/linear/desired",
        "/plots/velocity/angular/desired",
    } <= entities
    platform = paper_platform()
    pose_t, translations = data[("/world/platform", "Transform3D:translation")]
    _, quaternions = data[("/world/platform", "Transform3D:quaternion")]
    length_t, lengths = data[("/plots/leg_lengths", "Scalars:scalars")]
    # Time stamps are the messages' stamps: every logged time in the monitored window (the nodes run
    # on a little while they are being stopped) is the stamp of a state the simulator published, as
    # the bag recorded them (the monitor in this process may miss one on a loaded machine).
    seen = np.round(result.times * 1e9).astype(np.int64)
    window = [t for t in pose_t if t <= seen[-1]]
    assert set(window) <= _bag_pose_stamps(files.bag)
    assert len(window) > 0.9 * result.times[-1] * demo.VIEWER_RATE
    # Nothing lost on the way: the demo logs at most VIEWER_RATE of 1 ms states, so one per 1/VIEWER_RATE.
    # A rerun_viz busy for longer than its queue holds would leave gaps (depth 100 did: 20-30 ms), and one
    # stopped before it had logged the run would end early.
    for key in (
        ("/world/platform", "Transform3D:translation"),
        ("/plots/leg_forces", "Scalars:scalars"),
        ("/plots/leg_force_commands", "Scalars:scalars"),
        ("/world/desired", "Transform3D:translation"),
    ):
        times = np.array(sorted(t for t in data[key][0] if t <= seen[-1]))
        gaps = np.diff(times)
        assert gaps.max() <= round(1e9 / demo.VIEWER_RATE), (key[0], times[np.argmax(gaps)] * 1e-9, gaps.max())
        assert times[-1] >= seen[-1] - round(1e9 / demo.VIEWER_RATE), (key[0], times[-1], seen[-1])
        # ... and from the start: the commands and the desired motion too, which come from the other node.
        assert times[0] <= round(1e9 / demo.VIEWER_RATE), (key[0], times[0] * 1e-9)
    by_time = dict(zip(length_t, lengths))
    positions = np.array([t[0] for t in translations], dtype=float)
    xyzw = np.array([q[0] for q in quaternions], dtype=float)
    rotations = quaternion_to_matrix(xyzw[:, [3, 0, 1, 2]])
    logged = np.array([by_time[t] for t in pose_t])
    # The logged leg lengths (mm) are the inverse kinematics of the logged poses (stored as float32).
    np.testing.assert_allclose(logged, leg_lengths(platform, positions, rotations) * 1e3, atol=2e-3)
    # The pose plots are the logged transform, in m and in the paper's Euler angles (deg).
    series_t, series = data[("/plots/pose/position", "Scalars:scalars")]
    assert series_t == pose_t
    np.testing.assert_allclose(np.array(series, dtype=float), positions, atol=1e-6)
    _, angles = data[("/plots/pose/orientation", "Scalars:scalars")]
    np.testing.assert_allclose(np.array(angles, dtype=float), np.degrees(matrix_to_euler(rotations)), atol=1e-4)
    # The actual path is the platform origin's positions so far, in order: logged live as segments
    # (stewart_ros.viz.paths.PathTrail), each from the last point of the one before, which the 3D view shows
    # together; joined, they are the logged positions, every one once.
    strip_t, strips = data[("/world/paths/actual", "LineStrips3D:strips")]
    segments = [np.array(strip[0], dtype=float) for _, strip in sorted(zip(strip_t, strips), key=lambda ts: ts[0])]
    for before, after in zip(segments, segments[1:]):
        np.testing.assert_array_equal(after[0], before[-1])
    path = np.concatenate([segments[0]] + [segment[1:] for segment in segments[1:]])
    assert len(path) > 0.9 * len(positions) - 10, (len(path), len(positions))
    np.testing.assert_allclose(path, positions[: len(path)], atol=1e-6)
    # Compacted before it was written: a few chunks per entity, not one per logged state.
    from rerun.chunk import RrdReader

    chunks = {}
    for chunk in RrdReader(rrd).stream():
        chunks[chunk.entity_path] = chunks.get(chunk.entity_path, 0) + 1
    assert max(chunks.values()) <= 4, sorted(chunks.items(), key=lambda kv: -kv[1])[:5]


def _process_tree(pid: int) -> list:
    """The process pid and its descendants (psutil.Process, which tells a reused PID apart)."""
    import psutil

    root = psutil.Process(pid)
    return [root, *root.children(recursive=True)]


def _alive(process) -> bool:
    import psutil

    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _series_rows(image: Image.Image, box) -> int:
    """Rows of box holding pixels in a series' colour: saturated, unlike the viewer's greys (background,
    grid, axes, text)."""
    region = np.asarray(image.convert("RGB").crop(box), dtype=int)
    chroma = region.max(axis=-1) - region.min(axis=-1)
    return int(np.count_nonzero((chroma > 80).sum(axis=1) >= 2))


# Where the default blueprint puts the views in a 1600 x 900 viewport, as fractions of it: the top
# bar and the collapsed time panel take the first 4 % and the last 3.5 % of the height; the 3D view
# has the left 3/5, the plots the right 2/5 in four rows of equal height, each under a tab bar.
TOP, BOTTOM, PLOTS_LEFT = 0.04, 0.965, 0.6


def _plot_boxes(width: int, height: int) -> list[tuple[int, int, int, int]]:
    """The inner part of each of the four plot panels: below the tab bar, right of the legend."""
    row = (BOTTOM - TOP) / 4
    return [
        (
            int(0.72 * width),
            int((TOP + (k + 0.2) * row) * height),
            int(0.98 * width),
            int((TOP + (k + 0.9) * row) * height),
        )
        for k in range(4)
    ]


def test_web_viewer_shows_the_whole_run(demo_run):
    """The demo's screenshot of the web viewer (headless Chromium) showing its .rrd: taken with the
    whole recording loaded and the time cursor at its end, data in every plot, no error."""
    _, files, servers, _ = demo_run
    assert files.problems == [] and files.screenshot.exists(), files.problems
    # The screenshot's `rerun --serve-web` and the viewer binary its wrapper started are gone.
    assert len(servers) == 1 and len(servers[0]) >= 2, servers
    assert not [p for p in servers[0] if _alive(p)], servers
    state = files.viewer_state
    data, _ = _columns(files.rrd)
    last = max(max(times) for times, _ in data.values())  # ns: the recording's end, read from the file
    assert state["loading"] == [] and state["panic"] is None, state
    (recording,) = [r for r in state["recordings"] if r["store_id"] == state["active_store_id"]]
    assert recording["current_timeline"] == "sim_time"
    (timeline,) = [t for t in recording["timelines"] if t["name"] == "sim_time"]
    assert int(timeline["end_ns"]) == last and int(recording["current_time_ns"]) == last, (recording, last)
    assert recording["play_state"] == "following"  # the blueprint's: a recording opens at its end
    assert all(view["reports"] == [] for view in state["views"]), [v for v in state["views"] if v["reports"]]
    assert {"platform", "leg forces (N)", "leg lengths (mm)", "tracking error (mm, deg)"} <= {
        view["name"] for view in state["views"] if view["visible"]
    }

    image = Image.open(files.screenshot)
    width, height = image.size
    assert (width, height) == (1600, 900)
    blank = Image.new("RGB", image.size, (255, 255, 255))
    for k, box in enumerate(_plot_boxes(width, height)):
        assert _series_rows(blank, box) == 0  # the measure tells an empty panel apart
        rows = _series_rows(image, box)
        assert rows >= 5, (k, box, rows)
    # The 3D view shows the mechanism at the recording's end: pixels of the six legs' colours there,
    # as the .rrd logged them (by force), run from the base plate to the platform, which the camera
    # frames in the view's height (viz.blueprint.camera). A blank view, an error overlay or a view of
    # something else has none or few of them, or not spread so.
    box = (int(0.02 * width), int(0.08 * height), int(0.55 * width), int(0.9 * height))
    legs = _leg_pixels(image, box, _leg_colours_at_end(data))
    rows, columns = np.nonzero(legs)
    assert rows.size >= 6 * 200, rows.size  # six legs, each hundreds of pixels long and a few wide
    assert np.ptp(rows) >= 0.4 * legs.shape[0] and np.ptp(columns) >= 0.2 * legs.shape[1], (
        np.ptp(rows),
        np.ptp(columns),
        legs.shape,
    )
    plate = (
        np.abs(np.asarray(image.convert("RGB").crop(box), dtype=int) - scene.PLATFORM_COLOR).max(axis=-1)
        <= COLOUR_TOLERANCE
    )
    assert np.count_nonzero(plate) >= 100, np.count_nonzero(plate)  # the platform's outline


# Per channel: how far a rendered pixel of a line strip is from its logged colour (antialiasing and
# the software rasterizer's blending at the edges; the middle of a line is the colour itself).
COLOUR_TOLERANCE = 30


def _leg_colours_at_end(data) -> np.ndarray:
    """(6, 3) RGB of the legs as logged at the last stamp of /world/legs."""
    times, colours = data[("/" + scene.ENTITIES["legs"], "LineStrips3D:colors")]
    rgba = np.array(colours[int(np.argmax(times))], dtype=np.uint32)
    return np.stack([(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255], axis=1).astype(int)


def _leg_pixels(image: Image.Image, box, colours: np.ndarray) -> np.ndarray:
    region = np.asarray(image.convert("RGB").crop(box), dtype=int)
    return np.any([np.abs(region - colour).max(axis=-1) <= COLOUR_TOLERANCE for colour in colours], axis=0)


def test_rrd_holds_the_commands_and_the_twists(demo_run):
    """Checked against what the other nodes did. A command has no stamp; one logged at stamp t is the
    force the simulator reports applying over the step from t (the run stays below max_force: nothing
    clamps), as the bag recorded it. The desired twist is the Section IV trajectory's at its stamps."""
    result, files, *_ = demo_run
    data, _ = _columns(files.rrd)
    command_t, commands = data[("/plots/leg_force_commands", "Scalars:scalars")]
    applied = _bag_applied_forces(files.bag)
    # Within the recorded window: rerun_viz, keeping up, logs on while the nodes are being stopped.
    window = [(t, c) for t, c in zip(command_t, commands) if t + 1_000_000 <= max(applied)]
    checked = [(np.array(c, dtype=float), applied[t + 1_000_000]) for t, c in window if t + 1_000_000 in applied]
    # rerun_viz logs a command at most every 1 / max_rate s of simulation time (demo.VIEWER_RATE): a
    # run of 1.2 s has at most 120; a command it cannot place (its joint state or its step lost) is
    # not drawn, so half of them is the bound of "it logs the commands", and the equality below the
    # check of what it logs.
    most = demo.VIEWER_RATE * result.times[-1]
    assert len(window) >= 0.5 * most and len(checked) >= 0.9 * len(window), (len(checked), len(window), most)
    for commanded, reported in checked:
        np.testing.assert_array_equal(commanded, reported)
    pose_t = set(data[("/world/platform", "Transform3D:translation")][0])
    trajectory = PaperSectionIV(paper_platform().home_position)
    for entity, attribute, scale in (("linear", "velocity", 1.0), ("angular", "angular_velocity", 180 / np.pi)):
        actual_t, _ = data[(f"/plots/velocity/{entity}/actual", "Scalars:scalars")]
        # With the logged states (at most VIEWER_RATE a second): twists at half of them at least, the
        # values checked below. ("More than 100" asked for all 101 of the motion's second.)
        assert set(actual_t) <= pose_t and len(actual_t) >= 0.5 * most, (len(actual_t), most)
        assert len(set(actual_t)) == len(actual_t)  # a re-sent state's twist once
        desired_t, desired = data[(f"/plots/velocity/{entity}/desired", "Scalars:scalars")]
        inside = [k for k, t in enumerate(desired_t) if t <= trajectory.duration * 1e9]
        assert len(inside) >= 0.5 * demo.VIEWER_RATE * trajectory.duration, len(inside)
        expected = getattr(trajectory(np.array(desired_t)[inside] * 1e-9), attribute) * scale
        np.testing.assert_allclose(np.array(desired, dtype=float)[inside], expected, atol=1e-9 * scale)


def test_demo_says_where_its_files_are_and_how_to_open_them(demo_run):
    from rosbags.rosbag2 import Reader

    _, files, _, printed = demo_run
    text = demo.files_text(files)
    assert text in printed
    for path in (files.bag, files.rrd, files.screenshot, files.overview):
        assert str(path) in text and path.exists()
    assert files.overview.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (files.rrd.parent / ".section4.live.rrd").exists()  # the uncompacted one is gone
    assert f"rerun {files.rrd}" in text and f"bag play {files.bag}" in text
    with Reader(files.bag) as reader:  # a bag of the run, with the contract's topics
        topics = {c.topic for c in reader.connections}
        assert {"/platform/pose", "/joint_states", "/leg_forces", "/platform/trajectory"} <= topics
        assert reader.message_count > 1000


def test_messages_lost_to_a_full_queue_are_counted_and_warned(tmp_path):
    """rerun_viz with a queue of 2 and a burst of joint states: what it misses shows in its
    diagnostics (gaps in the publisher's sequence numbers), received + missed = sent, and a WARN."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ros_helpers import BIN, STARTUP_TIMEOUT, Processes, RosSession, TopicLog, wait_until

    ros, processes = RosSession(), Processes(tmp_path)
    try:
        node = ros.node("burst_probe")
        diagnostics = TopicLog(node, DiagnosticArray, "/diagnostics")
        joints = node.create_publisher(
            JointState, "joint_states", QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        )
        ros.add(node)
        viz = processes.start(
            "rerun_viz",
            {"output": "save", "rrd_path": str(tmp_path / "viz.rrd"), "queue_depth": 2},
            executable=BIN / "rerun_viz",
        )
        wait_until(lambda: joints.get_subscription_count() or not viz.running(), STARTUP_TIMEOUT, "rerun_viz")

        def send(k: int) -> None:
            message = JointState(name=[f"leg_{i}" for i in range(1, 7)], position=[0.33] * 6, effort=[3.0] * 6)
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            joints.publish(message)

        def latest() -> dict:
            found = [s for a in diagnostics.snapshot() for s in a.status if s.hardware_id == "/rerun_viz"]
            return {kv.key: kv.value for kv in found[-1].values} if found else {}

        def total() -> int:
            values = latest()
            return int(values["messages_received"]) + int(values["messages_missed"]) if values else 0

        # Slowly until one arrives: what goes out before both ends have matched is not missed.
        k = 0
        while total() == 0:
            assert k < 100, f"rerun_viz received none of {k} joint states:\n{viz.describe()}"
            send(k)
            k += 1
            time.sleep(0.2)
        time.sleep(1.5)  # a status after the last of them
        before = total()
        burst = 3000
        for j in range(burst):
            send(k + j)
        time.sleep(1.0)
        send(k + burst)  # after the burst: its number shows what was missed at the end
        wait_until(lambda: total() >= before + burst + 1 or not viz.running(), 30.0, "rerun_viz counting the burst")
        values = latest()
        assert viz.running(), viz.describe()
        assert int(values["messages_missed"]) > 0, values
        assert total() == before + burst + 1, (before, values)
        warned = [
            s
            for a in diagnostics.snapshot()
            for s in a.status
            if s.hardware_id == "/rerun_viz" and s.level == DiagnosticStatus.WARN
        ]
        assert warned and "missed" in warned[0].message, warned
        assert "messages missed" in viz.output(), viz.output()[-2000:]
    finally:
        processes.close()
        ros.close()


def test_states_go_to_rerun_in_batches_and_none_waits_long(tmp_path):
    """rerun_viz (in this process, its callbacks called directly) sends its rows when it holds
    `batch` states, and the rest after FLUSH_AGE_S of wall time even when no more states come; the
    .rrd holds every state, once."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.rerun_viz_node import FLUSH_AGE_S, RerunVizNode

    from ros_helpers import RosSession

    ros, rrd = RosSession(), tmp_path / "batched.rrd"
    try:
        # A live viewer's flush_period (to a file the default is longer, SAVE_FLUSH_AGE_S).
        node = RerunVizNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("output", value="save"),
                Parameter("rrd_path", value=str(rrd)),
                Parameter("batch", value=3),
                Parameter("flush_period", value=FLUSH_AGE_S),
            ],
        )
        on_pose = next(s for s in node.subscriptions if s.topic_name == "/platform/pose").callback
        home = PlatformState(paper_platform().home_position, np.eye(3), np.zeros(3), np.zeros(3)).packed()
        states, flushes = StateMessages("base", "platform"), []
        flush = node.batch.flush
        node.batch.flush = lambda: (flushes.append(len(node.batch)), flush())[1]
        for k in range(7):  # no joint states: a pose alone is a state
            on_pose(states.pose(home, (k + 1) * 10_000_000), {})
        assert flushes == [3, 3] and len(node.batch) == 1
        executor = SingleThreadedExecutor(context=ros.context)
        executor.add_node(node)
        started = time.monotonic()
        while not flushes[2:] and time.monotonic() - started < 5.0:
            executor.spin_once(timeout_sec=0.01)
        waited = time.monotonic() - started
        assert flushes == [3, 3, 1] and FLUSH_AGE_S * 0.5 <= waited < 1.0, (flushes, waited)
        executor.remove_node(node)
        node.stop()
        node.destroy_node()
    finally:
        ros.close()
    data, _ = _columns(rrd)
    assert data[("/world/platform", "Transform3D:translation")][0] == [(k + 1) * 10_000_000 for k in range(7)]


def test_the_last_poses_are_logged_when_their_joint_states_never_come(tmp_path):
    """rerun_viz (in this process, its callbacks called directly) waits for a pose's joint state while
    they flow; when they stop (the end of a run whose last joint states were lost) it logs the poses
    left waiting, without forces, a second of wall time later, and not before."""
    from rclpy.parameter import Parameter

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages, joint_state_cdr
    from stewart_ros.ros.rerun_viz_node import RerunVizNode

    from ros_helpers import RosSession

    ros, rrd = RosSession(), tmp_path / "lost_joints.rrd"
    ms = 1_000_000
    try:
        node = RerunVizNode(
            context=ros.context,
            parameter_overrides=[Parameter("output", value="save"), Parameter("rrd_path", value=str(rrd))],
        )
        callbacks = {s.topic_name: s.callback for s in node.subscriptions}
        on_pose, on_joints = callbacks["/platform/pose"], callbacks["/joint_states"]
        home = PlatformState(paper_platform().home_position, np.eye(3), np.zeros(3), np.zeros(3)).packed()
        states = StateMessages("base", "platform")
        lengths, forces = np.full(6, 0.6), np.arange(1.0, 7.0)
        for k in range(1, 46):  # 1 kHz stamps, max_rate 100 Hz: slots of 10 ms
            on_pose(states.pose(home, k * ms), {})
            if k <= 30:  # the joint states of 31..45 ms are lost
                on_joints(joint_state_cdr(lengths, np.zeros(6), forces, k * ms), {})
        node.poll()
        assert node.last_logged_ns == 30 * ms  # 40 ms waits for its joint state while they flow
        started = time.monotonic()
        while node.last_logged_ns == 30 * ms and time.monotonic() - started < 5.0:
            time.sleep(0.05)
            node.poll()
        waited = time.monotonic() - started
        assert node.last_logged_ns == 40 * ms and waited >= 0.9, waited
        node.stop()
        node.destroy_node()
    finally:
        ros.close()
    data, _ = _columns(rrd)
    assert data[("/world/platform", "Transform3D:translation")][0] == [1 * ms, 10 * ms, 20 * ms, 30 * ms, 40 * ms]
    forced = {t for (entity, _), (times, _) in data.items() if entity == "/world/legs/force" for t in times}
    # The first pose came before any joint state flowed, and the one at 40 ms had none to wait for.
    assert forced == {10 * ms, 20 * ms, 30 * ms}


def test_what_is_queued_when_the_publishers_go_is_logged_before_the_source_is_given_up(tmp_path):
    """A bag player exits as soon as rerun_viz's queue has acknowledged its last messages, before
    rerun_viz has taken them; rerun_viz then gives up the source whose publishers are all gone. What
    was queued must be logged first: every pose sent, up to the last. (In this process: its poll is
    called directly, and the publisher is destroyed once the queue holds all.)"""
    from geometry_msgs.msg import PoseStamped
    from rclpy.duration import Duration
    from rclpy.parameter import Parameter

    from stewart_ros.model.state import PlatformState
    from stewart_ros.ros.cdr import StateMessages
    from stewart_ros.ros.rerun_viz_node import SOURCE_GRACE_S, RerunVizNode
    from stewart_ros.ros.topics import STATE_QOS

    from ros_helpers import RosSession

    ros, rrd = RosSession(), tmp_path / "publishers_gone.rrd"
    ms = 1_000_000
    try:
        node = RerunVizNode(
            context=ros.context,
            parameter_overrides=[Parameter("output", value="save"), Parameter("rrd_path", value=str(rrd))],
        )
        player = ros.node("player")
        publisher = player.create_publisher(PoseStamped, "platform/pose", STATE_QOS)
        poses = [s for s in node.subscriptions if s.topic_name == "/platform/pose"]
        ros.wait_until(lambda: all(s.get_publisher_count() for s in poses), 20.0, "rerun_viz matching the player")
        ros.wait_until(lambda: publisher.get_subscription_count() >= 1, 20.0, "the player matching rerun_viz")
        started = time.monotonic()
        while node.source["state"] != "full" and time.monotonic() - started < 10.0:
            node.poll()
            time.sleep(SOURCE_GRACE_S / 5)
        assert node.source["state"] == "full"
        home = PlatformState(paper_platform().home_position, np.eye(3), np.zeros(3), np.zeros(3)).packed()
        states = StateMessages("base", "platform")
        stamps = [k * 10 * ms for k in range(1, 31)]
        for stamp in stamps:
            publisher.publish(states.pose(home, stamp))
        assert publisher.wait_for_all_acked(Duration(seconds=10.0)), "the messages in rerun_viz's queue"
        player.destroy_publisher(publisher)
        ros.wait_until(lambda: not any(s.get_publisher_count() for s in poses), 20.0, "the player's publisher gone")
        node._sources_checked = -1e9  # the once-a-second look at the sources is due in this poll
        node.poll()
        assert node.source["state"] is None  # given up: nobody publishes the state any more
        assert node.last_logged_ns == stamps[-1], (node.last_logged_ns, node.counts)
        node.stop()
        node.destroy_node()
    finally:
        ros.close()
    data, _ = _columns(rrd)
    assert data[("/world/platform", "Transform3D:translation")][0] == stamps


# -- the live view: what it promises, and its memory ------------------------------------------------


def test_a_live_view_of_a_realtime_loop_logs_every_state_it_promises(tmp_path):
    """rerun_viz on its defaults (output save, max_rate 100 Hz, source auto) beside the simulator and
    inverse_dynamics on theirs (realtime, 1 kHz): read back from its .rrd (Rerun's own reader, not the
    node's counters), it logged a state at every 10 ms of simulation time from its first to its last,
    no gap wider and none between, each a stamp the simulator published (a probe's record of
    platform/pose). The commands are logged at the start of the step that ends at a logged state, the
    desired motion at logged states."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from ros_helpers import (
        BIN,
        STARTUP_TIMEOUT,
        Processes,
        RosSession,
        TopicLog,
        stamp_ns,
        wait_until,
        warm_numba_cache,
    )

    warm_numba_cache()
    ros, processes, rrd = RosSession(), Processes(tmp_path), tmp_path / "live.rrd"
    try:
        probe = ros.node("live_probe")
        poses = TopicLog(probe, PoseStamped, "platform/pose")
        diagnostics = TopicLog(probe, DiagnosticArray, "/diagnostics")
        # What the viewers' stream offered it: a loaded machine's controller skips periods, and what is
        # not offered cannot be logged.
        offered_commands = TopicLog(probe, JointState, "viewer/leg_force_commands")
        offered_desired = TopicLog(probe, PoseStamped, "viewer/platform/desired_pose")
        ros.add(probe)
        simulator = processes.start("simulator", {})
        processes.start("inverse_dynamics", {})
        # The viewer last, as a user opens it on a running loop: it then finds the stream and the 1 kHz
        # topics of the simulator together (with the viewer first, slow discovery on a loaded machine
        # can show it the 1 kHz topics long enough before the stream that it takes them).
        wait_until(
            lambda: (
                any(s.name == "simulator: state" for a in diagnostics.snapshot() for s in a.status)
                or not simulator.running()
            ),
            STARTUP_TIMEOUT,
            "the simulator's first status",
        )
        viz = processes.start("rerun_viz", {"output": "save", "rrd_path": str(rrd)}, executable=BIN / "rerun_viz")

        def viewer() -> dict:
            found = [s for a in diagnostics.snapshot() for s in a.status if s.name == "rerun_viz: logging"]
            return {kv.key: kv.value for kv in found[-1].values} if found else {}

        def logged_s() -> float:
            stamp = viewer().get("last_logged_stamp", "none")
            return float(stamp) if stamp != "none" else -1.0

        # The controller comes up last (it loads its kernels): from its first command on, 3 s more.
        # Each source is chosen once its publishers matched: the state's and the desired motion's apart.
        wait_until(
            lambda: (viewer().get("source_desired") == viewer().get("source_state") == "viewer") or not viz.running(),
            STARTUP_TIMEOUT,
            f"rerun_viz taking the state and the desired motion:\n{viz.describe()}",
        )
        assert viewer()["source_state"] == "viewer", viewer()
        # The window starts once the controller commands: on a loaded machine it loads its kernels
        # for many seconds after the viewer has found the stream.
        wait_until(
            lambda: (offered_commands.snapshot() and offered_desired.snapshot()) or not viz.running(),
            STARTUP_TIMEOUT,
            f"the controller's first command and desired pose on the viewers' stream:\n{processes.describe()}",
        )
        # And from a state it has logged: the controller may command before the viewer logs its first.
        wait_until(
            lambda: logged_s() >= 0.0 or not viz.running(), STARTUP_TIMEOUT, f"a state logged:\n{viz.describe()}"
        )
        start = logged_s()
        wait_until(lambda: logged_s() >= start + 3.0 or not viz.running(), 120.0, f"3 s logged:\n{viz.describe()}")
        code = viz.stop(timeout=15.0)
        assert code == 0, viz.describe()
        data, _ = _columns(rrd)
        times = np.array(sorted(data[("/world/platform", "Transform3D:translation")][0]))
        # From the state logged when both sources were the stream on: before that the viewer takes
        # whichever publisher it sees first.
        times = times[times >= round(start * 1e9)]
        begin = times[0]
        # The probe's 1 kHz subscription trails the viewers' stream: wait until it has the last state logged.
        poses.wait_for(lambda m: stamp_ns(m.header.stamp) >= times[-1], 30.0, what="the probe at the last logged state")
        published = np.array(sorted({stamp_ns(m.header.stamp) for m in poses.snapshot()}))
        commands_offered = {stamp_ns(m.header.stamp) for m in offered_commands.snapshot()}
        desired_offered = {stamp_ns(m.header.stamp) for m in offered_desired.snapshot()}
    finally:
        processes.close()
        ros.close()
    assert times.size >= 300 and len(set(times.tolist())) == times.size, times.size
    np.testing.assert_array_equal(np.diff(times), 10_000_000)  # every 10 ms: nothing missed, no extra
    assert np.all(times % 10_000_000 == 0)  # the first of each 10 ms of a 1 ms stream
    # Each a published stamp, where the probe (this process, which a loaded machine can stall) took
    # every state; where it missed some, on the 1 ms grid inside its gap.
    index = np.searchsorted(published, times)
    seen = published[np.minimum(index, published.size - 1)] == times
    in_probe_gap = (
        (index > 0)
        & (index < published.size)
        & (published[np.minimum(index, published.size - 1)] - published[np.maximum(index - 1, 0)] > 1_000_000)
    )
    in_probe_gap |= times < published[0]  # before the probe's subscription matched
    assert np.all(seen | in_probe_gap), times[~(seen | in_probe_gap)][:5]
    print(f"{np.count_nonzero(seen)} of {times.size} logged states seen by the probe, the rest in its gaps")
    for entity in ("/plots/leg_lengths", "/plots/leg_forces", "/plots/pose/position", "/world/legs"):
        key = next(k for k in data if k[0] == entity)
        assert sorted(t for t in data[key][0] if t >= begin) == times.tolist(), entity
    logged = set(times.tolist())
    command_times = [t for t in data[("/plots/leg_force_commands", "Scalars:scalars")][0] if t + 1_000_000 >= begin]
    assert {t + 1_000_000 for t in command_times} <= logged
    # Of the commands offered for a logged state's step (as the probe saw them), nearly all logged.
    loggable = {t for t in commands_offered if t + 1_000_000 in logged and t + 1_000_000 >= begin}
    assert loggable and len(loggable & set(command_times)) >= 0.9 * len(loggable), (len(loggable), len(command_times))
    desired_times = [t for t in data[("/world/desired", "Transform3D:translation")][0] if t >= begin]
    assert set(desired_times) <= logged
    loggable = {t for t in desired_offered & logged if t >= begin}
    assert loggable and len(loggable & set(desired_times)) >= 0.9 * len(loggable), (len(loggable), len(desired_times))
    print(f"commands logged {len(command_times)}, desired poses logged {len(desired_times)}, of {times.size} states")


def test_the_viewer_memory_stays_flat_over_a_long_run(tmp_path, monkeypatch):
    """rerun_viz in this process (output save), fed six minutes of simulation time of the viewers'
    stream at 100 Hz through its subscriptions (the bytes the simulator and the controller send), on a
    clock that runs with the stamps: it batches as in a live run, a chunk per entity every
    flush_period, here 1 s (ten times its default's chunks, so that a cost per chunk stands out of the
    allocators' steps). Its resident memory (psutil, each time Rerun has written what it was sent)
    grows by at most 3 MB from the first minute to the last, the issue's bound of 5 MB from minute 1 to
    10 over five minutes (bench/soak.py --viewer measures a live run's ten), and by at most 0.3 KB
    per chunk written: Rerun's file writer, when it makes the footer, keeps ~2 KB of index per chunk
    until the file is closed (6,000 chunks: +11 MB here). The chunks are counted in the .rrd, which
    must then have its footer (rerun.chunk.RrdReader reads only such files)."""
    import types

    import psutil
    from rclpy.parameter import Parameter
    from rerun.chunk import RrdReader

    from stewart_ros.ros import cdr, rerun_viz_node
    from stewart_ros.ros.rerun_viz_node import RerunVizNode

    from ros_helpers import RosSession

    clock = [0.0]  # s: the stream's own pace, 100 states a second
    fake_time = types.SimpleNamespace(monotonic=lambda: clock[0], sleep=time.sleep)
    monkeypatch.setattr(rerun_viz_node, "time", fake_time)
    monkeypatch.setattr(batching, "time", fake_time)
    platform, rss, process = paper_platform(), [], psutil.Process()
    rrd = tmp_path / "long.rrd"
    ros = RosSession()
    try:
        node = RerunVizNode(
            context=ros.context,
            parameter_overrides=[Parameter("rrd_path", value=str(rrd)), Parameter("flush_period", value=1.0)],
        )
        receive = {s.topic_name.lstrip("/"): s.callback for s in node.subscriptions}
        states = cdr.StateMessages("base", "platform")
        minutes = 6

        def resident_mb() -> float:
            node.recording.flush(timeout_sec=60.0)  # what Rerun's writer still has queued is not growth
            return process.memory_info().rss / 2**20

        for k in range(minutes * 60 * 100):
            t, clock[0] = k * 10_000_000, k * 0.01
            phase = 2 * np.pi * k * 0.01  # a 1 Hz circle of 5 mm: every state differs
            x = np.concatenate(
                [
                    platform.home_position + [0.005 * np.cos(phase), 0.005 * np.sin(phase), 0.0],
                    np.eye(3).ravel(),
                    [-0.03 * np.sin(phase), 0.03 * np.cos(phase), 0.0],
                    np.zeros(3),
                ]
            )
            forces = np.full(6, 3.0) + 0.1 * np.sin(phase + np.arange(6))
            receive["viewer/platform/pose"](states.pose(x, t), {})
            receive["viewer/platform/twist"](states.twist(x, t), {})
            receive["viewer/joint_states"](cdr.joint_state_cdr(np.full(6, 0.33), np.zeros(6), forces, t), {})
            receive["viewer/leg_force_commands"](cdr.leg_efforts_cdr(forces, t - 1_000_000), {})
            receive["viewer/platform/desired_pose"](states.pose(x, t), {})
            receive["viewer/platform/desired_twist"](states.twist(x, t), {})
            if k % 10 == 0:
                node.poll()  # the node's timer: sends what is due
            if k % 6000 == 0:
                rss.append(resident_mb())
        rss.append(resident_mb())
        assert node.counts["states_logged"] == minutes * 60 * 100 and node.counts["messages_ignored"] == 0
        node.stop()
        node.destroy_node()
    finally:
        ros.close()
    chunks = [chunk for chunk in RrdReader(rrd).stream() if not chunk.is_static]
    after_minute_1 = sum(1 for chunk in chunks if chunk.to_record_batch().column("sim_time")[0].value >= 60e9)
    growth = rss[-1] - rss[1]
    print(
        f"\nrerun_viz RSS by simulated minute (MB): {[round(v, 1) for v in rss]}; from minute 1 to {minutes}: "
        f"{growth:+.2f} MB, {after_minute_1} chunks written: {growth * 1024 / after_minute_1:+.3f} KB per chunk"
    )
    assert after_minute_1 >= (minutes - 1) * 60 * 12, len(chunks)  # ~17 entities a flush, ~1.1 s apart
    assert growth <= 3.0, rss
    assert growth * 1024 / after_minute_1 <= 0.3, rss


# -- output spawn where there is no viewer window to open ------------------------------------------


def _spawn_run(tmp_path, display: str | None):
    """rerun_viz -p output:=spawn as the tour starts it from .venv/bin with the venv not activated
    (PATH without it), on a free port: (exit code, stderr, seconds)."""
    import shutil
    import socket

    from ros_helpers import BIN, child_environment, run_command

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = child_environment(PATH="/usr/bin:/bin")
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        env.pop(name, None)
    if display is not None:
        env["DISPLAY"] = display
    assert shutil.which("rerun", path=env["PATH"]) is None  # only the environment's own viewer can be found
    code, _, stderr, seconds = run_command(
        [BIN / "rerun_viz", "--ros-args", "-p", "output:=spawn", "-p", f"url:=rerun+http://127.0.0.1:{port}/proxy"],
        timeout=90.0,
        env=env,
        cwd=tmp_path,
    )
    return code, stderr, seconds


def test_spawn_without_a_display_exits_2_and_says_what_to_use():
    """msg_docs (rerun_viz, output spawn): no DISPLAY or WAYLAND_DISPLAY: exit 2 (a node that cannot
    start), one line naming output:=serve and output:=save; no traceback, no viewer started."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        code, stderr, seconds = _spawn_run(Path(folder), None)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, (code, stderr)
    assert "no display" in lines[0] and "output:=serve" in lines[0] and "output:=save" in lines[0], lines[0]
    assert "Traceback" not in stderr and seconds < 30.0, (stderr, seconds)


def test_spawn_finds_the_viewer_of_its_own_environment_and_exits_2_when_it_cannot_open_a_window(tmp_path):
    """With a DISPLAY no X server answers, the node starts the `rerun` beside its own Python (PATH
    does not have it: the error would say it cannot start it otherwise), sees it exit, and exits 2 with
    one line naming output:=serve and output:=save, promptly: nothing is logged into a dead viewer."""
    from pathlib import Path

    display = next(f":{n}" for n in range(7531, 7600) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    code, stderr, seconds = _spawn_run(tmp_path, display)
    lines = [line for line in stderr.splitlines() if line.strip() and "rerun_viz:" in line]
    assert code == 2 and len(lines) == 1, (code, stderr[-3000:])
    assert "exited with" in lines[0] and "output:=serve" in lines[0] and "output:=save" in lines[0], lines[0]
    assert "Traceback" not in stderr and seconds < 60.0, (stderr[-3000:], seconds)
