"""Parameters: declared typed, with ranges, choices and read_only in their descriptors (as
describe_parameters returns them over DDS); start-up values converted to the declared types; run-time
changes validated as at start-up, invalid ones refused and changing nothing."""

import math
import re

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.parameter import Parameter

from stewart_ros.ros import inverse_dynamics_node, rerun_viz_node, simulator_node, trajectory_publisher_node

from ros_helpers import BIN, STARTUP_TIMEOUT, warm_numba_cache

MODULES = {
    "simulator": simulator_node,
    "inverse_dynamics": inverse_dynamics_node,
    "trajectory_publisher": trajectory_publisher_node,
    "rerun_viz": rerun_viz_node,
}
INT64_MAX = 2**63 - 1


@pytest.fixture
def ros_context():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


def test_simulator_refuses_invalid_and_fixed_parameters(ros_context):
    from stewart_ros.ros.simulator_node import SimulatorNode

    node = SimulatorNode(context=ros_context, parameter_overrides=[Parameter("mode", value="lockstep")])
    try:
        before = node.params
        # Who refuses, in the reason: rclpy (type, range, read_only: before the node's callback;
        # its type message does not name the parameter) or check_parameter (the rest).
        for name, value, reason in [
            ("command_timeout", -1.0, "Parameter command_timeout out of range"),
            ("command_timeout", "soon", "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.STRING'"),
            ("timeout_policy", "panic", "parameter timeout_policy: expected one of zero, hold"),
            ("mode", "realtime", "Trying to set a read-only parameter: mode"),
            ("physics_step", 0.002, "Trying to set a read-only parameter: physics_step"),
            ("real_time_factor", 0.0, "parameter real_time_factor: must be greater than 0.0"),  # in the inclusive range
        ]:
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and reason in result.reason, (name, value, result.reason)
        assert node.params == before
        assert node.set_parameters([Parameter("command_timeout", value=0.5)])[0].successful
        assert node.params.command_timeout == 0.5 and node.simulation.config.command_timeout == 0.5
        assert node.set_parameters([Parameter("command_timeout", value=2)])[0].successful  # an integer for a double
        assert node.params.command_timeout == 2.0 and node.get_parameter("command_timeout").value == 2.0
        assert node.set_parameters([Parameter("timeout_policy", value="hold")])[0].successful
        assert node.params.timeout_policy == "hold"
    finally:
        node.stop()
        node.destroy_node()


def test_inverse_dynamics_gains_change_at_run_time_and_stay_valid(ros_context):
    from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode

    node = InverseDynamicsNode(context=ros_context, parameter_overrides=[Parameter("trigger", value="state")])
    try:
        assert not node.set_parameters([Parameter("kp", value=-1.0)])[0].successful
        assert not node.set_parameters([Parameter("trigger", value="timer")])[0].successful
        assert node.params.kp == 2500.0 and node.controller.config.feedback
        assert node.set_parameters([Parameter("kp", value=0.0), Parameter("kd", value=0.0)])[0].successful
        assert not node.controller.config.feedback
        assert node.set_parameters([Parameter("kp", value=400)])[0].successful  # an integer is fine
        assert node.params.kp == 400.0 and node.controller.config.feedback
        assert node.get_parameter("kp").type_ == Parameter.Type.DOUBLE
    finally:
        node.stop()
        node.destroy_node()


def test_start_up_values_take_the_declared_types(tmp_path):
    """Integers for doubles, from -p and from a parameter file, and an empty-array default given
    three numbers (integers, as YAML reads `[0, 0, 1]`), are converted; what is not given keeps its
    typed default, an empty double array included."""
    from stewart_ros.ros.simulator_node import SimulatorNode

    path = tmp_path / "simulator.yaml"
    path.write_text(
        "/**/simulator:\n  ros__parameters:\n    publish_rate: 500\n    hold_position: [0, 0, 1]\n"
        "    initial_position: [0.0, 0.0, 0.4]\n"
    )
    context = rclpy.Context()
    rclpy.init(args=["test", "--ros-args", "-p", "real_time_factor:=2", "--params-file", str(path)], context=context)
    try:
        node = SimulatorNode(context=context, start=False)
        got = {}
        for name in ("real_time_factor", "publish_rate", "hold_position", "initial_position", "kp"):
            p = node.get_parameter(name)
            got[name] = (p.type_, list(p.value) if p.type_ == Parameter.Type.DOUBLE_ARRAY else p.value)
        assert got == {
            "real_time_factor": (Parameter.Type.DOUBLE, 2.0),
            "publish_rate": (Parameter.Type.DOUBLE, 500.0),
            "hold_position": (Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, 1.0]),
            "initial_position": (Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, 0.4]),
            "kp": (Parameter.Type.DOUBLE, 2500.0),
        }
        assert node.params.real_time_factor == 2.0 and list(node.params.hold_position) == [0.0, 0.0, 1.0]
        node.destroy_node()
    finally:
        context.try_shutdown()


