"""The Gymnasium environments' cost against their peers, all measured in this run: prints figures and
ratios, asserts nothing.

    .venv/bin/python bench/bench_envs.py [--envs 256] [--steps 200] [--learn]

CPU time (this process, time.process_time) at a 1 ms control period, one control period per env step,
Track-v0 in raw-force mode; each figure is printed beside its peer and the target ratio:

* native vector env (N envs, threads=1): CPU per env-step against the batch kernels' per run-step
  (stewart_ros.simulate_batch on one thread, N runs of the computed-torque loop: its marginal cost per
  control period, the difference of two durations). Target <= 1.5.
* the same against gymnasium's SyncVectorEnv over N single envs: env-steps per second. Target >= 20.
* the single env (unwrapped, the computed-torque forces of info as its action) against
  stewart_ros.simulate's per control period. Target <= 3. Through gymnasium.make (its passive checker
  and order-enforcing wrappers) beside it.
* --learn: R0, R_CT and the cross-entropy search's best return for both tasks (the README's table).
"""

from __future__ import annotations

import argparse
import datetime
import os
import time

import gymnasium
import numpy as np

import stewart_ros
import stewart_ros.envs  # noqa: F401  (registers the environments)
from stewart_ros.envs.search import LegFeedback, cross_entropy_search, episode_returns
from stewart_ros.envs.single import TrackEnv
from stewart_ros.model.trajectories import PaperSectionIV

ROWS: list[tuple[str, str, str, str]] = []


def _cpu(function) -> float:
    started = time.process_time()
    function()
    return time.process_time() - started


def _best(function, rounds: int = 3) -> float:
    return min(_cpu(function) for _ in range(rounds))


def row(figure: str, value: str, peer: str, ratio: str) -> None:
    ROWS.append((figure, value, peer, ratio))
    print(f"{figure:58s} {value:>14s} {peer:>22s} {ratio:>16s}", flush=True)


def vector_against_batch(n: int, steps: int) -> float:
    platform = stewart_ros.load_platform()
    motion = PaperSectionIV(platform.home_position)
    stewart_ros.simulate_batch(
        motion, duration=0.002, platform=[platform] * 2, record=(), threads=1
    )  # loads the kernels
    short = _best(
        lambda: stewart_ros.simulate_batch(motion, duration=0.1, platform=[platform] * n, record=(), threads=1)
    )
    long = _best(
        lambda: stewart_ros.simulate_batch(
            motion, duration=0.1 + steps * 1e-3, platform=[platform] * n, record=(), threads=1
        )
    )
    batch = (long - short) / (steps * n)
    envs = gymnasium.make_vec(
        "stewart_ros/Track-v0", num_envs=n, vectorization_mode="vector_entry_point", duration=10.0
    )
    holding = np.tile(LegFeedback(platform).holding, (n, 1))

    def run():
        for _ in range(steps):
            envs.step(holding)

    envs.reset(seed=0)  # episodes of 10 s: the rounds below stay within one, with no reset
    envs.step(holding)
    native = _best(run, rounds=3) / (steps * n)
    row(
        f"native vector env, N = {n}: CPU per env-step",
        f"{native * 1e6:.2f} us",
        f"batch per run-step {batch * 1e6:.2f} us",
        f"{native / batch:.2f} (<= 1.5)",
    )
    return native


def vector_against_sync(n: int, steps: int, native: float) -> None:
    platform = stewart_ros.load_platform()
    sync = gymnasium.make_vec("stewart_ros/Track-v0", num_envs=n, vectorization_mode="sync", duration=10.0)
    holding = np.tile(LegFeedback(platform).holding, (n, 1))
    sync.reset(seed=0)
    sync.step(holding)
    count = max(steps // 10, 5)
    cost = _best(lambda: [sync.step(holding) for _ in range(count)], rounds=2) / (count * n)
    row(
        f"native vector env, N = {n}: env-steps/s (CPU)",
        f"{1 / native:,.0f}",
        f"SyncVectorEnv {1 / cost:,.0f}",
        f"{cost / native:.1f}x (>= 20)",
    )


def single_against_simulate(steps: int) -> None:
    platform = stewart_ros.load_platform()
    motion = PaperSectionIV(platform.home_position, duration=steps * 1e-3)
    stewart_ros.simulate(motion, duration=0.01)
    simulate = _best(lambda: stewart_ros.simulate(motion)) / steps
    for name, env in (
        ("single env (unwrapped)", TrackEnv(duration=steps * 1e-3, reference=motion)),
        (
            "single env via gymnasium.make",
            gymnasium.make("stewart_ros/Track-v0", duration=steps * 1e-3, reference=motion),
        ),
    ):

        def episode():
            _, info = env.reset(seed=0)
            truncated = False
            while not truncated:
                _, _, _, truncated, info = env.step(info["computed_torque"])

        episode()
        reset = _best(lambda: env.reset(seed=0))
        cost = (_best(episode) - reset) / steps
        row(
            f"{name}: CPU per step",
            f"{cost * 1e6:.2f} us",
            f"simulate {simulate * 1e6:.2f} us",
            f"{cost / simulate:.2f} (<= 3)",
        )


def learning() -> None:
    platform = stewart_ros.load_platform()
    seeds, population = [1000, 1001], 24
    for task, iterations in (("Track-v0", 14), ("Hold-v0", 24)):
        options = dict(duration=1.0, vectorization_mode="vector_entry_point")
        few = gymnasium.make_vec(f"stewart_ros/{task}", num_envs=len(seeds), **options)
        policy = LegFeedback(platform)
        r0 = episode_returns(few, seeds, lambda o, _: np.tile(policy.holding, (len(o), 1))).mean()
        r_ct = episode_returns(few, seeds, lambda _, infos: infos["computed_torque"].copy()).mean()
        envs = gymnasium.make_vec(f"stewart_ros/{task}", num_envs=population * len(seeds), **options)
        started = time.perf_counter()
        result = cross_entropy_search(envs, platform, seeds, iterations=iterations, population=population)
        took = time.perf_counter() - started
        row(
            f"{task}: CEM best return ({iterations} iterations, {took:.0f} s)",
            f"{result.best_return:.1f}",
            f"R0 {r0:.1f}, R_CT {r_ct:.1f}",
            f"{(result.best_return - r0) / (r_ct - r0):.2f} of gap (>= 0.8)",
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--learn", action="store_true", help="also the learning table (about a minute)")
    args = parser.parse_args()
    print(
        f"bench_envs {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, load average "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} cores"
    )
    native = vector_against_batch(args.envs, args.steps)
    vector_against_sync(args.envs, args.steps, native)
    single_against_simulate(1000)
    if args.learn:
        learning()
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
