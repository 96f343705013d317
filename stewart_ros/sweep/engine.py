"""Running a sweep: its runs in chunks on the batch kernels, in this process or on a Dask cluster, each
chunk written when it is done, and the table assembled from them.

A chunk is a contiguous range of runs, simulated by stewart_ros.simulate_batch and reduced to one row
per run (its parameters, seed index and metrics) where it ran: a Dask worker returns its rows, and only
this process writes DIR (workers share no disk). Each chunk is written to DIR/chunks/runs-START-STOP.parquet
through a temporary file and a rename, so a chunk is there whole or not at all; an interrupted sweep
(Ctrl-C, a killed process) goes on with ``resume`` from the runs no chunk holds, and the table is made
from the chunks in the order of their runs, each run exactly once. Every run's row depends on its
values and its seed only, not on its chunk, its engine or its threads: the same sweep gives the same
table on every engine.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import yaml

from stewart_ros.model.platform import PlatformError
from stewart_ros.sweep import metrics
from stewart_ros.sweep.parameters import RunBuilder, SpecError
from stewart_ros.sweep.spec import Sweep

RESULTS, CSV, SPEC, SUMMARY, CHUNKS = "results.parquet", "results.csv", "spec.yaml", "summary.png", "chunks"
# Chunks are sized for this much work each, from this estimate of a closed-loop physics step: a sizing,
# not a promise. A chunk costs about 7 ms of CPU beyond its runs (sampling and checking the motion, its
# arrays, a Parquet file, a Dask task): 0.7 % of 1 s of work, 0.2 % of 4 s. An interruption loses at
# most one chunk in flight per worker.
CHUNK_SECONDS = 4.0
STEP_SECONDS = 15e-6
MAX_CHUNK_RUNS = 512  # and the chunk's recorded rows stay a few tens of MB
_RECORD = ("position", "rotation", "applied", "leg_rates", "desired")
_CHUNK_NAME = re.compile(r"runs-(\d{9})-(\d{9})\.parquet")
# simulate's defaults, for the runs of a chunk that leave a parameter to them.
_DEFAULTS = {
    "kp": 2500.0,
    "kd": 100.0,
    "control_period": 1e-3,
    "physics_step": 1e-3,
    "integrator": "rk4",
    "force_limit_policy": "clamp",
    "viscous_friction": 0.0,
    "coulomb_friction": 0.0,
    "coulomb_velocity": 1e-3,
    "wrench_frame": "base",
}


class SweepError(RuntimeError):
    """A sweep that cannot go on (its output folder holds another sweep, a run refused its inputs)."""


def chunk_runs(sweep: Sweep, workers: int = 1) -> int:
    """Runs per chunk: about CHUNK_SECONDS of work (at least one run), fewer where that leaves some
    workers of a cluster without a few chunks each."""
    steps = sweep.duration / float(sweep.fixed.get(_key(sweep, "physics_step"), 1e-3) or 1e-3)
    per_run = max(steps, 1.0) * STEP_SECONDS
    runs = max(1, min(MAX_CHUNK_RUNS, int(CHUNK_SECONDS / per_run)))
    if workers > 1:
        runs = min(runs, max(1, math.ceil(sweep.runs / (4 * workers)), math.ceil(0.1 / per_run)))
    return runs


def _key(sweep: Sweep, name: str):
    return next((key for key in sweep.fixed if key.text == name), None)


# -- one chunk, where it runs -----------------------------------------------------------------------------


def _value_text(value):
    """A parameter's value as the table holds it: numbers and words as they are, arrays as JSON."""
    return json.dumps(value) if isinstance(value, (list, tuple)) else value


