"""``bag record --use-sim-time``: each message is logged at the simulated time of its publication.

The core (stewart_ros.bags.sim_time) is checked on made-up timestamps: the order in which messages
and /clock messages are taken does not change a bag time; a message waits for a later /clock; one
published before the first /clock is placed at the clock's rate; a stop writes everything held.

Then a realtime run and a lockstep run of the simulator, recorded by `bag record --use-sim-time`
as its own process, started while the simulator runs. The test's own node is the controller: it
answers each platform/pose with holding forces on leg_forces, numbered in the layout's label. The
oracles do not use the recorder's mapping:

* platform/pose carries its own stamp: the simulated time it was published at.
* leg_forces has no header. In lockstep, time stands at the pose's stamp until the command for it
  comes: that stamp is the command's simulated time. In realtime the simulated time runs with the
  wall clock: the controller notes the wall time at which it publishes each command (before and
  after the call; not placed when the call took over 1 ms: the thread was descheduled), and the
  simulated time then is interpolated between the two poses of consecutive steps it received
  around it (their stamps at their source timestamps; commands between poses further apart, where
  this process fell behind and lost some, are not placed). That is the recorder's principle,
  computed here on the poses' own stamps instead of /clock; where the machine let the controller
  answer within 2 ms, the command is also checked against the pose's stamp plus that delay, which
  needs no interpolation.

The whole distribution is checked (99th percentile and maximum), and the first messages.

ROS_DOMAIN_ID comes from conftest (one per test run).
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stewart_ros import processes
from stewart_ros.bags.sim_time import EXTRAPOLATION_LIMIT_NS, HOLD_LIMIT_NS, SimTimeStamper

BAG = [sys.executable, "-m", "stewart_ros.apps.cli", "bag", "record"]
STEP_NS = 1_000_000  # the simulator's physics step and control period (its defaults)
TOLERANCE_NS = 2_000_000  # the target: 99 % of the messages, and the first ones, within 2 ms
# The worst message may be further off only where the machine stalled a process for longer than a
# step (the realtime simulator then runs late steps in a burst): bounded well below the ~0.2 s the
# recorder was off when it stamped with its newest /clock.
WORST_NS = 50_000_000
PACE_NS = 500_000  # ns: simulated against wall time over a pose-to-command interval, to call it wall speed
RECORD_SECONDS = 4.0  # of wall time at least
RECORD_COMMANDS = 600  # commands sent while recording, at least (a loaded machine runs lockstep slowly)


# -- the core on made-up timestamps ----------------------------------------------------------------


def clock_events(steps: int, period_ns: int = 1_000_000, start_ns: int = 7_000_000_000):
    """A realtime simulator's publications: each step's state (its stamp), 20 us later that step's
    /clock, one step a period of the publisher's clock. (kind, source ns, value ns)."""
    events = []
    for k in range(steps):
        source, value = start_ns + k * period_ns, k * STEP_NS
        events.append(("state", source, value))
        events.append(("clock", source + 20_000, value))
    return events


def replay(events, stamper: SimTimeStamper | None = None) -> dict:
    """Feed events to a stamper as a recorder's callbacks would; state value -> bag time."""
    stamper = stamper or SimTimeStamper()
    logged = {}
    for kind, source, value in events:
        released = stamper.add_clock(source, value, 0) if kind == "clock" else stamper.add_message(source, value, 0)
        logged.update({item: stamp for stamp, item in released})
    logged.update({item: stamp for stamp, item in stamper.flush()})
    return logged


def test_a_state_is_logged_at_its_own_stamp_whatever_order_the_callbacks_take_it_in():
    events = clock_events(400)
    in_order = replay(events)
    assert len(in_order) == 400
    assert max(abs(stamp - value) for value, stamp in in_order.items()) <= 20_000  # 20 us before its /clock
    # Callbacks of different subscriptions run in any order: each topic in its own order, but the
    # states taken up to 300 events late against the clocks, or clocks late against the states.
    states = [e for e in events if e[0] == "state"]
    clocks = [e for e in events if e[0] == "clock"]
    for seed in range(5):
        rng = random.Random(seed)
        merged, i, j = [], 0, 0
        while i < len(states) or j < len(clocks):
            if j >= len(clocks) or (i < len(states) and rng.random() < 0.5):
                merged.append(states[i])
                i += 1
            else:
                merged.append(clocks[j])
                j += 1
        assert replay(merged) == in_order, seed


def test_messages_before_the_first_clock_are_held_and_logged_at_it():
    """The recorder subscribes once the first /clock has come, so only a latched message (published
    before the recorder started) is older than it: it is logged at the first /clock's time."""
    stamper = SimTimeStamper()
    assert stamper.add_message(5_000_000, "latched", 0) == []
    assert stamper.held == 1
    assert stamper.add_clock(8_000_000, 100_000_000, 0) == [(100_000_000, "latched")]
    assert stamper.sim_time(0) == 100_000_000


