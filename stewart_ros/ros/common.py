"""What every node shares: parameters declared from one table (which also makes ``--help``), time
as integer nanoseconds, diagnostics, and a ``main`` that shuts down cleanly on SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import faulthandler
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from stewart_ros import contract
from stewart_ros.model.platform import Platform, PlatformError, default_platform_path, load_platform


def qos_profile(qos: contract.Qos) -> QoSProfile:
    """The rclpy profile of a QoS of the contract."""
    return QoSProfile(depth=qos.depth, reliability=ReliabilityPolicy.RELIABLE if qos.reliability == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.TRANSIENT_LOCAL
                      if qos.durability == "transient_local" else DurabilityPolicy.VOLATILE)  # fmt: skip


def publisher_qos(topic: str) -> QoSProfile:
    """What this package's publishers of a topic offer (stewart_ros.contract)."""
    return qos_profile(contract.topic(topic).qos)


# What the state and command publishers offer (stewart_ros.contract.STREAM), for subscribers that
# take every message.
STATE_QOS = qos_profile(contract.STREAM)
COMMAND_QOS = qos_profile(contract.STREAM)
TRAJECTORY_QOS = qos_profile(contract.LATCHED)
CLOCK_QOS = qos_profile(contract.SHALLOW)
# A controller answering each state: every state counts, but only the newest is worth answering.
RELIABLE_NEWEST_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
# Subscriptions to a stream of which only the newest sample matters (leg_forces in realtime, the state
# for a timer-driven controller). Reliable in-order delivery would hold every later sample back behind
# one lost packet until the writer's next heartbeat (100-300 ms with Fast DDS): longer than
# command_timeout. Best effort takes what arrives; the next sample replaces a lost one a period later.
# A best-effort reader matches the (reliable) publishers, so recorders still get everything.
BEST_EFFORT_COMMAND_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
BEST_EFFORT_NEWEST_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
# A node that has not finished shutting down this long after SIGINT/SIGTERM prints the stack of every
# thread and exits 1: a stuck flush or DDS teardown then says where it hangs instead of hanging on.
# Less than the 10 s that stewart_ros's own process helpers wait before SIGKILL.
SHUTDOWN_WATCHDOG_S = 8.0


def type_name(message_type) -> str:
    """package/msg/Name of an rclpy message class."""
    return f"{message_type.__module__.split('.')[0]}/msg/{message_type.__name__}"


def contract_publisher(node: Node, message_type, topic: str, **kwargs):
    """A publisher of a topic of the contract, with the contract's QoS; its type is checked against
    the contract's, so code and contract cannot drift apart."""
    entry = contract.topic(topic)
    if type_name(message_type) != entry.type:
        raise TypeError(f"{topic}: the contract says {entry.type}, the code publishes {type_name(message_type)}")
    return node.create_publisher(message_type, topic, qos_profile(entry.qos), **kwargs)


class ListenedPublisher:
    """A publisher of a topic of the contract (contract_publisher) that knows how many subscriptions
    it has, from its matched events: asking rclpy (get_subscription_count) costs ~4 us a call, and
    the loops ask for every topic every step to skip the ones nobody listens to."""

    def __init__(self, node: Node, message_type, topic: str):
        self.subscribers = 0
        self.publisher = contract_publisher(node, message_type, topic,
                                            event_callbacks=PublisherEventCallbacks(matched=self._on_matched))
        self.subscribers = self.publisher.get_subscription_count()

    def _on_matched(self, info) -> None:
        self.subscribers = info.current_count

    def publish(self, message) -> None:
        self.publisher.publish(message)

    def get_subscription_count(self) -> int:
        return self.subscribers


class StepTimes:
    """Where a node's per-step time goes, inside its callbacks: seconds per phase summed since the last
    report (time.perf_counter: ~0.1 us a reading). What a profile of the loop needs beside the
    process's CPU time, whose remainder is rclpy's executor and the middleware's take."""

    def __init__(self, *phases: str):
        self.phases = phases
        self.totals = dict.fromkeys(phases, 0.0)
        self.steps = 0

    def add(self, phase: str, seconds: float) -> None:
        self.totals[phase] += seconds

    def report(self) -> dict:
        """step_us_<phase>: mean microseconds per step since the last report; then starts anew."""
        steps, totals = self.steps, self.totals
        self.totals, self.steps = dict.fromkeys(self.phases, 0.0), 0
        return {f"step_us_{phase}": f"{totals[phase] / steps * 1e6:.1f}" if steps else "none" for phase in self.phases}