def run_chunk(sweep: Sweep, start: int, stop: int, threads: int | None = None) -> dict[str, list]:
    """The rows of runs start .. stop - 1, by column: run, seed_index, the parameters, the metrics."""
    from stewart_ros.sim.batch import simulate_batch

    builder = RunBuilder(sweep.platform)
    runs = range(start, stop)
    inputs = []
    for run, values in zip(runs, sweep.rows(start, stop)):
        try:
            inputs.append((values, builder.build(values)))
        except (PlatformError, ValueError) as error:
            raise SweepError(f"run {run} ({_described(values)}): {error}") from None
    arguments = {
        name: [run_inputs.simulate.get(name, default) for _, run_inputs in inputs]
        for name, default in _DEFAULTS.items()
    }
    known = [run_inputs.simulate.get("feedforward_wrench") for _, run_inputs in inputs]
    wrench = [run_inputs.wrench for _, run_inputs in inputs]
    try:
        batch = simulate_batch(
            sweep.trajectory,
            duration=sweep.duration,
            platform=[r.platform for _, r in inputs],
            controller_platform=[r.controller_platform for _, r in inputs],
            initial_state=[r.initial_state for _, r in inputs],
            actuators=[r.actuators for _, r in inputs],
            sensors=[r.sensors for _, r in inputs],
            seed=[sweep.noise_seed(run) for run in runs],
            wrench=[np.zeros(6) if w is None else w for w in wrench],
            feedforward_wrench=[np.zeros(6) if w is None else w for w in known],
            threads=threads,
            record=_RECORD,
            **arguments,
        )
    except ValueError as error:
        match = re.match(r"run (\d+): (.*)", str(error), re.S)
        if match:
            run = start + int(match.group(1))
            raise SweepError(f"run {run} ({_described(sweep.values(run))}): {match.group(2)}") from None
        raise SweepError(str(error)) from None
    rows = metrics.Rows(
        batch.times,
        batch.position,
        batch.rotation,
        batch.applied,
        batch.leg_rates,
        batch.desired.position,
        batch.desired.rotation,
    )
    table: dict[str, list] = {"run": list(runs), "seed_index": [sweep.seed_index(run) for run in runs]}
    for key in sweep.keys:
        table[key.text] = [_value_text(values[key]) for values, _ in inputs]
    table.update(
        metrics.compute(
            sweep.metrics,
            rows,
            batch.rows,
            sweep.reference_end,
            sweep.settle_tolerance,
            batch.end_stop_contacts,
            list(batch.reason),
        )
    )
    return table


def _described(values: dict) -> str:
    return ", ".join(f"{key.text} = {value!r}" for key, value in values.items())


def replay(sweep: Sweep, run: int) -> dict:
    """Run ``run`` alone, by stewart_ros.simulate (the single-run reference, not the batch): its row."""
    from stewart_ros.model.dynamics import packed_constants
    from stewart_ros.model.kinematics import legs_of_states
    from stewart_ros.model.layout import STATE, STATE_SIZE, pack_fields
    from stewart_ros.model.state import PlatformState
    from stewart_ros.sim.api import simulate

    values = sweep.values(run)
    try:
        inputs = RunBuilder(sweep.platform).build(values)
        result = simulate(sweep.trajectory, duration=sweep.duration, seed=sweep.noise_seed(run), **inputs.arguments())
    except (PlatformError, ValueError) as error:
        raise SweepError(f"run {run}: {error}") from None
    n = len(result.times)
    states = pack_fields(
        np.empty((n, STATE_SIZE)),
        STATE,
        PlatformState(result.position, result.rotation, result.velocity, result.angular_velocity),
    )
    lengths, rates = np.empty((n, 6)), np.empty((n, 6))
    legs_of_states(
        packed_constants(inputs.platform), states, lengths, rates
    )  # the rates the kernels record, by legs_into
    rows = metrics.Rows(
        *(
            x[None]
            for x in (
                result.times,
                result.position,
                result.rotation,
                result.applied,
                rates,
                result.desired.position,
                result.desired.rotation,
            )
        )
    )
    row = {
        "run": run,
        "seed_index": sweep.seed_index(run),
        **{key.text: _value_text(values[key]) for key in sweep.keys},
    }
    figures = metrics.compute(
        sweep.metrics,
        rows,
        [n],
        sweep.reference_end,
        sweep.settle_tolerance,
        [result.end_stop_contacts],
        [result.fault or ""],
    )
    row.update({name: values[0] for name, values in figures.items()})
    return row


# -- the output folder ------------------------------------------------------------------------------------


