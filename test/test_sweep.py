"""Sweeps (stewart-ros sweep, stewart_ros.sweep): a known answer, bad specs named by their key, the same
table from an interrupted and resumed sweep, from --replay, and from a Dask cluster that loses a worker.

Oracles: the statics of test/reference.py (virtual work on the platform file read as YAML, no
stewart_ros) for the holding forces against payload mass; stewart_ros.simulate run alone (the single-run
reference) for --replay; and, for resume and Dask, the table of the same sweep uninterrupted in this
process (the claim is that the engine changes nothing).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest
import yaml

from stewart_ros.sweep import engine
from stewart_ros.sweep.parameters import SpecError
from stewart_ros.sweep.spec import load, resolve

import reference

REPO = Path(__file__).resolve().parent.parent
STEWART_ROS = [sys.executable, "-m", "stewart_ros.apps.cli"]


def _spec(tmp_path: Path, document: dict, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document))
    return path


def _table(path: Path) -> list[dict]:
    """The rows of a table, NaN as the word (so that equal tables compare equal)."""
    return [
        {k: "nan" if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()}
        for row in pq.read_table(path).to_pylist()
    ]


# A small Monte Carlo over a grid: uncertain payload, sensor noise, several chunks.
SMALL = {
    "trajectory": {"name": "quintic", "duration": 0.05, "target_position": [0.0, 0.0, 0.3925]},
    "duration": 0.06,
    "fixed": {"kd": 60.0},
    "grid": {"kp": [900.0, 2500.0]},
    "random": {
        "n": 5,
        "plant.payload.mass": {"uniform": [0.0, 0.8]},
        "sensor_position_noise": {"uniform": [0.0, 2e-6]},
    },
    "seed": 5,
}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """SMALL run to its end in this process, three runs a chunk: its folder."""
    folder = tmp_path_factory.mktemp("sweep")
    sweep = resolve(SMALL, folder)
    engine.run_sweep(sweep, folder / "out", runs_per_chunk=3)
    return folder / "out"


def test_holding_forces_against_payload_mass_are_the_statics():
    """Held at home (a quintic move to where it starts), each leg's peak force is the static force of
    the platform and its payload, from virtual work on the platform file (test/reference.py)."""
    com = [0.01, -0.02, 0.03]
    masses = [0.0, 0.5, 1.0, 2.0]
    spec = {
        "trajectory": {"name": "quintic", "duration": 0.02},
        "duration": 0.03,
        "fixed": {"payload.com": com},
        "grid": {"payload.mass": masses},
        "metrics": ["peak_force", "max_position_error"],
    }
    sweep = resolve(spec, REPO)
    rows = [engine.run_chunk(sweep, 0, sweep.runs)]
    for k, mass in enumerate(masses):
        expected = np.abs(
            reference.holding_forces(reference.CONTRACT.home, np.eye(3), reference.CONTRACT.with_payload(mass, com))
        )
        got = np.array([rows[0][f"peak_force_{i}"][k] for i in range(1, 7)])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
        assert rows[0]["max_position_error"][k] < 1e-12  # it stays at home
    assert rows[0]["peak_force"][3] > rows[0]["peak_force"][0] + 1.0  # the payload is carried


@pytest.mark.parametrize(
    "change, message",
    [
        ({"grid": {"kpp": [1.0]}}, "grid: unknown parameter kpp"),
        ({"grid": {"kp": []}}, "grid: kp: expected a non-empty list"),
        ({"grid": {"kp": [100.0, -1.0]}}, "grid: kp: must be at least 0"),
        ({"fixed": {"sensor_position_noise": "loud"}}, "fixed: sensor_position_noise: expected a finite number"),
        (
            {"grid": {"publish_rate": [10.0]}},
            "grid: publish_rate: the simulator's parameter publish_rate cannot be swept",
        ),
        ({"fixed": {"sensor_seed": 3}}, "sensor_seed cannot be swept: the sweep seeds"),
        ({"fixed": {"integrator": "leapfrog"}}, "fixed: integrator: expected one of rk4"),
        ({"fixed": {"actuator_max_force": [1.0, 2.0]}}, "fixed: actuator_max_force: expected 6 numbers"),
        ({"grid": {"payload.mass": [0.0, -0.5]}}, "payload.mass = -0.5: payload.mass: must not be negative"),
        ({"grid": {"payload.com.w": [0.1]}}, "payload.com.w: element 'w'"),
        ({"random": {"n": 0, "kp": {"uniform": [1.0, 2.0]}}}, "random: n: expected a whole number >= 1"),
        ({"random": {"n": 3, "kp": {"gaussian": [1.0, 2.0]}}}, "random: kp: expected {uniform"),
        ({"random": {"n": 3, "kp": {"uniform": [-5.0, 2.0]}}}, "random: kp: must be at least 0"),
        ({"random": {"n": 3, "payload": {"uniform": [0.0, 1.0]}}}, "random: payload: not a number"),
        ({"fixed": {"kp": 1.0}, "grid": {"kp": [2.0]}}, "grid: kp is in fixed too"),
        ({"metrics": ["max_position_error", "speed"]}, "metrics: unknown speed"),
        ({"trajectory": "section5"}, "trajectory 'section5': expected one of section3, section4, quintic"),
        ({"duration": -1.0}, "duration: expected a positive number"),
        ({"colour": "red"}, "unknown key(s) colour"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_key(tmp_path, change, message):
    with pytest.raises(SpecError) as caught:
        load(_spec(tmp_path, {**SMALL, **change}))
    assert message in str(caught.value)


def test_a_bad_spec_on_the_command_line_exits_2_and_writes_nothing(tmp_path):
    spec = _spec(tmp_path, {**SMALL, "grid": {"kp": [900.0, -1.0]}})
    done = subprocess.run(
        [*STEWART_ROS, "sweep", str(spec), "-o", str(tmp_path / "out")], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 2 and "grid: kp: must be at least 0" in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_the_table_holds_every_run_with_its_values_seed_index_and_metrics(uninterrupted):
    table = _table(uninterrupted / engine.RESULTS)
    assert [row["run"] for row in table] == list(range(10))
    assert [row["seed_index"] for row in table] == [0, 1, 2, 3, 4] * 2  # each grid point sees the same samples
    assert [row["kp"] for row in table] == [900.0] * 5 + [2500.0] * 5
    masses = [row["plant.payload.mass"] for row in table]
    assert masses[:5] == masses[5:] and len(set(masses)) == 5 and all(0.0 <= m <= 0.8 for m in masses)
    assert all(not row["failed"] and row["failure"] == "" for row in table)
    # The uncertain payload is felt: the heaviest sample tracks worst at either gain.
    for grid_point in (table[:5], table[5:]):
        heaviest = max(grid_point, key=lambda row: row["plant.payload.mass"])
        assert heaviest["max_position_error"] == max(row["max_position_error"] for row in grid_point)
    csv = pa_csv.read_csv(uninterrupted / engine.CSV).to_pylist()
    assert [row["run"] for row in csv] == list(range(10))
    assert all(a["max_position_error"] == b["max_position_error"] for a, b in zip(csv, table))  # shortest round trip
    assert yaml.safe_load((uninterrupted / engine.SPEC).read_text())["runs"] == 10
    assert (uninterrupted / engine.SUMMARY).stat().st_size > 10_000 and not (uninterrupted / engine.CHUNKS).exists()


def test_replay_gives_the_same_row_as_the_table(uninterrupted):
    """Run 7 alone by stewart_ros.simulate (the single-run reference), on the command line: its row."""
    folder = uninterrupted.parent
    spec = _spec(folder, SMALL, "replay.yaml")
    done = subprocess.run(
        [*STEWART_ROS, "sweep", str(spec), "--replay", "7", "-o", str(uninterrupted)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0 and "the same row as run 7" in done.stdout, done.stdout + done.stderr
    row = engine.replay(resolve(SMALL, folder), 7)
    assert {k: "nan" if isinstance(v, float) and math.isnan(v) else v for k, v in row.items()} == _table(
        uninterrupted / engine.RESULTS
    )[7]


def test_an_interrupted_sweep_resumed_gives_the_uninterrupted_table(tmp_path, uninterrupted):
    """Ctrl-C after the second chunk, then --resume (with chunks of another size): the same table, each run
    once; a spec changed since is refused."""
    sweep = resolve(SMALL, tmp_path)
    out = tmp_path / "out"

    def interrupt(done, total):
        if done >= 6:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        engine.run_sweep(sweep, out, runs_per_chunk=3, on_chunk=interrupt)
    assert sorted(p.name for p in (out / engine.CHUNKS).iterdir()) == [
        "runs-000000000-000000003.parquet",
        "runs-000000003-000000006.parquet",
    ]
    assert not (out / engine.RESULTS).exists()
    with pytest.raises(engine.SweepError, match="already holds a sweep"):
        engine.run_sweep(sweep, out)
    with pytest.raises(engine.SweepError, match="holds another sweep .* differs in seed"):
        engine.run_sweep(resolve({**SMALL, "seed": 6}, tmp_path), out, resume=True)
    engine.run_sweep(sweep, out, resume=True, runs_per_chunk=4)
    assert _table(out / engine.RESULTS) == _table(uninterrupted / engine.RESULTS)


# The command line, stopping itself (SIGSTOP) once its first chunk is written: the kill then finds it with
# that chunk alone written, however fast the machine (otherwise the sweep may end before the kill).
_STOP_AFTER_FIRST_CHUNK = """
import os, signal, sys
from stewart_ros.apps import cli
from stewart_ros.sweep import engine
written = engine.write_chunk
def write_then_stop(*args):
    written(*args)
    os.kill(os.getpid(), signal.SIGSTOP)
