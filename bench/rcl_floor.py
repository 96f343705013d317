"""The lockstep message pattern with no executor and no computation: the fastest a lockstep loop
of two rclpy processes can go on this machine. Prints figures, asserts nothing.

    .venv/bin/python bench/rcl_floor.py [--rounds 3000] [--domain 62]

One process publishes a nav_msgs/Odometry (the simulator's state); the other answers with one
Float64MultiArray (the controller's command): the two-node loop's own message pattern. Each side
takes its messages from a bare rcl wait set (rclpy's WaitSet and take_message, as the executor does
inside), so the round trip is DDS and the rclpy message conversion alone. bench_ros.py's
"transport floor" is the same exchange through rclpy's SingleThreadedExecutor.
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
WARM_UP = 100  # round trips left out of the figures


def node_side(role: str, rounds: int) -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.topics import COMMAND_QOS, STATE_QOS

    rclpy.init()
    node = rclpy.create_node(f"rcl_floor_{role}")

    def waiter(subscriptions):
        wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, node.context.handle)

        def wait() -> None:
            wait_set.clear_entities()
            for subscription in subscriptions:
                wait_set.add_subscription(subscription.handle)
            wait_set.wait(1_000_000_000)

        return wait

    def take(subscription):
        """The serialized message (raw, as the nodes take theirs), or None."""
        taken = subscription.handle.take_message(subscription.msg_type, True)
        return None if taken is None else taken[0]

    ignore = lambda _message: None  # noqa: E731 (the executor never runs: messages are taken here)
    if role == "controller":
        publisher = node.create_publisher(Float64MultiArray, "floor/command", COMMAND_QOS)
        state = node.create_subscription(Odometry, "floor/odom", ignore, STATE_QOS)
        wait = waiter([state])
        deadline = time.monotonic() + 120.0
        answered, cpu_start = 0, None
        while rclpy.ok() and time.monotonic() < deadline:
            wait()
            newest = None
            while (message := take(state)) is not None:
                newest = struct.unpack_from("<I", message, 8)[0]  # header.stamp.nanosec
            if newest is not None:
                publisher.publish(b"\x00\x01\x00\x00" + struct.pack("<III4x6d", 0, 0, 6, *([float(newest)] * 6)))
                answered += 1
                if newest == WARM_UP + 1:
                    cpu_start = time.process_time()
                if newest == rounds and cpu_start is not None:
                    print(f"cpu {(time.process_time() - cpu_start) / (rounds - WARM_UP - 1):.9f}", flush=True)
        return
    state_publisher = node.create_publisher(Odometry, "floor/odom", STATE_QOS)
    commands = node.create_subscription(Float64MultiArray, "floor/command", ignore, COMMAND_QOS)
    deadline = time.monotonic() + 60.0
    while not (state_publisher.get_subscription_count() and node.count_publishers("floor/command")):
        if time.monotonic() > deadline:
            print("no controller side", flush=True)
            return
        time.sleep(0.05)
    time.sleep(0.5)  # discovery is not simultaneous on both sides
    wait, times = waiter([commands]), []
    cpu_start = 0.0
    for n in range(1, rounds + 1):
        if n == WARM_UP + 2:
            cpu_start = time.process_time()
        odometry = Odometry()
        odometry.header.stamp.nanosec = n
        state_publisher.publish(odometry)
        answered = False
        while not answered:
            wait()
            while (message := take(commands)) is not None:
                answered = answered or int(struct.unpack_from("<d", message, 20)[0]) == n
        times.append(time.perf_counter())
    cpu = (time.process_time() - cpu_start) / (rounds - WARM_UP - 1)
    steps = np.diff(times)[WARM_UP:]
    print(f"{np.median(steps):.9f} {np.percentile(steps, 90):.9f} {cpu:.9f}", flush=True)


def measure(rounds: int, domain: int) -> tuple[float, float, float] | None:
    """(median, p90) round trip in seconds and the CPU seconds per round trip of both processes
    together (after the warm-up), or None when the exchange did not run."""
    log_dir = REPO / "out" / "rcl_floor"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(log_dir / "ros_log"),
    )
    script = str(Path(__file__).resolve())
    with open(log_dir / "controller.log", "w") as log:
        controller = subprocess.Popen(
            [sys.executable, script, "--role", "controller", "--rounds", str(rounds)],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        result = subprocess.run(
            [sys.executable, script, "--role", "simulator", "--rounds", str(rounds)],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        controller.terminate()
        controller.wait(10)
    try:
        median, p90, cpu = (float(v) for v in result.stdout.split())
        (controller_cpu,) = [
            float(line.split()[1])
            for line in (log_dir / "controller.log").read_text().splitlines()
            if line.startswith("cpu ")
        ]
    except ValueError:
        return None
    return median, p90, cpu + controller_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3000)
    parser.add_argument("--domain", type=int, default=62, help="ROS_DOMAIN_ID")
    parser.add_argument("--role", choices=("simulator", "controller"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        node_side(args.role, args.rounds)
        return
    for attempt in (1, 2):
        found = measure(args.rounds, args.domain)
        if found is None:
            print(f"run {attempt}: the exchange did not run (logs in out/rcl_floor/)")
            continue
        median, p90, cpu = found
        print(
            f"run {attempt}: round trip median {median * 1e6:.0f} us, p90 {p90 * 1e6:.0f} us = at most "
            f"{1e-3 / median:.2f}x real time at a 1 ms control period, with no computation at all; "
            f"CPU per round trip, both processes: {cpu * 1e6:.0f} us (load {os.getloadavg()[0]:.2f})"
        )


if __name__ == "__main__":
    main()
