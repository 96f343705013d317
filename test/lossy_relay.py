"""The shim of a lossy link, as a process of its own (python test/lossy_relay.py SEED): forwards the
serialized commands on controller/leg_forces to leg_forces after a delay, or drops each with a
probability. Its own process, so the observer in the test process cannot stall the forwarding.

stdin, one line each: "set DROP DELAY_S" (answers "ok"), "counts" (answers a JSON line
{"received", "dropped", "forwarded"}), "quit"."""

from __future__ import annotations

import json
import random
import sys
import threading
import time
from collections import deque

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

from ros_helpers import COMMANDS  # the contract's leg_forces QoS (this script's folder is on sys.path)


def main() -> None:
    rng = random.Random(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
    settings = {"drop": 0.0, "delay": 0.0}
    counts = {"received": 0, "dropped": 0, "forwarded": 0}
    queue: deque = deque()
    condition = threading.Condition()
    stop = threading.Event()
    rclpy.init()
    node = rclpy.create_node("lossy_relay")
    publisher = node.create_publisher(Float64MultiArray, "leg_forces", COMMANDS)

    def on_command(data: bytes) -> None:
        counts["received"] += 1
        if rng.random() < settings["drop"]:
            counts["dropped"] += 1
            return
        with condition:
            queue.append((time.monotonic() + settings["delay"], data))
            condition.notify()

    def forward() -> None:
        while not stop.is_set():
            with condition:
                if not queue:
                    condition.wait(0.05)
                    continue
                due, data = queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    condition.wait(wait)
                    continue
                queue.popleft()
            publisher.publish(data)
            counts["forwarded"] += 1

    node.create_subscription(Float64MultiArray, "controller/leg_forces", on_command, COMMANDS, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=lambda: executor.spin(), daemon=True)
    forwarder = threading.Thread(target=forward, daemon=True)
    spinner.start(), forwarder.start()
    print("ready", flush=True)
    for line in sys.stdin:
        words = line.split()
        if not words or words[0] == "quit":
            break
        if words[0] == "set":
            settings["drop"], settings["delay"] = float(words[1]), float(words[2])
            print("ok", flush=True)
        elif words[0] == "counts":
            print(json.dumps(counts), flush=True)
    stop.set()
    forwarder.join(5.0)
    executor.shutdown(timeout_sec=2.0)
    spinner.join(5.0)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
