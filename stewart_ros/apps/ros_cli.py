"""``stewart-ros topic | param | service | diagnostics``: what the README and msg_docs ask a user to do
with `ros2 topic`, `ros2 param` and `ros2 service`, for installations without the ros2 CLI (it is
not on PyPI). The same arguments as ros2's where ros2 has them; stewart_ros.ros.graph_tools runs them.

    stewart-ros topic list [-t]
    stewart-ros topic pub TOPIC TYPE [VALUES] [-r HZ] [-1 | -t N] [-w N] [--qos-reliability R] [--qos-durability D]
    stewart-ros topic echo TOPIC [TYPE] [--once] [--field F] [--timeout S]
    stewart-ros topic hz TOPIC [--window N] [--duration S]
    stewart-ros param get NODE NAME | param set NODE NAME VALUE | param list NODE
    stewart-ros service call SERVICE TYPE [VALUES]
    stewart-ros diagnostics [--once] [--keys K ...]

Exit codes: 0 success (also Ctrl-C, which ends echo, hz and an endless pub), 2 bad input (an unknown
type, values that do not fit the message), 1 other failure (nothing came in time, a refused call).
"""

from __future__ import annotations

import argparse
import signal
import sys


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {text}")
    return value


def _tool(function):
    """Run a tool: a ToolError is bad input (2); Ctrl-C or SIGTERM ends it normally (0)."""

    def run(args) -> int:
        from stewart_ros.ros.graph_tools import ToolError

        previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM as Ctrl-C: a clean end
        try:
            return function(args)
        except ToolError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            return 0
        finally:
            signal.signal(signal.SIGTERM, previous)

    return run


def _list(args) -> int:
    from stewart_ros.ros.graph_tools import list_topics

    return list_topics(args.show_types, args.spin_time)


def _pub(args) -> int:
    from stewart_ros.ros.graph_tools import publish

    times = 1 if args.once else args.times
    wait = args.wait_matching_subscriptions
    if wait is None:  # as ros2 topic pub: wait for a subscriber when a count is given
        wait = 1 if times else 0
    return publish(
        args.topic,
        args.type,
        args.values,
        args.rate,
        times,
        wait,
        {"reliability": args.qos_reliability, "durability": args.qos_durability},
    )


def _echo(args) -> int:
    from stewart_ros.ros.graph_tools import echo

    return echo(args.topic, args.type, args.once, args.field, args.timeout)


def _hz(args) -> int:
    from stewart_ros.ros.graph_tools import rate

    return rate(args.topic, None, args.window, args.duration)


def _param(args) -> int:
    from stewart_ros.ros import graph_tools

    if args.param_command == "get":
        return graph_tools.get_parameter(args.node, args.name, args.timeout)
    if args.param_command == "set":
        return graph_tools.set_parameter(args.node, args.name, args.value, args.timeout)
    return graph_tools.list_parameters(args.node, args.timeout)


def _call(args) -> int:
    from stewart_ros.ros.graph_tools import call_service

    return call_service(args.service, args.type, args.values, args.timeout)


def _diagnostics(args) -> int:
    from stewart_ros.ros.graph_tools import diagnostics

    return diagnostics(args.once, args.timeout, args.keys)


COMMANDS = ("topic", "param", "service", "diagnostics")


