"""What `ros2 topic`, `ros2 param` and `ros2 service` do that the README and msg_docs ask of a user,
for installations without the ros2 CLI (it is not on PyPI): the rclpy side of `stewart-ros topic`,
`param`, `service` and `diagnostics` (stewart_ros.apps.ros_cli parses their arguments).

Each function runs in a Session (stewart_ros.ros.session) of its own, prints what it finds on
stdout, and returns the process's exit code: 0 done, 1 it could not (nothing came in time, a call
failed), 2 bad input (ToolError: an unknown type, a field that does not fit). Names are resolved as
ros2 resolves them, from the root: ``platform/wrench`` is ``/platform/wrench``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable

import numpy as np
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.parameter import get_parameter_value, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from stewart_ros import contract
from stewart_ros.ros.message_yaml import (
    MessageFieldError,
    fill_message,
    load_values,
    message_class,
    message_to_data,
    to_yaml,
)
from stewart_ros.ros.session import Session, acknowledged
from stewart_ros.ros.topics import qos_profile

# s to wait, once a publisher sees its subscriptions, for them to match it too (as bag play
# --wait-for-subscribers does).
MATCH_SETTLE = 0.5


class ToolError(ValueError):
    """Bad input to a tool (exit code 2); the message says what is wrong."""


def _session() -> Session:
    # A hidden node (leading underscore, as ros2cli's): not one of the graph's nodes for `bag record -a`
    # and the like.
    return Session(f"_stewart_ros_cli_{os.getpid()}")


def _say(text: str) -> None:
    print(text, flush=True)


def full_type_name(type_name: str) -> str:
    """package/msg/Name of package/Name or package/msg/Name."""
    parts = type_name.strip("/").split("/")
    return "/".join([parts[0], "msg", parts[1]]) if len(parts) == 2 else "/".join(parts)


# -- topics --------------------------------------------------------------------------------------


def resolved_name(name: str) -> str:
    """A topic or service name resolved from the root, as the tools' node (at the root) resolves it."""
    return name if name.startswith("/") else "/" + name


def _contract_entry(topic: str) -> contract.Topic | None:
    """The contract's row of a topic name, if it is one of the contract's (in the root namespace)."""
    return next((entry for entry in contract.TOPICS if resolved_name(entry.name) == resolved_name(topic)), None)


def _topic_type(session: Session, topic: str, given: str | None, timeout: float) -> str:
    """The type of a topic: as given, or from the graph (waiting up to timeout s for a publisher:
    discovery takes a few seconds), or from the contract."""
    if given:
        return given
    node = session.node
    found: list[str] = []

    def known() -> bool:
        found[:] = [t for name, types in node.get_topic_names_and_types() if name == topic for t in types]
        return bool(found)

    if session.spin_until(known, timeout):
        return found[0]
    entry = _contract_entry(topic)
    if entry is not None:
        return entry.type
    raise ToolError(f"{topic}: no publisher seen within {timeout:g} s and not a topic of the contract; give its type")


def matching_qos(offers, depth: int) -> QoSProfile:
    """A subscription that every offer matches and that gets what they give: reliable if all offer
    reliable, transient local if all are (as ros2 topic echo and rosbag2 adapt); reliable volatile
    when nothing is offered yet."""
    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = bool(offers) and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _subscribe(session: Session, topic: str, type_name: str, callback, depth: int, raw: bool = False):
    node = session.node
    offers = [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]
    try:
        cls = message_class(type_name)
    except MessageFieldError as error:
        raise ToolError(str(error)) from None
    return node.create_subscription(cls, topic, callback, matching_qos(offers, depth), raw=raw)


def list_topics(show_types: bool, spin_time: float) -> int:
    """`ros2 topic list [-t]` without a daemon: the topics seen after spin_time s of discovery (as
    ros2's --spin-time: a node's endpoints are discovered one by one, seconds apart on a loaded
    machine, so an early list misses some)."""
    session = _session()
    try:
        session.spin_for(spin_time)
        seen = dict(session.node.get_topic_names_and_types())
        for name in sorted(seen):
            _say(f"{name} [{', '.join(seen[name])}]" if show_types else name)
        return 0
    finally:
        session.close()


