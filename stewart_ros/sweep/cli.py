"""``stewart-ros sweep SPEC.yaml -o DIR [--dask ADDRESS | --dask local[:N]] [--resume] [--replay I]``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

SPEC_HELP = """Run a parameter sweep or a Monte Carlo of the closed loop (the simulator with its computed-torque
controller) in chunks on the batch kernels: in this process, or on a Dask cluster.

The spec (YAML) names the platform file, the trajectory (section3, section4, quintic or a CSV file)
and the duration; grid: (every combination of the listed values) and/or random: (n samples, each
parameter {uniform: [lo, hi]} or {normal: [mu, sigma]}) with a seed; fixed: values of every run;
metrics: by name. Parameters: any of the simulator's and its controller's by their node names (kp,
actuator_time_constant, sensor_position_noise, ...), wrench and wrench_frame, and the platform file's
fields by dotted path (payload.mass, payload.com.x, ...; plant.payload.mass for the simulated platform
alone). DIR gets results.parquet and results.csv (one row per run: its parameters, seed index and
metrics), spec.yaml (the spec resolved) and summary.png. The README has worked examples.

Exit codes: 0 done, 2 a bad spec or option (the message names the key), 1 a run or the engine failed,
130 interrupted (the chunks done are kept: --resume goes on)."""


def add_sweep_command(commands) -> None:
    sweep = commands.add_parser(
        "sweep",
        help="many closed-loop runs: a parameter grid, a Monte Carlo, on Dask",
        description=SPEC_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sweep.add_argument("spec", metavar="SPEC.yaml", help="the sweep's spec")
    sweep.add_argument("-o", "--output", metavar="DIR", help="output folder (needed unless --replay)")
    sweep.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on Dask: local or local:N (a LocalCluster of N worker "
        "processes, default one per core), or tcp://HOST:PORT of a running scheduler (dask scheduler; "
        "dask worker tcp://HOST:PORT --nthreads 1); default: in this process",
    )
    sweep.add_argument(
        "--resume", action="store_true", help="go on with an interrupted sweep in DIR (its chunks are kept)"
    )
    sweep.add_argument(
        "--chunk",
        type=int,
        metavar="RUNS",
        help="runs per chunk (default: about a second of work each, "
        "and a few chunks per Dask worker); each chunk is written when it is done",
    )
    sweep.add_argument(
        "--replay",
        type=int,
        metavar="I",
        help="run I alone (stewart_ros.simulate) and print its row; with -o, compare it with the table's",
    )
    sweep.set_defaults(run=command_sweep)


def command_sweep(args) -> int:
    from stewart_ros.sweep.engine import SweepError
    from stewart_ros.sweep.parameters import SpecError
    from stewart_ros.sweep.spec import load

    try:
        sweep = load(args.spec)
    except SpecError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    try:
        if args.replay is not None:
            return _replay(sweep, args)
        if not args.output:
            print("error: -o DIR is needed (where the results go)", file=sys.stderr)
            return 2
        if args.chunk is not None and args.chunk < 1:
            print(f"error: --chunk must be at least 1 run, got {args.chunk}", file=sys.stderr)
            return 2
        return _run(sweep, args)
    except (SweepError, SpecError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2 if isinstance(error, SpecError) else 1


def _replay(sweep, args) -> int:
    import pyarrow.parquet as pq

    from stewart_ros.sweep.engine import RESULTS, replay

    row = replay(sweep, args.replay)
    width = max(len(name) for name in row)
    for name, value in row.items():
        print(f"{name:<{width}}  {value!r}")
    if not args.output:
        return 0
    results = Path(args.output) / RESULTS
    if not results.exists():
        print(f"error: {results}: no table to compare with", file=sys.stderr)
        return 1
    table = pq.read_table(results, filters=[("run", "=", args.replay)]).to_pylist()
    if len(table) != 1:
        print(f"error: {results} has no run {args.replay}", file=sys.stderr)
        return 1
    differ = [name for name, value in row.items() if not _same(table[0].get(name), value)]
    if differ:
        print(f"differs from {results} in: {', '.join(differ)}", file=sys.stderr)
        return 1
    print(f"the same row as run {args.replay} of {results}")
    return 0


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _run(sweep, args) -> int:
    from tqdm import tqdm

    from stewart_ros.sweep import engine

    out = Path(args.output)
    client, close, startup = None, lambda: None, 0.0
    if args.dask:
        print(f"starting Dask ({args.dask}) ...", file=sys.stderr, flush=True)
        client, close, startup = engine.open_cluster(args.dask)
        print(f"Dask ready in {startup:.1f} s: {len(client.nthreads())} workers", file=sys.stderr, flush=True)
    bar = tqdm(total=sweep.runs, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True)
    started = time.perf_counter()

    def on_chunk(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    try:
        timings = engine.run_sweep(
            sweep, out, client=client, resume=args.resume, on_chunk=on_chunk, runs_per_chunk=args.chunk
        )
    except KeyboardInterrupt:
        bar.close()
        print(
            f"interrupted: the chunks done are in {out / engine.CHUNKS}; `stewart-ros sweep {args.spec} -o {out} --resume` "
            "goes on from there",
            file=sys.stderr,
        )
        return 130
    finally:
        bar.close()
        close()
    print(
        f"{sweep.runs} runs in {time.perf_counter() - started:.1f} s (runs {timings['runs']:.1f} s, table and summary "
        f"{timings['assemble']:.1f} s{f', Dask start-up {startup:.1f} s before' if args.dask else ''})"
    )
    for name in (engine.RESULTS, engine.CSV, engine.SPEC, engine.SUMMARY):
        print(f"wrote {out / name}")
    return 0