engine.write_chunk = write_then_stop
sys.exit(cli.main(sys.argv[1:]))
"""


def test_a_killed_sweep_resumed_gives_the_uninterrupted_table(tmp_path, uninterrupted):
    """The command line killed (SIGKILL) once its first chunk is written, then run again with --resume."""
    spec = _spec(tmp_path, SMALL)
    out = tmp_path / "out"
    arguments = ["sweep", str(spec), "-o", str(out), "--chunk", "1"]
    command = [*STEWART_ROS, *arguments]
    process = subprocess.Popen(
        [sys.executable, "-c", _STOP_AFTER_FIRST_CHUNK, *arguments],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        while process.poll() is None and not any((out / engine.CHUNKS).glob("runs-*.parquet")):
            try:
                process.wait(timeout=0.05)
            except subprocess.TimeoutExpired:
                pass
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=60)
    written = list((out / engine.CHUNKS).glob("runs-*.parquet"))
    assert len(written) == 1 and not (out / engine.RESULTS).exists()
    done = subprocess.run([*command, "--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert _table(out / engine.RESULTS) == _table(uninterrupted / engine.RESULTS)


def test_a_dask_cluster_that_loses_a_worker_gives_the_same_table(tmp_path, uninterrupted):
    """On a real LocalCluster of two worker processes, one killed (SIGKILL) after the first chunk: Dask
    runs its chunk again elsewhere, the table is the one made in this process, and the worker started
    in its place loaded the kernels as it joined."""
    distributed = pytest.importorskip("distributed")
    from stewart_ros.sweep import workers

    client, close, _ = engine.open_cluster("local:2")
    try:
        pids = client.run(os.getpid)
        killed = []

        def kill_one(done, total):
            if not killed:  # a worker with a chunk in hand, being run or run and not yet fetched: lost with it
                processing, held = client.processing(), client.has_what()
                chunks = {
                    a: [k for k in (*processing.get(a, ()), *held.get(a, ())) if str(k).startswith("run_chunk")]
                    for a in pids
                }
                busy = {a: sum(1 for k in processing.get(a, ()) if str(k).startswith("run_chunk")) for a in pids}
                address = max((a for a in pids if chunks[a]), key=lambda a: (busy[a], len(chunks[a])))
                os.kill(pids[address], signal.SIGKILL)
                killed.append(chunks[address])

        engine.run_sweep(resolve(SMALL, tmp_path), tmp_path / "out", client=client, runs_per_chunk=1, on_chunk=kill_one)
        # The scheduler's record: a chunk the killed worker had went to another and ran there again.
        story = client.story(*killed[0])
        again = [
            key for key in killed[0] if sum(1 for event in story if event[1] == key and event[3] == "processing") >= 2
        ]
        assert again and isinstance(client, distributed.Client), story
        # The worker its nanny started again loaded the kernels as it joined, as the first two did.
        client.wait_for_workers(2, timeout=120)
        warmed = client.run(workers.warm_seconds)
        assert set(warmed) - set(pids) and all(math.isfinite(seconds) for seconds in warmed.values()), warmed
    finally:
        close()
    assert _table(tmp_path / "out" / engine.RESULTS) == _table(uninterrupted / engine.RESULTS)


def test_the_sweep_needs_no_ros():
    code = (
        "import sys; import stewart_ros.sweep.cli, stewart_ros.sweep.engine, stewart_ros.sweep.spec, stewart_ros.sweep.summary; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces') or m.startswith('stewart_ros.ros')]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_metrics_follow_their_definitions():
    """Two runs of made-up rows (one of 5 rows, one of 4 of its 5): each metric against its README
    definition written here in numpy, the angle of R_d R^T by scipy's Rotation."""
    from scipy.spatial.transform import Rotation

    from stewart_ros.sweep import metrics

    rng = np.random.default_rng(3)
    runs, n, counts = 2, 5, [5, 4]
    times = np.tile(np.arange(n) * 0.1, (runs, 1))
    position, desired_position = rng.normal(0.0, 1e-3, (runs, n, 3)), rng.normal(0.0, 1e-3, (1, n, 3))
    rotation = Rotation.from_rotvec(rng.normal(0.0, 0.02, (runs * n, 3))).as_matrix().reshape(runs, n, 3, 3)
    desired_rotation = Rotation.from_rotvec(rng.normal(0.0, 0.02, (n, 3))).as_matrix()[None]
    applied, rates = rng.normal(0.0, 50.0, (runs, n, 6)), rng.normal(0.0, 0.1, (runs, n, 6))
    # Run 0 is within the tolerance from row 3 on: it settles 0.1 s after the motion's end at 0.2 s.
    position[0, 3:], rotation[0, 3:] = desired_position[0, 3:], desired_rotation[0, 3:]
    rows = metrics.Rows(
        times,
        position,
        rotation,
        applied,
        rates,
        np.broadcast_to(desired_position, (runs, n, 3)),
        np.broadcast_to(desired_rotation, (runs, n, 3, 3)),
    )
    got = metrics.compute(metrics.METRICS, rows, counts, 0.2, (1e-4, 1e-3), [0, 3], ["", ""])
    for b, m in enumerate(counts):
        e_p = np.linalg.norm(desired_position[0, :m] - position[b, :m], axis=1)
        e_o = Rotation.from_matrix(desired_rotation[0, :m] @ np.swapaxes(rotation[b, :m], 1, 2)).magnitude()
        tau = applied[b, :m]
        expected = {
            "max_position_error": e_p.max(),
            "rms_position_error": np.sqrt(np.mean(e_p**2)),
            "max_orientation_error": e_o.max(),
            "rms_orientation_error": np.sqrt(np.mean(e_o**2)),
            "peak_force": np.abs(tau).max(),
            "rms_force": np.sqrt(np.mean(tau**2)),
            "peak_power": np.abs(tau * rates[b, :m]).sum(axis=1).max(),
            **{f"peak_force_{i + 1}": np.abs(tau[:, i]).max() for i in range(6)},
        }
        for name, value in expected.items():
            assert got[name][b] == pytest.approx(value, rel=1e-12, abs=1e-15), (b, name)
    assert got["settling_time"][0] == pytest.approx(0.1, abs=1e-12)
    assert math.isnan(got["settling_time"][1])  # its last row is outside: it never settles within the run
    assert got["end_stop_contacts"] == [0, 3] and got["failed"] == [False, False]


def test_a_spec_file_reads_1e_5_as_a_number(tmp_path):
    """PyYAML reads 1e-5 (no dot) as a string; a spec file takes it as the number anyone means."""
    path = tmp_path / "noise.yaml"
    path.write_text(
        "trajectory: {name: quintic, duration: 0.02}\nduration: 0.02\n"
        "random: {n: 2, sensor_position_noise: {uniform: [0.0, 1e-5]}}\nfixed: {kd: 2e1}\n"
    )
    sweep = load(path)
    assert sweep.random[0][1:] == ("uniform", 0.0, 1e-5)
    assert [values for key, values in sweep.fixed.items() if key.text == "kd"] == [20.0]
