"""The loop's driver (stewart_ros.sim.driver) without ROS: a host of this file hands it timers that the
test fires by hand, and counts the states it is asked to publish.

Oracles: the contract's held-command semantics (msg_docs: lockstep, one control period per command
answered with the state at its end; a refused command advances nothing; the state re-sent while
none comes; a controller on simulation time given its first period) and the simulation's own clock,
which the driver must move by exactly the periods it promises."""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest

from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.controller import Controller, ControllerConfig
from stewart_ros.sim.driver import BATCH_S, Driver, Pacing
from stewart_ros.sim.simulation import Simulation, SimulationConfig

from support.statics import holding_forces

PLATFORM = paper_platform()
MS = 1_000_000


class FakeTimer:
    def __init__(self, period: float, callback):
        self.period, self.callback, self.canceled = period, callback, False

    def cancel(self) -> None:
        self.canceled = True

    def reset(self) -> None:
        self.canceled = False

    def is_canceled(self) -> bool:
        return self.canceled

    def fire(self) -> None:
        if not self.canceled:
            self.callback()


class Host:
    def __init__(self, driver: Driver, sim_time_controller: bool = False):
        self.driver, self.timers, self.states, self.commands = driver, [], [], []
        self.clock_listener = sim_time_controller

    def create_timer(self, period_s, callback):
        self.timers.append(FakeTimer(period_s, callback))
        return self.timers[-1]

    def publish_state(self) -> bool:
        self.states.append(self.driver.simulation.time_ns)
        return True

    def publish_command(self, t_ns: int) -> None:
        self.commands.append(t_ns)

    def sim_time_controller(self) -> bool:
        return self.clock_listener


def simulation(expire: bool = False) -> Simulation:
    config = SimulationConfig(commands_expire=expire, hold_until_first_command=True)
    return Simulation(PLATFORM, config, PlatformState.at_rest(PLATFORM.home_position))


def test_lockstep_advances_one_control_period_per_command_and_answers_with_its_end():
    sim = simulation()
    driver = Driver(sim, realtime=False, control_ns=2 * MS, physics_step_ns=MS, resend_period=0.2)
    host = Host(driver)
    driver.start(host)
    assert host.states == [0] and len(host.timers) == 1  # the state at t = 0, and the resend timer
    tau = holding_forces(PLATFORM, PLATFORM.home_position)
    for k in range(1, 4):
        outcome = driver.command(tau)
        assert outcome.publish and not outcome.clamped and outcome.rejected is None
        assert sim.time_ns == 2 * MS * k
    refused = driver.command(np.full(6, np.nan))
    assert refused.rejected and "leg_forces rejected" in refused.rejected and not refused.publish
    assert sim.time_ns == 6 * MS and sim.counts["commands_rejected"] == 1  # a refused command is no step
    clamped = driver.command(np.full(6, 10 * PLATFORM.max_force))
    assert clamped.clamped and sim.time_ns == 8 * MS
    assert driver.newest_command_only is False and driver.executor == "events"


def test_lockstep_resends_the_state_and_gives_a_controller_on_simulation_time_its_first_period():
    for listening, advanced in ((False, 0), (True, 2 * MS)):
        sim = simulation()
        driver = Driver(sim, realtime=False, control_ns=2 * MS, physics_step_ns=MS, resend_period=0.0)
        host = Host(driver, sim_time_controller=listening)
        driver.start(host)
        host.timers[0].fire()
        assert host.states == [0, advanced], listening
        driver.command(holding_forces(PLATFORM, PLATFORM.home_position))
        host.timers[0].fire()  # after the first command: re-sent, never advanced
        assert host.states[-1] == sim.time_ns == advanced + 2 * MS


