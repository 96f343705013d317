"""A bag converted to a Rerun recording (.rrd), as rerun_viz would have logged the run live, on the
``sim_time`` timeline of the message stamps. No ROS import.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from stewart_ros.bags.outputs import publish_file, temporary_beside
from stewart_ros.bags.series import RunSeries, deserialize, leg_joints, run_series, stamp_ns, tracking_error
from stewart_ros.bags.store import Bag, BagError, read_bag


def placed_commands(bag: Bag, series: RunSeries, max_force: float) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, forces) of the leg_forces commands, placed as rerun_viz places them live: where the
    joint states show them applied (stewart_ros.viz.matching.CommandPlacer), in bag order."""
    from stewart_ros.viz.matching import CommandPlacer

    commands, joints = series.topics.get("leg_forces"), series.topics.get("joint_states")
    if commands is None or joints is None:
        return []
    placer, placed, counts = CommandPlacer(max_force), [], {commands: 0, joints: 0}
    for name, t, data in bag.messages:
        if name not in counts:
            continue
        message = deserialize(bag, name, counts[name], t, data)
        counts[name] += 1
        if name == commands and len(message.data) == 6 and np.all(np.isfinite(message.data)):
            hit = placer.command(message.data)
        elif name == joints and (legs := leg_joints(message)) is not None and np.all(np.isfinite(legs[1])):
            hit = placer.joint_state(stamp_ns(message.header), legs[1])
        else:
            continue
        if hit is not None:
            placed.append(hit)
    return placed


def _end_stamp_ns(series: RunSeries) -> int:
    """The last stamp of the run's poses, desired poses and joint states."""
    stamps = [s.stamps[-1] for s in (series.pose, series.desired) if s is not None]
    if series.joint_stamps is not None:
        stamps.append(series.joint_stamps[-1])
    return int(max(stamps))


TO_RRD_ROWS_PER_CHUNK = 2000  # rows held before they are sent: up to 200 path strips of up to 5000 points


def to_rrd(bag_path, out, platform, say: Callable = lambda line: None) -> str:
    """Convert a bag to a Rerun recording saved at ``out`` (logged to a temporary file, compacted
    into another and renamed). Returns a one-line summary. Timeline ``sim_time`` = message stamps.
    The forces are drawn to the scale of the largest in the bag; the plots span the run. say(line)
    reports each stage."""
    import rerun as rr

    from stewart_ros.viz.batching import StateBatch
    from stewart_ros.viz.blueprint import default_blueprint
    from stewart_ros.viz.paths import trails
    from stewart_ros.viz.recording import optimize_rrd
    from stewart_ros.viz.scene import force_scale, log_static_scene

    bag = read_bag(bag_path)
    say(f"read {len(bag.messages)} messages of {len(bag.topics)} topics")
    series = run_series(bag)
    if series.pose is None and series.joint_stamps is None and series.desired is None:
        raise BagError(
            f"{bag.path}: no platform/pose, joint_states or platform/desired_pose messages: nothing to convert"
        )
    out = Path(out)
    if out.is_dir():
        raise BagError(f"{out}: is a directory; expected the path of the .rrd file to write")
    finite = series.efforts[np.all(np.isfinite(series.efforts), axis=1)] if series.efforts is not None else None
    scale = force_scale(np.abs(finite).max()) if finite is not None and finite.size else None
    blueprint = default_blueprint(platform, end_time=_end_stamp_ns(series) * 1e-9)
    logged, temporary = temporary_beside(out), temporary_beside(out)
    try:
        recording = rr.RecordingStream("stewart_ros")
        recording.save(logged, default_blueprint=blueprint)
        rr.set_log_time_enabled(False, recording=recording)  # wall time of the conversion: meaningless
        log_static_scene(platform, recording=recording)
        # Sent as a chunk of columns per entity every TO_RRD_ROWS_PER_CHUNK rows, not a rr.log per
        # entity and state; bounded, as the rows of the paths so far are long ones.
        batch = StateBatch(platform, recording=recording, force_scale=scale, max_rows=TO_RRD_ROWS_PER_CHUNK)
        at = lambda ns: np.timedelta64(int(ns), "ns")  # noqa: E731  (exact stamps on the timeline)
        joints = {}
        if series.joint_stamps is not None:
            joints = {int(s): k for k, s in enumerate(series.joint_stamps)}
        posed = set()
        actual_path, desired_path = trails()
        if series.pose is not None:
            for k, stamp in enumerate(series.pose.stamps):
                actual_path.add(at(stamp), series.pose.positions[k], batch)
                j = joints.get(int(stamp))
                lengths = series.lengths[j] if j is not None else None
                forces = series.efforts[j] if j is not None and np.all(np.isfinite(series.efforts[j])) else None
                batch.add_state(at(stamp), series.pose.positions[k], series.pose.rotations[k], lengths, forces)
                posed.add(int(stamp))
        for stamp, j in joints.items():
            if stamp not in posed:
                forces = series.efforts[j] if np.all(np.isfinite(series.efforts[j])) else None
                batch.add_leg_series(at(stamp), series.lengths[j], forces)
        if series.desired is not None:
            for k, stamp in enumerate(series.desired.stamps):
                batch.add_desired(at(stamp), series.desired.positions[k], series.desired.rotations[k])
                desired_path.add(at(stamp), series.desired.positions[k], batch)
        error = tracking_error(series)
        if error is not None:
            for stamp, mm, deg in zip(error.stamps, error.position_mm, error.orientation_deg):
                batch.add_tracking_error(at(stamp), mm, deg)
        for twists, desired in ((series.twist, False), (series.desired_twist, True)):
            if twists is not None:
                for k, stamp in enumerate(twists.stamps):
                    batch.add_twist(at(stamp), twists.linear[k], twists.angular[k], desired=desired)
        for stamp, forces in placed_commands(bag, series, platform.max_force):
            batch.add_leg_force_commands(at(stamp), forces)
        batch.flush()
        recording.flush()
        recording.disconnect()
        say(f"logged {logged.stat().st_size / 1e6:.1f} MB to Rerun")
        optimize_rrd(logged, temporary)
        say(f"compacted to {temporary.stat().st_size / 1e6:.1f} MB")
        publish_file(temporary, out)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    finally:
        logged.unlink(missing_ok=True)
    counts = [
        f"{len(series.pose.stamps) if series.pose else 0} poses",
        f"{len(series.joint_stamps) if series.joint_stamps is not None else 0} joint states",
        f"{len(series.desired.stamps) if series.desired else 0} desired poses",
    ]
    return f"wrote {out}: {', '.join(counts)} on the sim_time timeline"
