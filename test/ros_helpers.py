"""Shared helpers of the ROS 2 tests (test_ros_*.py): real DDS, no mocks.

* ``RosSession``: rclpy in the test process (``stewart_ros.ros.session.Session``, the one way the
  demo, the benchmarks and the tests run it), spinning in a thread.
* ``TopicLog``: a subscription that keeps every message, with waits that poll under a condition.
* ``NodeProcess``: a node started as its own process (``python -m stewart_ros.ros.<node>_node``
  or an executable), output to a log file, stopped with SIGINT then SIGKILL.
* Small waits (``wait_until``) and diagnostics parsing.

The ROS environment (ROS_DOMAIN_ID per run, ROS_LOG_DIR, LOCALHOST discovery) comes from
conftest.py, which sets it in os.environ at import: processes started here inherit it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from stewart_ros.processes import NODE_MODULES, die_with_parent, kill_with_stacks, node_command, parameter_text  # noqa: F401
from stewart_ros.ros.node_main import SHUTDOWN_WATCHDOG_S
from stewart_ros.ros.session import Session

REPO_ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent  # the console scripts of the editable install

# What a test subscribes with: reliable like every topic of the contract, deep enough that a test
# that looks only now and then loses nothing.
DEEP = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMANDS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # the contract's leg_forces QoS

# s: SIGINT/SIGTERM end a node promptly. The target is 2 s (bench/bench_loop.py measures it); a test on
# a loaded 2-core machine allows this much, well below the 8 s shutdown watchdog, so that a hang or a
# join that waits for a timeout still fails.
PROMPT_EXIT_S = 5.0
# s a node is given to stop after SIGINT: longer than its own shutdown watchdog (which ends it with its
# stacks after SHUTDOWN_WATCHDOG_S), so that a slow shutdown on a loaded machine is told from a hung one.
STOP_TIMEOUT = SHUTDOWN_WATCHDOG_S + 7.0
STARTUP_TIMEOUT = 60.0  # s: a node process starts in ~1.5 s; a loaded 2-core machine is slow


def wait_until(predicate: Callable[[], Any], timeout: float, what: str, interval: float = 0.005):
    """Poll predicate until it returns something truthy (and return that), or fail naming `what`."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# -- rclpy in the test process -----------------------------------------------------------------


class RosSession(Session):
    """stewart_ros.ros.session.Session spinning in a background thread from the start.

    Create nodes with ``context=session.context`` (and their subscriptions) before ``add``-ing
    them: then nothing is created while the executor iterates. ``close`` stops the spin loop and
    joins it before the executor and rclpy go away (a spin thread alive at exit aborts the process),
    and raises what a callback raised.
    """

    def __init__(self):
        super().__init__()  # no rclpy signal handlers: pytest keeps its own Ctrl-C handling
        self.spin_in_background()

    def node(self, name: str, **kwargs) -> Node:
        """A plain node on this context (not yet spinning: call add())."""
        return self.create_node(name, **kwargs)

    def check(self) -> None:
        if self.error is not None:
            raise AssertionError(f"a callback in the test process raised: {self.error!r}") from self.error

    def wait_until(self, predicate: Callable[[], Any], timeout: float, what: str):
        def checked():
            self.check()
            return predicate()

        return wait_until(checked, timeout, what)

    def call(self, client, request, timeout: float = 10.0):
        """Call a service from the test thread (the executor thread completes the future)."""
        self.wait_until(lambda: client.service_is_ready(), STARTUP_TIMEOUT, f"service {client.srv_name}")
        future = client.call_async(request)
        self.wait_until(future.done, timeout, f"the response of {client.srv_name}")
        return future.result()

    def close(self) -> None:
        super().close()
        self.check()


class TopicLog:
    """Every message of one topic, with the wall time of its arrival (time.monotonic) and of its
    sending (the middleware's source timestamp, ns of the system clock: the sender's time, which a
    reader that lags does not shift)."""

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile = DEEP):
        self.topic = topic
        self.messages: list = []
        self.arrivals: list[float] = []
        self.sent: list[int] = []
        self._condition = threading.Condition()
        self.subscription = node.create_subscription(msg_type, topic, self._on_message, qos)

    def _on_message(self, message, info) -> None:
        with self._condition:
            self.messages.append(message)
            self.arrivals.append(time.monotonic())
            self.sent.append(int(info.get("source_timestamp") or 0))
            self._condition.notify_all()

    def __len__(self) -> int:
        with self._condition:
            return len(self.messages)

    def snapshot(self, start: int = 0) -> list:
        with self._condition:
            return self.messages[start:]

    def latest(self):
        with self._condition:
            return self.messages[-1] if self.messages else None

    def wait_for(
        self,
        predicate: Callable[[Any], bool] = lambda m: True,
        timeout: float = 10.0,
        start: int = 0,
        what: str | None = None,
    ):
        """The first message at index >= start that satisfies predicate (waiting for it)."""
        return self.find(predicate, timeout, start, what)[1]

    def find(
        self,
        predicate: Callable[[Any], bool] = lambda m: True,
        timeout: float = 10.0,
        start: int = 0,
        what: str | None = None,
    ) -> tuple[int, Any]:
        """(index, message) of the first message at index >= start that satisfies predicate."""
        deadline = time.monotonic() + timeout
        index = start
        with self._condition:
            while True:
                while index < len(self.messages):
                    if predicate(self.messages[index]):
                        return index, self.messages[index]
                    index += 1
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f"timed out after {timeout:g} s waiting for {what or 'a message'} on "
                        f"{self.topic} ({len(self.messages)} messages seen)"
                    )
                self._condition.wait(min(left, 0.1))

    def wait_count(self, count: int, timeout: float = 10.0) -> None:
        self.wait_for(lambda m: True, timeout, start=count - 1, what=f"{count} messages")


