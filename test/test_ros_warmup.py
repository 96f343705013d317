"""No compiler in a callback: after the warm-up a node runs before it subscribes (its main's
``warm_up``), the loops of both nodes compile no numba kernel. (A kernel called with another array
type, a writable where the warm-up passed a read-only one, say, compiles again, for seconds on a slow
day, inside the callback.)"""

from __future__ import annotations

import sys
import time

import pytest
from numba.core.dispatcher import Dispatcher
from rclpy.parameter import Parameter

from ros_helpers import static_forces


def compiled_signatures() -> dict[str, int]:
    """Every numba kernel of the package and how many signatures it has compiled (or loaded)."""
    found = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("stewart_ros") and module is not None:
            for attribute, value in vars(module).items():
                if isinstance(value, Dispatcher):
                    found[f"{name}.{attribute}"] = len(value.signatures)
    return found


@pytest.fixture(scope="module")
def warmed():
    from stewart_ros.ros import inverse_dynamics_node, simulator_node

    simulator_node.warm_up()
    inverse_dynamics_node.warm_up()
    return compiled_signatures()


def _spin(ros, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ros.check()
        time.sleep(0.05)


def test_the_in_process_loop_compiles_nothing_after_the_warm_up(ros, warmed):
    from stewart_ros.ros.simulator_node import SimulatorNode

    simulator = SimulatorNode(
        context=ros.context,
        parameter_overrides=[Parameter("mode", value="lockstep"), Parameter("controller", value="computed_torque")],
    )
    ros.add(simulator)
    try:
        ros.wait_until(lambda: simulator.simulation.time_ns > 200_000_000, 30.0, "0.2 s of simulation")
    finally:
        simulator.stop()
    grown = {k: (warmed.get(k, 0), n) for k, n in compiled_signatures().items() if n > warmed.get(k, 0)}
    assert not grown, f"compiled after the warm-up (before, after): {grown}"


def test_the_two_node_loop_compiles_nothing_after_the_warm_up(ros, warmed):
    from stewart_ros.model.platform import paper_platform
    from stewart_ros.ros.inverse_dynamics_node import InverseDynamicsNode
    from stewart_ros.ros.simulator_node import SimulatorNode

    platform = paper_platform()
    simulator = SimulatorNode(context=ros.context, parameter_overrides=[Parameter("mode", value="lockstep")])
    controller = InverseDynamicsNode(context=ros.context, parameter_overrides=[Parameter("trigger", value="state")])
    ros.add(simulator, controller)
    try:
        ros.wait_until(lambda: simulator.simulation.time_ns > 100_000_000, 60.0, "0.1 s of the two-node lockstep")
    finally:
        simulator.stop()
        controller.stop()
    grown = {k: (warmed.get(k, 0), n) for k, n in compiled_signatures().items() if n > warmed.get(k, 0)}
    assert not grown, f"compiled after the warm-up (before, after): {grown}"
    # The loop ran: the controller held the platform, with the static forces.
    assert abs(simulator.simulation.applied - static_forces(platform, platform.home_position)).max() < 1e-3
