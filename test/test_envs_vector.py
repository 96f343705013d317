"""The native vector environment (stewart_ros.envs.vector) against gymnasium's own SyncVectorEnv over
the single environments: the same observations, rewards and flags step by step for the same seeds, in
each autoreset mode."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import stewart_ros.envs  # noqa: F401  (registers the environments)

N = 4
# Episodes of 25 steps; env 1 and 3 push every leg out at max_force (200 N) to the end stops
# (terminated within ~16 steps), env 0 and 2 near the holding forces (3.01 N) to the horizon (truncated).
OPTIONS = dict(duration=0.025)
PUSH = np.array([3.0, 200.0, 3.0, 200.0])[:, None] * np.ones(6)


def _pair(env_id, mode, **options):
    native = gymnasium.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", autoreset_mode=mode, **OPTIONS, **options
    )
    sync = gymnasium.make_vec(
        env_id, num_envs=N, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **OPTIONS, **options
    )
    return native, sync


@pytest.mark.parametrize("env_id", ["stewart_ros/Track-v0", "stewart_ros/Hold-v0"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_each_autoreset_mode_is_sync_vector_envs_step_by_step(env_id, mode):
    native, sync = _pair(env_id, mode)
    assert isinstance(native, VectorEnv) and native.metadata["autoreset_mode"] == mode
    observations, _ = native.reset(seed=42)
    expected, _ = sync.reset(seed=42)
    assert np.array_equal(observations, expected)
    ends = resets = 0
    for step in range(70):
        observations, rewards, terminated, truncated, infos = native.step(PUSH)
        expected, expected_rewards, expected_terminated, expected_truncated, expected_infos = sync.step(PUSH)
        assert np.array_equal(observations, expected), step
        assert np.array_equal(rewards, expected_rewards) and np.array_equal(terminated, expected_terminated), step
        assert np.array_equal(truncated, expected_truncated), step
        done = terminated | truncated
        ends += int(done.sum())
        if mode == AutoresetMode.SAME_STEP and done.any():
            assert np.array_equal(infos["_final_obs"], expected_infos["_final_obs"])
            for i in np.flatnonzero(done):
                assert np.array_equal(infos["final_obs"][i], expected_infos["final_obs"][i])
        if mode == AutoresetMode.DISABLED and done.any():
            native.reset(options={"reset_mask": done.copy()})
            sync.reset(options={"reset_mask": done.copy()})
            resets += 1
        if mode == AutoresetMode.NEXT_STEP:
            resets += int(np.sum(rewards == 0))
    assert ends >= 6 and (mode == AutoresetMode.SAME_STEP or resets > 0)
    native.close()
    sync.close()


def test_both_ends_happen_in_that_run():
    native, _ = _pair("stewart_ros/Track-v0", AutoresetMode.NEXT_STEP)
    native.reset(seed=42)
    seen_terminated, seen_truncated = np.zeros(N, bool), np.zeros(N, bool)
    for _ in range(30):
        _, _, terminated, truncated, _ = native.step(PUSH)
        seen_terminated |= terminated
        seen_truncated |= truncated
    assert seen_terminated.tolist() == [False, True, False, True] and seen_truncated.tolist() == [
        True,
        False,
        True,
        False,
    ]


def test_env_i_under_seed_s_is_the_single_env_under_seed_s_plus_i():
    envs = gymnasium.make_vec("stewart_ros/Hold-v0", num_envs=3, vectorization_mode="vector_entry_point", duration=0.05)
    observations, _ = envs.reset(seed=100)
    single = gymnasium.make("stewart_ros/Hold-v0", duration=0.05)
    rng = np.random.default_rng(0)
    actions = rng.uniform(0.0, 6.0, (40, 3, 6))
    rows = [observations]
    for a in actions:
        rows.append(envs.step(a)[0])
    for i in range(3):
        observation, _ = single.reset(seed=100 + i)
        assert np.array_equal(observation, rows[0][i])
        for k, a in enumerate(actions):
            observation, *_ = single.step(a[i])
            assert np.array_equal(observation, rows[k + 1][i]), (i, k)


def test_threads_give_the_same_numbers_and_a_seed_the_same_run():
    runs = []
    for threads in (1, None, 1):
        envs = gymnasium.make_vec(
            "stewart_ros/Hold-v0", num_envs=8, vectorization_mode="vector_entry_point", duration=0.02, threads=threads
        )
        rows = [envs.reset(seed=5)[0]]
        for _ in range(30):
            rows.append(envs.step(np.full((8, 6), 4.0))[0])
        runs.append(np.array(rows))
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


def test_bad_actions_and_options_are_value_errors_naming_them():
    envs = gymnasium.make_vec(
        "stewart_ros/Track-v0", num_envs=2, vectorization_mode="vector_entry_point", duration=0.01
    )
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        envs.step(np.zeros(6))
    with pytest.raises(ValueError, match="action"):
        envs.step(np.array([[0.0] * 6, [np.nan] * 6]))
    with pytest.raises(ValueError, match="colour"):
        envs.reset(options={"colour": 1})
    with pytest.raises(ValueError, match="autoreset_mode"):
        gymnasium.make_vec(
            "stewart_ros/Track-v0", num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="Never"
        )
    with pytest.raises(ValueError, match="gain"):
        gymnasium.make_vec("stewart_ros/Track-v0", num_envs=2, vectorization_mode="vector_entry_point", gain=2)


def test_rgb_array_frames_of_every_environment():
    envs = gymnasium.make_vec(
        "stewart_ros/Track-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        duration=0.01,
        render_mode="rgb_array",
    )
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and all(f.shape == (240, 320, 3) for f in frames)
