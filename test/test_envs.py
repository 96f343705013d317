"""The single Gymnasium environments (stewart_ros.envs): registration, gymnasium's own checker, seeded
determinism, bad input, and the physics they step checked against stewart_ros.simulate."""

import os
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stewart_ros
import stewart_ros.envs  # noqa: F401  (registers the environments)
from stewart_ros.envs.options import RANDOMIZATION
from stewart_ros.envs.single import ROW, HoldEnv, TrackEnv
from stewart_ros.envs.spaces import OBSERVATION
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.layout import SAMPLE, STATE
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV

IDS = ("stewart_ros/Track-v0", "stewart_ros/Hold-v0")
SHORT = dict(duration=0.03)


def test_the_environments_are_made_by_id_in_a_new_process_through_the_module_and_the_entry_point():
    # gymnasium 1.4 reads no plugin entry points: "module:id" imports the module that registers them,
    # and the gymnasium.envs entry point setup.py declares registers them when a loader calls it.
    script = """
import importlib.metadata, sys, gymnasium
assert "stewart_ros" not in sys.modules
env = gymnasium.make("stewart_ros.envs:stewart_ros/Track-v0", duration=0.01)
assert env.reset(seed=1)[0].shape == (36,)
(point,) = [p for p in importlib.metadata.entry_points(group="gymnasium.envs") if p.name == "stewart_ros"]
point.load()()
assert gymnasium.make("stewart_ros/Hold-v0", duration=0.01).reset(seed=1)[0].shape == (36,)
print("made")
"""
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert done.returncode == 0 and done.stdout.strip() == "made", done.stdout + done.stderr


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasiums_checker_passes(env_id, render_mode):
    env = gymnasium.make(env_id, render_mode=render_mode, action="normalized", **SHORT).unwrapped
    with warnings.catch_warnings(record=True) as heard:
        warnings.simplefilter("always")
        check_env(env)
    assert not [str(w.message) for w in heard], "check_env warned"
    # The raw-force action space is not normalised: check_env only recommends [-1, 1] then.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*we recommend using a symmetric and normalized space")
        check_env(gymnasium.make(env_id, render_mode=render_mode, **SHORT).unwrapped)


def _episode(env, seed, steps, action=None):
    observation, _ = env.reset(seed=seed)
    rows = [observation]
    rewards = []
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(np.zeros(6) if action is None else action(observation))
        rows.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(rows), np.array(rewards)


@pytest.mark.parametrize("cls", [TrackEnv, HoldEnv])
def test_a_seed_gives_the_same_episode_and_another_seed_another(cls):
    env = cls(duration=0.02, residual=True)
    first, first_rewards = _episode(env, 7, 30)
    again, again_rewards = _episode(cls(duration=0.02, residual=True), 7, 30)
    other, _ = _episode(env, 8, 30)
    assert np.array_equal(first, again) and np.array_equal(first_rewards, again_rewards)
    assert first.shape == other.shape and not np.array_equal(first, other)


def test_the_random_reference_starts_at_home_at_rest_and_moves_within_its_bounds():
    env = TrackEnv(duration=2.0)
    env.reset(seed=3)
    table = env.engine.desired[0]
    home = env.options.platform.home_position
    assert np.allclose(table[0, :3], home, atol=0) and np.allclose(table[0, 12:], 0.0, atol=0)
    excursion = np.abs(table[:, :3] - home).max(axis=0)
    assert np.all(excursion <= env.options.reference_position_amplitude) and np.all(excursion > 1e-3)


def test_the_observation_holds_what_its_table_says():
    env = TrackEnv(duration=0.5)
    observation, _ = env.reset(seed=5)
    for _ in range(200):
        observation, *_ = env.step(np.full(6, 3.0))
    engine = env.engine
    x, desired = engine.x[0], engine.desired[0, engine.rows[0]]
    rotation, desired_rotation = x[STATE.rotation].reshape(3, 3), desired[SAMPLE.rotation].reshape(3, 3)
    assert np.allclose(
        observation[OBSERVATION.position_error], desired[SAMPLE.position] - x[STATE.position], atol=1e-15
    )
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_matrix(desired_rotation @ rotation.T).as_rotvec()
    assert np.allclose(observation[OBSERVATION.orientation_error], turn, atol=1e-12)
    assert np.array_equal(observation[OBSERVATION.velocity], x[STATE.velocity])
    platform = env.options.platform
    legs = x[:3] + platform.platform_points @ rotation.T - platform.base_points
    assert np.allclose(observation[OBSERVATION.leg_lengths], np.linalg.norm(legs, axis=1), atol=1e-15)
    assert np.array_equal(observation[OBSERVATION.reference_acceleration], desired[SAMPLE.acceleration])


def test_zero_residual_tracks_as_simulate_does():
    motion = PaperSectionIV(stewart_ros.load_platform().home_position)
    env = TrackEnv(duration=1.0, residual=True, reference=motion)
    observation, _ = env.reset(seed=0)
    positions = [env.engine.x[0, :3].copy()]
    truncated = False
    while not truncated:
        observation, reward, terminated, truncated, info = env.step(np.zeros(6))
        assert not terminated
        positions.append(env.engine.x[0, :3].copy())
    run = stewart_ros.simulate(motion)
    assert len(positions) == len(run.position) == 1001
    # simulate's own tolerance of its trajectory (the same controller, plant and step; the desired
    # samples are the motion's at the same times)
    assert np.max(np.abs(np.array(positions) - run.position)) < 1e-12
    assert info["position_error"] == pytest.approx(
        np.linalg.norm(run.desired.position[-1] - run.position[-1]), abs=1e-12
    )