def _write_atomically(path: Path, write: Callable[[Path], None]) -> None:
    """write(temporary path) then rename it to path: a reader finds it whole or not at all."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _chunk_table(columns: dict[str, list]) -> pa.Table:
    return pa.table({name: pa.array(values) for name, values in columns.items()})


def prepare(sweep: Sweep, out: Path, resume: bool) -> list[tuple[int, int]]:
    """The output folder made ready (spec.yaml written, or compared for a resume): the ranges of runs
    that no chunk holds yet."""
    out.mkdir(parents=True, exist_ok=True)
    chunks = out / CHUNKS
    spec_path = out / SPEC
    resolved = yaml.safe_dump(sweep.resolved, sort_keys=False)
    if spec_path.exists():
        if not resume:
            raise SweepError(
                f"{out} already holds a sweep ({spec_path}): --resume to go on with it, or choose another -o"
            )
        stored = yaml.safe_load(spec_path.read_text())
        if stored != yaml.safe_load(resolved):
            changed = sorted(
                k for k in set(stored) | set(sweep.resolved) if stored.get(k) != yaml.safe_load(resolved).get(k)
            )
            raise SweepError(
                f"{out} holds another sweep (its {SPEC} differs in {', '.join(changed)}): resume it with its "
                f"own spec, or choose another -o"
            )
    elif resume and any(out.iterdir()):
        raise SweepError(f"{out} has no {SPEC}: nothing to resume")
    else:
        _write_atomically(spec_path, lambda path: path.write_text(resolved))
    chunks.mkdir(exist_ok=True)
    for stale in chunks.glob(".*.tmp"):  # of a process killed while writing
        stale.unlink(missing_ok=True)
    done = sorted(_chunk_ranges(chunks))
    missing, position = [], 0
    for start, stop in done + [(sweep.runs, sweep.runs)]:
        if start > position:
            missing.append((position, start))
        position = max(position, stop)
    return missing


def _chunk_ranges(chunks: Path) -> list[tuple[int, int]]:
    ranges = []
    for path in chunks.iterdir():
        match = _CHUNK_NAME.fullmatch(path.name)
        if match:
            ranges.append((int(match.group(1)), int(match.group(2))))
    return ranges


def write_chunk(out: Path, start: int, stop: int, columns: dict[str, list]) -> None:
    table = _chunk_table(columns)
    _write_atomically(out / CHUNKS / f"runs-{start:09d}-{stop:09d}.parquet", lambda path: pq.write_table(table, path))


def assemble(sweep: Sweep, out: Path) -> None:
    """results.parquet and results.csv from the chunks, in run order, each run once (SweepError where
    runs are missing or held twice); then the chunks go."""
    ranges = sorted(_chunk_ranges(out / CHUNKS))
    position = 0
    for start, stop in ranges:
        if start != position:
            raise SweepError(
                f"runs {position} to {start - 1} are missing"
                if start > position
                else f"runs {start} to {min(stop, position) - 1} are held twice in {out / CHUNKS}"
            )
        position = stop
    if position != sweep.runs:
        raise SweepError(f"runs {position} to {sweep.runs - 1} are missing")
    paths = [out / CHUNKS / f"runs-{start:09d}-{stop:09d}.parquet" for start, stop in ranges]
    schema = pq.read_schema(paths[0])

    def tables():
        for path in paths:  # one chunk in memory at a time
            table = pq.read_table(path)
            yield table.cast(schema) if table.schema != schema else table

    def write_parquet(path: Path) -> None:
        with pq.ParquetWriter(path, schema) as writer:
            for table in tables():
                writer.write_table(table)

    def write_csv(path: Path) -> None:
        with pa_csv.CSVWriter(path, schema) as writer:
            for table in tables():
                writer.write_table(table)

    _write_atomically(out / RESULTS, write_parquet)
    _write_atomically(out / CSV, write_csv)
    for path in paths:
        path.unlink()
    (out / CHUNKS).rmdir()


# -- the engines ---------------------------------------------------------------------------------------------


def _chunks(missing: list[tuple[int, int]], size: int) -> list[tuple[int, int]]:
    return [(start, min(start + size, stop)) for begin, stop in missing for start in range(begin, stop, size)]


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    *,
    client=None,
    resume: bool = False,
    threads: int | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
    runs_per_chunk: int | None = None,
) -> dict:
    """Run the sweep into ``out`` (in this process on the kernels' threads, or on the Dask ``client``'s
    cluster, one kernel thread per task), writing each chunk as it is done, then the table and
    summary.png. ``on_chunk(runs done, runs in all)`` after each chunk. Returns timings (s): "runs"
    (the chunks' work, from the first submitted to the last written) and "assemble"."""
    out = Path(out)
    missing = prepare(sweep, out, resume)
    workers = 1 if client is None else max(1, sum(client.nthreads().values()))
    size = runs_per_chunk or chunk_runs(sweep, workers)
    chunks = _chunks(missing, size)
    done = sweep.runs - sum(stop - start for start, stop in missing)
    started = time.perf_counter()

    def finished(start: int, stop: int, columns: dict) -> None:
        nonlocal done
        write_chunk(out, start, stop, columns)
        done += stop - start
        if on_chunk is not None:
            on_chunk(done, sweep.runs)

    if client is None:
        for start, stop in chunks:
            finished(start, stop, run_chunk(sweep, start, stop, threads))
    else:
        _on_cluster(client, sweep, chunks, finished, workers)
    timings = {"runs": time.perf_counter() - started}
    started = time.perf_counter()
    assemble(sweep, out)
    from stewart_ros.sweep.summary import write_summary

    write_summary(sweep, out / RESULTS, out / SUMMARY)
    timings["assemble"] = time.perf_counter() - started
    return timings


def _on_cluster(client, sweep: Sweep, chunks: list[tuple[int, int]], finished, workers: int) -> None:
    """The chunks as Dask tasks, a few per worker in flight at a time (a lost worker's task is Dask's to
    run again elsewhere), each written here as it comes back."""
    from distributed import as_completed

    shared = client.scatter(sweep, broadcast=True)
    pending = iter(chunks)
    ranges = {}
    flight = as_completed()
    try:
        for start, stop in _take(pending, 2 * workers):
            future = client.submit(run_chunk, shared, start, stop, 1, pure=False)
            ranges[future.key] = (start, stop)
            flight.add(future)
        for future in flight:
            start, stop = ranges.pop(future.key)
            try:
                columns = future.result()
            except SweepError:
                raise
            except Exception as error:  # a task that failed on the cluster: what it raised, named
                raise SweepError(
                    f"runs {start} to {stop - 1} failed on the cluster: {type(error).__name__}: {error}"
                ) from error
            finished(start, stop, columns)
            del future, columns
            for start, stop in _take(pending, 1):
                next_future = client.submit(run_chunk, shared, start, stop, 1, pure=False)
                ranges[next_future.key] = (start, stop)
                flight.add(next_future)
    finally:
        with contextlib.suppress(Exception):
            client.cancel(list(flight.futures), force=True)


def _take(iterator, count: int) -> list:
    items = []
    for item in iterator:
        items.append(item)
        if len(items) == count:
            break
    return items


# The Dask settings of a LocalCluster the sweep starts (and of its client): see open_cluster.
QUIET_DASK = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.deploy.cluster-repr-interval": "5s",
    "distributed.client.scheduler-info-interval": "10s",
    # It would move the broadcast sweep's replicas about; the sweep holds no other data on the cluster.
    "distributed.scheduler.active-memory-manager.start": False,
}