def test_in_process_lockstep_steps_in_batches_publishing_every_state():
    sim = simulation()
    controller = Controller(PLATFORM, ControllerConfig(), PLATFORM.home_position, np.eye(3))
    loop = ClosedLoop(sim, controller, MS)
    driver = Driver(sim, realtime=False, control_ns=MS, physics_step_ns=MS, loop=loop)
    host = Host(driver)
    driver.start(host)
    batch, resume = host.timers
    assert batch.period == 0.0 and driver.executor == "single"
    started = time.monotonic()
    batch.fire()
    assert time.monotonic() - started >= BATCH_S  # a batch runs its wall time, then yields
    steps = sim.time_ns // MS
    assert steps >= 1 and host.states == list(range(0, (steps + 1) * MS, MS))  # every state, once
    assert host.commands == list(range(0, steps * MS, MS))  # each period's command at its start


def test_in_process_lockstep_waits_for_a_motion_then_goes_on():
    sim = simulation()
    controller = Controller(PLATFORM, ControllerConfig(), PLATFORM.home_position, np.eye(3))
    driver = Driver(
        sim,
        realtime=False,
        control_ns=MS,
        physics_step_ns=MS,
        loop=ClosedLoop(sim, controller, MS),
        wait_for_motion=True,
        resend_period=0.0,
    )
    host = Host(driver)
    driver.start(host)
    batch, resume = host.timers
    batch.fire()
    assert batch.is_canceled() and sim.time_ns == 0  # no motion yet: no step
    resume.fire()
    assert batch.is_canceled() and host.states == [0, 0]  # still waiting: the state re-sent
    controller.add_setpoint(0, PLATFORM.home_position, np.eye(3))  # a motion: the platform held where it is
    resume.fire()
    assert not batch.is_canceled()
    batch.fire()
    assert sim.time_ns > 0


def test_realtime_steps_on_a_thread_and_gives_the_switch_interval_back():
    sim = simulation(expire=True)
    before = sys.getswitchinterval()
    driver = Driver(
        sim, realtime=True, control_ns=MS, physics_step_ns=MS, pacing=Pacing(real_time_factor=1.0, publish_rate=100.0)
    )
    host = Host(driver)
    driver.start(host)
    try:
        assert sys.getswitchinterval() < before and driver.newest_command_only
        deadline = time.monotonic() + 30.0
        while len(host.states) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        outcome = driver.command(holding_forces(PLATFORM, PLATFORM.home_position))
        assert not outcome.publish  # realtime: the loop publishes, not the command
    finally:
        driver.stop()
    assert sys.getswitchinterval() == before
    assert len(host.states) >= 5
    with driver.lock:
        states = list(host.states)
    assert all(t % (10 * MS) == 0 for t in states)  # at publish_rate 100 Hz: every tenth 1 ms step


@pytest.mark.parametrize("realtime, loop, publish", [(False, False, True), (False, True, False), (True, False, False)])
def test_reset_says_whether_the_state_is_due(realtime, loop, publish):
    sim = simulation()
    closed = (
        ClosedLoop(sim, Controller(PLATFORM, ControllerConfig(), PLATFORM.home_position, np.eye(3)), MS)
        if loop
        else None
    )
    driver = Driver(sim, realtime=realtime, control_ns=MS, physics_step_ns=MS, loop=closed)
    assert driver.reset() is publish


def test_run_offline_commands_every_period_and_observes_each_instant_before_its_step():
    sim = simulation()
    asked: list[float] = []

    def law(t: float, state) -> np.ndarray:
        asked.append(t)
        return holding_forces(PLATFORM, PLATFORM.home_position)

    loop = ClosedLoop(sim, law, 2 * MS)
    driver = Driver(sim, realtime=False, control_ns=2 * MS, physics_step_ns=MS, loop=loop)
    seen: list[tuple[int, int]] = []
    assert driver.run(5, lambda k: seen.append((k, sim.time_ns))) == 5
    # Period k is observed at k control periods, after the controller's answer for that instant;
    # the last period is observed but not stepped.
    assert seen == [(k, 2 * MS * k) for k in range(5)]
    assert asked == pytest.approx([2e-3 * k for k in range(5)])
    assert sim.time_ns == 2 * MS * 4


def test_run_offline_refuses_a_loop_it_does_not_drive():
    with pytest.raises(ValueError, match="in-process controller"):
        Driver(simulation(), realtime=False, control_ns=MS, physics_step_ns=MS).run(1, lambda k: None)
