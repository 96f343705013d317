"""The simulator's core (stewart_ros.sim.simulator_core) without ROS: what the node delegates to it.

Oracles: the contract in msg_docs (a wrench in an unknown frame is refused, counted and the last one
stays; the diagnostics name the commands rejected and clamped over the last period and the real-time
factor over it; the desired pose exists only once the controller has commanded) and the simulation's
own clock."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_ros.model.platform import paper_platform, payload_fields
from stewart_ros.model.state import PlatformState
from stewart_ros.sim.controller import Controller, ControllerConfig
from stewart_ros.sim.driver import Pacing
from stewart_ros.sim.simulation import SimulationConfig
from stewart_ros.sim.simulator_core import SimulatorCore

PLATFORM = paper_platform()
MS = 1_000_000
FRAMES = {"": "base", "base": "base", "platform": "platform"}


def core(controller: Controller | None = None, realtime: bool = False) -> SimulatorCore:
    return SimulatorCore(
        PLATFORM,
        SimulationConfig(commands_expire=realtime),
        PlatformState.at_rest(PLATFORM.home_position),
        controller,
        realtime=realtime,
        control_ns=MS,
        physics_step_ns=MS,
        resend_period=0.2,
        wait_for_motion=False,
        pacing=Pacing(),
        log=lambda level, text: None,
    )


def test_a_wrench_in_a_frame_not_named_is_refused_counted_and_the_last_one_stays():
    c = core()
    assert c.set_wrench(np.array([0, 0, -5.0, 0, 0, 0]), "platform", FRAMES) is None
    refused = c.set_wrench(np.array([1.0, 0, 0, 0, 0, 0]), "world", FRAMES)
    assert refused is not None and "'world'" in refused and "'base'" in refused and "'platform'" in refused
    np.testing.assert_array_equal(c.simulation.wrench, [0, 0, -5.0, 0, 0, 0])
    assert c.simulation.wrench_frame == "platform"
    assert c.simulation.counts["wrenches_rejected"] == 1


def test_status_counts_the_period_and_starts_anew_after_a_full_one():
    c = core()
    c.count("rejected")
    c.count("rejected")
    c.count("clamped")
    level, message, values = c.status(500.0, full_period=False)
    assert level == "WARN" and "2 commands rejected" in message and "1 commands clamped" in message
    c.driver.command(np.zeros(6))
    c.driver.command(np.zeros(6))  # lockstep: two control periods of simulated time
    level, message, values = c.status(500.0, full_period=True)
    assert "2 commands rejected" in message  # the period that ends now is still reported
    assert float(values["real_time_factor"]) > 0 and values["sim_time"] == f"{2 * MS * 1e-9:.6f}"
    assert values["step_us_compute"] != "none"  # two steps timed in the period
    level, message, values = c.status(500.0, full_period=False)
    assert "rejected" not in message and "clamped" not in message


def test_the_desired_pose_exists_once_the_controller_has_commanded():
    controller = Controller(PLATFORM, ControllerConfig(kp=0.0, kd=0.0), PLATFORM.home_position, np.eye(3))
    c = core(controller)
    assert c.desired_pose() is None
    c.loop.command()
    position, rotation = c.desired_pose()
    np.testing.assert_allclose(position, PLATFORM.home_position)
    np.testing.assert_allclose(rotation, np.eye(3))
    assert core().desired_pose() is None  # no controller in this process


def test_reconfigure_swaps_the_config_pacing_and_platform_of_plant_and_controller():
    controller = Controller(PLATFORM, ControllerConfig(), PLATFORM.home_position, np.eye(3))
    c = core(controller)
    heavier = PLATFORM.replace(**payload_fields(mass=2.0))
    config, pacing = SimulationConfig(command_timeout=0.5), Pacing(real_time_factor=0.5)
    with c.lock:
        c.reconfigure(config, pacing, heavier)
    assert c.simulation.config is config and c.driver.pacing is pacing
    assert c.simulation.platform is heavier and controller.platform is heavier


@pytest.mark.parametrize("outcome", ["rejected", "clamped"])
def test_count_takes_only_the_outcomes_the_diagnostics_name(outcome):
    c = core()
    c.count(outcome)
    with pytest.raises(KeyError):
        c.count("lost")
