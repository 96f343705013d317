"""The controllers' motion input (stewart_ros.ros.motion_input) in this process, no traffic: the
trajectory callback only queues, a thread of its own decodes and checks, and the control loop goes
on meanwhile; the same message arriving through both trajectory subscriptions is taken once."""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.serialization import serialize_message

from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV
from stewart_ros.ros import conversions
from stewart_ros.ros.motion_input import MotionInput
from stewart_ros.sim.controller import Controller

from ros_helpers import wait_until

PLATFORM = paper_platform()
HOME = PLATFORM.home_position


def heave(points: int, frame_id: str = "base") -> bytes:
    """A slow 5 mm heave at 1 kHz, as a recorded motion would be: `points` points."""
    times = np.arange(points) * 1e-3
    motion = PaperSectionIV(HOME, rise=0.005, angle=0.0, duration=times[-1])
    message = conversions.trajectory_message(np.arange(points) * 1_000_000, motion(times), frame_id=frame_id)
    return serialize_message(message)


def test_a_long_trajectory_is_checked_beside_the_loop(ros):
    node = ros.node("motion_input_probe")
    controller = Controller(PLATFORM)
    lock = threading.Lock()
    changes = []
    motion_input = MotionInput(
        node, controller, lock, lambda: 7_000_000, lambda: changes.append(time.monotonic()), "base"
    )
    try:
        data = heave(100_000)
        started = time.monotonic()
        motion_input._on_trajectory(data, 0)  # through the transient-local subscription
        returned = time.monotonic() - started
        assert motion_input.busy() and controller.pending is None  # queued, not yet taken
        # The loop goes on with the hold while the trajectory is decoded and checked.
        updates = 0
        while motion_input.busy():
            with lock:
                assert controller.update(updates * 1_000_000, None)
            updates += 1
            time.sleep(0.001)
        checked = time.monotonic() - started
        print(
            f"100,000 points: the callback returned after {returned * 1e3:.1f} ms; checked after {checked:.2f} s, "
            f"{updates} control updates meanwhile"
        )
        assert updates > 0 and changes
        assert controller.counts["trajectories_received"] == 1, controller.last_error
        # A zero stamp starts at the controller's time of acceptance (the updates may have switched to it).
        start_ns = controller.pending[1] if controller.pending else controller.motion_start_ns
        assert (
            start_ns == 7_000_000
            and len(controller.pending[0].times if controller.pending else controller.motion.times) == 100_000
        )
        # Its second copy, through the volatile subscription, is dropped; another message is taken.
        motion_input._on_trajectory(data, 1)
        wait_until(lambda: not motion_input.busy(), 60.0, "the copy looked at")
        assert controller.counts["trajectories_received"] == 1
        motion_input._on_trajectory(heave(10, frame_id="world"), 1)
        wait_until(lambda: not motion_input.busy(), 60.0, "the second trajectory checked")
        assert controller.counts["trajectories_rejected"] == 1 and "frame_id 'world'" in controller.last_error
    finally:
        motion_input.stop()


def test_each_message_of_either_kind_of_publisher_is_taken_once():
    """A transient-local publisher's messages come through both subscriptions (0: transient local,
    1: volatile), in either order; a volatile one's through 1 only; the same bytes published again
    are a new message."""
    from stewart_ros.ros.motion_input import _Duplicates

    duplicates = _Duplicates()
    a, b = b"trajectory a", b"trajectory b"
    assert [duplicates.first_copy(a, s) for s in (0, 1, 1, 0)] == [True, False, True, False]  # a twice, latched
    assert [duplicates.first_copy(b, s) for s in (1, 1, 1)] == [True, True, True]  # b three times, volatile
    assert duplicates.first_copy(a, 1) and not duplicates.first_copy(a, 0)  # a again, the volatile copy first
