"""Run-time parameter changes are validated as at start-up; invalid ones are refused and change nothing."""

import pytest
import rclpy
from rclpy.parameter import Parameter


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
        before = dict(node.params)
        for name, value in [("command_timeout", -1.0), ("command_timeout", "soon"), ("timeout_policy", "panic"),
                            ("mode", "realtime"), ("physics_step", 0.002), ("real_time_factor", 0.0)]:  # fmt: skip
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and name in result.reason, (name, value, result.reason)
        assert node.params == before
        assert node.set_parameters([Parameter("command_timeout", value=0.5)])[0].successful
        assert node.params["command_timeout"] == 0.5 and node.simulation.config.command_timeout == 0.5
        assert node.set_parameters([Parameter("timeout_policy", value="hold")])[0].successful
        assert node.params["timeout_policy"] == "hold"
    finally:
        node.stop()
        node.destroy_node()


def test_inverse_dynamics_gains_change_at_run_time_and_stay_valid(ros_context):
    from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode

    node = InverseDynamicsNode(context=ros_context, parameter_overrides=[Parameter("trigger", value="state")])
    try:
        assert not node.set_parameters([Parameter("kp", value=-1.0)])[0].successful
        assert not node.set_parameters([Parameter("trigger", value="timer")])[0].successful
        assert node.params["kp"] == 2500.0 and node.controller.config.feedback
        assert node.set_parameters([Parameter("kp", value=0.0), Parameter("kd", value=0.0)])[0].successful
        assert not node.controller.config.feedback
        assert node.set_parameters([Parameter("kp", value=400)])[0].successful  # an integer is fine
        assert node.params["kp"] == 400.0 and node.controller.config.feedback
    finally:
        node.stop()
        node.destroy_node()
