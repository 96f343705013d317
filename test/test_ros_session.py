"""stewart_ros.ros.session.Session: the one way the demo, the benchmarks and the tests run rclpy
beside the nodes. Real rclpy, no DDS traffic needed."""

import os
import threading

import pytest

from stewart_ros.ros.session import Session


def test_a_callback_that_raises_in_the_background_is_kept_and_the_thread_ends():
    session = Session("raiser")
    ran = threading.Event()

    def tick():
        ran.set()
        raise ValueError("from a callback")

    session.node.create_timer(0.01, tick)
    session.spin_in_background()
    assert ran.wait(10.0)
    session._thread.join(10.0)  # the loop ended on the exception
    assert not session._thread.is_alive()
    assert isinstance(session.error, ValueError)
    session.close()
    assert not session.context.ok()


def test_sessions_in_one_process_do_not_share_a_shutdown():
    first, second = Session("first"), Session("second")
    first.close()
    assert not first.context.ok() and second.context.ok()
    ticks = []
    second.node.create_timer(0.01, lambda: ticks.append(1))
    assert second.spin_until(lambda: len(ticks) >= 3, 10.0)
    second.close()


def test_an_executor_on_another_sessions_context_leaves_it_running():
    owner = Session("owner")
    guest = Session(context=owner.context)
    guest.add(guest.create_node("guest"))
    guest.spin_in_background()
    guest.close()
    assert owner.context.ok()  # the owner shuts it down
    owner.close()
    assert not owner.context.ok()


def test_spin_until_says_whether_the_condition_came():
    session = Session("waiter")
    try:
        assert session.spin_until(lambda: True, 0.0)
        assert not session.spin_until(lambda: False, 0.2)
    finally:
        session.close()


@pytest.mark.parametrize("variable", ["ROS_DOMAIN_ID", "ROS_LOG_DIR"])
def test_the_environment_of_the_nodes_is_applied_before_rclpy_starts(monkeypatch, tmp_path, variable):
    value = {"ROS_DOMAIN_ID": "57", "ROS_LOG_DIR": str(tmp_path)}[variable]
    monkeypatch.setenv(variable, "")
    session = Session("joiner", environment={variable: value, "UNRELATED": "x"})
    try:
        assert os.environ[variable] == value and "UNRELATED" not in os.environ
        if variable == "ROS_DOMAIN_ID":
            assert session.context.get_domain_id() == 57
    finally:
        session.close()


@pytest.mark.parametrize("namespace", ["/", "/lab/cell_2"])
def test_matched_publishers_names_topics_as_the_contract_and_counts_on_the_subscribing_side(namespace):
    """stewart_ros.ros.diagnostics.matched_publishers, the 'publishers TOPIC' values of the nodes'
    diagnostics: relative topics without the namespace, /clock from the root; a subscription with no
    publisher counts 0, one with two counts 2."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from stewart_ros.ros.diagnostics import matched_publishers

    session = Session()
    try:
        node = session.add(session.create_node("subscriber", namespace=namespace))
        for message_type, topic in (
            (Float64MultiArray, "leg_forces"),
            (Clock, "/clock"),
            (Float64MultiArray, "unheard"),
        ):
            node.create_subscription(message_type, topic, lambda m: None, 10)
        talker = session.add(session.create_node("talker", namespace=namespace))
        talker.create_publisher(Float64MultiArray, "leg_forces", 10)
        talker.create_publisher(Float64MultiArray, "leg_forces", 10)
        talker.create_publisher(Clock, "/clock", 10)
        wanted = {"publishers leg_forces": 2, "publishers /clock": 1, "publishers unheard": 0}
        assert session.spin_until(lambda: matched_publishers(node) == wanted, 20.0), matched_publishers(node)
    finally:
        session.close()
