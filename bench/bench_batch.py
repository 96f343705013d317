"""Many runs at once: the batch kernels against their peer and their floors, measured in one run;
prints each figure beside its peer, the ratio, the target, the date and the load. Asserts nothing
(machines here are shared and noisy: read the ratios and the load printed with them).

    .venv/bin/python bench/bench_batch.py [--quick]

* peer: stewart_ros.rollout on one thread against mujoco.rollout on one thread, on the MuJoCo twin
  of the mechanism (test/support/mujoco_model.py), same dt (1 ms), integrator (RK4), steps, CPU time;
* floor: the per-run step in a batch of 256 against one run's step looped in a compiled kernel, the
  physics alone (open loop: the RK4 step; closed loop: the RK4 step and the computed torque), CPU time;
* threads: 2 threads against 1, wall time, with the load average while it ran;
* the sweep's overhead (engine, inputs, metrics, writing) against its bare batch kernels, for 10^4
  runs of Section IV (1 s), in this process and on a LocalCluster of 2 workers (its start-up apart),
  and of 0.2 s in this process;
* a sweep's peak RSS for 10^3 and 10^4 runs of 0.2 s (the command line as a process).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform as host
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from numba import njit

from stewart_ros.model.control import computed_torque_into
from stewart_ros.model.dynamics import packed_constants
from stewart_ros.model.integrators import rk4_into
from stewart_ros.model.layout import SAMPLE_SIZE, STATE_SIZE, no_loads
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.state import PlatformState
from stewart_ros.model.trajectories import PaperSectionIV, SampledTrajectory
from stewart_ros.sim import batch as batch_module
from stewart_ros.sim.batch import rollout, simulate_batch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))  # the MuJoCo twin is test support

TARGETS = {"peer": 6.0, "floor": 1.25, "threads": 1.6, "overhead": 0.10}


def measured_when() -> str:
    load = os.getloadavg()
    now = datetime.datetime.now(datetime.timezone.utc).astimezone()
    return (
        f"{now:%Y-%m-%d %H:%M %Z}, {os.cpu_count()} cores, load average {load[0]:.2f} / {load[1]:.2f} / "
        f"{load[2]:.2f} (1, 5, 15 min)"
    )


def say(text: str) -> None:
    print(text, flush=True)


def cpu(function) -> float:
    """CPU seconds of the process (all threads) for one call."""
    start = time.process_time()
    function()
    return time.process_time() - start


def wall(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def best(function, rounds: int, clock=cpu) -> float:
    function()  # compiled, cached, warm
    return min(clock(function) for _ in range(rounds))


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


@njit(cache=True)
def _one_run_rk4(constants, loads, x, forces, h, out):
    """The floor of a rollout's step: one run's RK4 steps, looped here (no checks, no end stops)."""
    state, stepped = x.copy(), np.empty(STATE_SIZE)
    for k in range(forces.shape[0]):
        rk4_into(constants, loads, state, forces[k], forces[k], forces[k], h, stepped)
        state, stepped = stepped, state
    out[:] = state


@njit(cache=True)
def _one_run_closed_loop(constants, loads, x, desired, kp, kd, h, out):
    """The floor of a closed-loop step: one run's computed torque and RK4 step, looped here."""
    state, stepped, tau, error = x.copy(), np.empty(STATE_SIZE), np.empty(6), np.empty(6)
    for k in range(desired.shape[0]):
        computed_torque_into(constants, loads, desired[k], state, kp, kd, tau, error)
        rk4_into(constants, loads, state, tau, tau, tau, h, stepped)
        state, stepped = stepped, state
    out[:] = state


