"""rclpy in a process that watches or drives the nodes without being one of them: the demo's
monitor, the benchmarks' and the tests' probes.

One context of its own (so that several sessions, or a session and a node's main, share a process
without sharing a shutdown), one single-threaded executor, and the nodes added to it. The caller
spins it (``spin_for``, ``spin_until``) or hands it to a background thread (``spin_in_background``);
``close`` takes it down in the order rclpy needs: the thread joined, the executor shut down, the
nodes destroyed, the context shut down.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

# What rcl reads from the environment when a context starts: a session joins the nodes it watches
# by taking these from their environment.
ROS_ENVIRONMENT = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")
ACK_POLL_S = 0.002  # s between polls of a publisher's acknowledgements


class Session:
    """A context, an executor and (with a name) `node`, a node of that name already added."""

    def __init__(
        self, name: str | None = None, *, environment: Mapping[str, str] | None = None, context: Context | None = None
    ):
        """environment: the ROS_* variables (ROS_ENVIRONMENT) of the nodes to join, applied to this
        process first. context: another session's, for an executor of its own on it (its callbacks
        do not wait on the other's); that session shuts it down. No rclpy signal handlers: Ctrl-C
        stays Python's KeyboardInterrupt, which the caller handles (and pytest its own way)."""
        if environment is not None:
            os.environ.update({k: environment[k] for k in ROS_ENVIRONMENT if k in environment})
        self._owns_context = context is None
        if context is None:
            context = Context()
            rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []
        self.error: BaseException | None = None  # what a callback raised in the background thread
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if name is not None:  # without a name there is no `node` (a subclass may call a method so)
            self.node = self.add(self.create_node(name))

    def create_node(self, name: str, **kwargs) -> Node:
        """A node on this context, not yet spinning (add() it once its endpoints are created)."""
        return Node(name, context=self.context, **kwargs)

    def add(self, *nodes: Node) -> Node | None:
        """Add nodes to the executor; returns the last."""
        for node in nodes:
            self.nodes.append(node)
            self.executor.add_node(node)
        return nodes[-1] if nodes else None

    def spin_once(self, timeout: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(0.05, left))

    def spin_until(self, predicate: Callable[[], Any], timeout: float) -> bool:
        """Spin until predicate() is true (checked between callbacks); whether it became so."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def spin_in_background(self) -> None:
        """Spin in a thread from now until close(); the caller then waits on what the callbacks
        record, and reads `error` for what one raised."""
        self._thread = threading.Thread(target=self._spin, name=f"rclpy-session-{id(self):x}", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass
        except BaseException as error:  # kept for the caller: a thread's exception is otherwise only printed
            self.error = error

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
            if self._thread.is_alive():
                raise RuntimeError("the session's spin thread did not stop within 10 s")
        for node in self.nodes:
            if hasattr(node, "stop"):
                node.stop()  # a node's own threads (the simulator's physics loop)
        self.executor.shutdown(timeout_sec=5.0)
        for node in self.nodes:
            node.destroy_node()
        self.nodes = []
        if self._owns_context:
            self.context.try_shutdown()


def acknowledged(publisher, timeout: float) -> bool:
    """Whether every subscriber matched to a reliable publisher has acknowledged what it published,
    within timeout s: proof that both ends of the topic have matched (each side's discovery of the
    other completes on its own, so a publisher that sees a subscriber may not be seen by it yet).

    Polled rather than one blocking wait: rclpy's wait holds the GIL, and an acknowledgement can take
    a heartbeat period (3 s in Fast DDS), during which this process's other subscriptions would stall
    and a keep-last writer at 1 kHz would overwrite what they have not taken."""
    deadline = time.monotonic() + timeout
    while not publisher.wait_for_all_acked(Duration(nanoseconds=0)):
        if time.monotonic() >= deadline:
            return False
        time.sleep(ACK_POLL_S)
    return True
