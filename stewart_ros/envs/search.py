"""A baseline learner for the environments, in numpy: a cross-entropy search over a linear feedback
policy, run on the native vector env. It is the package's learning check (test/test_envs_learning.py)
and a floor for any learner to beat.

The policy is linear in the observation, leg by leg: with J0 the Jacobian at home (l' = J0 [v; w],
stewart_ros.model.kinematics) and the holding forces tau_0 at home,

    tau_i = tau_0,i + k_i (J0 e)_i + d_i (J0 (t_d - t))_i        e: the pose error; t, t_d: the twist, the reference's

(12 gains: a stiffness k_i in N/m and a damping d_i in N*s/m per leg, searched as K_SCALE and D_SCALE
times the parameters). Each candidate runs the same episodes (the seeds), its return is their mean.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.envs.spaces import OBSERVATION
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.kinematics import inverse_kinematics, jacobian
from stewart_ros.model.platform import Platform
from stewart_ros.model.state import PlatformState

K_SCALE = 4000.0  # N/m per unit of a stiffness parameter
D_SCALE = 100.0  # N*s/m per unit of a damping parameter
PARAMETERS = 12


class LegFeedback:
    """The policy of the module docstring for a platform: ``forces(observations, parameters)``."""

    def __init__(self, platform: Platform):
        home = PlatformState.at_rest(platform.home_position)
        self.holding = inverse_dynamics(platform, *home, np.zeros(3), np.zeros(3))  # tau_0, N
        self.jacobian = jacobian(inverse_kinematics(platform, home.position, home.rotation))  # J0

    def forces(self, observations: np.ndarray, parameters: np.ndarray) -> np.ndarray:
        """(N, 6) leg forces (N) for observations (N, 36) and parameters (N or 1, 12)."""
        error = np.concatenate(
            [observations[:, OBSERVATION.position_error], observations[:, OBSERVATION.orientation_error]], 1
        )
        twist = np.concatenate(
            [observations[:, OBSERVATION.velocity], observations[:, OBSERVATION.angular_velocity]], 1
        )
        reference = np.concatenate(
            [observations[:, OBSERVATION.reference_velocity], observations[:, OBSERVATION.reference_angular_velocity]],
            1,
        )
        stretch, rate = error @ self.jacobian.T, (reference - twist) @ self.jacobian.T
        return self.holding + K_SCALE * parameters[:, :6] * stretch + D_SCALE * parameters[:, 6:] * rate


def episode_returns(envs, seeds: list[int], policy) -> np.ndarray:
    """The return of each environment of ``envs`` (a vector env with autoreset NEXT_STEP, num_envs a
    multiple of len(seeds)), env j on seeds[j % len(seeds)], under ``policy(observations, infos)`` -> (N, 6)
    actions, each episode to its end (terminated or truncated; what an environment does after its end,
    the next episode, does not count)."""
    n = envs.num_envs
    observations, infos = envs.reset(seed=[seeds[j % len(seeds)] for j in range(n)])
    returns, alive = np.zeros(n), np.ones(n, dtype=bool)
    while alive.any():
        observations, rewards, terminated, truncated, infos = envs.step(policy(observations, infos))
        returns += np.where(alive, rewards, 0.0)
        alive &= ~(terminated | truncated)
    return returns


class SearchResult(NamedTuple):
    parameters: np.ndarray  # (12,) the best candidate's
    best_return: float  # its mean return over the seeds
    history: list[float]  # the best mean return of each iteration


def cross_entropy_search(
    envs,
    platform: Platform,
    seeds: list[int],
    iterations: int = 10,
    population: int = 24,
    elite: int = 6,
    seed: int = 0,
    initial_std: float = 1.0,
) -> SearchResult:
    """The search: ``population`` candidates per iteration drawn from a diagonal Gaussian (mean 0 = the
    holding forces, std ``initial_std``), refitted to the ``elite`` best; envs has population *
    len(seeds) environments (autoreset NEXT_STEP)."""
    if envs.num_envs != population * len(seeds):
        raise ValueError(
            f"envs: expected population * len(seeds) = {population * len(seeds)} environments, got {envs.num_envs}"
        )
    rng = np.random.default_rng(seed)
    policy = LegFeedback(platform)
    mean, std = np.zeros(PARAMETERS), np.full(PARAMETERS, initial_std)
    best, best_return, history = mean.copy(), -np.inf, []
    for _ in range(iterations):
        candidates = mean + std * rng.standard_normal((population, PARAMETERS))
        rows = np.repeat(candidates, len(seeds), axis=0)
        returns = episode_returns(envs, seeds, lambda obs, _infos: policy.forces(obs, rows)).reshape(
            population, len(seeds)
        )
        scores = returns.mean(axis=1)
        order = np.argsort(scores)[::-1]
        if scores[order[0]] > best_return:
            best, best_return = candidates[order[0]].copy(), float(scores[order[0]])
        history.append(float(scores[order[0]]))
        chosen = candidates[order[:elite]]
        mean, std = chosen.mean(axis=0), chosen.std(axis=0) + 0.05
    return SearchResult(best, best_return, history)
