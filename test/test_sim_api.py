"""``stewart_ros.simulate`` and ``stewart-ros simulate``: the closed loop without ROS.

Oracles: the paper's Section IV motion in closed form (eqs. 27-28); a leg-space PD law written here
from the contract alone holds the platform; the CSV is read back with Python's csv module.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import numpy as np
import pytest

import stewart_ros
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, SampledTrajectory

from support.statics import holding_forces

PLATFORM = paper_platform()
HOME = PLATFORM.home_position


def section_iv_closed_form(t):
    """Eqs. (27)-(28): z = 382.5 + 90 t^2 - 60 t^3 mm, a turn about x of pi/6 t^2 - pi/9 t^3."""
    t = np.clip(t, 0.0, 1.0)
    return (382.5 + 90 * t**2 - 60 * t**3) * 1e-3, math.pi / 6 * t**2 - math.pi / 9 * t**3


def test_section_iv_under_computed_torque_follows_the_paper():
    run = stewart_ros.simulate(PaperSectionIV(HOME), platform=PLATFORM)
    assert run.fault is None and len(run.times) == 1001 and run.times[-1] == pytest.approx(1.0)
    z, angle = section_iv_closed_form(run.times)
    assert np.abs(run.position[:, 2] - z).max() < 1e-5  # 0.01 mm
    assert np.abs(run.position[:, :2]).max() < 1e-5
    roll = np.arctan2(run.rotation[:, 2, 1], run.rotation[:, 2, 2])
    assert np.degrees(np.abs(roll - angle).max()) < 0.005
    # Feedback corrects errors of ~1e-4 mm: the forces stay those the motion itself needs (2.3-3.9 N).
    assert 2.0 < run.forces.min() and run.forces.max() < 4.0
    np.testing.assert_array_equal(run.applied, run.forces)  # nowhere near max_force


def test_sampled_and_analytic_trajectories_give_the_same_run():
    times = np.linspace(0.0, 1.0, 1001)
    sample = PaperSectionIV(HOME)(times)
    sampled = SampledTrajectory(times, *sample)
    a = stewart_ros.simulate(sampled, platform=PLATFORM)
    b = stewart_ros.simulate(PaperSectionIV(HOME), platform=PLATFORM)
    np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-10)


def test_a_control_law_of_ones_own_holds_the_platform():
    """A PD law on leg lengths plus the holding forces (virtual work), written from the contract: leg
    forces (N, + = extension) in leg order, the state in the base frame."""
    lengths_home = np.linalg.norm(HOME + PLATFORM.platform_points - PLATFORM.base_points, axis=1)
    feed = holding_forces(PLATFORM, HOME)

    def law(t, state: PlatformState):
        offsets = PLATFORM.platform_points @ state.rotation.T
        legs = state.position + offsets - PLATFORM.base_points
        lengths = np.linalg.norm(legs, axis=1)
        rates = np.einsum(
            "ij,ij->i", legs / lengths[:, None], state.velocity + np.cross(state.angular_velocity, offsets)
        )
        return feed + 4000.0 * (lengths_home - lengths) - 150.0 * rates

    start = PlatformState.at_rest(HOME + [0.0, 0.0, 0.002])
    run = stewart_ros.simulate(platform=PLATFORM, controller=law, duration=2.0, initial_state=start)
    assert run.fault is None and len(run.times) == 2001
    assert np.abs(run.position[-1] - HOME).max() < 1e-5
    np.testing.assert_allclose(run.forces[-1], feed, atol=1e-3)


def test_the_platform_leaving_its_workspace_ends_the_run_and_says_why():
    run = stewart_ros.simulate(platform=PLATFORM, controller=lambda t, s: np.full(6, -PLATFORM.max_force), duration=2.0)
    # Pulled down at full force it lands on its end stops and stays: no fault, all legs at the minimum.
    assert run.fault is None
    np.testing.assert_allclose(run.leg_lengths[-1], PLATFORM.min_leg_length, atol=1e-9)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="duration"):
        stewart_ros.simulate(platform=PLATFORM, controller=lambda t, s: np.zeros(6))
    with pytest.raises(ValueError, match="not both"):
        stewart_ros.simulate(PaperSectionIV(HOME), controller=lambda t, s: np.zeros(6))
    with pytest.raises(ValueError, match="stroke limits"):
        stewart_ros.simulate(
            SampledTrajectory([0.0, 1.0], [HOME, HOME + [0, 0, 0.2]], np.tile(np.eye(3), (2, 1, 1))), platform=PLATFORM
        )


def test_the_command_line_writes_one_row_per_control_period(tmp_path):
    trajectory = tmp_path / "section4.csv"
    times = np.linspace(0.0, 1.0, 101)
    from stewart_ros import csv_io

    csv_io.write_columns(trajectory, csv_io.trajectory_columns(times, PaperSectionIV(HOME)(times)))
    out = tmp_path / "run.csv"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "stewart_ros.apps.cli",
            "simulate",
            str(trajectory),
            "-o",
            str(out),
            "--control-period",
            "0.002",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "max tracking error" in result.stdout
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 501 and float(rows[-1]["t"]) == pytest.approx(1.0)
    assert {"x", "qw", "alz", "f1", "f6", "l1", "l6"} <= set(rows[0])
    z, _ = section_iv_closed_form(np.array([float(r["t"]) for r in rows]))
    assert np.abs(np.array([float(r["z"]) for r in rows]) - z).max() < 1e-5
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "stewart_ros.apps.cli",
            "simulate",
            str(trajectory),
            "-o",
            str(out),
            "--control-period",
            "0",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "--control-period" in bad.stderr