# -- diagnostics ---------------------------------------------------------------------------------


@dataclass
class Status:
    level: int
    name: str
    message: str
    values: dict[str, str]


def statuses(log: TopicLog, name: str, start: int = 0) -> list[Status]:
    """The DiagnosticStatus entries called `name` in a /diagnostics log."""
    found = []
    for array in log.snapshot(start):
        for status in array.status:
            if status.name == name:
                found.append(
                    Status(
                        _level(status.level), status.name, status.message, {kv.key: kv.value for kv in status.values}
                    )
                )
    return found


def _level(level) -> int:
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


OK, WARN, ERROR = 0, 1, 2


def wait_for_status(
    log: TopicLog, name: str, predicate: Callable[[Status], bool], timeout: float = 10.0, start: int = 0, what: str = ""
) -> Status:
    """The first status `name` (in messages from index `start` on) satisfying predicate."""

    def match(array: DiagnosticArray) -> bool:
        return any(
            status.name == name
            and predicate(
                Status(_level(status.level), status.name, status.message, {kv.key: kv.value for kv in status.values})
            )
            for status in array.status
        )

    try:
        log.wait_for(match, timeout, start, what=f"diagnostics '{name}' {what}")
    except AssertionError as timed_out:
        newest = {}  # by publisher: what each node called `name` said last
        for array in log.snapshot(start):
            for status in array.status:
                if status.name == name:
                    newest[status.hardware_id] = (status.message, {kv.key: kv.value for kv in status.values})
        said = "; ".join(f"{node}: {message!r} {values}" for node, (message, values) in newest.items()) or "none"
        raise AssertionError(f"{timed_out}; the newest of each node: {said}") from None
    return [s for s in statuses(log, name, start) if predicate(s)][0]


# -- node processes ------------------------------------------------------------------------------


def child_environment(**extra: str) -> dict:
    env = dict(os.environ)  # conftest's ROS_DOMAIN_ID, ROS_LOG_DIR, ROS_AUTOMATIC_DISCOVERY_RANGE
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