# -- the descriptors over DDS ---------------------------------------------------------------------

# Written from msg_docs/README.md, not from the nodes' tables: what can change at run time ...
LIVE = {
    "simulator": {
        "command_timeout",
        "wrench_timeout",
        "timeout_policy",
        "force_limit_policy",
        "real_time_factor",
        "publish_rate",
        "payload",
        "feedforward_wrench",
        "max_jacobian_condition",
        "kp",
        "kd",
        "state_timeout",
        "max_state_speed",
        "max_state_angular_speed",
    },
    "inverse_dynamics": {
        "payload",
        "feedforward_wrench",
        "kp",
        "kd",
        "state_timeout",
        "max_jacobian_condition",
        "max_state_speed",
        "max_state_angular_speed",
    },
    "trajectory_publisher": set(),
    "rerun_viz": {"max_rate", "batch", "flush_period"},
}
# ... and representative parameters: (type, range (from, to) or None, additional_constraints).
DOUBLE, INTEGER, STRING, BOOL, DOUBLES = (
    ParameterType.PARAMETER_DOUBLE,
    ParameterType.PARAMETER_INTEGER,
    ParameterType.PARAMETER_STRING,
    ParameterType.PARAMETER_BOOL,
    ParameterType.PARAMETER_DOUBLE_ARRAY,
)
EXPECTED = {
    "simulator": {
        "physics_step": (DOUBLE, (0.0, math.inf), "> 0"),  # exclusive: 0 itself refused by the node
        "command_timeout": (DOUBLE, (0.0, math.inf), "> 0"),
        "initial_position": (DOUBLES, None, "3 numbers, or empty"),
        "initial_orientation": (DOUBLES, None, "4 numbers"),
        "mode": (STRING, None, "one of: realtime, lockstep"),
        "integrator": (STRING, None, "one of: rk4, semi-implicit, paper-euler"),
        "hold_until_first_command": (BOOL, None, ""),
    },
    "inverse_dynamics": {
        "kp": (DOUBLE, (0.0, math.inf), ">= 0"),
        "max_jacobian_condition": (DOUBLE, (1.0, math.inf), "> 1"),
        "setpoint_window": (INTEGER, (1, INT64_MAX), "> 0"),
        "trigger": (STRING, None, "one of: state, timer"),
        "hold_position": (DOUBLES, None, "3 numbers, or empty"),
    },
    "trajectory_publisher": {
        "start_delay": (DOUBLE, (0.0, math.inf), ">= 0"),
        "target_position": (DOUBLES, None, "3 numbers, or empty"),
        "trajectory": (STRING, None, "one of: section3, section4, quintic, file"),
    },
    "rerun_viz": {
        "max_rate": (DOUBLE, (0.0, math.inf), "> 0"),
        "batch": (INTEGER, (1, INT64_MAX), "> 0"),
        "web_port": (INTEGER, (1, 65535), "> 0; <= 65535"),
        "output": (STRING, None, "one of: spawn, save, connect, serve"),
    },
}
DOC_TYPES = {
    "double": DOUBLE,
    "int": INTEGER,
    "string": STRING,
    "bool": BOOL,
    "double[3]": DOUBLES,
    "double[4]": DOUBLES,
    "double[6]": DOUBLES,
    "double[]": DOUBLES,
}


def documented_types(repo_root) -> dict[str, dict[str, int]]:
    """Per node, the parameter types of msg_docs/README.md's tables (rows of one parameter with a type)."""
    text = (repo_root / "msg_docs" / "README.md").read_text()
    types = {}
    for node, section in re.findall(r"^## Node `(\w+)`(.*?)(?=^## )", text, re.M | re.S):
        rows = re.findall(r"^\| `(\w+)` \| ([\w\[\]]+) \|", section, re.M)
        types[node] = {name: DOC_TYPES[kind] for name, kind in rows}
        assert len(types[node]) >= 9, (node, types[node])  # the table was read
    return types


