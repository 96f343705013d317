"""Speed of the model: prints figures, asserts nothing (machines here are shared and noisy; compare the
ratios measured in one run).

    .venv/bin/python bench/bench_model.py [--quick]

Targets on a 2-core machine: one RK4 step <= 100 us; batched inverse dynamics >= 200,000 samples/s.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stewart_ros.model.dynamics import forward_acceleration, inverse_dynamics
from stewart_ros.model.integrators import (
    PaperEulerState,
    PlatformState,
    paper_euler_step,
    rk4_step,
    semi_implicit_euler_step,
)
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV


def best_of(function, repeats: int, rounds: int = 5) -> float:
    """Seconds per call: the best of several rounds (the least disturbed by other load)."""
    function()  # compile / warm up
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    repeats = 300 if args.quick else 3000

    platform = paper_platform()
    trajectory = PaperSectionIV(platform.home_position)
    sample = trajectory(0.5)
    state = PlatformState(sample.position, sample.rotation, sample.velocity, sample.angular_velocity)
    tau = inverse_dynamics(platform, *sample)
    constant = lambda t: tau  # noqa: E731

    rows = []
    rows.append(("inverse dynamics, one state (eq. 22)", best_of(lambda: inverse_dynamics(platform, *sample), repeats) * 1e6, "us"))
    rows.append(("forward acceleration, one state (eq. 24)",
                 best_of(lambda: forward_acceleration(platform, *state, tau), repeats) * 1e6, "us"))
    steps = {
        "rk4": lambda: rk4_step(platform, state, 0.0, 1e-3, constant),
        "semi-implicit": lambda: semi_implicit_euler_step(platform, state, 0.0, 1e-3, constant),
        "paper-euler": lambda: paper_euler_step(platform, PaperEulerState.from_state(state), 0.0, 1e-3, constant),
    }
    step_times = {}
    for name, step in steps.items():
        step_times[name] = best_of(step, repeats) * 1e6
        rows.append((f"forward step, {name}", step_times[name], "us"))

    n = 10_000 if args.quick else 100_000
    times = np.linspace(0.0, 1.0, n)
    batch = trajectory(times)
    inverse_dynamics(platform, *trajectory(times[:10]))
    seconds = min(_timed(lambda: inverse_dynamics(platform, *batch)) for _ in range(3))
    rows.append((f"batched inverse dynamics, {n} samples", n / seconds, "samples/s"))

    print(f"{'what':48s} {'figure':>14s}  unit")
    for what, value, unit in rows:
        print(f"{what:48s} {value:14.1f}  {unit}")
    print(f"\ntargets: RK4 step {step_times['rk4']:.1f} us (<= 100 us: {'met' if step_times['rk4'] <= 100 else 'MISSED'}), "
          f"batched inverse dynamics {n / seconds:,.0f} samples/s (>= 200,000: {'met' if n / seconds >= 2e5 else 'MISSED'})")

    try:
        from stewart_ros.verification.mujoco_model import mujoco_step_benchmark
    except ImportError as error:
        print(f"\nMuJoCo comparison skipped: {error}")
        return
    report = mujoco_step_benchmark(platform)
    print("\nMuJoCo, same mechanism (universal + slide legs, loops closed by connect constraints), RK4:")
    for key, value in report.items():
        print(f"  {key}: {value}")
    per_ms_ours = step_times["rk4"]
    if report["target_reached"]:
        dt = report["needed_timestep"]
        per_ms_mujoco = report["us_per_step_at_needed_timestep"] * (1e-3 / dt)
        print(f"  cost of 1 ms of simulated time at equal accuracy: ours {per_ms_ours:.1f} us (one RK4 step), "
              f"MuJoCo {per_ms_mujoco:.1f} us ({1e-3 / dt:.0f} mj_step): ratio MuJoCo/ours = {per_ms_mujoco / per_ms_ours:.1f}")
    else:
        # No listed timestep is as accurate: the most accurate one bounds the ratio from below, and the
        # fitted power law estimates the timestep it would take (its mj_step cost taken as the same).
        best = report["selected"]
        per_ms_best = best["mj_step_us"] * (1e-3 / best["timestep"])
        fitted = report["fitted_timestep"]
        per_ms_fitted = best["mj_step_us"] * (1e-3 / fitted)
        print(f"  no listed timestep reaches our accuracy ({report['target_position_error_m']:.1e} m); at the most "
              f"accurate one ({best['timestep']:.1e} s, {best['position_error_m']:.1e} m) MuJoCo costs "
              f"{per_ms_best:.1f} us per simulated ms: ratio MuJoCo/ours >= {per_ms_best / per_ms_ours:.1f}; at the "
              f"fitted timestep {fitted:.1e} s about {per_ms_fitted / per_ms_ours:.0f}")


def _timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
