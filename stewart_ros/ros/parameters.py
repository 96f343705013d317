"""A node's parameters from its interface (stewart_ros.node_parameters.NodeInterface): declared typed
with full descriptors, read into the node's typed, frozen parameters object, validated at start-up
and at run time the same way (a valid run-time change makes a new object, swapped in whole), and the
``--help`` text made from the same table."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from stewart_ros import contract
from stewart_ros.model.platform import (
    Platform,
    PlatformError,
    default_platform_path,
    load_platform,
    payload_from_values,
)
from stewart_ros.node_parameters import (
    BY_NODE,
    PLATFORM_PARAMETERS,
    ConfigError,
    NodeInterface,
    NodeParameters,
    Param,
    check_parameter,
    constraints,
)

__all__ = [
    "PLATFORM_PARAMETERS",
    "ConfigError",
    "Param",
    "check_parameter",
    "constraints",
    "declare_parameters",
    "help_text",
    "load_platform_parameter",
    "watch_parameters",
    "with_payload",
    "describe_payload",
]


INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def parameter_type(p: Param) -> Parameter.Type:
    if isinstance(p.default, list):
        return Parameter.Type.DOUBLE_ARRAY  # the only array_type (see Param)
    return Parameter.Type.from_parameter_value(p.default)


def value_range(p: Param) -> dict:
    """The descriptor's floating_point_range or integer_range. ROS ranges are inclusive: an exclusive
    minimum is the from_value of a double's range (the exclusion said in additional_constraints and
    enforced by check_parameter), minimum + 1 of an integer's. No bound above: to_value inf (rclpy
    compares with < and isclose, which inf passes) or the int64 maximum. Step 0: any value."""
    if (
        isinstance(p.default, bool)
        or not isinstance(p.default, (int, float))
        or (p.minimum, p.at_least, p.maximum) == (None, None, None)
    ):
        return {}
    if isinstance(p.default, float):
        low = max((b for b in (p.minimum, p.at_least) if b is not None), default=-math.inf)
        high = math.inf if p.maximum is None else p.maximum
        return {"floating_point_range": [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]}
    exclusive = None if p.minimum is None else p.minimum + 1
    low = max((b for b in (exclusive, p.at_least) if b is not None), default=INT64_MIN)
    high = INT64_MAX if p.maximum is None else p.maximum
    return {"integer_range": [IntegerRange(from_value=int(low), to_value=int(high), step=0)]}


def parameter_descriptor(p: Param) -> ParameterDescriptor:
    """The full descriptor: typed (rclpy enforces the type), ranged, and read_only unless live."""
    return ParameterDescriptor(
        name=p.name,
        type=parameter_type(p).value,
        description=p.description,
        additional_constraints=constraints(p),
        read_only=not p.live,
        **value_range(p),
    )


def declare_parameters(node: Node, interface: NodeInterface) -> NodeParameters:
    """Declare every parameter of the node's interface, typed and read-only unless live, and return
    their values, checked, as the interface's parameters object."""
    values = {}
    for p in interface.parameters:
        # Declared untyped first, to take the value --ros-args or a parameter file gives as it comes:
        # check_parameter converts what is sensible (`kp: 2500`, an integer, for a double) and names what
        # is not, where typed rclpy would refuse either with a traceback.
        untyped = ParameterDescriptor(dynamic_typing=True)
        given = node.declare_parameter(p.name, None if p.default == [] else p.default, untyped).value
        values[p.name] = check_parameter(p, given)
        # Then typed, holding the converted value. A typed empty array cannot be declared directly:
        # rclpy reads [] as a byte array.
        converted = Parameter(p.name, parameter_type(p), _plain(values[p.name])).get_parameter_value()
        node.set_descriptor(p.name, parameter_descriptor(p), converted)
    types = {p.name: parameter_type(p) for p in interface.parameters}
    # One pre-set callback per node: rclpy concatenates what several return.
    node.add_pre_set_parameters_callback(lambda parameters: [_as_declared(types, q) for q in parameters])
    return interface.Parameters.from_values(values)


def _plain(value):
    return [float(v) for v in value] if isinstance(value, (np.ndarray, tuple)) else value


def _as_declared(types: dict, parameter: Parameter) -> Parameter:
    """A run-time integer for a double (`ros2 param set /simulator kp 400`), or integers for a double
    array, converted as at start-up before rclpy's type check would refuse them."""
    declared, given = types.get(parameter.name), parameter.type_
    if declared == Parameter.Type.DOUBLE and given == Parameter.Type.INTEGER:
        return Parameter(parameter.name, declared, float(parameter.value))
    if declared == Parameter.Type.DOUBLE_ARRAY and given == Parameter.Type.INTEGER_ARRAY:
        return Parameter(parameter.name, declared, [float(v) for v in parameter.value])
    return parameter