class NodeExit(Exception):
    """Raised from a callback to end the node normally (exit code 0)."""


class ConfigError(ValueError):
    """A parameter or parameter file that makes the node unable to start; the message names it."""


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    choices: tuple = ()
    minimum: float | None = None  # exclusive lower bound for numbers
    at_least: float | None = None  # inclusive lower bound for numbers
    maximum: float | None = None  # inclusive upper bound for numbers
    length: int | None = None  # required length of an array (empty allowed when default is empty)
    array_type: type = float  # element type of an array: what an empty default is declared as

    def __post_init__(self):
        # check_parameter reads every array as numbers: double arrays only, until a table needs more.
        if isinstance(self.default, list) and (self.array_type is not float
                                               or not all(isinstance(v, float) for v in self.default)):  # fmt: skip
            raise TypeError(f"parameter {self.name}: only double arrays are supported")


INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def parameter_type(p: Param) -> Parameter.Type:
    if isinstance(p.default, list):
        return Parameter.Type.DOUBLE_ARRAY  # the only array_type (see Param)
    return Parameter.Type.from_parameter_value(p.default)


def constraints(p: Param) -> str:
    """What check_parameter enforces beyond the type, in words (a descriptor's additional_constraints)."""
    parts = [f"one of: {', '.join(p.choices)}"] if p.choices else []
    parts += [f"{sign} {bound:g}" for sign, bound in ((">", p.minimum), (">=", p.at_least), ("<=", p.maximum))
              if bound is not None]  # fmt: skip
    if p.length is not None:
        parts.append(f"{p.length} numbers" + (", or empty" if p.default == [] else ""))
    return "; ".join(parts)


def value_range(p: Param) -> dict:
    """The descriptor's floating_point_range or integer_range. ROS ranges are inclusive: an exclusive
    minimum is the from_value of a double's range (the exclusion said in additional_constraints and
    enforced by check_parameter), minimum + 1 of an integer's. No bound above: to_value inf (rclpy
    compares with < and isclose, which inf passes) or the int64 maximum. Step 0: any value."""
    if isinstance(p.default, bool) or not isinstance(p.default, (int, float)) or \
            (p.minimum, p.at_least, p.maximum) == (None, None, None):
        return {}
    if isinstance(p.default, float):
        low = max((b for b in (p.minimum, p.at_least) if b is not None), default=-math.inf)
        high = math.inf if p.maximum is None else p.maximum
        return {"floating_point_range": [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]}
    exclusive = None if p.minimum is None else p.minimum + 1
    low = max((b for b in (exclusive, p.at_least) if b is not None), default=INT64_MIN)
    high = INT64_MAX if p.maximum is None else p.maximum
    return {"integer_range": [IntegerRange(from_value=int(low), to_value=int(high), step=0)]}


def parameter_descriptor(p: Param, live: bool) -> ParameterDescriptor:
    """The full descriptor: typed (rclpy enforces the type), ranged, and read_only unless live."""
    return ParameterDescriptor(name=p.name, type=parameter_type(p).value, description=p.description,
                               additional_constraints=constraints(p), read_only=not live, **value_range(p))  # fmt: skip


def declare_parameters(node: Node, table: list[Param], live: set[str] = frozenset()) -> dict[str, Any]:
    """Declare every parameter of the table, typed and read-only unless in ``live``, and return their
    validated values."""
    values = {}
    for p in table:
        # Declared untyped first, to take the value --ros-args or a parameter file gives as it comes:
        # check_parameter converts what is sensible (`kp: 2500`, an integer, for a double) and names what
        # is not, where typed rclpy would refuse either with a traceback.
        untyped = ParameterDescriptor(dynamic_typing=True)
        given = node.declare_parameter(p.name, None if p.default == [] else p.default, untyped).value
        values[p.name] = check_parameter(p, given)
        # Then typed, holding the converted value. A typed empty array cannot be declared directly:
        # rclpy reads [] as a byte array.
        converted = Parameter(p.name, parameter_type(p), _plain(values[p.name])).get_parameter_value()
        node.set_descriptor(p.name, parameter_descriptor(p, p.name in live), converted)
    types = {p.name: parameter_type(p) for p in table}
    # One pre-set callback per node: rclpy concatenates what several return.
    node.add_pre_set_parameters_callback(lambda parameters: [_as_declared(types, q) for q in parameters])
    return values


