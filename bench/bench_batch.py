"""Many runs at once: the batch kernels against their peer and their floors, measured in one run;
prints each figure beside its peer, the ratio, the target, the date and the load. Asserts nothing
(machines here are shared and noisy: read the ratios and the load printed with them).

    .venv/bin/python bench/bench_batch.py [--quick]

* peer: stewart_ros.rollout on one thread against mujoco.rollout on one thread, on the MuJoCo twin
  of the mechanism (test/support/mujoco_model.py), same dt (1 ms), integrator (RK4), steps, CPU time;
* floor: the per-run step in a batch of 256 against one run's step looped in a compiled kernel, the
  physics alone (open loop: the RK4 step; closed loop: the RK4 step and the computed torque), CPU time;
* threads: 2 threads against 1, wall time, judged only at a load average below 0.5 (else said so);
* the sweep's overhead (engine, inputs, metrics, writing) against its bare batch kernels, for 10^4
  runs of Section IV of 1 s and of 0.2 s, in this process and on a LocalCluster of 2 workers (its
  start-up apart), split into where it goes, and the cluster's CPU beside the same runs in process;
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
QUIET_LOAD = 0.5  # the load average below which the thread figure is judged (two threads need both cores)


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

    def one_thread():
        return rollout(platform, state, forces, threads=1)

    def two_threads():
        return rollout(platform, state, forces, threads=2)

    one_thread(), two_threads()  # compiled, cached, warm
    # Alternated, so that a slower or faster spell of the machine falls on both alike.
    rounds = [(wall(one_thread), wall(two_threads)) for _ in range(5)]
    one, two = (min(times) for times in zip(*rounds))
    load_after = os.getloadavg()[0]
    ratio = one / two
    # The load the other processes put on the machine: the one average before this measurement (its own
    # two threads, a few seconds, raise the one after by ~0.15 of their own).
    quiet = load_before < QUIET_LOAD
    judged = (
        verdict(ratio >= TARGETS["threads"])
        if quiet
        else f"not judgeable, the machine was not quiet (load >= {QUIET_LOAD:g}): rerun when `uptime` shows less"
    )
    return [
        f"rollout, {runs} runs x {steps} steps, wall time: 1 thread {one:.3f} s, 2 threads {two:.3f} s: {ratio:.2f}x the "
        f"throughput (target >= {TARGETS['threads']:g}x at a load average below {QUIET_LOAD:g}: {judged}; the load "
        f"average was {load_before:.2f} before and {load_after:.2f} after)"
    ]


def _install_kernel_clock() -> None:
    """Wrap the closed-loop kernel to add up its wall and CPU seconds (CPU of the whole process: the
    calling thread waits in the kernel while its threads run), what the sweep's runs cost bare, and the
    sweep's chunks (engine.run_chunk: a chunk's inputs, its kernels and its metrics) to add up their CPU
    seconds; kept on the modules themselves (the functions here reach Dask's workers by value, the
    modules by reference: a task's run_chunk is the module's)."""
    from stewart_ros.sweep import engine

    if not hasattr(batch_module, "_bare_closed_loop_batch"):
        batch_module._bare_closed_loop_batch = batch_module.closed_loop_batch

        def timed(*args):
            wall_start, cpu_start = time.perf_counter(), time.process_time()
            batch_module._bare_closed_loop_batch(*args)
            batch_module._kernel_seconds[0] += time.perf_counter() - wall_start
            batch_module._kernel_seconds[1] += time.process_time() - cpu_start

        batch_module.closed_loop_batch = timed
    if not hasattr(engine, "_bare_run_chunk"):
        engine._bare_run_chunk = engine.run_chunk

        def timed_chunk(*args, **kwargs):
            cpu_start = time.process_time()
            try:
                return engine._bare_run_chunk(*args, **kwargs)
            finally:
                batch_module._kernel_seconds[2] += time.process_time() - cpu_start

        engine.run_chunk = timed_chunk
    batch_module._kernel_seconds = [0.0, 0.0, 0.0]


def _read_kernel_clock() -> tuple[float, float, float]:
    """(wall s, CPU s) in the kernels and CPU s in the chunks, since _install_kernel_clock."""
    return tuple(batch_module._kernel_seconds)


def _process_cpu() -> float:
    return time.process_time()


def _tree_cpu() -> float:
    """CPU seconds of this process and of every process it started (a LocalCluster's nannies and
    workers), those still running."""
    import psutil

    total = 0.0
    me = psutil.Process()
    for process in [me, *me.children(recursive=True)]:
        try:
            times = process.cpu_times()
        except psutil.Error:  # gone meanwhile
            continue
        total += times.user + times.system
    return total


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


def _percent(part: float, whole: float) -> str:
    return f"{100 * part / whole:.1f} %"


def _sweep_in_process(sweep, folder: Path) -> dict:
    """The sweep in this process (2 kernel threads): its CPU s, split, and its wall s."""
    from stewart_ros.sweep import engine

    _install_kernel_clock()
    load = os.getloadavg()[0]
    wall_start, cpu_start = time.perf_counter(), time.process_time()
    timings = engine.run_sweep(sweep, folder)
    wall, cpu = time.perf_counter() - wall_start, time.process_time() - cpu_start
    kernel_wall, kernels, chunks = _read_kernel_clock()
    return {
        "cpu": cpu,
        "kernels": kernels,
        "kernel_wall": kernel_wall,
        "inputs": chunks - kernels,  # the chunks' inputs and metrics
        "engine": cpu - chunks,  # writing the chunks, the table and summary.png
        "assemble": timings["assemble"],
        "wall": wall,
        "load": (load, os.getloadavg()[0]),
    }


def _sweep_on_cluster(sweep, folder: Path, client) -> dict:
    """The sweep on the client's LocalCluster: the CPU s of every process of it (this one with the
    scheduler, the workers and their nannies), split, and its wall s."""
    from stewart_ros.sweep import engine

    client.run(_install_kernel_clock)
    load = os.getloadavg()[0]
    workers_before = client.run(_process_cpu)
    tree_before, wall_start, cpu_start = _tree_cpu(), time.perf_counter(), time.process_time()
    timings = engine.run_sweep(sweep, folder, client=client)
    wall, client_cpu = time.perf_counter() - wall_start, time.process_time() - cpu_start
    tree = _tree_cpu() - tree_before
    workers_after = client.run(_process_cpu)
    clocks = client.run(_read_kernel_clock)
    workers = sum(workers_after[a] - workers_before[a] for a in workers_after)
    kernels = sum(c[1] for c in clocks.values())
    chunks = sum(c[2] for c in clocks.values())
    return {
        "cpu": tree,
        "kernels": kernels,
        "kernel_wall": max(c[0] for c in clocks.values()),  # the workers run side by side
        "inputs": chunks - kernels,
        "dask": workers - chunks,  # the workers beside their tasks: Dask's task handling and housekeeping
        "client": client_cpu,  # the scheduler, the results received, the chunks, table and summary.png written
        "nannies": tree - client_cpu - workers,
        "assemble": timings["assemble"],
        "wall": wall,
        "load": (load, os.getloadavg()[0]),
    }


def _overhead_verdict(overhead: float) -> str:
    return f"overhead {100 * overhead:.1f} % (target <= {100 * TARGETS['overhead']:g} %: {verdict(overhead <= TARGETS['overhead'])})"


def sweep_overhead(quick: bool, folder: Path) -> list[str]:
    """10^4 runs (4 gains x 2500 samples of an uncertain payload and sensor noise, the paper's Section IV,
    1 s each), and the same of 0.2 s each (the engine's cost per run is much the same, the kernels' a
    fifth), in this process and on a LocalCluster of 2 workers: each sweep's CPU time (every process of
    it) against its kernels' CPU time, split into where it goes, and the cluster's beside the same runs
    in this process (its peer). The cluster's start-up is apart."""
    from stewart_ros.sweep import engine
    from stewart_ros.sweep.spec import resolve

    samples = 250 if quick else 2500
    sweeps = [
        resolve(dict(SWEEP_SPEC, duration=duration, random=dict(SWEEP_SPEC["random"], n=samples)), folder)
        for duration in (1.0, 0.2)
    ]
    local = [_sweep_in_process(sweep, folder / f"in_process_{k}") for k, sweep in enumerate(sweeps)]
    client, close, startup = engine.open_cluster("local:2")
    try:
        cluster = [_sweep_on_cluster(sweep, folder / f"cluster_{k}", client) for k, sweep in enumerate(sweeps)]
    finally:
        close()
    lines = []
    for sweep, here, there in zip(sweeps, local, cluster):
        what = f"sweep of {sweep.runs} runs of {sweep.duration:g} s"
        for name, figures in (("in this process (2 kernel threads)", here), ("on a LocalCluster of 2 workers", there)):
            kernels = figures["kernels"]
            overhead = figures["cpu"] / kernels - 1.0
            parts = [f"the chunks' inputs and metrics {_percent(figures['inputs'], kernels)}"]
            if "dask" in figures:
                parts += [
                    f"Dask on the workers {_percent(figures['dask'], kernels)}",
                    f"the client with the scheduler, the chunks, table and summary.png {_percent(figures['client'], kernels)}",
                    f"the nannies {_percent(figures['nannies'], kernels)}",
                ]
            else:
                parts.append(f"writing the chunks, table and summary.png {_percent(figures['engine'], kernels)}")
            lines.append(
                f"{what} {name}: CPU {figures['cpu']:.1f} s, its batch kernels {kernels:.1f} s: {_overhead_verdict(overhead)}; "
                f"of the kernels' CPU: {', '.join(parts)} (the table and summary.png {figures['assemble']:.1f} s wall); "
                f"wall {figures['wall']:.1f} s against the kernels' {figures['kernel_wall']:.1f} s "
                f"({100 * (figures['wall'] / figures['kernel_wall'] - 1):+.1f} %); load average {figures['load'][0]:.2f} "
                f"before, {figures['load'][1]:.2f} after"
            )
        lines.append(
            f"{what}, the cluster beside its peer, the same runs in this process: CPU {there['cpu']:.1f} s / "
            f"{here['cpu']:.1f} s = {there['cpu'] / here['cpu']:.3f}; kernels {there['kernels']:.1f} s / {here['kernels']:.1f} s "
            f"= {there['kernels'] / here['kernels']:.3f}"
        )
    lines.append(f"LocalCluster start-up (apart): {startup:.1f} s wall, the workers loading the cached kernels")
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
