"""The learning check of the environments: a cross-entropy search over a linear feedback policy
(stewart_ros.envs.search) on the native vector env, in raw-force mode, must close 80 % of the gap
between the holding forces (no feedback) and the computed-torque controller, both measured here on the
same episodes. It fails when the environment's reward, observation or dynamics do not let a policy
learn what the controller does."""

import gymnasium
import numpy as np

import stewart_ros
import stewart_ros.envs  # noqa: F401  (registers the environments)
from stewart_ros.envs.search import cross_entropy_search, episode_returns
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.state import PlatformState

SEEDS = [1000, 1001]
POPULATION = 24
OPTIONS = dict(duration=1.0, residual=False, action="force", vectorization_mode="vector_entry_point")


def test_a_cross_entropy_search_learns_most_of_what_computed_torque_does():
    platform = stewart_ros.load_platform()
    # The static forces at home at rest (the verified inverse dynamics, eq. 22, with no motion).
    holding = inverse_dynamics(platform, *PlatformState.at_rest(platform.home_position), np.zeros(3), np.zeros(3))
    few = gymnasium.make_vec("stewart_ros/Track-v0", num_envs=len(SEEDS), **OPTIONS)
    r0 = episode_returns(few, SEEDS, lambda observations, _: np.tile(holding, (len(observations), 1))).mean()
    r_ct = episode_returns(few, SEEDS, lambda _, infos: infos["computed_torque"].copy()).mean()
    horizon = 1000
    assert r_ct > 0.99 * horizon and r0 < 0.2 * horizon, (r0, r_ct)  # the gap the search must close
    envs = gymnasium.make_vec("stewart_ros/Track-v0", num_envs=POPULATION * len(SEEDS), **OPTIONS)
    result = cross_entropy_search(envs, platform, SEEDS, iterations=14, population=POPULATION, elite=6, seed=0)
    print(f"R0 {r0:.1f}, R_CT {r_ct:.1f}, learned {result.best_return:.1f} ({[round(h) for h in result.history]})")
    assert result.best_return >= r0 + 0.8 * (r_ct - r0), (r0, r_ct, result)
    # The best candidate's return is its own, again, on the same episodes.
    again = episode_returns(
        few, SEEDS, lambda observations, _: _policy_forces(platform, observations, result.parameters)
    )
    assert again.mean() == result.best_return


def _policy_forces(platform, observations, parameters):
    from stewart_ros.envs.search import LegFeedback

    return LegFeedback(platform).forces(observations, parameters[None])