def _plain(value):
    return [float(v) for v in value] if isinstance(value, np.ndarray) else value


def _as_declared(types: dict, parameter: Parameter) -> Parameter:
    """A run-time integer for a double (`ros2 param set /simulator kp 400`), or integers for a double
    array, converted as at start-up before rclpy's type check would refuse them."""
    declared, given = types.get(parameter.name), parameter.type_
    if declared == Parameter.Type.DOUBLE and given == Parameter.Type.INTEGER:
        return Parameter(parameter.name, declared, float(parameter.value))
    if declared == Parameter.Type.DOUBLE_ARRAY and given == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, declared, [float(v) for v in parameter.value])
    return parameter


def check_parameter(p: Param, value):
    """The value, converted and checked against the table entry; ConfigError names what is wrong."""
    if isinstance(p.default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"parameter {p.name}: expected true or false, got {value!r}")
        return value
    if isinstance(p.default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ConfigError(f"parameter {p.name}: expected a finite number, got {value!r}")
        _check_bounds(p, value)
        return float(value)
    if isinstance(p.default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"parameter {p.name}: expected an integer, got {value!r}")
        _check_bounds(p, value)
        return value
    if isinstance(p.default, str):
        if not isinstance(value, str):
            raise ConfigError(f"parameter {p.name}: expected a string, got {value!r}")
        if p.choices and value not in p.choices:
            raise ConfigError(f"parameter {p.name}: expected one of {', '.join(p.choices)}, got {value!r}")
        return value
    # Arrays: of doubles (see Param), given as numbers.
    if value is not None and (isinstance(value, (str, bytes)) or not hasattr(value, "__len__")):
        raise ConfigError(f"parameter {p.name}: expected a list of numbers, got {value!r}")
    try:
        array = np.asarray(list(value) if value is not None else [], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"parameter {p.name}: expected a list of numbers, got {value!r}") from None
    if array.size and (p.length is not None and array.size != p.length):
        raise ConfigError(f"parameter {p.name}: expected {p.length} numbers, got {list(value)!r}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"parameter {p.name}: every value must be finite, got {list(value)!r}")
    return array


def _check_bounds(p: Param, value) -> None:
    if p.minimum is not None and not value > p.minimum:
        raise ConfigError(f"parameter {p.name}: must be greater than {p.minimum}, got {value!r}")
    if p.at_least is not None and not value >= p.at_least:
        raise ConfigError(f"parameter {p.name}: must be at least {p.at_least}, got {value!r}")
    if p.maximum is not None and not value <= p.maximum:
        raise ConfigError(f"parameter {p.name}: must be at most {p.maximum}, got {value!r}")


TYPE_NAMES = {Parameter.Type.BOOL: "bool", Parameter.Type.INTEGER: "int", Parameter.Type.DOUBLE: "double",
              Parameter.Type.STRING: "string", Parameter.Type.DOUBLE_ARRAY: "double[]"}  # msg_docs' names


def help_text(node_name: str, summary: str, table: list[Param], live: set[str] = frozenset()) -> str:
    lines = [f"usage: ros2 run stewart_ros {node_name} [--help] [--ros-args ...]", "", summary, "", "parameters:"]
    for p in table:
        details = [TYPE_NAMES[parameter_type(p)], f"default: {p.default!r}", constraints(p),
                   "changes at run time" if p.name in live else "read-only"]  # fmt: skip
        lines.append(f"  {p.name} ({'; '.join(d for d in details if d)})\n      {p.description}")
    lines += ["", "Set them with --ros-args -p NAME:=VALUE or --params-file FILE.yaml; a read-only one only there, at",
              "start-up. Topics, frames and units: the installed msg_docs/README.md (share/stewart_ros/msg_docs)."]  # fmt: skip
    return "\n".join(lines)


def load_platform_parameter(path: str) -> Platform:
    try:
        return load_platform(path or default_platform_path())
    except (PlatformError, FileNotFoundError) as error:
        raise ConfigError(f"parameter platform_file: {error}") from None


def stamp_to_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


INT32_MAX = 2**31 - 1


def stamp_fields(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a Time or Duration for ns. Normalised (nanosec < 1e9) where sec fits its
    int32; beyond, sec stays at its maximum and nanosec (uint32) carries the rest, as the stamp it
    answers was written: a stamp of sec 2^31-1, nanosec 4e9 reads as that many ns (rclpy's Time),
    and an answer to it must carry the same time."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    if sec > INT32_MAX:
        sec, nanosec = INT32_MAX, int(ns) - INT32_MAX * 1_000_000_000
    if not (-(2**31) <= sec and nanosec < 2**32):
        raise ValueError(f"{ns} ns cannot be a builtin_interfaces stamp")
    return sec, nanosec


def ns_to_stamp(ns: int, stamp_type):
    stamp = stamp_type()
    stamp.sec, stamp.nanosec = stamp_fields(ns)
    return stamp


class Diagnostics:
    """One DiagnosticStatus of a node, published once a second and at once when its level changes.

    The node hands its status to ``update`` often (``CHECK_PERIOD``); a status is published when its
    level differs from the last one published or a second has passed."""

    LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}
    CHECK_PERIOD = 0.05  # s of wall time: "at once" means within this

    def __init__(self, node: Node, name: str, status: Callable[[], tuple[str, str, dict]]):
        self.node = node
        self.name = f"{node.get_name()}: {name}"
        self.publisher = contract_publisher(node, DiagnosticArray, "/diagnostics")
        self.level = None
        self.last_publish = -1e9
        self.status = status
        # Steady time: diagnostics go on also while a simulation clock stands still.
        self.timer = node.create_timer(self.CHECK_PERIOD, self.update, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def update(self) -> None:
        now = time.monotonic()
        level, message, values = self.status(now - self.last_publish >= 1.0)
        if self.LEVELS[level] != self.level or now - self.last_publish >= 1.0:
            self.publish(level, message, values)
            self.last_publish = now

    def publish(self, level: str, message: str, values: dict[str, Any]) -> None:
        status = DiagnosticStatus(level=self.LEVELS[level], name=self.name, message=message,
                                  hardware_id=self.node.get_fully_qualified_name())  # fmt: skip
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(array)
        self.level = status.level


def watch_parameters(node: Node, table: list[Param], live: set[str], apply: Callable[[dict], None]) -> None:
    """Validate run-time parameter changes the same way as at start-up. A valid change of a parameter
    in ``live`` is applied (``apply`` may still refuse it with ConfigError); any other change is
    refused with the reason, and the node goes on as it was. (rclpy refuses a change of a read_only
    parameter, and a wrong type or a value out of range, before this callback: declare_parameters
    with the same ``live``.)"""
    by_name = {p.name: p for p in table}

    def callback(parameters):
        changes = {}
        for parameter in parameters:
            entry = by_name.get(parameter.name)
            if entry is None:
                continue  # use_sim_time and the like: rclpy's own
            if parameter.name not in live:
                return SetParametersResult(successful=False,
                                           reason=f"parameter {parameter.name}: cannot change at run time; restart the node")
            try:
                changes[parameter.name] = check_parameter(entry, parameter.value)
            except ConfigError as error:
                return SetParametersResult(successful=False, reason=str(error))
        try:
            apply(changes)
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if changes:
            node.get_logger().info(f"parameters changed: {changes}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


EXECUTORS = ("single", "events")


def make_executor(kind: str):
    """rclpy's SingleThreadedExecutor ("single"), or its C++ EventsExecutor ("events": several times
    less CPU per callback; it takes no guard conditions and no callbacks with a message-info
    argument). STEWART_ROS_EXECUTOR overrides the node's choice, for A/B measurements."""
    kind = os.environ.get("STEWART_ROS_EXECUTOR", kind)
    if kind not in EXECUTORS:
        raise ConfigError(f"STEWART_ROS_EXECUTOR: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def run(node_factory: Callable[[], Node], node_name: str, summary: str, table: list[Param], argv=None,
        warm_up: Callable[[], float] | None = None, executor: str = "single", live: set[str] = frozenset()) -> int:
    """Parse --help, start rclpy, spin the node until SIGINT/SIGTERM and shut down cleanly.

    ``node_factory(start=...)`` makes the node; with ``warm_up`` (compile or load the numba kernels;
    returns seconds) it is made unstarted, the warm-up runs (in a thread: SIGINT/SIGTERM still end
    the process at once while a kernel compiles), and then ``node.start()`` subscribes.

    Returns 0 on a clean shutdown, 2 when the node cannot start (bad parameter or file); exits 1 with
    every thread's stack on stderr when shutting down, up to the process's exit, takes longer than
    SHUTDOWN_WATCHDOG_S. SIGUSR1 prints every thread's stack at any time, even when the main thread
    is stuck in a callback (where no Python signal handler runs): what a supervisor sends before it
    kills a node that does not stop. Meant as a process's main, not to be called twice in one process."""
    argv = sys.argv if argv is None else argv
    non_ros = rclpy.utilities.remove_ros_args(argv)[1:]
    parser = argparse.ArgumentParser(prog=f"ros2 run stewart_ros {node_name}", add_help=False)
    parser.add_argument("-h", "--help", action="store_true")
    known, unknown = parser.parse_known_args(non_ros)
    if known.help:
        try:
            print(help_text(node_name, summary, table, live))
        except BrokenPipeError:  # `--help | head`
            pass
        return 0
    if unknown:
        print(f"{node_name}: unknown argument(s) {' '.join(unknown)}; see --help", file=sys.stderr)
        return 2
    # Our own SIGINT/SIGTERM handlers only set a flag; the executor spins in short slices and stops
    # when it is set. rclpy's handlers shut the context down at once, under running callbacks and
    # threads (RCLError, exit 1), and an idle node sometimes missed SIGTERM altogether.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        executor = make_executor(executor)
    except ConfigError as error:
        print(f"{node_name}: {error}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    warming = None
    try:
        # Made (parameters checked, publishers created), then the kernels, then started (subscribed):
        # a bad parameter fails at once, and no callback ever waits for a compiler.
        node = node_factory(start=False) if warm_up is not None else node_factory()
        if warm_up is not None:
            warming = _start_warm_up(warm_up, node_name)
            while warming.is_alive() and not stop.is_set():
                warming.join(0.05)
            if stop.is_set():
                return 0
            if warming.error is not None:
                raise warming.error
            node.start()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as error:
        print(f"{node_name}: {error}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException, NodeExit):
        pass
    finally:
        faulthandler.dump_traceback_later(SHUTDOWN_WATCHDOG_S, exit=True)
        if node is not None and hasattr(node, "stop"):
            node.stop()  # joins the node's own threads before rclpy goes away
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        # The watchdog stays armed: run() is the process's main, and the interpreter's exit (Rerun's
        # atexit flush among it) can hang too. A prompt exit does not wait for it.
        if warming is not None and warming.is_alive():
            # Stopped while a kernel compiles: nothing has started, and the compiler would hold
            # the interpreter's exit for as long as it still takes.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
    return 0


class _WarmUp(threading.Thread):
    def __init__(self, warm_up: Callable[[], float], node_name: str):
        super().__init__(name="warm-up", daemon=True)
        self.warm_up, self.node_name, self.error = warm_up, node_name, None

    def run(self) -> None:
        logger = rclpy.logging.get_logger(self.node_name)
        started = time.monotonic()
        logger.info("compiling or loading the numba kernels")
        try:
            self.warm_up()
        except BaseException as error:  # raised again in the main thread
            self.error = error
            return
        logger.info(f"numba kernels ready in {time.monotonic() - started:.1f} s")


def _start_warm_up(warm_up: Callable[[], float], node_name: str) -> _WarmUp:
    thread = _WarmUp(warm_up, node_name)
    thread.start()
    return thread


def join_quietly(thread: threading.Thread | None, timeout: float = 1.0) -> None:
    if thread is not None and thread.is_alive() and thread is not threading.current_thread():
        thread.join(timeout)