def open_cluster(address: str):
    """(client, close, start-up seconds) of --dask ADDRESS: "local" or "local:N" starts a LocalCluster of N
    worker processes (default: one per core), one thread each; another address is an existing
    scheduler's (tcp://HOST:PORT). Every worker, those that join later too, loads the batch kernels before
    its first chunk (stewart_ros.sweep.workers)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    started = time.perf_counter()
    cluster = None
    # Dask's housekeeping costs CPU beside the kernels: its statistical profiler samples each worker's
    # task thread every 10 ms, and the event loops tick every 20 ms (together 5-7 % of a core per
    # process here, idle). A sweep's tasks are long and opaque: neither tells anything about them.
    # With the monitors' intervals stretched too, the idle cluster of two workers and its client cost
    # 1.4 % of a core instead of 2.5 % (all four processes and the nannies, measured here).
    with dask.config.set(QUIET_DASK):
        if address == "local" or address.startswith("local:"):
            count = address.partition(":")[2]
            if count and not (count.isdigit() and int(count) >= 1):
                raise SpecError(f"--dask {address}: expected local or local:N with N >= 1 workers")
            cluster = LocalCluster(
                n_workers=int(count) if count else os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )  # any free port: others may run one
            client = Client(cluster)
        else:
            client = Client(address, timeout=30)
    from stewart_ros.sweep.workers import WarmKernels

    client.register_plugin(WarmKernels())  # set up on each worker there is (waited for) and on those to come

    def close() -> None:
        client.close()
        if cluster is not None:
            cluster.close()

    return client, close, time.perf_counter() - started