def publish(
    topic: str, type_name: str, values_text: str, rate: float, times: int, wait_matching: int, qos: dict
) -> int:
    """`ros2 topic pub`: the message of ``values_text`` (YAML) at ``rate`` Hz, ``times`` times (0:
    until Ctrl-C), once ``wait_matching`` subscriptions have matched (and MATCH_SETTLE s more). With the contract's QoS for
    the contract's topics (what the nodes' subscriptions expect), else reliable, volatile, depth 10;
    ``qos`` overrides reliability and durability. A run of a given count ends when every
    subscriber has acknowledged it (reliable), so no message is lost by exiting."""
    from builtin_interfaces.msg import Time

    try:  # all checked before a node starts
        cls = message_class(type_name)
        values = load_values(values_text)
        fill_message(cls(), values, now=Time)
    except MessageFieldError as error:
        raise ToolError(str(error)) from None
    resolved, entry = resolved_name(topic), _contract_entry(topic)
    if entry is not None and entry.type != full_type_name(type_name):
        raise ToolError(f"{resolved}: the contract's type is {entry.type}, not {type_name}")
    session = _session()
    try:
        node = session.node
        time_now = lambda: node.get_clock().now().to_msg()  # noqa: E731
        profile = qos_profile(entry.qos) if entry is not None else QoSProfile(depth=10)
        if qos.get("reliability"):
            profile.reliability = (
                ReliabilityPolicy.RELIABLE if qos["reliability"] == "reliable" else ReliabilityPolicy.BEST_EFFORT
            )
        if qos.get("durability"):
            profile.durability = (
                DurabilityPolicy.TRANSIENT_LOCAL
                if qos["durability"] == "transient_local"
                else DurabilityPolicy.VOLATILE
            )
        publisher = node.create_publisher(cls, resolved, profile)
        if wait_matching:
            _say(f"waiting for {wait_matching} matching subscription(s) on {resolved} ...")
            while publisher.get_subscription_count() < wait_matching:
                session.spin_once(0.1)
            # This side sees the subscription before the subscription's side has matched this
            # publisher, and a volatile subscription drops what comes before that: a loaded machine
            # lost a whole stream of setpoints so (and acknowledged it). The bag player waits as long.
            session.spin_for(MATCH_SETTLE)
        count, next_due, period = 0, time.monotonic(), 1.0 / rate
        while times == 0 or count < times:
            left = next_due - time.monotonic()
            if left > 0:
                session.spin_once(min(left, 0.05))
                continue
            message = fill_message(cls(), values, now=time_now)  # `now` anew for each message
            publisher.publish(message)
            count += 1
            _say(
                f"publishing #{count}: {yaml.safe_dump(message_to_data(message), default_flow_style=True, width=math.inf).strip()}"
            )
            next_due += period
        if publisher.get_subscription_count() and not acknowledged(publisher, 5.0):
            print(f"{resolved}: a subscriber did not acknowledge within 5 s", file=sys.stderr)
            return 1
        return 0
    finally:
        session.close()


def echo(topic: str, type_name: str | None, once: bool, field: str | None, timeout: float) -> int:
    """`ros2 topic echo`: each message as YAML, then ``---``; ``once``: the first one only (exit 1
    when none came within timeout s)."""
    session = _session()
    try:
        resolved = resolved_name(topic)
        type_name = _topic_type(session, resolved, type_name, timeout if once else 5.0)
        received = []

        def show(message) -> None:
            data = message_to_data(message)
            if field:
                for part in field.split("."):
                    if not isinstance(data, dict) or part not in data:
                        raise ToolError(f"--field {field}: {type_name} has no field {part!r}")
                    data = data[part]
            sys.stdout.write(to_yaml(data) + "---\n")
            sys.stdout.flush()
            received.append(True)

        _subscribe(session, resolved, type_name, show, depth=100)
        if once:
            if not session.spin_until(lambda: received, timeout):
                print(f"{resolved}: no message within {timeout:g} s", file=sys.stderr)
                return 1
            return 0
        while True:
            session.spin_once(0.1)
    finally:
        session.close()


