"""The contract (stewart_ros.contract) against the two other places it shows: msg_docs/README.md,
read as a reader would (its topic table and its QoS table), and the running nodes, whose publishers'
QoS and types the ROS graph reports. A topic added to one and not the others fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from stewart_ros import contract

from ros_helpers import RosSession, wait_for_graph, warm_numba_cache
from support.markdown import markdown_table

MSG_DOCS = Path(__file__).resolve().parent.parent / "msg_docs" / "README.md"


def names(cell: str) -> set[str]:
    return set(re.findall(r"`([^`]+)`", cell))


def test_msg_docs_topic_table_is_the_contract():
    rows = markdown_table(MSG_DOCS.read_text(), "| topic | type |")
    documented = {next(iter(names(row[0]))): row for row in rows}
    assert set(documented) == {t.name for t in contract.TOPICS}
    for topic in contract.TOPICS:
        row = documented[topic.name]
        assert names(row[1]) == {topic.type}, topic.name
        assert set(topic.publishers) <= names(row[3]), (topic.name, row[3])


def test_msg_docs_qos_table_is_the_contract():
    rows = markdown_table(MSG_DOCS.read_text(), "| topic | reliability | durability | depth |")
    documented = {row[0].strip("`"): (row[1].strip("`"), row[2].strip("`"), int(row[3])) for row in rows}
    assert documented == {t.name: (t.qos.reliability, t.qos.durability, t.qos.depth) for t in contract.TOPICS}


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    warm_numba_cache()


RELIABILITY = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best_effort"}
DURABILITY = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient_local"}


def test_the_running_nodes_publish_what_the_contract_says(ros: RosSession):
    """The simulator (with the in-process controller, so that it publishes the commands and the
    desired motion too), the inverse-dynamics node and the trajectory publisher in this process; the
    graph's view of every publisher of theirs."""
    from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode
    from stewart_ros.ros.simulator_node import SimulatorNode
    from stewart_ros.ros.trajectory_publisher_node import TrajectoryPublisherNode

    def overrides(**values):
        return [Parameter(k, value=v) for k, v in values.items()]

    nodes = [
        SimulatorNode(
            context=ros.context,
            parameter_overrides=overrides(mode="lockstep", controller="computed_torque", wait_for_trajectory=True),
        ),
        InverseDynamicsNode(context=ros.context),
        TrajectoryPublisherNode(context=ros.context),
    ]
    ros.add(*nodes)
    probe = ros.node("contract_probe")
    ours = {node.get_name() for node in nodes}
    expected = {(t.name, node) for t in contract.TOPICS for node in t.publishers if node in ours}

    def offered():
        seen = {}
        for topic in contract.TOPICS:
            for info in probe.get_publishers_info_by_topic(probe.resolve_topic_name(topic.name)):
                if info.node_name in ours:
                    seen[(topic.name, info.node_name)] = info
        return seen

    wait_for_graph(probe, lambda _: expected <= set(offered()), "every publisher of the contract in the graph")
    seen = offered()
    assert set(seen) == expected, sorted(set(seen) ^ expected)
    for (name, node), info in sorted(seen.items()):
        entry = contract.topic(name)
        assert info.topic_type == entry.type, (name, node, info.topic_type)
        assert RELIABILITY[info.qos_profile.reliability] == entry.qos.reliability, (name, node)
        assert DURABILITY[info.qos_profile.durability] == entry.qos.durability, (name, node)
        assert info.qos_profile.depth in (0, entry.qos.depth), (name, node, info.qos_profile.depth)  # 0: not reported