TYPE_NAMES = {
    Parameter.Type.BOOL: "bool",
    Parameter.Type.INTEGER: "int",
    Parameter.Type.DOUBLE: "double",
    Parameter.Type.STRING: "string",
    Parameter.Type.DOUBLE_ARRAY: "double[]",
}  # msg_docs' names


def help_text(
    node_name: str,
    summary: str,
    table: Iterable[Param],
    live: Iterable[str] | None = None,
    program: str | None = None,
) -> str:
    """The node's --help: ``program`` is how it was started (default: the ros2 run form); ``live``
    overrides the table's live column (for a table that is not a node's)."""
    program = program or f"ros2 run stewart_ros {node_name}"
    live = {p.name for p in table if p.live} if live is None else set(live)
    lines = [f"usage: {program} [--help] [--ros-args ...]", "", summary, "", "parameters:"]
    for p in table:
        details = [
            TYPE_NAMES[parameter_type(p)],
            f"default: {p.default!r}",
            constraints(p),
            "changes at run time" if p.name in live else "read-only",
        ]
        lines.append(f"  {p.name} ({'; '.join(d for d in details if d)})\n      {p.description}")
    lines += [
        "",
        "Set them with --ros-args -p NAME:=VALUE or --params-file FILE.yaml; a read-only one only there, at",
        "start-up. Topics, frames and units: the installed msg_docs/README.md (share/stewart_ros/msg_docs).",
    ]
    interface = BY_NODE.get(node_name)
    if interface is not None:
        lines += ["", "publishes:", *map(_publication_line, interface.publications)]
        if interface.subscriptions:
            lines += ["subscribes:", *map(_subscription_line, interface.subscriptions)]
    return "\n".join(lines)


def _publication_line(topic: contract.Topic) -> str:
    """A published topic in --help: name, type and the QoS offered."""
    qos = topic.qos
    return f"  {topic.name} ({topic.type}; {qos.reliability}, {qos.durability}, depth {qos.depth})"


def _subscription_line(entry: contract.Subscription) -> str:
    """A subscription in --help: name, type, the QoS asked for and, of several, when it is made."""
    qos, depth = entry.qos, f"depth {entry.qos.depth}"
    if entry.depth_parameter:
        depth = f"depth {entry.depth_parameter} ({qos.depth})"
    case = f"; {entry.case}" if entry.case else ""
    return f"  {entry.topic} ({entry.type}; {qos.reliability}, {qos.durability}, {depth}{case})"


def load_platform_parameter(path: str) -> Platform:
    try:
        return load_platform(path or default_platform_path())
    except (PlatformError, FileNotFoundError) as error:
        raise ConfigError(f"parameter platform_file: {error}") from None


def with_payload(platform: Platform, values) -> Platform:
    """The platform with the payload of a ``payload`` parameter (empty: the platform unchanged)."""
    if len(values) == 0:
        return platform
    try:
        return platform.replace(**payload_from_values(values))
    except PlatformError as error:
        raise ConfigError(f"parameter {error}") from None


def describe_payload(platform: Platform) -> str:
    if platform.payload_mass == 0:
        return "no payload"
    return (
        f"payload {platform.payload_mass:g} kg at {np.round(platform.payload_com, 6).tolist()} m in the platform frame"
    )


def watch_parameters(
    node: Node,
    current: Callable[[], NodeParameters],
    apply: Callable[[NodeParameters, frozenset[str]], None],
) -> None:
    """Validate run-time parameter changes the same way as at start-up: a valid change of live
    parameters makes a new parameters object from ``current()``, which ``apply(new, changed names)``
    swaps in whole (or refuses with ConfigError, changing nothing); any other change is refused with
    the reason, and the node goes on as it was. (rclpy refuses a change of a read_only parameter, and
    a wrong type or a value out of range, before this callback: declare_parameters declares them so.)"""

    def callback(parameters):
        params = current()
        declared = {p.name for p in params.TABLE}
        changes = {q.name: q.value for q in parameters if q.name in declared}  # use_sim_time: rclpy's own
        try:
            new = params.changed(changes)
            apply(new, frozenset(changes))
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if changes:
            said = ", ".join(f"{name} {_plain(getattr(new, name))!r}" for name in changes)
            node.get_logger().info(f"parameters changed: {said}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