def test_after_the_last_clock_the_rate_is_taken_over_a_window_not_a_burst():
    stamper = SimTimeStamper()
    for k in range(300):  # 1 ms of simulated time per 1 ms, then a burst: ten late steps within 0.1 ms
        stamper.add_clock(k * 1_000_000, k * 1_000_000, 0)
    for k in range(10):
        stamper.add_clock(300_000_000 + k * 10_000, (300 + k) * 1_000_000, 0)
    last_source, last_value = 300_090_000, 309_000_000
    # 1 ms after the burst: about 1 ms later (the rate over RATE_WINDOW_NS), not 100 ms (the burst's).
    assert abs(stamper.sim_time(last_source + 1_000_000) - (last_value + 1_000_000)) < 100_000
    # No further than EXTRAPOLATION_LIMIT_NS at that rate.
    assert stamper.sim_time(last_source + 10 * EXTRAPOLATION_LIMIT_NS) < last_value + 1.1 * EXTRAPOLATION_LIMIT_NS


def test_a_stop_writes_every_held_message_and_an_overdue_one_is_not_held_for_ever():
    stamper = SimTimeStamper()
    stamper.add_clock(1_000_000, 10_000_000, 0)
    stamper.add_clock(2_000_000, 11_000_000, 0)
    assert stamper.add_message(2_500_000, "a", received_ns=0) == []
    assert stamper.release_overdue(HOLD_LIMIT_NS // 2) == []
    assert stamper.release_overdue(HOLD_LIMIT_NS + 1) == [(11_500_000, "a")]
    stamper.add_message(2_600_000, "b", received_ns=0)
    stamper.add_message(2_700_000, "c", received_ns=0)
    assert stamper.flush() == [(11_600_000, "b"), (11_700_000, "c")] and stamper.held == 0
    # No /clock at all: logged at time 0 rather than lost.
    lone = SimTimeStamper()
    lone.add_message(5, "x", 0)
    assert lone.release_overdue(10 * HOLD_LIMIT_NS) == [] and lone.flush() == [(0, "x")]


def test_a_paused_clock_and_a_jump_back_keep_the_time_of_the_clock():
    stamper = SimTimeStamper()
    # Lockstep waiting for a command: the same /clock re-sent.
    for source in (0, 200_000_000, 400_000_000):
        stamper.add_clock(source, 5_000_000, 0)
    assert stamper.sim_time(300_000_000) == 5_000_000
    # A looped bag or a restart: the publication just before the /clock that jumped back is of it.
    stamper.add_clock(401_000_000, 1_000_000, 0)
    assert stamper.sim_time(400_900_000) == 1_000_000


# -- recorded runs ----------------------------------------------------------------------------------


def wait_for_text(path: Path, text: str, process: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        assert process.poll() is None, f"{process.args} exited with {process.returncode}:\n{path.read_text()}"
        time.sleep(0.05)
    pytest.fail(f"no {text!r} from {process.args} within {timeout} s:\n{path.read_text()}")


class NumberedController:
    """In this process: answers each new platform/pose stamp with the holding forces on leg_forces,
    the command's number in its layout label, and notes (number, pose stamp, wall ns from the pose's
    publication to the command's)."""

    def __init__(self, env: dict):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension

        from stewart_ros.model.platform import paper_platform
        from stewart_ros.ros.session import Session
        from stewart_ros.ros.topics import COMMAND_QOS

        from ros_helpers import static_forces

        platform = paper_platform()
        self.forces = [float(f) for f in static_forces(platform, platform.home_position)]
        self.session = Session("numbered_controller", environment=env)
        node = self.session.node
        self.publisher = node.create_publisher(Float64MultiArray, "leg_forces", COMMAND_QOS)
        self.message, self.dimension = Float64MultiArray, MultiArrayDimension
        # number -> (pose stamp, its source timestamp, system clock before and after the publication) ns
        self.sent: dict[int, tuple[int, int, int, int]] = {}
        self.poses: list[tuple[int, int]] = []  # (source timestamp, stamp) ns of every pose received
        self.last_stamp = None
        state_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        from geometry_msgs.msg import PoseStamped

        node.create_subscription(PoseStamped, "platform/pose", self.on_pose, state_qos, raw=True)
        self.session.spin_in_background()

    def on_pose(self, data: bytes, info) -> None:
        sec, nanosec = np.frombuffer(data, dtype="<i4", count=2, offset=4)  # CDR: header.stamp first
        stamp = int(sec) * 1_000_000_000 + int(np.uint32(nanosec))
        self.poses.append((int(info["source_timestamp"]), stamp))
        if stamp == self.last_stamp or self.publisher.get_subscription_count() == 0:
            return  # a re-sent state is answered once; nobody to command yet (a lockstep re-send comes)
        self.last_stamp = stamp
        number = len(self.sent)
        message = self.message(data=self.forces)
        message.layout.dim = [self.dimension(label=str(number), size=6, stride=6)]
        before = time.time_ns()
        self.publisher.publish(message)
        self.sent[number] = (stamp, int(info["source_timestamp"]), before, time.time_ns())

    def close(self) -> None:
        self.session.close()


def record_run(out: Path, mode: str) -> tuple[dict, NumberedController]:
    """The simulator in ``mode`` driven by a NumberedController, `bag record --use-sim-time` of
    pose, joint_states, leg_forces and /clock started while they run, recorded for RECORD_SECONDS;
    the bag's messages by topic, and what the controller sent."""
    from stewart_ros.bags.store import read_bag

    env = processes.ros_environment(out / "ros_log")
    # A command that comes late (this process is not a realtime controller) holds the last one
    # rather than dropping the platform onto its end stops.
    simulator = processes.start_node("simulator", {"mode": mode, "timeout_policy": "hold"}, out / "simulator.log", env)
    bag, log = out / "bag", out / "record.log"
    controller = None
    try:
        wait_for_text(out / "simulator.log", "numba kernels:", simulator, 120)
        controller = NumberedController(env)
        with open(log, "w") as stream:
            recorder = subprocess.Popen(
                [*BAG, "-o", str(bag), "--use-sim-time", "platform/pose", "joint_states", "leg_forces", "/clock"],
                stdout=stream,
                stderr=subprocess.STDOUT,
                env=env,
                preexec_fn=processes.die_with_parent,
            )
        for topic in ("/platform/pose", "/clock", "/leg_forces"):
            wait_for_text(log, f"first message on {topic}", recorder, 120)
        sent, deadline = len(controller.sent), time.monotonic() + 120
        time.sleep(RECORD_SECONDS)
        while time.monotonic() < deadline and (
            len(controller.sent) < sent + RECORD_COMMANDS or mode == "realtime" and placeable(controller, sent) < 300
        ):
            time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(30) == 0, log.read_text()
    finally:
        if controller is not None:
            controller.close()
        processes.stop_processes([simulator])
    messages = {}
    for topic, log_ns, data in read_bag(bag).messages:
        messages.setdefault(topic, []).append((log_ns, data))
    return messages, controller


def placeable(controller: NumberedController, first: int) -> int:
    """How many commands from number ``first`` on the realtime oracle of command_oracle can place so
    far (their publish call within 1 ms, between poses of consecutive steps)."""
    poses = sorted(controller.poses)
    sent = [controller.sent[n] for n in range(first, len(controller.sent))]
    if len(poses) < 2 or not sent:
        return 0
    sources, stamps = (np.array(v, dtype=np.int64) for v in zip(*poses))
    _, _, before, after = (np.array(v, dtype=np.int64) for v in zip(*sent))
    quick = after - before <= 1_000_000
    low, high = np.searchsorted(sources, before), np.searchsorted(sources, after)
    inside = (low > 0) & (high < len(sources))
    low, high = np.clip(low, 1, len(sources) - 1), np.clip(high, 0, len(sources) - 1)
    dense = stamps[high] - stamps[low - 1] <= 2 * STEP_NS
    return int(np.sum(quick & inside & dense))


def header_stamps(messages, msgtype: str) -> tuple[np.ndarray, np.ndarray]:
    from stewart_ros.bags import typestore

    store = typestore()
    logged, stamps = [], []
    for log_ns, data in messages:
        stamp = store.deserialize_cdr(data, msgtype).header.stamp
        logged.append(log_ns)
        stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return np.array(logged, dtype=np.int64), np.array(stamps, dtype=np.int64)


def command_oracle(messages: dict, controller: NumberedController, mode: str, quick_ns: int | None = None):
    """(bag time, earliest and latest simulated time of the publication) of each recorded leg_forces:
    in lockstep the stamp of the pose it answers; in realtime the poses' stamps interpolated at the
    system clock before and after the publication; with ``quick_ns`` only the commands answered
    within that many ns of their pose's publication, at the pose's stamp plus that delay."""
    from stewart_ros.bags import typestore

    store = typestore()
    sources, stamps = (np.array(v, dtype=np.int64) for v in zip(*sorted(controller.poses)))
    logged, earliest, latest = [], [], []
    for log_ns, data in messages["/leg_forces"]:
        number = int(store.deserialize_cdr(data, "std_msgs/msg/Float64MultiArray").layout.dim[0].label)
        stamp, pose_source, before, after = controller.sent[number]
        if mode == "lockstep":
            window = (stamp, stamp)
        elif after - before > 1_000_000:
            continue  # this thread was descheduled during the publication
        elif quick_ns is not None:
            if after - pose_source > quick_ns:
                continue
            # The window assumes simulated time ran at wall speed from the pose to the command: only
            # where the next pose after the command shows it did (a loop that lags or catches up does not),
            # and that pose is one of the next two steps' (where this process missed poses, the pace over
            # a longer interval can be right on average and wrong at the command).
            following = np.searchsorted(sources, after)
            if (
                following >= len(sources)
                or stamps[following] - stamp > 2 * STEP_NS
                or abs((stamps[following] - stamp) - (sources[following] - pose_source)) > PACE_NS
            ):
                continue
            window = (stamp + before - pose_source, stamp + after - pose_source)
        else:
            # Between two poses of consecutive steps only: where this process fell behind, the
            # simulator's writer dropped poses it had not taken, and a wider interval would be a guess.
            first, last = np.searchsorted(sources, before), np.searchsorted(sources, after)
            if not 0 < first <= last < len(sources) or stamps[last] - stamps[first - 1] > 2 * STEP_NS:
                continue
            window = tuple(
                round(np.interp(t, sources[first - 1 : last + 1], stamps[first - 1 : last + 1]))
                for t in (before, after)
            )
        logged.append(log_ns)
        earliest.append(window[0])
        latest.append(window[1])
    return (np.array(logged, dtype=np.int64), np.array(earliest, dtype=np.int64), np.array(latest, dtype=np.int64))


def check(
    name: str,
    logged: np.ndarray,
    earliest: np.ndarray,
    latest: np.ndarray | None = None,
    worst_ns: int = WORST_NS,
    first_ones: bool = True,
) -> None:
    """The bag times against the simulated times (or the window [earliest, latest] the truth is in);
    ``first_ones``: the first ten messages within the tolerance too."""
    latest = earliest if latest is None else latest
    error = np.where(logged < earliest, logged - earliest, np.where(logged > latest, logged - latest, 0))
    size = np.abs(error)
    p99 = np.percentile(size, 99)
    print(
        f"\n{name}: {len(error)} messages, bag time - simulated time: median {np.median(error) * 1e-6:.3f} ms, "
        f"99 % within {p99 * 1e-6:.3f} ms, max {size.max() * 1e-6:.3f} ms, first 10 within "
        f"{size[:10].max() * 1e-6:.3f} ms, {np.mean(size > TOLERANCE_NS) * 100:.2f} % beyond 2 ms"
    )
    assert p99 <= TOLERANCE_NS, name
    assert not first_ones or size[:10].max() <= TOLERANCE_NS, f"{name}: the first messages {error[:10]}"
    assert size.max() <= worst_ns, name


@pytest.fixture(scope="module", params=["realtime", "lockstep"])
def run(request, tmp_path_factory):
    return request.param, record_run(tmp_path_factory.mktemp(f"sim_time_{request.param}"), request.param)


def test_a_stamped_message_is_logged_at_its_stamp(run):
    mode, (messages, _) = run
    logged, stamps = header_stamps(messages["/platform/pose"], "geometry_msgs/msg/PoseStamped")
    assert len(logged) >= 500, f"{mode}: only {len(logged)} poses"
    check(f"{mode} platform/pose", logged, stamps)
    clock_logged, clock_values = [], []
    from stewart_ros.bags import typestore

    for log_ns, data in messages["/clock"]:
        clock = typestore().deserialize_cdr(data, "rosgraph_msgs/msg/Clock").clock
        clock_logged.append(log_ns)
        clock_values.append(clock.sec * 1_000_000_000 + clock.nanosec)
    check(f"{mode} /clock", np.array(clock_logged), np.array(clock_values))


def test_a_message_without_a_header_is_logged_at_its_publication(run):
    mode, (messages, controller) = run
    logged, earliest, latest = command_oracle(messages, controller, mode)
    print(
        f"\n{mode}: {len(logged)} of {len(messages['/leg_forces'])} recorded leg_forces placed by the oracle "
        f"({len(controller.sent)} sent)"
    )
    if mode == "lockstep":
        assert len(logged) == len(messages["/leg_forces"]) >= 150, mode
    else:  # this process drops poses while it falls behind: only commands between consecutive ones count
        assert len(logged) >= 100, mode
    check(f"{mode} leg_forces", logged, earliest, latest)
    if mode == "realtime":
        quick = command_oracle(messages, controller, mode, quick_ns=2_000_000)
        print(f"{len(quick[0])} of them answered within 2 ms of their pose")
        if len(quick[0]) >= 50:  # a machine that lets this process answer in time
            # This window assumes simulated time ran at wall speed since the pose went out; a realtime
            # loop catching up after its start does not, so the first commands are held by the
            # interpolated oracle above, not by this one.
            check(f"{mode} leg_forces answered within 2 ms, at stamp + delay", *quick, first_ones=False)
