"""stewart_ros.viz: what a state looks like in Rerun, and where the stamp-less commands go."""

from __future__ import annotations

import datetime

import numpy as np
import pytest
import rerun as rr
from hypothesis import given, settings
from hypothesis import strategies as st

from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.rotations import euler_to_matrix
from stewart_ros.viz import batching, scene
from stewart_ros.viz.matching import CommandPlacer
from stewart_ros.viz.paths import PathTrail, trails

MS = 1_000_000  # ns
MAX_FORCE = 200.0


def lockstep_run(steps: int, seed: int):
    """Commands c_k answering the state at k ms, and the joint states at (k + 1) ms that report the
    clamped c_k as applied over the step from k ms."""
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-1.5 * MAX_FORCE, 1.5 * MAX_FORCE, (steps, 6))
    joints = [(0, np.zeros(6))] + [((k + 1) * MS, np.clip(commands[k], -MAX_FORCE, MAX_FORCE)) for k in range(steps)]
    return commands, joints


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    steps=st.integers(2, 60),
    lag=st.integers(-8, 8),
    jitter=st.integers(0, 4),
    lost=st.sets(st.integers(2, 59), max_size=5),
)
def test_a_command_is_placed_at_the_step_it_was_applied_over_whatever_the_arrival_order(seed, steps, lag, jitter, lost):
    """Each topic keeps its own order; between them any interleaving (a command up to 8 states early
    or late, with jitter), and some joint states lost after the first two (the step is learnt from
    two consecutive ones). Every placement is right, and every command whose joint state arrived is
    placed."""
    commands, joints = lockstep_run(steps, seed)
    rng = np.random.default_rng(seed + 1)
    arrivals = [(k + 1 + lag + rng.integers(0, jitter + 1), 1, ("command", k)) for k in range(steps)]
    arrivals += [(k, 0, ("joint", k)) for k in range(len(joints)) if k not in lost]
    arrivals.sort(key=lambda a: (a[0], a[1]))
    # Per-topic order must hold (DDS keeps a writer's order): sort each topic's events back in order.
    events = [e for *_, e in arrivals]
    order = {
        "command": iter(sorted(k for kind, k in events if kind == "command")),
        "joint": iter(sorted(k for kind, k in events if kind == "joint")),
    }
    events = [(kind, next(order[kind])) for kind, _ in events]
    placer, placed = CommandPlacer(MAX_FORCE), []
    for kind, k in events:
        hit = placer.command(commands[k]) if kind == "command" else placer.joint_state(*joints[k])
        if hit is not None:
            placed.append(hit)
    by_stamp = {stamp: forces for stamp, forces in placed}
    assert len(by_stamp) == len(placed)  # one command per step
    for stamp, forces in placed:
        assert stamp % MS == 0
        np.testing.assert_array_equal(forces, commands[stamp // MS])  # unclamped, at the step it answers
    # The step of c_k is known once joint state k + 1 and one other joint state have arrived.
    reported = {k for k in range(steps) if k + 1 not in lost}
    assert len(placed) >= len(reported) - 1, (len(placed), len(reported))


def test_a_replaced_or_rejected_command_is_not_placed():
    placer = CommandPlacer(MAX_FORCE)
    first, second, rejected = np.full(6, 10.0), np.full(6, 20.0), np.full(6, 300.0)
    assert placer.joint_state(0, np.zeros(6)) is None
    assert placer.command(first) is None and placer.command(second) is None
    stamp, forces = placer.joint_state(1 * MS, second)  # the simulator took the newer one
    assert stamp == 0 and np.array_equal(forces, second)
    assert placer.joint_state(2 * MS, second) is None  # held: the step shows no new command
    assert placer.command(first) is None  # ... and an old command does not take a held step
    assert placer.command(rejected) is None
    assert placer.joint_state(3 * MS, second) is None  # rejected: the simulator kept the held force


def test_a_clamped_command_is_placed_with_what_was_asked():
    placer = CommandPlacer(MAX_FORCE)
    asked = np.array([250.0, -250.0, 10.0, 0.0, 199.0, -201.0])
    placer.joint_state(0, np.zeros(6))
    placer.joint_state(1 * MS, np.clip(asked, -MAX_FORCE, MAX_FORCE))  # the joint state came first
    stamp, forces = placer.command(asked)
    assert stamp == 0 and np.array_equal(forces, asked)


def _logged(rrd, entity: str, column: str) -> list:
    from rerun.chunk import RrdReader

    values = []
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static and chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                values += batch.column(column).to_pylist()
    return values


@pytest.fixture
def recording(tmp_path):
    rrd = tmp_path / "state.rrd"
    stream = rr.RecordingStream("test_rerun_logging")
    stream.save(rrd)
    yield stream, rrd


def test_a_leg_at_a_stroke_limit_is_drawn_thicker_and_labelled(recording):
    stream, rrd = recording
    platform = paper_platform()
    # Straight down until the shortest leg is at the minimum length: a pose on the limit.
    drop = min(leg_lengths(platform, platform.home_position, np.eye(3))) - platform.min_leg_length
    position = platform.home_position
    low = position.copy()
    for _ in range(50):  # legs are not vertical: iterate the drop to the exact limit
        low[2] -= drop
        drop = min(leg_lengths(platform, low, np.eye(3))) - platform.min_leg_length
    lengths = leg_lengths(platform, low, np.eye(3))
    assert abs(lengths.min() - platform.min_leg_length) < 1e-12
    batching.log_state(0.0, position, np.eye(3), platform=platform, recording=stream)
    batching.log_state(0.1, low, np.eye(3), platform=platform, recording=stream)
    stream.flush()
    stream.disconnect()
    radii = _logged(rrd, "/world/legs", "LineStrips3D:radii")
    labels = _logged(rrd, "/world/legs", "LineStrips3D:labels")
    assert radii[0] == pytest.approx([scene.LEG_RADIUS] * 6)
    assert all("at limit" not in label for label in labels[0])
    at_limit = np.abs(lengths - platform.min_leg_length) < 1e-9
    assert at_limit.all()  # a pure drop: all six legs equally long
    assert radii[1] == pytest.approx([scene.AT_LIMIT_RADIUS] * 6)
    assert labels[1] == [f"leg_{i} at limit" for i in range(1, 7)]


def test_pose_and_twist_series_are_in_the_documented_units(recording):
    stream, rrd = recording
    platform = paper_platform()
    angle = np.radians(5.0)
    rotation = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])  # about x
    batching.log_state(np.timedelta64(7, "ms"), platform.home_position, rotation, platform=platform, recording=stream)
    batching.log_twist(np.timedelta64(7, "ms"), [0.1, 0.0, 0.0], [0.0, 0.0, np.pi], recording=stream)
    stream.flush()
    stream.disconnect()
    assert _logged(rrd, "/plots/pose/position", "Scalars:scalars")[0] == pytest.approx(platform.home_position)
    assert _logged(rrd, "/plots/pose/orientation", "Scalars:scalars")[0] == pytest.approx([5.0, 0.0, 0.0])
    assert _logged(rrd, "/plots/velocity/linear/actual", "Scalars:scalars")[0] == pytest.approx([0.1, 0.0, 0.0])
    assert _logged(rrd, "/plots/velocity/angular/actual", "Scalars:scalars")[0] == pytest.approx([0.0, 0.0, 180.0])
    assert _logged(rrd, "/plots/velocity/angular/actual", "sim_time") == [datetime.timedelta(milliseconds=7)]