def peer(quick: bool, folder: Path) -> list[str]:
    """rollout against mujoco.rollout, one thread each, CPU time per step."""
    import mujoco
    from mujoco import rollout as mujoco_rollout

    from support import mujoco_model as mm

    platform = paper_platform()
    trajectory = PaperSectionIV(platform.home_position)
    steps, runs = 1000, 4 if quick else 16
    run = mm.driven_run(platform, trajectory, steps * 1e-3, 1e-3)  # RK4 at 1 ms, our forces at the step midpoints
    model, data = run.model, mujoco.MjData(run.model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, run.data, initial, spec)
    controls = np.tile(run.controls[None, :steps], (runs, 1, 1))
    forces = np.ascontiguousarray(controls[..., run.addresses.actuators])
    start = trajectory(0.0)
    state = PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity)
    theirs = best(lambda: mujoco_rollout.rollout(model, data, np.tile(initial, (runs, 1)), controls), 3) / (
        runs * steps
    )
    ours = best(lambda: rollout(platform, state, forces, 1e-3, threads=1), 3) / (runs * steps)
    ratio = theirs / ours
    return [
        f"rollout, one thread, {runs} runs x {steps} RK4 steps of 1 ms: {ours * 1e6:.2f} us per step; mujoco.rollout "
        f"(mujoco {mujoco.__version__}, its twin: 24 dof, 18 loop constraints) {theirs * 1e6:.2f} us per step: "
        f"{ratio:.1f}x its throughput (target >= {TARGETS['peer']:g}x: {verdict(ratio >= TARGETS['peer'])})"
    ]


def floors(quick: bool, folder: Path) -> list[str]:
    """The per-run step of a batch of 256 against one run's physics looped in a compiled kernel."""
    platform = paper_platform()
    constants, loads = packed_constants(platform), no_loads()
    trajectory = PaperSectionIV(platform.home_position)
    steps, runs = (300, 64) if quick else (1000, 256)
    times = np.arange(steps) * 1e-3
    sampled = SampledTrajectory(times, *trajectory(times))
    start = trajectory(0.0)
    state = PlatformState(start.position, start.rotation, start.velocity, start.angular_velocity)
    from stewart_ros.model.dynamics import inverse_dynamics

    forces = np.ascontiguousarray(inverse_dynamics(platform, *trajectory(times + 0.5e-3)))
    x, out = state.packed(), np.empty(STATE_SIZE)
    single = best(lambda: _one_run_rk4(constants, loads, x, forces, 1e-3, out), 5) / steps
    batched = best(lambda: rollout(platform, state, np.broadcast_to(forces, (runs, steps, 6)), 1e-3, threads=1), 3) / (
        runs * steps
    )
    desired = np.empty((steps, SAMPLE_SIZE))
    for k, t in enumerate(times):
        sampled.sample_into(float(t), desired[k])
    single_loop = best(lambda: _one_run_closed_loop(constants, loads, x, desired, 2500.0, 100.0, 1e-3, out), 5) / steps
    duration = (steps - 1) * 1e-3
    # The rows a sweep keeps (its metrics need no accelerations, which cost a forward dynamics a row after the loop).
    loop = best(
        lambda: simulate_batch(
            sampled,
            duration=duration,
            platform=[platform] * runs,
            threads=1,
            record=("position", "rotation", "applied", "leg_rates"),
        ),
        3,
    ) / (runs * steps)
    lines = []
    for what, ours, floor in (
        ("open loop (rollout)", batched, single),
        ("closed loop (simulate_batch)", loop, single_loop),
    ):
        ratio = ours / floor
        lines.append(
            f"{what}, {runs} runs x {steps} steps, one thread: {ours * 1e6:.2f} us per run-step; one run looped in a "
            f"compiled kernel {floor * 1e6:.2f} us: {ratio:.2f}x (target <= {TARGETS['floor']:g}x: "
            f"{verdict(ratio <= TARGETS['floor'])})"
        )
    return lines


