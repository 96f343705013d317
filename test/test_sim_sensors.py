"""The sensor model (stewart_ros.sim.sensors) in the simulation core: the statistics of its noise
against the configured ones, bias, quantisation, delay, and repeatability for a seed."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stewart_ros.model.layout import STATE
from stewart_ros.model.platform import paper_platform
from stewart_ros.sim.closed_loop import ClosedLoop
from stewart_ros.sim.controller import Controller
from stewart_ros.sim.sensors import SensorConfig
from stewart_ros.sim.simulation import Simulation, SimulationConfig

from support.statics import holding_forces

PLATFORM = paper_platform()
HOME = PLATFORM.home_position
MS = 1_000_000


def readings(sensors: SensorConfig, steps: int = 2000):
    """(true, measured) packed states and leg lengths over steps 1 ms steps held at home."""
    sim = Simulation(PLATFORM, SimulationConfig(commands_expire=False, sensors=sensors))
    sim.set_command(holding_forces(PLATFORM, HOME))
    out = []
    for _ in range(steps):
        sim.advance(MS)
        out.append(
            (
                sim.packed_state.copy(),
                sim.measured_state.copy(),
                sim.leg_lengths.copy(),
                sim.measured_leg_lengths.copy(),
                sim.leg_rates.copy(),
                sim.measured_leg_rates.copy(),
            )
        )
    return [np.array(column) for column in zip(*out)]


def test_noise_has_the_configured_standard_deviation_per_channel():
    config = SensorConfig(
        seed=3,
        length_noise=1e-5,
        rate_noise=2e-4,
        position_noise=3e-5,
        orientation_noise=1e-4,
        velocity_noise=5e-4,
        angular_velocity_noise=2e-3,
    )
    x, xm, l, lm, r, rm = readings(config)
    # 2000 samples per channel: the sample deviation is within 5 % of sigma with overwhelming odds
    # (its relative error is ~1/sqrt(2 n) = 1.6 %); and the seed makes this run the same run every time.
    for error, sigma in (
        (lm - l, 1e-5),
        (rm - r, 2e-4),
        (xm[:, STATE.position] - x[:, STATE.position], 3e-5),
        (xm[:, STATE.velocity] - x[:, STATE.velocity], 5e-4),
        (xm[:, STATE.angular_velocity] - x[:, STATE.angular_velocity], 2e-3),
    ):
        assert np.std(error, axis=0) == pytest.approx(np.full(error.shape[1], sigma), rel=0.05)
        assert np.abs(np.mean(error, axis=0)).max() < 4 * sigma / np.sqrt(len(error))
    # The orientation: a small rotation of the true one, of the configured size per axis, still a rotation.
    turns = Rotation.from_matrix(
        xm[:, STATE.rotation].reshape(-1, 3, 3) @ np.swapaxes(x[:, STATE.rotation].reshape(-1, 3, 3), 1, 2)
    ).as_rotvec()
    assert np.std(turns, axis=0) == pytest.approx(np.full(3, 1e-4), rel=0.05)
    R = xm[:, STATE.rotation].reshape(-1, 3, 3)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)


def test_bias_and_quantisation_of_the_leg_lengths():
    bias, quantum = tuple(1e-4 * k for k in range(1, 7)), 1e-5
    _, _, l, lm, _, _ = readings(SensorConfig(length_bias=bias, length_quantum=quantum), steps=50)
    units = lm / quantum
    np.testing.assert_allclose(units, np.round(units), rtol=0, atol=1e-6)  # multiples of the quantum
    assert np.abs(lm - (l + np.array(bias))).max() <= quantum / 2 + 1e-15


def test_a_delayed_sensor_reads_the_state_of_delay_earlier():
    _, xm, l, lm, _, _ = readings(SensorConfig(delay=5e-3), steps=40)
    x, _, l_true, _, _, _ = readings(SensorConfig(), steps=40)
    np.testing.assert_array_equal(lm[5:], l_true[:-5])
    np.testing.assert_array_equal(xm[5:], x[:-5])


def test_a_seed_repeats_its_run_and_another_seed_does_not():
    first, again, other = (
        readings(SensorConfig(seed=s, position_noise=1e-4, length_noise=1e-5), steps=30) for s in (7, 7, 8)
    )
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert not np.array_equal(first[1], other[1])


def test_the_in_process_controller_acts_on_the_measurement():
    """Closed loop under computed torque holding home: with ideal sensors the platform stays there to
    ~1e-9 m; with a noisy pose sensor the controller answers the noise and the platform moves by a
    fraction of its size."""
    errors = []
    for sensors in (SensorConfig(), SensorConfig(seed=1, position_noise=1e-4)):
        sim = Simulation(PLATFORM, SimulationConfig(commands_expire=False, sensors=sensors))
        loop = ClosedLoop(sim, Controller(PLATFORM), MS)
        for _ in range(200):
            loop.step()
        errors.append(np.abs(sim.packed_state[STATE.position] - HOME).max())
    assert errors[0] < 1e-8 and 1e-7 < errors[1] < 1e-3, errors