class NodeProcess:
    """A node in its own process; output (stdout and stderr) in a log file."""

    def __init__(self, command: list[str], log_path: Path, env: dict | None = None):
        self.command = command
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "w")
        self.popen = subprocess.Popen(
            command,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env if env is not None else child_environment(),
            preexec_fn=die_with_parent,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        try:
            self._log.flush()
        except ValueError:  # closed by stop(): the file on disk is complete
            pass
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def describe(self) -> str:
        return f"{' '.join(self.command)}\n--- output ({self.log_path}) ---\n{self.output()[-4000:]}"

    def signal_and_wait(self, sig: int, timeout: float = 15.0) -> tuple[int | None, float]:
        """Send sig; (exit code or None if still running after timeout, seconds until it exited)."""
        start = time.monotonic()
        self.popen.send_signal(sig)
        try:
            code = self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None, time.monotonic() - start
        return code, time.monotonic() - start

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """SIGINT, then (stacks to the log and) SIGKILL after timeout; the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                kill_with_stacks(self.popen)
        self._log.close()
        return self.popen.returncode


class Processes:
    """The node processes of one test or module; all stopped at close (each by its own pid)."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.started: list[NodeProcess] = []

    def start(
        self,
        name: str,
        parameters: dict | None = None,
        ros_args=(),
        executable=None,
        tag: str = "",
        env: dict | None = None,
    ) -> NodeProcess:
        log = self.log_dir / f"{tag or name}.log"
        process = NodeProcess(node_command(name, parameters, ros_args, executable), log, env)
        self.started.append(process)
        return process

    def close(self) -> None:
        for process in self.started:
            process.stop()

    def describe(self) -> str:
        return "\n\n".join(p.describe() for p in self.started)


def run_command(command: list, timeout: float = 60.0, env: dict | None = None, cwd=None):
    """Run to completion: (exit code, stdout, stderr, seconds)."""
    start = time.monotonic()
    done = subprocess.run(
        [str(c) for c in command],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env if env is not None else child_environment(),
        cwd=cwd,
    )
    return done.returncode, done.stdout, done.stderr, time.monotonic() - start


def run_commands(commands: dict, timeout: float = 60.0, env: dict | None = None, cwd=None) -> dict:
    """run_command for each value of commands, all at once (start-up failures of a node take ~1 s
    each, mostly imports: in parallel they cost about as much as one); results by key."""
    results: dict = {}

    def run(key, command):
        results[key] = run_command(command, timeout, env, cwd)

    threads = [threading.Thread(target=run, args=item) for item in commands.items()]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return results


NEGATIVE_MASS = "negative_mass"  # in a bad-parameter table: platform_file pointing at a platform of negative mass


def startup_runs(executable: str, bad_parameters, directory: Path) -> dict:
    """`executable --help` (key "--help") and the executable started with each bad `name:=value`
    parameter (NEGATIVE_MASS: a platform file whose platform_mass is negative), all at once."""
    import yaml

    from stewart_ros.model.platform import default_platform_path

    document = yaml.safe_load(default_platform_path().read_text())
    document["platform"]["platform_mass"] = -0.815
    bad_platform = Path(directory) / "negative_mass.yaml"
    bad_platform.write_text(yaml.safe_dump(document))
    commands = {"--help": [BIN / executable, "--help"]}
    for argument in bad_parameters:
        text = f"platform_file:={bad_platform}" if argument == NEGATIVE_MASS else argument
        commands[argument] = [BIN / executable, "--ros-args", "-p", text]
    return run_commands(commands)


def assert_help_lists(result, executable: str, names) -> None:
    """--help of BIN/executable: exit 0, the usage line names the program as it was started (not the
    ros2 run form), and every name is listed."""
    code, out, err, _ = result
    assert code == 0, err
    usage = out.splitlines()[0]
    assert usage in (f"usage: {program} [--help] [--ros-args ...]" for program in (BIN / executable, executable)), usage
    for name in names:
        assert name in out, f"{name} missing from {executable} --help:\n{out}"


def assert_refused_at_start(result, name: str) -> None:
    """Exit code 2 at start-up, the offending field named, no traceback."""
    code, out, err, seconds = result
    assert code == 2, (code, out, err)
    assert name in err, err
    assert "Traceback" not in err, err
    assert seconds < 30.0, (
        seconds
    )  # fails at start-up, does not hang (~1 s alone, more run in parallel on a busy machine)


def wait_for_graph(
    node: Node,
    predicate: Callable[[Node], bool],
    what: str,
    processes: Processes | None = None,
    timeout: float = STARTUP_TIMEOUT,
) -> None:
    """Wait for a graph condition (publishers/subscribers seen by `node`); a dead process fails at once."""

    def check():
        if processes is not None:
            for process in processes.started:
                if process.popen.poll() is not None:
                    raise AssertionError(
                        f"a node process exited with {process.popen.returncode} while waiting "
                        f"for {what}:\n{process.describe()}"
                    )
        return predicate(node)

    try:
        wait_until(check, timeout, what, interval=0.02)
    except AssertionError as error:
        if processes is not None and "timed out" in str(error):
            raise AssertionError(f"{error}\n{processes.describe()}") from None
        raise


# -- the platform, for expectations --------------------------------------------------------------


def static_forces(platform, position, rotation=None) -> np.ndarray:
    """Leg forces (N) that hold the platform at rest at a pose (gravity only)."""
    from stewart_ros.model.dynamics import inverse_dynamics

    z = np.zeros(3)
    rotation = np.eye(3) if rotation is None else rotation
    return np.asarray(inverse_dynamics(platform, np.asarray(position, float), rotation, z, z, z, z), dtype=float)


def warm_numba_cache() -> None:
    """Run the numba kernels the nodes use once in this process, so that they are compiled and in the
    on-disk cache (stewart_ros/model/__pycache__) before node processes need them. On a fresh
    checkout a node would otherwise compile them at its first physics step (~10-20 s here), inside
    a callback, where a test's signal would wait for the compiler."""
    from stewart_ros.model.dynamics import forward_acceleration
    from stewart_ros.model.integrators import rk4_step
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.model.state import PlatformState
    from stewart_ros.model.stroke_limits import enforce_stroke_limits

    platform = paper_platform()
    state = PlatformState.at_rest(platform.home_position)
    static = static_forces(platform, platform.home_position)
    forward_acceleration(platform, *state, static)
    for _ in range(40):  # 200 N on every leg: at the upper stroke limits within ~20 ms
        state = enforce_stroke_limits(platform, rk4_step(platform, state, 0.0, 1e-3, lambda t: np.full(6, 200.0))).state


def pose_arrays(message) -> tuple[np.ndarray, np.ndarray]:
    """(position, quaternion x y z w) of a PoseStamped."""
    p, o = message.pose.position, message.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])
