"""A lossy link between the controller and the simulator (issue 5, "Reliability"): outages are
reported and tracking recovers. Real node processes over real DDS.

With root and iproute2, the controller runs in a network namespace of its own and packets are dropped
on the veth pair (this kernel has no netem: a BPF classifier drops them); otherwise that test fails
with the reason (or is skipped with STEWART_ROS_EXCLUDE=netns). A relay in this process (the shim)
drops and delays whole commands instead; it runs everywhere.

The realtime loop of these tests (test/support/faults.py): the simulator in realtime mode (physics
at 1 kHz, states and /clock at 500 Hz to spare the shared 2-core machine) and inverse_dynamics with
``use_sim_time`` and ``trigger: timer`` at 500 Hz, holding the platform at home by computed torque.
Timing is asserted in simulation time where the contract defines it (command_timeout), otherwise only
through generous wall-clock timeouts; the figures are printed (``pytest -s``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stewart_ros.model.platform import paper_platform

from ros_helpers import (
    WARN,
    NodeProcess,
    child_environment,
    node_command,
    stamp_ns,
    wait_for_status,
)
from support.faults import (
    COMMAND_TIMEOUT,
    CONTROLLER,
    HELD,
    MS,
    REALTIME,
    RECOVERY_TIMEOUT,
    SIM_STATUS,
    TRACKED,
    TRACKING,
    Observer,
    assert_no_traceback,
    position_errors,
    wait_for_loop,
)


@pytest.fixture(scope="module")
def platform():
    return paper_platform()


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
            link.namespace, link.root_device, link.ns_device = (
                probe,
                f"stwpr{os.getpid() % 10000}",
                f"stwpc{os.getpid() % 10000}",
            )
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
            for command in (
                ["tc", "qdisc", "add", "dev", device, "root", "handle", "1:", "htb", "default", "10"],
                ["tc", "class", "add", "dev", device, "parent", "1:", "classid", "1:10", "htb", "rate", "10gbit"],
                ["tc", "class", "add", "dev", device, "parent", "1:", "classid", "1:20", "htb", "rate", "8bit"],
                ["tc", "qdisc", "add", "dev", device, "parent", "1:20", "handle", "20:", "pfifo", "limit", "0"],
            ):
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
                code = (
                    "1,6 0 0 4294967295"
                    if percent >= 100
                    else f"4,32 0 0 4294963256,37 0 1 {threshold},6 0 0 4294967295,6 0 0 0"
                )
                self._check(
                    wrap(
                        [
                            "tc",
                            "filter",
                            "add",
                            "dev",
                            device,
                            "parent",
                            "1:",
                            "prio",
                            "1",
                            "bpf",
                            "bytecode",
                            code,
                            "flowid",
                            "1:20",
                        ]
                    )
                )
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
        phase = dict(
            label=label,
            joint=joint,
            pose=pose,
            diag=diag,
            errors=errors,
            stamps=np.array([stamp_ns(m.header.stamp) for m in poses], dtype=np.int64),
            stale=stale_runs(self.observer.joints.snapshot(), joint),
            stale_statuses=stale,
        )
        self.phases.append(phase)
        return phase

    def text(self) -> str:
        lines = []
        for p in self.phases:
            e = p["errors"]
            lines.append(
                f"  {p['label']:34s}: {e.size} states, position error median {np.median(e) * 1e3:.3f} mm, "
                f"max {e.max() * 1e3:.2f} mm; {len(p['stale'])} stale episode(s) "
                f"{episodes_ms(p['stale'])[:12]} ms (simulation time); {len(p['stale_statuses'])} "
                f"status(es) reporting stale_commands"
            )
        return "\n".join(lines)


def test_lossy_link_between_namespaces_outage_reported_and_tracking_recovers(netns, ros, processes, platform, tmp_path):
    """The controller in its own network namespace: 20 % packet loss each way, then an outage, then a
    clean link. No crash; the outage is reported (zero forces, the log, /diagnostics); the platform is
    back under control once the link is."""
    home = platform.home_position
    observer = Observer(ros)
    observer.start()
    with LossyLink() as link:
        simulator = NodeProcess(
            node_command("simulator", REALTIME), tmp_path / "simulator.log", link.root_environment()
        )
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
        status = wait_for_status(
            observer.diagnostics,
            SIM_STATUS,
            lambda s: s.values.get("stale_commands") == "True",
            30.0,
            outage["diag"],
            "a status reporting the outage's stale commands",
        )
    assert all(p.running() for p in alive), "\n".join(p.describe() for p in alive)

    def loss_text(counts):
        return ", ".join(
            f"{'to the controller' if d == link.root_device else 'to the simulator'} "
            f"{dropped / max(passed + dropped, 1) * 100:.1f}% of {passed + dropped} packets"
            for d, (passed, dropped) in counts.items()
        )

    print(
        "\nlossy link between network namespaces (loss by a BPF classifier; no added delay: no netem in this kernel):"
    )
    print(phases.text())
    print(f"  20% phase, measured loss: {loss_text(lossy_counts)}")
    print(
        f"  outage: stale episodes from its start {episodes_ms(outage_stale)[:5]} ms; reported as {status.message!r}; "
        f"link clean again: within {TRACKING * 1e3:g} mm for {TRACKED} states after "
        f"{observer.poses.arrivals[tracked] - restored_wall:.1f} s (wall)"
    )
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
        simulator = NodeProcess(
            node_command("simulator", REALTIME), tmp_path / "simulator.log", link.root_environment()
        )
        controller = link.node("inverse_dynamics", CONTROLLER, tmp_path / "inverse_dynamics.log")
        processes.started += [simulator, controller]
        wait_for_loop(observer, [simulator, controller], home)
        phases = LinkPhases(observer, home)
        phase = phases.run(
            "1% packet loss each way", LOSSY_SECONDS, [simulator, controller], lambda: link.set_loss(1.0)
        )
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
        self.popen = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("lossy_relay.py")), str(seed)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self.log,
            text=True,
            env=child_environment(),
        )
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
        status = wait_for_status(
            observer.diagnostics,
            SIM_STATUS,
            lambda s: s.values.get("stale_commands") == "True",
            30.0,
            outage["diag"],
            "a status reporting the outage's stale commands",
        )
        outage_stale = stale_runs(observer.joints.snapshot(), outage["joint"])
    finally:
        relay.close()
    print(
        f"\nlossy link shim (relay process): {counts['received']} commands, {counts['dropped']} dropped "
        f"({counts['dropped'] / max(counts['received'], 1) * 100:.1f}%) in the 20% phase"
    )
    print(phases.text())
    print(
        f"  outage: stale episodes from its start {episodes_ms(outage_stale)[:5]} ms; reported as {status.message!r}; "
        f"back within {TRACKING * 1e3:g} mm for {TRACKED} states (20% drops, 5 ms delay) {recovery:.1f} s (wall) "
        f"after the link came back"
    )
    assert counts["received"] >= 500 and 0.1 <= counts["dropped"] / counts["received"] <= 0.3, counts  # 20 %, seeded
    assert_held_through(lossy_phase, "at 20 % drops")
    assert all(p.running() for p in alive), "\n".join(p.describe() for p in alive)
    assert outage_stale, "the outage left no zero-force (stale) state"
    assert status.level == WARN and "stale" in status.message, status
    assert "leg_forces stale" in simulator.output() and "leg_forces fresh again" in simulator.output()
    assert_no_traceback(simulator, controller)
