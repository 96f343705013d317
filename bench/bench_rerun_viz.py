"""CPU cost of rerun_viz: a recorded bag's messages fed to the node's subscription callbacks in this
process, as fast as they go (no DDS, no executor), saving to a temporary .rrd. Prints CPU seconds
(all threads of the process, Rerun's encoder and writer included, up to the final flush; the
decoding of the messages of subscriptions that are not raw, which the executor would do, included)
per second of simulated time. The machines here are shared (2 cores): the load average is printed
too, and runs of the same build differ by tens of per cent on a loaded machine.

    .venv/bin/python bench/bench_rerun_viz.py BAG [--max-rate 200] [--batch 10] [--repeats 3]

BAG is a rosbag2 directory such as the demo's ``section4_bag``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from stewart_ros.bags.store import Bag, read_bag
from stewart_ros.ros.bag_common import message_class
from stewart_ros.ros.rerun_viz_node import PARAMETERS, RerunVizNode


def feed(bag: Bag, max_rate: float, batch: int | None, rrd: Path) -> tuple[float, float, float, float, int]:
    """(CPU s of the process, of its main thread, of the main thread in batch flushes, simulated s,
    states logged) of one pass of the bag through a new rerun_viz."""
    overrides = [
        Parameter("output", value="save"),
        Parameter("rrd_path", value=str(rrd)),
        Parameter("max_rate", value=float(max_rate)),
    ]
    if batch is not None:
        overrides.append(Parameter("batch", value=int(batch)))
    node = RerunVizNode(parameter_overrides=overrides)
    try:
        by_topic = {sub.topic_name: sub for sub in node.subscriptions}
        # (callback, CDR bytes, the message class to decode them with first or None for a raw subscription)
        calls = [
            (by_topic[topic].callback, data, None if by_topic[topic].raw else message_class(bag.topics[topic].msgtype))
            for topic, _, data in bag.messages
            if topic in by_topic
        ]
        in_flush = [0.0]
        if hasattr(node, "batch"):
            flush = node.batch.flush

            def timed_flush() -> None:
                start = time.thread_time()
                flush()
                in_flush[0] += time.thread_time() - start

            node.batch.flush = timed_flush
        start, main_start = time.process_time(), time.thread_time()
        for callback, data, cls in calls:
            # What the executor does for a subscription that is not raw: decode, then call back.
            callback(data if cls is None else deserialize_message(data, cls), {})
        node.stop()
        cpu, main = time.process_time() - start, time.thread_time() - main_start
        logged = node.counts["states_logged"]
    finally:
        node.destroy_node()
    stamps = [t for topic, t, _ in bag.messages if topic in by_topic]
    return cpu, main, in_flush[0], (max(stamps) - min(stamps)) * 1e-9, logged


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--max-rate", type=float, default=200.0, help="Hz of simulation time")
    parser.add_argument("--batch", type=int, default=None, help="states per flush (if the node has the parameter)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.batch is not None and "batch" not in {p.name for p in PARAMETERS}:
        parser.error("this rerun_viz has no batch parameter")
    bag = read_bag(args.bag)
    rclpy.init(args=[])
    try:
        with tempfile.TemporaryDirectory() as folder:
            results = [feed(bag, args.max_rate, args.batch, Path(folder) / f"run{k}.rrd") for k in range(args.repeats)]
    finally:
        rclpy.shutdown()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"bag {args.bag}: max_rate {args.max_rate:g} Hz, batch {args.batch}, load average {load}")
    for cpu, main, in_flush, simulated, logged in results:
        print(
            f"  {cpu:6.3f} s CPU for {simulated:.3f} s simulated ({logged} states logged): "
            f"{cpu / simulated:.3f} CPU s per simulated s; main thread {main:.3f} s, of it {in_flush:.3f} s "
            "in batch flushes"
        )
    best = min(cpu / simulated for cpu, _, _, simulated, _ in results)
    print(f"best: {best:.3f} CPU s per simulated s")


if __name__ == "__main__":
    main()