def threads(quick: bool, folder: Path) -> list[str]:
    platform = paper_platform()
    state = PlatformState.at_rest(platform.home_position)
    from stewart_ros.model.dynamics import inverse_dynamics

    hold = inverse_dynamics(platform, platform.home_position, np.eye(3), *np.zeros((4, 3)))
    runs, steps = (64, 300) if quick else (256, 1000)
    forces = np.broadcast_to(hold, (runs, steps, 6))
    load_before = os.getloadavg()[0]
    one = best(lambda: rollout(platform, state, forces, threads=1), 3, clock=wall)
    two = best(lambda: rollout(platform, state, forces, threads=2), 3, clock=wall)
    load_after = os.getloadavg()[0]
    ratio = one / two
    quiet = max(load_before, load_after) < 0.5
    return [
        f"rollout, {runs} runs x {steps} steps, wall time: 1 thread {one:.3f} s, 2 threads {two:.3f} s: {ratio:.2f}x the "
        f"throughput (target >= {TARGETS['threads']:g}x at a load average below 0.5: {verdict(ratio >= TARGETS['threads'])}"
        f"; the load average was {load_before:.2f} before and {load_after:.2f} after"
        + ("" if quiet else ", so the machine was not quiet: rerun on a quiet one")
        + ")"
    ]


def _install_kernel_clock() -> None:
    """Wrap the closed-loop kernel to add up its wall and CPU seconds (CPU of the whole process: the
    calling thread waits in the kernel while its threads run), what the sweep's runs cost bare; kept on
    the batch module itself (the functions here reach Dask's workers by value, the module by reference)."""
    if not hasattr(batch_module, "_bare_closed_loop_batch"):
        batch_module._bare_closed_loop_batch = batch_module.closed_loop_batch

        def timed(*args):
            wall_start, cpu_start = time.perf_counter(), time.process_time()
            batch_module._bare_closed_loop_batch(*args)
            batch_module._kernel_seconds[0] += time.perf_counter() - wall_start
            batch_module._kernel_seconds[1] += time.process_time() - cpu_start

        batch_module.closed_loop_batch = timed
    batch_module._kernel_seconds = [0.0, 0.0]


def _read_kernel_clock() -> tuple[float, float]:
    """(wall s, CPU s) in the kernels since _install_kernel_clock."""
    return tuple(batch_module._kernel_seconds)


def _process_cpu() -> float:
    return time.process_time()


SWEEP_SPEC = {
    "trajectory": "section4",
    "duration": 1.0,
    "grid": {"kp": [400.0, 900.0, 2500.0, 4000.0]},
    "random": {
        "n": 2500,
        "plant.payload.mass": {"uniform": [0.0, 1.0]},
        "sensor_position_noise": {"uniform": [0.0, 2e-6]},
    },
    "seed": 1,
}


def _overhead_line(what: str, wall: float, kernel_wall: float, cpu: float, kernel_cpu: float, extra: str = "") -> str:
    overhead, wall_overhead = cpu / kernel_cpu - 1.0, wall / kernel_wall - 1.0
    return (
        f"{what}: CPU {cpu:.1f} s{extra}, of which the batch kernels {kernel_cpu:.1f} s: overhead {100 * overhead:.1f} % "
        f"(target <= {100 * TARGETS['overhead']:g} %: {verdict(overhead <= TARGETS['overhead'])}); wall {wall:.1f} s "
        f"against the kernels' {kernel_wall:.1f} s: {100 * wall_overhead:+.1f} %"
    )


