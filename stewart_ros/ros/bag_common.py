"""What the bag recorder and the bag player share: stop signals that never cut a callback in half, a
private rclpy context, and the message class of a type name."""

from __future__ import annotations

import importlib
import signal
import threading

import rclpy
from rclpy.signals import SignalHandlerOptions

from stewart_ros.bags.store import BagError


class StopSignals:
    """SIGINT/SIGTERM set a flag instead of raising (so a callback is never cut in half); the
    previous handlers come back on exit."""

    def __init__(self):
        self.event = threading.Event()
        self.received: int | None = None
        self._previous = {}

    def _handler(self, signum, _frame):
        self.received = signum
        self.event.set()

    def __enter__(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handler)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        return False


def init_ros(ros_args, program: str):
    """A new rclpy context for ``program`` with ``ros_args`` (what follows --ros-args), leaving the
    signals to StopSignals; BagError for ROS arguments rclpy refuses."""
    context = rclpy.Context()
    args = [program, "--ros-args", *ros_args] if ros_args else [program]
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:
        raise BagError(f"--ros-args {' '.join(ros_args)}: {error}") from None
    return context


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``; BagError when its package is not installed."""
    package, kind, name = (msgtype.split("/") + ["", ""])[:3]
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type {msgtype}: its Python package is not installed") from None
