"""The lockstep message pattern with no executor and no computation: the fastest a lockstep loop
of two rclpy processes can go on this machine. Prints figures, asserts nothing.

    .venv/bin/python bench/rcl_floor.py [--rounds 3000] [--domain 62]

One process publishes a PoseStamped and a TwistStamped of one stamp (the simulator's state); the
other answers with one Float64MultiArray (the controller's command) once it has both. Each side
takes its messages from a bare rcl wait set (rclpy's WaitSet and take_message, as the executor does
inside), so the round trip is DDS and the rclpy message conversion alone. bench_ros.py's
"transport floor" is the same exchange through rclpy's SingleThreadedExecutor.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def node_side(role: str, rounds: int) -> None:
    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.common import COMMAND_QOS, STATE_QOS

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
        taken = subscription.handle.take_message(subscription.msg_type, False)
        return None if taken is None else taken[0]

    ignore = lambda _message: None  # noqa: E731 (the executor never runs: messages are taken here)
    if role == "controller":
        publisher = node.create_publisher(Float64MultiArray, "floor/command", COMMAND_QOS)
        subscriptions = {"pose": node.create_subscription(PoseStamped, "floor/pose", ignore, STATE_QOS),
                         "twist": node.create_subscription(TwistStamped, "floor/twist", ignore, STATE_QOS)}
        wait, newest = waiter(list(subscriptions.values())), {"pose": -1, "twist": -2}
        deadline = time.monotonic() + 120.0
        while rclpy.ok() and time.monotonic() < deadline:
            wait()
            for kind, subscription in subscriptions.items():
                while (message := take(subscription)) is not None:
                    newest[kind] = message.header.stamp.nanosec
            if newest["pose"] == newest["twist"]:
                publisher.publish(Float64MultiArray(data=[float(newest["pose"])] * 6))
                newest["twist"] = -2
        return
    pose_publisher = node.create_publisher(PoseStamped, "floor/pose", STATE_QOS)
    twist_publisher = node.create_publisher(TwistStamped, "floor/twist", STATE_QOS)
    commands = node.create_subscription(Float64MultiArray, "floor/command", ignore, COMMAND_QOS)
    deadline = time.monotonic() + 60.0
    while not (pose_publisher.get_subscription_count() and twist_publisher.get_subscription_count()
               and node.count_publishers("floor/command")):  # fmt: skip
        if time.monotonic() > deadline:
            print("no controller side", flush=True)
            return
        time.sleep(0.05)
    time.sleep(0.5)  # discovery is not simultaneous on both sides
    wait, times = waiter([commands]), []
    for n in range(1, rounds + 1):
        pose, twist = PoseStamped(), TwistStamped()
        pose.header.stamp.nanosec = twist.header.stamp.nanosec = n
        pose_publisher.publish(pose)
        twist_publisher.publish(twist)
        answered = False
        while not answered:
            wait()
            while (message := take(commands)) is not None:
                answered = answered or int(message.data[0]) == n
        times.append(time.perf_counter())
    steps = np.diff(times)[100:]  # after a warm-up
    print(f"{np.median(steps):.9f} {np.percentile(steps, 90):.9f}", flush=True)


def measure(rounds: int, domain: int) -> tuple[float, float] | None:
    """(median, p90) round trip in seconds, or None when the exchange did not run."""
    log_dir = REPO / "out" / "rcl_floor"
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOG_DIR=str(log_dir / "ros_log"))  # fmt: skip
    script = str(Path(__file__).resolve())
    with open(log_dir / "controller.log", "w") as log:
        controller = subprocess.Popen([sys.executable, script, "--role", "controller"], env=env, stdout=log,
                                      stderr=subprocess.STDOUT)  # fmt: skip
    try:
        result = subprocess.run([sys.executable, script, "--role", "simulator", "--rounds", str(rounds)], env=env,
                                capture_output=True, text=True, timeout=120)  # fmt: skip
    finally:
        controller.terminate()
        controller.wait(10)
    try:
        median, p90 = (float(v) for v in result.stdout.split())
    except ValueError:
        return None
    return median, p90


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
        median, p90 = found
        print(f"run {attempt}: round trip median {median * 1e6:.0f} us, p90 {p90 * 1e6:.0f} us = at most "
              f"{1e-3 / median:.2f}x real time at a 1 ms control period, with no computation at all "
              f"(load {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
