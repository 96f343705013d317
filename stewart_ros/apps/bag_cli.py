"""``stewart-ros bag``: record, play, convert and report ROS 2 bags of a run (see stewart_ros.bags;
the recorder and the player are stewart_ros.ros.bag_recorder and bag_player).

    stewart-ros bag record [-o DIR] [-a | TOPIC...] [--use-sim-time] [--ros-args ...]
    stewart-ros bag play BAG [--clock [HZ]] [-r R] [--start-offset S] [-l] [--topics T ...]
                             [--delay S] [--wait-for-subscribers S] [--ros-args ...]
    stewart-ros bag info BAG
    stewart-ros bag to-rrd BAG OUT.rrd [--params PLATFORM.yaml]
    stewart-ros bag report BAG [-o DIR]

Exit codes: 0 success, 2 bad input (the message names the bag, file or topic), 1 other failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _error(message: str, code: int) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


def _guarded(command):
    """Run a command; a BagError/PlatformError is bad input (2), a BagFailure or an OSError a
    failure (1)."""

    def run(args) -> int:
        from stewart_ros.bags.store import BagError, BagFailure
        from stewart_ros.model.platform import PlatformError

        try:
            return command(args)
        except BagFailure as error:
            return _error(str(error), 1)
        except (BagError, PlatformError) as error:
            return _error(str(error), 2)
        except OSError as error:
            return _error(f"{error.filename or ''}: {error.strerror or error}", 1)

    return run


def command_record(args) -> int:
    from stewart_ros.ros import bag_recorder

    return bag_recorder.record(
        args.output or bag_recorder.default_bag_name(),
        args.topics,
        use_sim_time=args.use_sim_time,
        ros_args=args.ros_args or (),
        every_topic=args.all,
    )


def command_play(args) -> int:
    from stewart_ros.ros.bag_player import play

    return play(
        args.bag,
        rate=args.rate,
        loop=args.loop,
        clock_hz=args.clock,
        topics=args.topics,
        delay=args.delay,
        wait_for_subscribers=args.wait_for_subscribers,
        start_offset=args.start_offset,
        ros_args=args.ros_args or (),
    )


def command_info(args) -> int:
    from stewart_ros.bags.store import info

    print(info(args.bag))
    return 0


def command_to_rrd(args) -> int:
    from stewart_ros.apps.progress import Progress
    from stewart_ros.bags.rrd import to_rrd
    from stewart_ros.model.platform import default_platform_path, load_platform

    platform = load_platform(args.params or default_platform_path())
    print(to_rrd(args.bag, args.output, platform, say=Progress()))
    return 0


def command_report(args) -> int:
    from stewart_ros.bags.reporting import report

    out = Path(args.output) if args.output else Path(str(Path(args.bag)).rstrip("/") + "_report")
    text, written = report(args.bag, out)
    print(text)
    print(f"\nwrote {len(written)} plot(s) to {out}/:")
    for path in written:
        print(f"  {path.name}")
    return 0


def add_bag_commands(commands) -> None:
    """Register ``bag`` (with record, play, info, to-rrd, report) on the stewart-ros subparsers."""
    bag = commands.add_parser(
        "bag",
        help="record, play, convert and report ROS 2 bags of a run",
        description="ROS 2 bags (rosbag2 format, MCAP storage, Jazzy messages) of "
        "the topics of msg_docs/README.md, without rosbag2: record, play back, "
        "convert to a Rerun recording, report the tracking errors.",
    )
    verbs = bag.add_subparsers(dest="bag_command", required=True, metavar="VERB")
    ros_args = dict(
        nargs=argparse.REMAINDER,
        dest="ros_args",
        metavar="...",
        help="ROS arguments for the node (e.g. -r __ns:=/stewart), to the end of the line",
    )

    record = verbs.add_parser(
        "record",
        help="record topics into a new bag until Ctrl-C/SIGTERM",
        description="Subscribe to the topics (serialized, with QoS matching the "
        "publishers) and write every message to a new bag directory, stamped with its "
        "receive time. SIGINT or SIGTERM stops it: every received message is written "
        "and the bag is closed.",
    )
    record.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="the new bag directory, which must not exist (default: rosbag2_YYYY_MM_DD-HH_MM_SS)",
    )
    record.add_argument(
        "topics",
        nargs="*",
        metavar="TOPIC",
        help="topics to record (default: the contract's topics but platform/odom, ground_truth/platform/odom and the viewers' "
        "robot_description, description/joint_states and platform/markers); names outside the "
        "contract are recorded once a publisher appears",
    )
    record.add_argument(
        "-a",
        "--all",
        action="store_true",
        help="record every topic that has a publisher, also those that appear later (not hidden ones)",
    )
    record.add_argument(
        "--use-sim-time",
        action="store_true",
        help="stamp messages with the simulation clock (/clock) instead of the system clock",
    )
    record.add_argument("--ros-args", **ros_args)
    record.set_defaults(run=_guarded(command_record))

    play = verbs.add_parser(
        "play",
        help="publish a bag's messages with the recorded timing",
        description="Publish the recorded messages (the recorded bytes) with the recorded "
        "timing and QoS. Ctrl-C stops it.",
    )
    play.add_argument("bag", metavar="BAG", help="bag directory")
    play.add_argument(
        "--clock",
        type=float,
        nargs="?",
        const=40.0,
        default=None,
        metavar="HZ",
        help="publish /clock from the bag time at HZ (default 40, as rosbag2) and before each message",
    )
    play.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor (default: %(default)s)")
    play.add_argument(
        "--start-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="start S seconds of bag time after the bag's first message (default: %(default)s)",
    )
    play.add_argument("-l", "--loop", action="store_true", help="play again and again (the time jumps back)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    play.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    play.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds until every topic has a subscriber (then 0.5 s more, for it to match too)",
    )
    play.add_argument("--ros-args", **ros_args)
    play.set_defaults(run=_guarded(command_play))

    info = verbs.add_parser(
        "info",
        help="print a bag's duration, message counts, types and QoS",
        description="Print what `ros2 bag info` prints of a bag (files, size, duration, "
        "start and end, per topic its type, message count and serialization format) and "
        "each topic's offered QoS, from the bag's metadata.",
    )
    info.add_argument("bag", metavar="BAG", help="bag directory")
    info.set_defaults(run=_guarded(command_info))

    to_rrd = verbs.add_parser(
        "to-rrd",
        help="convert a bag to a Rerun recording (.rrd)",
        description="Read the bag (no ROS needed) and write a Rerun recording: the "
        "platform, its legs coloured by force, the desired pose and time series, on the "
        "sim_time timeline of the message stamps.",
    )
    to_rrd.add_argument("bag", metavar="BAG", help="bag directory")
    to_rrd.add_argument("output", metavar="OUT.rrd", help="Rerun recording to write")
    to_rrd.add_argument("--params", metavar="PLATFORM.yaml", help="platform file (default: the paper's platform)")
    to_rrd.set_defaults(run=_guarded(command_to_rrd))

    report = verbs.add_parser(
        "report",
        help="tracking-error table and plots of a recorded run",
        description="Print the tracking error (platform/pose vs platform/desired_pose, "
        "matched by stamp) and the leg force ranges, and write PNG plots.",
    )
    report.add_argument("bag", metavar="BAG", help="bag directory")
    report.add_argument("-o", "--output", metavar="DIR", help="folder for the plots (default: BAG_report)")
    report.set_defaults(run=_guarded(command_report))
