"""A node process's main: ``--help``, start-up (kernels before subscriptions), the executor, and a
clean shutdown on SIGINT/SIGTERM with a watchdog that says where a hung shutdown hangs."""

from __future__ import annotations

import argparse
import faulthandler
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from stewart_ros.ros.parameters import ConfigError, Param, help_text

# A node that has not finished shutting down this long after SIGINT/SIGTERM prints the stack of every
# thread and exits 1: a stuck flush or DDS teardown then says where it hangs instead of hanging on.
# Less than the 10 s that stewart_ros's own process helpers wait before SIGKILL.
SHUTDOWN_WATCHDOG_S = 8.0


class NodeExit(Exception):
    """Raised from a callback to end the node normally (exit code 0)."""


EXECUTORS = ("single", "events")


def executor_kind(kind: str) -> str:
    """The executor a node runs on: its own choice, or STEWART_ROS_EXECUTOR's (for A/B measurements)."""
    kind = os.environ.get("STEWART_ROS_EXECUTOR", kind)
    if kind not in EXECUTORS:
        raise ConfigError(f"STEWART_ROS_EXECUTOR: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
    return kind


def make_executor(kind: str, context=None):
    """rclpy's SingleThreadedExecutor ("single"), or its C++ EventsExecutor ("events": several times
    less CPU per callback; it takes no guard conditions and no callbacks with a message-info
    argument, and a timer that is always due starves its other timers). STEWART_ROS_EXECUTOR
    overrides the node's choice."""
    if executor_kind(kind) == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run(
    node_factory: Callable[[], Node],
    node_name: str,
    summary: str,
    table: Sequence[Param],
    argv=None,
    warm_up: Callable[[], float] | None = None,
    executor: str | Callable[[Node], str] = "single",
    live: set[str] | None = None,
) -> int:
    """Parse --help, start rclpy, spin the node until SIGINT/SIGTERM and shut down cleanly.

    ``node_factory(start=...)`` makes the node; with ``warm_up`` (compile or load the numba kernels;
    returns seconds) it is made unstarted, the warm-up runs (in a thread: SIGINT/SIGTERM still end
    the process at once while a kernel compiles), and then ``node.start()`` subscribes. ``executor``
    is the kind of executor (make_executor), or a function of the started node that picks it.
    ``live`` overrides the table's live column in --help (for a table that is not a node's).

    Returns 0 on a clean shutdown, 2 when the node cannot start (bad parameter or file); exits 1 with
    every thread's stack on stderr when shutting down, up to the process's exit, takes longer than
    SHUTDOWN_WATCHDOG_S. SIGUSR1 prints every thread's stack at any time, even when the main thread
    is stuck in a callback (where no Python signal handler runs): what a supervisor sends before it
    kills a node that does not stop. Meant as a process's main, not to be called twice in one process."""
    argv = sys.argv if argv is None else argv
    non_ros = rclpy.utilities.remove_ros_args(argv)[1:]
    program = program_name(argv[0] if argv else "", node_name)
    parser = argparse.ArgumentParser(prog=program, add_help=False)
    parser.add_argument("-h", "--help", action="store_true")
    known, unknown = parser.parse_known_args(non_ros)
    if known.help:
        try:
            print(help_text(node_name, summary, table, live, program))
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
    node = spinner = None
    try:
        executor_kind("single")  # a bad STEWART_ROS_EXECUTOR fails before anything starts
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
        spinner = make_executor(executor(node) if callable(executor) else executor)
        spinner.add_node(node)
        while not stop.is_set() and rclpy.ok():
            spinner.spin_once(timeout_sec=0.1)
    except ConfigError as error:
        print(f"{node_name}: {error}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException, NodeExit):
        pass
    finally:
        faulthandler.dump_traceback_later(SHUTDOWN_WATCHDOG_S, exit=True)
        if node is not None and hasattr(node, "stop"):
            node.stop()  # joins the node's own threads before rclpy goes away
        if spinner is not None:
            spinner.shutdown(timeout_sec=1.0)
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


def program_name(argv0: str, node_name: str) -> str:
    """How the node was started, for its usage line: the ros2 run form for the executable ros2 run
    starts (<prefix>/lib/stewart_ros/NAME), ``python -m MODULE`` for a module, else the command as
    typed (its bare name when that is what PATH finds)."""
    path = Path(argv0)
    if path.parent.name == "stewart_ros" and path.parent.parent.name == "lib":
        return f"ros2 run stewart_ros {node_name}"
    if path.suffix == ".py":
        parts = path.resolve().with_suffix("").parts
        if "stewart_ros" in parts:
            return f"python -m {'.'.join(parts[len(parts) - 1 - parts[::-1].index('stewart_ros') :])}"
    if path.is_absolute() and (found := shutil.which(path.name)) and Path(found).resolve() == path.resolve():
        return path.name
    return argv0 or node_name


class _WarmUp(threading.Thread):
    def __init__(self, warm_up: Callable[[], float], node_name: str):
        super().__init__(name="warm-up", daemon=True)
        self.warm_up, self.node_name, self.error = warm_up, node_name, None

    def run(self) -> None:
        from stewart_ros.model.jit import cache_report

        logger = rclpy.logging.get_logger(self.node_name)
        started = time.monotonic()
        logger.info("compiling or loading the numba kernels")
        try:
            self.warm_up()
        except BaseException as error:  # raised again in the main thread
            self.error = error
            return
        # Loaded or compiled, how many and why: a cache that cannot serve (a read-only install,
        # another CPU, changed sources) costs tens of seconds at each start, and says so.
        report = cache_report()
        summary = report.summary(time.monotonic() - started)
        (logger.warning if report.compiled else logger.info)(summary)


def _start_warm_up(warm_up: Callable[[], float], node_name: str) -> _WarmUp:
    thread = _WarmUp(warm_up, node_name)
    thread.start()
    return thread


def join_quietly(thread: threading.Thread | None, timeout: float = 1.0) -> None:
    if thread is not None and thread.is_alive() and thread is not threading.current_thread():
        thread.join(timeout)
