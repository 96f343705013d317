"""A bag recorder stopped while messages flow (issue 5, "Reliability"). test/test_bags.py already
closes a bag with SIGINT after a real run and with SIGTERM after 2000 acknowledged messages (none
lost); the case here is the one it leaves out, the signal arriving while messages are still flowing.
"""

from __future__ import annotations

import signal
import time

import pytest
from std_msgs.msg import Float64MultiArray

from ros_helpers import (
    BIN,
    STARTUP_TIMEOUT,
    NodeProcess,
    wait_until,
)

# -- a recorder killed while messages flow -------------------------------------------------------


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_bag_record_stopped_while_messages_flow_keeps_every_received_message(ros, tmp_path, signum):
    """leg_forces numbered 0, 1, 2, ... at ~1 kHz from this process (reliable, keep all), and still
    flowing when the recorder gets the signal and until it has exited. The bag must be readable and
    hold exactly the messages the recorder says it received, consecutive, none missing. (test_bags.py
    covers the stop after a run and after every message was acknowledged.)"""
    import threading

    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Reader

    from stewart_ros.bags import typestore

    node = ros.node("bag_flow")
    publisher = node.create_publisher(
        Float64MultiArray,
        "leg_forces",
        QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
    )
    ros.add(node)
    bag, log = tmp_path / "flow", tmp_path / "record.log"
    recorder = NodeProcess([str(BIN / "stewart-ros"), "bag", "record", "-o", str(bag), "leg_forces"], log)
    try:
        wait_until(
            lambda: "recording to" in recorder.output() or not recorder.running(), STARTUP_TIMEOUT, "the recorder"
        )
        # Matched on this side; KEEP_ALL and reliable: what goes out before the recorder's side has
        # matched is repaired once it has.
        ros.wait_until(lambda: publisher.get_subscription_count() >= 1, STARTUP_TIMEOUT, "the recorder subscribed")
        sent = {"n": 0}
        stop = threading.Event()

        def flow():
            while not stop.is_set():
                publisher.publish(Float64MultiArray(data=[float(sent["n"])] * 6))
                sent["n"] += 1
                time.sleep(0.001)

        thread = threading.Thread(target=flow, daemon=True)
        thread.start()
        try:
            wait_until(lambda: sent["n"] >= 1500, 60.0, "1500 messages sent")
            at_signal = sent["n"]
            code, seconds = recorder.signal_and_wait(signum, timeout=30.0)
        finally:
            stop.set()
            thread.join(5.0)
    finally:
        recorder.stop()
    output = log.read_text()
    assert code == 0, output
    assert f"stopped by {signum.name}" in output, output
    logged_count = int(output.split("/leg_forces: ")[1].split(" messages")[0])
    store = typestore()
    with Reader(bag) as reader:
        values = [store.deserialize_cdr(data, connection.msgtype).data[0] for connection, _, data in reader.messages()]
    print(
        f"\nbag record {signum.name} while {at_signal} messages had been sent at ~1 kHz: exited {code} after "
        f"{seconds:.2f} s; {sent['n']} sent in all, {logged_count} received and {len(values)} in the bag"
    )
    assert len(values) == logged_count > 0
    # From the first one the recorder got (one sent before it had matched this node is lost on the
    # way, not by the recorder) to the last, none missing.
    assert values == [values[0] + k for k in range(len(values))], "the bag is not consecutive: a message went missing"
    assert len(values) >= at_signal * 0.9  # what came before the signal is in (most of it: delivery lags a little)