def test_forces_are_drawn_to_the_scale_of_the_forces_present_and_the_legend_says_it(recording):
    """Live (no scale given) the scale is the largest |force| so far rounded up to 1, 2 or 5 x 10^n
    N: colours full at the scale, arrows ARROW_LENGTH_AT_SCALE long at it; the legend is logged when
    the scale changes. With a scale given (a whole bag), that one."""
    stream, rrd = recording
    platform = paper_platform()
    rotation = np.eye(3)
    small = np.array([3.9, 2.5, -1.0, 0.0, 2.0, 3.0])  # largest 3.9 N: scale 5 N
    large = np.array([12.0, 2.5, -1.0, 0.0, 2.0, 3.0])  # 12 N: scale 20 N
    for k, forces in enumerate((small, small, large)):
        batching.log_state(
            0.1 * k, platform.home_position, rotation, forces=forces, platform=platform, recording=stream
        )
    given = rr.RecordingStream("test_rerun_logging_given")
    given_rrd = rrd.with_name("given.rrd")
    given.save(given_rrd)
    batching.log_state(
        0.0, platform.home_position, rotation, forces=large, platform=platform, recording=given, force_scale=50.0
    )
    for s in (stream, given):
        s.flush()
        s.disconnect()
    arrows = [
        np.linalg.norm(np.array(v, dtype=float), axis=1) for v in _logged(rrd, "/world/legs/force", "Arrows3D:vectors")
    ]
    np.testing.assert_allclose(arrows[0], 0.1 * np.abs(small) / 5.0, rtol=1e-6)
    np.testing.assert_allclose(arrows[2], 0.1 * np.abs(large) / 20.0, rtol=1e-6)
    legends = _logged(rrd, "/world/legend", "Points3D:labels")
    assert len(legends) == 2 and "= 5 N" in legends[0][0] and "= 20 N" in legends[1][0], legends
    assert "100 mm arrow" in legends[0][0] and "red push" in legends[0][0] and "blue pull" in legends[0][0]
    colours = [np.array(c, dtype=np.int64) for c in _logged(rrd, "/world/legs", "LineStrips3D:colors")]
    # Packed RGBA: red in the top byte. Grey (150) at 0 N, more red for a push, blue for a pull.
    red, blue = colours[0] >> 24 & 0xFF, colours[0] >> 8 & 0xFF
    assert red[3] == blue[3] == 150
    assert red[0] > red[1] > 150 and blue[2] > 150 and red[2] < 150
    np.testing.assert_allclose(
        np.linalg.norm(np.array(_logged(given_rrd, "/world/legs/force", "Arrows3D:vectors")[0], dtype=float), axis=1),
        0.1 * np.abs(large) / 50.0,
        rtol=1e-6,
    )
    assert "= 50 N" in _logged(given_rrd, "/world/legend", "Points3D:labels")[0][0]