def sweep_overhead(quick: bool, folder: Path) -> list[str]:
    """10^4 runs (4 gains x 2500 samples of an uncertain payload and sensor noise, the paper's Section IV,
    1 s each) in this process and on a LocalCluster of 2 workers, and of 0.2 s each in this process (the
    engine's cost per run is the same, the kernels' a fifth): the sweep's CPU time (every process of it:
    for the cluster the client with its scheduler and the workers) against its kernels' CPU time, and
    the same in wall time."""
    from stewart_ros.sweep import engine
    from stewart_ros.sweep.spec import resolve

    samples = 250 if quick else 2500
    sweep = resolve(dict(SWEEP_SPEC, random=dict(SWEEP_SPEC["random"], n=samples)), folder)
    short = resolve(dict(SWEEP_SPEC, duration=0.2, random=dict(SWEEP_SPEC["random"], n=samples)), folder)
    lines = []
    for name, which in (("in_process", sweep), ("short", short)):
        _install_kernel_clock()
        wall_start, cpu_start = time.perf_counter(), time.process_time()
        timings = engine.run_sweep(which, folder / name)
        wall, cpu = time.perf_counter() - wall_start, time.process_time() - cpu_start
        lines.append(
            _overhead_line(
                f"sweep of {which.runs} runs of {which.duration:g} s in this process (2 kernel threads)",
                wall,
                *_read_kernel_clock()[:1],
                cpu,
                _read_kernel_clock()[1],
                f" (the table and summary.png {timings['assemble']:.1f} s of wall time)",
            )
        )
    client, close, startup = engine.open_cluster("local:2")
    try:
        client.run(_install_kernel_clock)
        workers_before = client.run(_process_cpu)
        wall_start, cpu_start = time.perf_counter(), time.process_time()
        engine.run_sweep(sweep, folder / "cluster", client=client)
        wall, client_cpu = time.perf_counter() - wall_start, time.process_time() - cpu_start
        workers_after = client.run(_process_cpu)
        kernels = client.run(_read_kernel_clock)
    finally:
        close()
    workers_cpu = sum(workers_after[a] - workers_before[a] for a in workers_after)
    kernel_wall = max(k[0] for k in kernels.values())  # the workers run side by side
    kernel_cpu = sum(k[1] for k in kernels.values())
    lines.append(
        _overhead_line(
            f"the {sweep.runs} runs of {sweep.duration:g} s on a LocalCluster of 2 worker processes "
            "(1 kernel thread each)",
            wall,
            kernel_wall,
            client_cpu + workers_cpu,
            kernel_cpu,
            f" (client and scheduler {client_cpu:.1f} s, workers {workers_cpu:.1f} s) after a start-up of "
            f"{startup:.1f} s wall (the workers loading the cached kernels)",
        )
    )
    return lines


def peak_rss(quick: bool, folder: Path) -> list[str]:
    """The command line's peak RSS for a sweep of 10^3 and of 10^4 runs, each a process of its own."""
    sizes = (100, 1000) if quick else (1000, 10_000)
    figures = []
    for runs in sizes:
        spec = folder / f"rss_{runs}.yaml"
        spec.write_text(yaml.safe_dump(dict(SWEEP_SPEC, duration=0.2, random=dict(SWEEP_SPEC["random"], n=runs // 4))))
        process = subprocess.Popen(
            [sys.executable, "-m", "stewart_ros.apps.cli", "sweep", str(spec), "-o", str(folder / f"rss_{runs}")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
        figures.append((runs, usage.ru_maxrss / 1024.0, process.returncode))
    (small, small_rss, a), (large, large_rss, b) = figures
    return [
        f"peak RSS of `stewart-ros sweep`: {small} runs {small_rss:.0f} MB, {large} runs {large_rss:.0f} MB (ratio "
        f"{large_rss / small_rss:.2f}; exit codes {a}, {b})"
    ]


PARTS = {"peer": peer, "floors": floors, "threads": threads, "sweep": sweep_overhead, "rss": peak_rss}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller batches and sweeps")
    parser.add_argument("--part", action="append", choices=PARTS, help="measure only this (repeatable; default: all)")
    args = parser.parse_args()
    say(f"bench_batch: {measured_when()}; python {host.python_version()}, numpy {np.__version__}")
    lines = []
    with tempfile.TemporaryDirectory() as directory:
        for name in args.part or PARTS:
            for line in PARTS[name](args.quick, Path(directory)):
                lines.append(line)
                say(line)
    say("")
    say(f"summary ({measured_when()}; this process's CPU {resource.getrusage(resource.RUSAGE_SELF).ru_utime:.0f} s):")
    for line in lines:
        say(f"  - {line}")


if __name__ == "__main__":
    main()
