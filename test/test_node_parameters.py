"""The nodes' interfaces as data (stewart_ros.node_parameters), without ROS: the typed, frozen parameters
object each node reads, made and changed as the nodes do it. The expected values are written here from
msg_docs/README.md (defaults, what changes at run time, the reasons a change is refused), not read
from the tables under test."""

from __future__ import annotations

import dataclasses

import pytest

from stewart_ros import contract
from stewart_ros.node_parameters import (
    INVERSE_DYNAMICS,
    NODES,
    RERUN_VIZ,
    SIMULATOR,
    TRAJECTORY_PUBLISHER,
    ConfigError,
    NodeInterface,
)


def test_the_parameters_object_holds_the_defaults_typed() -> None:
    params = SIMULATOR.Parameters()
    assert (params.physics_step, params.mode, params.sensor_seed, params.hold_until_first_command) == (
        0.001,
        "realtime",
        0,
        True,
    )
    assert params.initial_position == () and params.initial_orientation == (0.0, 0.0, 0.0, 1.0)
    assert INVERSE_DYNAMICS.Parameters().kp == 2500.0 and RERUN_VIZ.Parameters().queue_depth == 1000


def test_start_up_values_are_checked_and_converted() -> None:
    params = SIMULATOR.Parameters.from_values({"kp": 400, "initial_position": [0, 0, 0.4], "mode": "lockstep"})
    assert type(params.kp) is float and params.kp == 400.0
    assert params.initial_position == (0.0, 0.0, 0.4) and isinstance(params.initial_position, tuple)
    assert params.mode == "lockstep" and params.command_timeout == 0.1  # not given: the default
    for values, reason in [
        ({"mode": "fast"}, "parameter mode: expected one of realtime, lockstep"),
        ({"physics_step": 0.0}, "parameter physics_step: must be greater than 0.0"),
        ({"initial_orientation": [0.0, 1.0]}, "parameter initial_orientation: expected 4 numbers"),
        ({"no_such_thing": 1}, "parameter no_such_thing: not a parameter of this node"),
    ]:
        with pytest.raises(ConfigError, match=reason):
            SIMULATOR.Parameters.from_values(values)


def test_the_object_is_frozen_and_a_change_makes_a_new_one() -> None:
    before = SIMULATOR.Parameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        before.kp = 1.0  # type: ignore[misc]
    after = before.changed({"command_timeout": 2, "payload": [1.0, 0.0, 0.0, 0.1]})
    assert (after.command_timeout, after.payload) == (2.0, (1.0, 0.0, 0.0, 0.1))
    assert (before.command_timeout, before.payload) == (0.1, ())  # the old one as it was
    assert after != before and after.changed({}) == after


def test_a_change_of_a_read_only_or_a_bad_value_is_refused_with_the_reason() -> None:
    params = SIMULATOR.Parameters()
    for changes, reason in [
        ({"physics_step": 0.002}, "parameter physics_step: cannot change at run time; restart the node"),
        ({"timeout_policy": "panic"}, "parameter timeout_policy: expected one of zero, hold"),
        ({"real_time_factor": 0.0}, "parameter real_time_factor: must be greater than 0.0"),
    ]:
        with pytest.raises(ConfigError, match=reason):
            params.changed(changes)


# What msg_docs/README.md lists as changing at run time, per node.
LIVE = {
    "simulator": {
        "command_timeout",
        "wrench_timeout",
        "timeout_policy",
        "force_limit_policy",
        "real_time_factor",
        "publish_rate",
        "payload",
        "max_jacobian_condition",
        "kp",
        "kd",
        "state_timeout",
        "max_state_speed",
        "max_state_angular_speed",
        "feedforward_wrench",
    },
    "inverse_dynamics": {
        "payload",
        "kp",
        "kd",
        "state_timeout",
        "max_jacobian_condition",
        "max_state_speed",
        "max_state_angular_speed",
        "feedforward_wrench",
    },
    "trajectory_publisher": set(),
    "rerun_viz": {"max_rate", "batch", "flush_period"},
}


@pytest.mark.parametrize("node", NODES, ids=lambda n: n.name)
def test_each_interface_is_one_declaration(node: NodeInterface) -> None:
    """Its parameters object has a field per parameter, in the table's order; its live column is what
    msg_docs says; its topics are the contract's rows that name it."""
    assert [f.name for f in dataclasses.fields(node.Parameters)] == [p.name for p in node.parameters]
    assert node.live == LIVE[node.name]
    assert node.publications == tuple(t for t in contract.TOPICS if node.name in t.publishers)
    assert all(node.name in s.subscribers for s in node.subscriptions)


def test_the_interfaces_are_the_four_nodes_and_their_topics() -> None:
    assert [n.name for n in NODES] == ["simulator", "inverse_dynamics", "trajectory_publisher", "rerun_viz"]
    assert {t.name for t in TRAJECTORY_PUBLISHER.publications} == {"platform/trajectory"}
    assert {s.topic for s in TRAJECTORY_PUBLISHER.subscriptions} == set()
    # A topic with several subscriptions says which is which; a lookup finds exactly one.
    cases = [(s.topic, s.case) for s in contract.SUBSCRIPTIONS]
    assert len(cases) == len(set(cases))
    assert contract.subscription("leg_forces", "mode: realtime").qos.reliability == "best_effort"
    with pytest.raises(KeyError, match="its cases"):
        contract.subscription("leg_forces")


def test_a_parameter_declared_twice_is_refused() -> None:
    with pytest.raises(ValueError, match="declared twice"):
        NodeInterface("twice", "", (*TRAJECTORY_PUBLISHER.parameters, TRAJECTORY_PUBLISHER.parameters[0]))