def test_force_scale_is_a_round_number_at_or_above_the_peak():
    expected = {0.3: 0.5, 1.0: 1.0, 1.01: 2.0, 2.0: 2.0, 3.94: 5.0, 5.0: 5.0, 5.01: 10.0, 13.0: 20.0, 200.0: 200.0}
    for peak, scale in expected.items():
        assert scene.force_scale(peak) == pytest.approx(scale), peak
    assert scene.force_scale(0.0) > 0


def test_leg_lengths_are_plotted_in_mm(recording):
    stream, rrd = recording
    platform = paper_platform()
    batching.log_state(0.0, platform.home_position, np.eye(3), platform=platform, recording=stream)
    batching.log_leg_series(0.1, lengths=np.full(6, 0.35), recording=stream)
    stream.flush()
    stream.disconnect()
    lengths = _logged(rrd, "/plots/leg_lengths", "Scalars:scalars")
    np.testing.assert_allclose(lengths[0], leg_lengths(platform, platform.home_position, np.eye(3)) * 1e3, rtol=1e-6)
    np.testing.assert_allclose(lengths[1], np.full(6, 350.0), rtol=1e-6)


def _rows(rrd) -> dict:
    """(entity, column) -> [(sim_time ns, value)] of the temporal chunks, in file order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows = {}
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times = batch.column("sim_time").cast(pa.int64()).to_pylist()
        for name in batch.schema.names:
            if ":" in name:
                rows.setdefault((chunk.entity_path, name), []).extend(
                    (t, v) for t, v in zip(times, batch.column(name).to_pylist()) if v is not None
                )
    return rows


def test_a_batch_logs_the_rows_of_the_functions_for_one_state(tmp_path):
    """StateBatch across several flushes (states with and without forces, given lengths and limits,
    a scale that grows) writes the rows the per-state functions write, one state at a time."""
    platform = paper_platform()
    rng = np.random.default_rng(7)
    states = []
    for k in range(23):
        forces = rng.normal(0.0, 2.0 * (k + 1), 6) if k % 5 != 2 else None
        lengths = rng.uniform(0.3, 0.4, 6) if k % 4 == 0 else None
        at_limit = rng.uniform(size=6) > 0.5 if k % 6 == 0 else None
        rotation = euler_to_matrix(rng.normal(0.0, 0.05, 3))
        states.append(
            (
                np.timedelta64(k * 5, "ms"),
                platform.home_position + rng.normal(0, 0.01, 3),
                rotation,
                lengths,
                forces,
                at_limit,
                rng.normal(size=3),
                rng.normal(size=3),
                rng.normal(size=6),
            )
        )
    one, batched = tmp_path / "one.rrd", tmp_path / "batched.rrd"
    streams = []
    for rrd in (one, batched):
        streams.append(rr.RecordingStream("test_batch"))
        streams[-1].save(rrd)
        rr.set_log_time_enabled(False, recording=streams[-1])
    single, several = streams
    batch = batching.StateBatch(platform, recording=several)
    paths = trails()[0], trails()[0]
    for k, (t, position, rotation, lengths, forces, at_limit, linear, angular, command) in enumerate(states):
        batching.log_state(t, position, rotation, lengths, forces, at_limit, platform=platform, recording=single)
        batching.log_twist(t, linear, angular, desired=True, recording=single)
        batching.log_desired(t, position + 0.001, rotation, recording=single)
        batching.log_tracking_error(t, k * 0.1, k * 0.01, recording=single)
        batching.log_leg_force_commands(t, command, recording=single)
        one_batch = batching.StateBatch(recording=single)
        paths[0].add(t, position, one_batch)
        one_batch.flush()
        batch.add_state(t, position, rotation, lengths, forces, at_limit)
        batch.add_twist(t, linear, angular, desired=True)
        batch.add_desired(t, position + 0.001, rotation)
        batch.add_tracking_error(t, k * 0.1, k * 0.01)
        batch.add_leg_force_commands(t, command)
        paths[1].add(t, position, batch)
        if len(batch) == 7:
            batch.flush()
    assert len(batch) == 2 and batch.held_since is not None
    batch.flush()
    assert len(batch) == 0 and batch.rows == 0 and batch.held_since is None
    for stream in streams:
        stream.flush()
        stream.disconnect()
    expected, logged = _rows(one), _rows(batched)
    assert set(logged) == set(expected) and len(expected) > 20, set(logged) ^ set(expected)
    for key, rows in expected.items():
        assert [t for t, _ in logged[key]] == [t for t, _ in rows], key
        for (_, a), (_, b) in zip(logged[key], rows):
            if isinstance(b, list) and b and isinstance(np.ravel(b)[0], float):
                np.testing.assert_allclose(np.array(a, dtype=float), np.array(b, dtype=float), rtol=1e-6, atol=1e-9)
            else:
                assert a == b, key
    assert len(logged[("/world/legend", "Points3D:labels")]) >= 2  # the scale grew within a batch and across


def test_a_path_trail_keeps_the_newest_points_and_goes_on_being_logged_when_full(recording):
    stream, rrd = recording
    trail = PathTrail("world/paths/actual", (1, 2, 3), every=4, max_points=10)
    batch = batching.StateBatch(recording=stream)
    for k in range(37):
        trail.add(np.timedelta64(k, "ms"), [k, 0.0, 0.0], batch)
    batch.flush()
    trail.clear()
    trail.add(np.timedelta64(50, "ms"), [5.0, 0.0, 0.0], batch)
    batch.flush()
    stream.flush()
    stream.disconnect()
    rows = _rows(rrd)
    strips = rows[("/world/paths/actual", "LineStrips3D:strips")]
    assert [t for t, _ in strips] == [k * MS for k in range(0, 37, 4)] + [50 * MS]  # the 1st, 5th, ... sample
    np.testing.assert_array_equal(np.array(strips[-2][1][0])[:, 0], np.arange(27, 37))  # the newest 10, oldest first
    np.testing.assert_array_equal(strips[-1][1][0], [[5.0, 0.0, 0.0]])  # cleared: a new path
    assert len(rows[("/world/paths/actual", "LineStrips3D:colors")]) == len(strips)
