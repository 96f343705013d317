"""Train stable-baselines3's PPO on stewart_ros/Track-v0 (an optional extra: `make` does not install it).

    pip install stable-baselines3        # pulls in torch
    .venv/bin/python examples/sb3_ppo.py [--timesteps 200000] [--envs 8]

The policy learns a residual over the computed-torque controller (``residual=True``) in normalised
actions, at 100 Hz (``frame_skip=10`` control periods of 1 ms), on episodes of 2 s. It prints the mean
return of the trained policy beside that of the zero residual (the computed-torque controller alone)
and of the holding forces with no feedback, on the same seeds.

What it reached: NOT RUN. stable-baselines3 and torch could not be installed on the machine this was
written on (no time to fetch torch's wheels); the script follows stable-baselines3 2.x's documented API
(PPO, make_vec_env, evaluate_policy) and has not been executed.
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np

import stewart_ros.envs  # noqa: F401  (registers stewart_ros/Track-v0)

OPTIONS = dict(residual=True, action="normalized", frame_skip=10, duration=2.0)


def mean_return(env: gymnasium.Env, act, seeds) -> float:
    """The mean return over episodes of the given seeds under act(observation) -> action."""
    returns = []
    for seed in seeds:
        observation, _ = env.reset(seed=int(seed))
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(act(observation))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--envs", type=int, default=8)
    args = parser.parse_args()
    train = make_vec_env("stewart_ros/Track-v0", n_envs=args.envs, seed=0, env_kwargs=OPTIONS)
    model = PPO("MlpPolicy", train, n_steps=200, batch_size=400, gamma=0.99, verbose=1, seed=0)
    model.learn(total_timesteps=args.timesteps)
    env = gymnasium.make("stewart_ros/Track-v0", **OPTIONS)
    seeds = range(10_000, 10_010)
    learned = mean_return(env, lambda o: model.predict(o, deterministic=True)[0], seeds)
    zero = mean_return(env, lambda o: np.zeros(6), seeds)
    raw = gymnasium.make("stewart_ros/Track-v0", **{**OPTIONS, "residual": False, "action": "force"})
    from stewart_ros.envs.search import LegFeedback

    forces = LegFeedback(raw.unwrapped.options.platform).holding  # the static forces at home
    still = mean_return(raw, lambda o: forces, seeds)
    print(
        f"mean return over {len(seeds)} episodes: PPO residual {learned:.1f}, zero residual (computed torque) "
        f"{zero:.1f}, holding forces {still:.1f} (at most {env.unwrapped.options.horizon} per episode)"
    )


if __name__ == "__main__":
    main()