def main(argv: list[str] | None = None) -> int:
    """``stewart-ros COMMAND ...`` for these commands alone: stewart_ros.apps.cli.main hands them here, so
    that they start without the model's imports."""
    parser = argparse.ArgumentParser(prog="stewart-ros")
    add_ros_commands(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = parser.parse_args(argv)
    return args.run(args)


WITHOUT_ROS2 = "for installations without the ros2 CLI (it is not on PyPI); with it, `ros2 {}` does the same"


def add_ros_commands(commands) -> None:
    """Register ``topic``, ``param``, ``service`` and ``diagnostics`` on the stewart-ros subparsers."""
    timeout = dict(
        type=_positive, default=10.0, metavar="S", help="s to wait for the node or service (default: %(default)s)"
    )

    topic = commands.add_parser(
        "topic",
        help="publish, echo, measure the rate of and list topics (as ros2 topic)",
        description="The topic verbs of ros2topic that the README and msg_docs use, "
        + WITHOUT_ROS2.format("topic")
        + ".",
    )
    verbs = topic.add_subparsers(dest="topic_command", required=True, metavar="VERB")

    listing = verbs.add_parser(
        "list",
        help="the topics seen",
        description="Print the topics seen in the graph after --spin-time s of discovery.",
    )
    listing.add_argument("-t", "--show-types", action="store_true", help="with their types")
    listing.add_argument(
        "--spin-time",
        type=_positive,
        default=2.0,
        metavar="S",
        help="s of discovery before listing (default: %(default)s; more on a loaded machine)",
    )
    listing.set_defaults(run=_tool(_list))

    pub = verbs.add_parser(
        "pub",
        help="publish a message given as YAML",
        description="Publish a message whose fields are given as YAML, as ros2 topic pub: "
        "'{header: {frame_id: base}, wrench: {force: {x: 5.0}}}'. A topic of the contract gets the "
        "contract's QoS (msg_docs/README.md), any other reliable volatile depth 10. 'now' for a "
        "stamp and 'auto' for a header take the current time. With a count (-1, -t) it waits for "
        "a subscriber first and ends when the subscribers have acknowledged every message.",
    )
    pub.add_argument("topic", metavar="TOPIC", help="e.g. platform/wrench")
    pub.add_argument("type", metavar="TYPE", help="e.g. geometry_msgs/msg/WrenchStamped")
    pub.add_argument("values", nargs="?", default="{}", metavar="VALUES", help="YAML of the fields (default: {})")
    pub.add_argument("-r", "--rate", type=_positive, default=1.0, metavar="HZ", help="Hz (default: %(default)s)")
    count = pub.add_mutually_exclusive_group()
    count.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    count.add_argument("-t", "--times", type=_count, default=0, metavar="N", help="publish N messages and exit")
    pub.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=_count,
        default=None,
        metavar="N",
        help="wait for N matching subscriptions first (default: 1 with -1 or -t, else 0)",
    )
    pub.add_argument("--qos-reliability", choices=("reliable", "best_effort"), help="instead of the contract's")
    pub.add_argument("--qos-durability", choices=("volatile", "transient_local"), help="instead of the contract's")
    pub.set_defaults(run=_tool(_pub))

    echo = verbs.add_parser(
        "echo",
        help="print a topic's messages as YAML",
        description="Print each message of a topic as YAML, then '---', as ros2 topic echo. The "
        "type comes from the graph when not given; the QoS matches the publishers'.",
    )
    echo.add_argument("topic", metavar="TOPIC")
    echo.add_argument("type", nargs="?", metavar="TYPE", help="the message type (default: the publishers')")
    echo.add_argument("--once", action="store_true", help="print the first message and exit")
    echo.add_argument("--field", metavar="F", help="only this field, e.g. pose.position")
    echo.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="with --once: exit 1 when no message came within S s (default: %(default)s)",
    )
    echo.set_defaults(run=_tool(_echo))

    hz = verbs.add_parser(
        "hz",
        help="a topic's rate",
        description="Print every second the rate at which a topic's messages arrive (wall time) "
        "over the last WINDOW messages, with the min, max and standard deviation of the gaps, as "
        "ros2 topic hz.",
    )
    hz.add_argument("topic", metavar="TOPIC")
    hz.add_argument("-w", "--window", type=int, default=10000, metavar="N", help="messages (default: %(default)s)")
    hz.add_argument(
        "--duration",
        type=_positive,
        default=None,
        metavar="S",
        help="end after S s (exit 1 if fewer than two messages came; default: at Ctrl-C)",
    )
    hz.set_defaults(run=_tool(_hz))

    param = commands.add_parser(
        "param",
        help="get, set and list a node's parameters (as ros2 param)",
        description="A running node's parameters, " + WITHOUT_ROS2.format("param") + ". "
        "The value of set is YAML, as for ros2 param set.",
    )
    param_verbs = param.add_subparsers(dest="param_command", required=True, metavar="VERB")
    for name, text in (
        ("get", "print a parameter's value"),
        ("set", "set a parameter (exit 1 if the node refuses)"),
        ("list", "the node's parameter names"),
    ):
        verb = param_verbs.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
        verb.add_argument("node", metavar="NODE", help="e.g. simulator or /stewart/simulator")
        if name != "list":
            verb.add_argument("name", metavar="NAME", help="e.g. kp")
        if name == "set":
            verb.add_argument("value", metavar="VALUE", help="YAML, e.g. 400.0 or '[0.5, 0, 0, 0.01]'")
        verb.add_argument("--timeout", **timeout)
        verb.set_defaults(run=_tool(_param))

    service = commands.add_parser(
        "service",
        help="call a service (as ros2 service call)",
        description="Call a service, " + WITHOUT_ROS2.format("service") + ".",
    )
    service_verbs = service.add_subparsers(dest="service_command", required=True, metavar="VERB")
    call = service_verbs.add_parser(
        "call",
        help="call a service with a request given as YAML",
        description="Call a service once and print its response as YAML: "
        "stewart-ros service call /simulator/reset std_srvs/srv/Trigger.",
    )
    call.add_argument("service", metavar="SERVICE", help="e.g. /simulator/reset")
    call.add_argument("type", metavar="TYPE", help="e.g. std_srvs/srv/Trigger")
    call.add_argument("values", nargs="?", default="{}", metavar="VALUES", help="YAML of the request (default: {})")
    call.add_argument("--timeout", **timeout)
    call.set_defaults(run=_tool(_call))

    diagnostics = commands.add_parser(
        "diagnostics",
        help="the nodes' /diagnostics: each node's level, message and values",
        description="Print the status each node publishes on /diagnostics (msg_docs/README.md lists the values), as "
        "it comes; with --once the newest of every node, once all have reported. What a controller's author "
        "watches to see that a loop keeps up: the simulator's real_time_factor, stale_commands and "
        "commands_received, the controller's commands_published and its level.",
    )
    diagnostics.add_argument("--once", action="store_true", help="the newest status of each node, then exit")
    diagnostics.add_argument(
        "--timeout",
        type=_positive,
        default=5.0,
        metavar="S",
        help="with --once: s to wait for every node (default: %(default)s)",
    )
    diagnostics.add_argument("--keys", nargs="+", metavar="K", help="only the values whose key contains K")
    diagnostics.set_defaults(run=_tool(_diagnostics))