def test_describe_parameters_over_dds(ros, processes, tmp_path, repo_root):
    """Each node kind in its own process, started with an integer for a double (-p ...:=2) where it
    has one; every parameter of its table described over DDS: typed, read_only unless msg_docs says it
    changes at run time, and the representative ones with their ranges and constraints."""
    warm_numba_cache()  # the nodes answer services once their kernels are loaded
    overrides = {
        "simulator": {"mode": "lockstep", "real_time_factor": 2},
        "inverse_dynamics": {"kp": 400},
        "trajectory_publisher": {},
        "rerun_viz": {"rrd_path": str(tmp_path / "viz.rrd")},
    }
    for name, parameters in overrides.items():
        processes.start(name, parameters, executable=BIN / name)
    documented = documented_types(repo_root)
    client = ros.node("describer")
    services = {
        name: (
            client.create_client(DescribeParameters, f"/{name}/describe_parameters"),
            client.create_client(GetParameters, f"/{name}/get_parameters"),
            client.create_client(SetParameters, f"/{name}/set_parameters"),
        )
        for name in MODULES
    }
    ros.add(client)
    for name, module in MODULES.items():
        describe, get, _ = services[name]
        names = [p.name for p in module.PARAMETERS]
        # The first answer waits for the node's kernels (compiled on a fresh checkout: the service is up before).
        descriptors = ros.call(describe, DescribeParameters.Request(names=names), STARTUP_TIMEOUT).descriptors
        values = ros.call(get, GetParameters.Request(names=names)).values
        assert [d.name for d in descriptors] == names, name
        for p, d, value in zip(module.PARAMETERS, descriptors, values):
            where = f"{name} {p.name}"
            assert d.type != ParameterType.PARAMETER_NOT_SET and value.type == d.type, (where, d, value)
            assert d.read_only == (p.name not in LIVE[name]), where
            assert not d.dynamic_typing and d.description == p.description, where
            if p.name in documented[name]:
                assert d.type == documented[name][p.name], (where, d.type)
        for parameter, (kind, bounds, constraints) in EXPECTED[name].items():
            d = descriptors[names.index(parameter)]
            where = f"{name} {parameter}"
            assert (d.type, d.additional_constraints) == (kind, constraints), (where, d)
            ranges = [(r.from_value, r.to_value, r.step) for r in (*d.floating_point_range, *d.integer_range)]
            assert ranges == ([] if bounds is None else [(*bounds, 0)]), (where, ranges)
        empty = {p.name for p in module.PARAMETERS if p.default == []}
        for p, value in zip(module.PARAMETERS, values):
            if p.name in empty:  # a typed empty array, not "not set" or a byte array
                assert (value.type, list(value.double_array_value)) == (DOUBLES, []), (name, p.name, value)
    values = {
        name: ros.call(services[name][1], GetParameters.Request(names=[parameter])).values[0]
        for name, parameter in (("simulator", "real_time_factor"), ("inverse_dynamics", "kp"))
    }
    assert [(v.type, v.double_value) for v in values.values()] == [(DOUBLE, 2.0), (DOUBLE, 400.0)]

    # Over the service, as `ros2 param set` calls it: a read-only parameter refused by rclpy, a live
    # double given as an integer taken.
    set_simulator = services["simulator"][2]
    for parameter, value, successful, reason in [
        ("physics_step", ParameterValue(type=DOUBLE, double_value=0.002), False, "read-only parameter: physics_step"),
        ("publish_rate", ParameterValue(type=INTEGER, integer_value=500), True, ""),
        ("publish_rate", ParameterValue(type=DOUBLE, double_value=-5.0), False, "out of range"),
    ]:
        request = SetParameters.Request(parameters=[ParameterMsg(name=parameter, value=value)])
        (result,) = ros.call(set_simulator, request).results
        assert (result.successful, reason in result.reason) == (successful, True), (parameter, result)
    rate = ros.call(services["simulator"][1], GetParameters.Request(names=["publish_rate"])).values[0]
    assert (rate.type, rate.double_value) == (DOUBLE, 500.0)


def test_help_says_what_is_read_only():
    from stewart_ros.ros.parameters import help_text

    text = help_text("simulator", "", simulator_node.PARAMETERS, simulator_node.LIVE_PARAMETERS)
    assert "  physics_step (double; default: 0.001; > 0; read-only)\n" in text
    assert "  command_timeout (double; default: 0.1; > 0; changes at run time)\n" in text
    assert "  initial_position (double[]; default: []; 3 numbers, or empty; read-only)\n" in text


def test_help_lists_the_topics_with_their_qos():
    """--help's topic lists, against the QoS written in msg_docs/README.md (not read from the contract)."""
    from stewart_ros.ros.parameters import help_text

    text = help_text("simulator", "", simulator_node.PARAMETERS)
    published, subscribed = text.split("\npublishes:\n", 1)[1].split("\nsubscribes:\n", 1)
    assert "  /clock (rosgraph_msgs/msg/Clock; reliable, volatile, depth 1000)" in published.splitlines()
    assert (
        "  platform/wrench (geometry_msgs/msg/WrenchStamped; reliable, volatile, depth 10)" in subscribed.splitlines()
    )
    assert (
        "  leg_forces (std_msgs/msg/Float64MultiArray; best_effort, volatile, depth 100; mode: realtime)"
        in subscribed.splitlines()
    )
    assert "platform/wrench" not in published  # only a user's node publishes it