def rate(topic: str, type_name: str | None, window: int, duration: float | None) -> int:
    """`ros2 topic hz`: the rate of arrival (wall time), printed every second over the last
    ``window`` messages: mean rate, and min, max and standard deviation of the gaps. Ends after
    ``duration`` s (exit 1 if fewer than two messages came), or at Ctrl-C."""
    session = _session()
    try:
        resolved = resolved_name(topic)
        type_name = _topic_type(session, resolved, type_name, 5.0)
        arrivals: list[float] = []
        _subscribe(session, resolved, type_name, lambda _data: arrivals.append(time.monotonic()), depth=1000, raw=True)
        start = time.monotonic()
        next_report, reported, total = start + 1.0, 0, 0
        while duration is None or time.monotonic() - start < duration:
            session.spin_once(0.05)
            if time.monotonic() < next_report:
                continue
            next_report += 1.0
            total += len(arrivals) - reported
            del arrivals[: -window - 1]
            if len(arrivals) == reported or len(arrivals) < 2:
                _say("no new messages")
            else:
                gaps = np.diff(arrivals)
                _say(
                    f"average rate: {1.0 / gaps.mean():.3f}\n\tmin: {gaps.min():.3f}s max: {gaps.max():.3f}s "
                    f"std dev: {gaps.std():.5f}s window: {len(arrivals)}"
                )
            reported = len(arrivals)
        if total + len(arrivals) - reported < 2:
            print(f"{resolved}: fewer than two messages in {duration:g} s", file=sys.stderr)
            return 1
        return 0
    finally:
        session.close()


# -- services and parameters -------------------------------------------------------------------


def _node_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def _call(session: Session, service_type, name: str, request, timeout: float):
    """The response of one call, or None (said on stderr) when the service is not there or does not
    answer within timeout s."""
    client = session.node.create_client(service_type, name)
    if not session.spin_until(client.service_is_ready, timeout):
        print(f"{name}: no such service within {timeout:g} s (is the node running?)", file=sys.stderr)
        return None
    future = client.call_async(request)
    if not session.spin_until(future.done, timeout):
        print(f"{name}: no answer within {timeout:g} s", file=sys.stderr)
        return None
    return future.result()


def call_service(name: str, type_name: str, values_text: str, timeout: float) -> int:
    """`ros2 service call`: the request of ``values_text`` (YAML); prints the response as YAML."""
    try:
        service = message_class(type_name)
        if not hasattr(service, "Request"):
            raise MessageFieldError(f"{type_name} is not a service type (package/srv/Name)")
        request = fill_message(service.Request(), load_values(values_text))
    except MessageFieldError as error:
        raise ToolError(str(error)) from None
    session = _session()
    try:
        resolved = resolved_name(name)
        _say(f"requester: making request: {yaml.safe_dump(message_to_data(request), default_flow_style=True).strip()}")
        response = _call(session, service, resolved, request, timeout)
        if response is None:
            return 1
        sys.stdout.write("\nresponse:\n" + to_yaml(message_to_data(response)))
        return 0
    finally:
        session.close()


TYPE_WORDS = {
    ParameterType.PARAMETER_BOOL: "Boolean value is",
    ParameterType.PARAMETER_INTEGER: "Integer value is",
    ParameterType.PARAMETER_DOUBLE: "Double value is",
    ParameterType.PARAMETER_STRING: "String value is",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte values are",
    ParameterType.PARAMETER_BOOL_ARRAY: "Boolean values are",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer values are",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "Double values are",
    ParameterType.PARAMETER_STRING_ARRAY: "String values are",
}