def test_holding_forces_hold_home_and_end_stops_terminate():
    platform = stewart_ros.load_platform()
    hold = inverse_dynamics(platform, *PlatformState.at_rest(platform.home_position), np.zeros(3), np.zeros(3))
    env = HoldEnv(
        duration=0.5, disturbance_force=0.0, disturbance_torque=0.0, payload_mass=(0.0, 0.0), randomization={}
    )
    env.reset(seed=0)
    for _ in range(500):
        observation, reward, terminated, truncated, _ = env.step(hold)
    assert truncated and not terminated and reward > 0.999  # at rest in equilibrium, up to the effort term
    assert np.abs(observation[OBSERVATION.position_error]).max() < 1e-9
    env.reset(seed=0)
    steps = 0
    terminated = False
    while not terminated and steps < 500:
        _, _, terminated, truncated, info = env.step(np.full(6, platform.max_force))  # all legs out: to the stops
        steps += 1
    assert terminated and not truncated and info["end_stop_contacts"] > 0 and steps < 200


def test_hold_draws_payload_wrench_and_randomisation_from_its_seed():
    env = HoldEnv(duration=0.01)
    env.reset(seed=11)
    engine = env.engine

    def rows():
        return tuple(
            array[ROW].copy()
            for array in (engine.constants, engine.loads, engine.actuator_params, engine.sensor_params)
        )

    first = rows()
    env.reset(seed=12)
    second = rows()
    env.reset(seed=11)
    assert all(np.array_equal(a, b) for a, b in zip(first, rows()))
    assert all(not np.array_equal(a, b) for a, b in zip(first, second))
    assert np.any(first[1][:6] != 0) and engine.sensor_on[0] and engine.actuator_on[0]
    # the controller's model stays the nominal platform: the payload is unknown to it
    assert np.array_equal(engine.controller_constants[0], engine.nominal_constants)


@pytest.mark.parametrize(
    "action",
    [np.zeros(5), np.zeros((1, 6)), [1.0, 2.0], np.array([0, 0, np.nan, 0, 0, 0]), np.array([np.inf, 0, 0, 0, 0, 0])],
)
def test_a_bad_action_is_a_value_error_naming_it(action):
    env = TrackEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


@pytest.mark.parametrize(
    "options, name",
    [
        (dict(gain=1.0), "gain"),
        (dict(frame_skip=0), "frame_skip"),
        (dict(action="torque"), "action"),
        (dict(control_period=-1e-3), "control_period"),
        (dict(randomization={"wind": (0, 1)}), "wind"),
        (dict(payload_mass=(2.0, 1.0)), "payload_mass"),
        (dict(position_scale=0.0), "position_scale"),
        (dict(residual="yes"), "residual"),
        (dict(integrator="paper-euler"), "integrator"),
    ],
)
def test_unknown_or_bad_options_are_rejected_by_name(options, name):
    with pytest.raises(ValueError, match=name):
        TrackEnv(**options)


def test_unknown_reset_options_are_rejected_and_a_reference_too_far_is_refused():
    env = TrackEnv(**SHORT)
    with pytest.raises(ValueError, match="speed"):
        env.reset(options={"speed": 2})
    with pytest.raises(ValueError, match="stroke limits"):
        TrackEnv(reference_position_amplitude=0.2, duration=2.0).reset(seed=0)
    assert set(RANDOMIZATION) >= {"actuator_time_constant", "viscous_friction", "position_noise", "sensor_delay"}


def test_rgb_array_draws_the_legs_coloured_by_force():
    env = TrackEnv(render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    env.step(np.array([20.0, 20.0, 20.0, -20.0, -20.0, -20.0]))
    image = env.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    colours = {tuple(c) for c in image.reshape(-1, 3)}
    assert (220, 30, 30) in colours and (30, 90, 230) in colours  # full red and blue legs at 0.1 max_force


def _readme_table(heading: str) -> list[list[str]]:
    """The rows (cells) of the first table after the line that starts with ``heading`` in the README."""
    lines = (stewart_ros_root() / "README.md").read_text().splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(heading))
    first = next(k for k in range(start, len(lines)) if lines[k].startswith("|"))
    rows = []
    for line in lines[first + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def stewart_ros_root():
    from pathlib import Path

    return Path(__file__).resolve().parent.parent


def test_the_readme_tables_are_the_spaces_and_the_options():
    import dataclasses

    from stewart_ros.envs.options import EnvOptions
    from stewart_ros.envs.spaces import UNITS

    rows = _readme_table("The observation (36 numbers")
    assert [row[1].strip("`") for row in rows] == list(OBSERVATION._fields)
    for elements, name, unit, _ in rows:
        index = getattr(OBSERVATION, name.strip("`"))
        first, last = (int(v) for v in elements.split("-"))
        assert (first, last + 1) == (index.start, index.stop) and unit == UNITS[name.strip("`")], name
    documented = {
        name.strip("` ") for row in _readme_table("The options (keyword arguments") for name in row[0].split(",")
    }
    assert documented == {f.name for f in dataclasses.fields(EnvOptions)} - {"task"} | {"autoreset_mode", "threads"}