def parameter_value(text: str) -> ParameterValue:
    """The value of ``text`` as `ros2 param set` reads it (YAML), but a list mixing integers and
    floats is a double array, and ``[]`` an empty double array (ros2 would make a string and a bool
    array of them, which the nodes' double-array parameters refuse)."""
    value = get_parameter_value(text)
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError:
        return value
    if isinstance(loaded, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in loaded):
        if value.type != ParameterType.PARAMETER_INTEGER_ARRAY or not loaded:
            return ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v) for v in loaded]
            )
    return value


def get_parameter(node_name: str, name: str, timeout: float) -> int:
    session = _session()
    try:
        response = _call(
            session,
            GetParameters,
            f"{_node_name(node_name)}/get_parameters",
            GetParameters.Request(names=[name]),
            timeout,
        )
        if response is None:
            return 1
        value = response.values[0] if response.values else ParameterValue()
        if value.type == ParameterType.PARAMETER_NOT_SET:
            print(f"{_node_name(node_name)}: parameter {name} not set", file=sys.stderr)
            return 1
        python = parameter_value_to_python(value)
        _say(f"{TYPE_WORDS[value.type]}: {python}")
        return 0
    finally:
        session.close()


def set_parameter(node_name: str, name: str, text: str, timeout: float) -> int:
    session = _session()
    try:
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=parameter_value(text))])
        response = _call(session, SetParameters, f"{_node_name(node_name)}/set_parameters", request, timeout)
        if response is None:
            return 1
        result = response.results[0]
        if result.successful:
            _say("Set parameter successful")
            return 0
        _say(f"Setting parameter failed: {result.reason}")
        return 1
    finally:
        session.close()


def list_parameters(node_name: str, timeout: float) -> int:
    session = _session()
    try:
        response = _call(
            session, ListParameters, f"{_node_name(node_name)}/list_parameters", ListParameters.Request(), timeout
        )
        if response is None:
            return 1
        for name in sorted(response.result.names):
            _say(f"  {name}")
        return 0
    finally:
        session.close()


# -- diagnostics ----------------------------------------------------------------------------------

LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def _status_text(status) -> str:
    level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
    lines = [f"{status.name} [{LEVEL_NAMES.get(level, level)}] {status.message}"]
    lines += [f"    {kv.key}: {kv.value}" for kv in status.values]
    return "\n".join(lines)


def diagnostics(once: bool, timeout: float, keys: list[str] | None = None, say: Callable[[str], None] = _say) -> int:
    """The nodes' /diagnostics, one block per status (level, message, key: value). ``once``: the
    newest status of each node that publishes /diagnostics, once all have reported (or after
    timeout s; exit 1 if none has); else every status as it comes, until Ctrl-C. ``keys``: only the
    values whose key contains one of these."""
    from diagnostic_msgs.msg import DiagnosticArray

    session = _session()
    try:
        node = session.node
        newest: dict[tuple[str, str], object] = {}

        def take(array) -> None:
            for status in array.status:
                if keys:
                    status.values = [kv for kv in status.values if any(k in kv.key for k in keys)]
                if once:
                    newest[(status.hardware_id, status.name)] = status
                else:
                    say(_status_text(status) + "\n")

        node.create_subscription(DiagnosticArray, "/diagnostics", take, QoSProfile(depth=100))
        if not once:
            while True:
                session.spin_once(0.1)

        def everyone_reported() -> bool:
            publishers = {
                f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                for i in node.get_publishers_info_by_topic("/diagnostics")
            }
            return bool(newest) and publishers <= {hardware_id for hardware_id, _ in newest}

        session.spin_until(everyone_reported, timeout)
        if not newest:
            print(f"/diagnostics: no status within {timeout:g} s (is a node running?)", file=sys.stderr)
            return 1
        for key in sorted(newest):
            say(_status_text(newest[key]) + "\n")
        return 0
    finally:
        session.close()
