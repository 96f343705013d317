"""Logging the platform to Rerun: one place for the live visualiser and ``stewart-ros bag to-rrd``,
so a live run and a played-back bag look the same.

Entity tree (base frame {A} = ``world``, z up, metres):

=================================  ===========================================================
``world``                          ViewCoordinates RIGHT_HAND_Z_UP (static)
``world/base/plate``               outline of the base hinge polygon (static)
``world/base/hinges``              the base hinges A_i (static)
``world/platform``                 Transform3D: the pose of the platform in the base frame; its
                                   axes (static TransformAxes3D) show the platform frame
``world/platform/plate``           outline of the platform hinge polygon, platform frame (static)
``world/platform/hinges``          the platform hinges B_i, platform frame (static)
``world/desired``                  Transform3D: the desired pose (``log_desired``)
``world/desired/plate``            outline of the desired platform (static)
``world/legs``                     six line strips A_i -> B_i coloured by force (blue = pull,
                                   grey = 0, red = push); legs at a stroke limit are thicker
``world/legs/force``               arrows along the legs at B_i, length proportional to the force
``world/paths/actual``             the path of the platform origin so far (``PathTrail``)
``world/paths/desired``            the desired path so far
``plots/leg_lengths``              six series, m
``plots/leg_forces``               six series, N
``plots/tracking_error/position``  mm
``plots/tracking_error/orientation``  deg
=================================  ===========================================================

Time: every ``log_*`` call with a time sets the ``sim_time`` timeline (a duration) to it. Pass the
message stamp (simulation time), as seconds (float) or exactly as ``numpy.timedelta64`` nanoseconds.
Every function takes an optional ``recording`` (a ``rr.RecordingStream``); the default is the
global one of ``rr.init``.
"""

from __future__ import annotations

import datetime

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import matrix_to_quaternion

TIMELINE = "sim_time"
LEG_NAMES = [f"leg_{i}" for i in range(1, 7)]
LEG_COLORS = [(230, 25, 75), (60, 180, 75), (255, 200, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180)]
BASE_COLOR = (120, 120, 120)
PLATFORM_COLOR = (40, 120, 220)
DESIRED_COLOR = (60, 200, 90, 160)
LEG_RADIUS = 0.003  # m
AT_LIMIT_RADIUS = 0.007  # m
ARROW_LENGTH_AT_MAX_FORCE = 0.15  # m

ENTITIES = {
    "world": "world",
    "base_plate": "world/base/plate",
    "base_hinges": "world/base/hinges",
    "platform": "world/platform",
    "platform_plate": "world/platform/plate",
    "platform_hinges": "world/platform/hinges",
    "desired": "world/desired",
    "desired_plate": "world/desired/plate",
    "legs": "world/legs",
    "leg_force_arrows": "world/legs/force",
    "actual_path": "world/paths/actual",
    "desired_path": "world/paths/desired",
    "leg_lengths": "plots/leg_lengths",
    "leg_forces": "plots/leg_forces",
    "position_error": "plots/tracking_error/position",
    "orientation_error": "plots/tracking_error/orientation",
}


def set_time(t, recording: rr.RecordingStream | None = None) -> None:
    """Set the ``sim_time`` timeline: t in seconds (float) or an exact ``numpy.timedelta64``."""
    if not isinstance(t, (np.timedelta64, datetime.timedelta)):
        t = float(t)
    rr.set_time(TIMELINE, duration=t, recording=recording)


def _quaternion_xyzw(rotation) -> rr.Quaternion:
    w, x, y, z = matrix_to_quaternion(np.asarray(rotation, dtype=float))
    return rr.Quaternion(xyzw=[x, y, z, w])


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _hinge_polygon(points: np.ndarray) -> np.ndarray:
    """The hinge points in their angular order about the centre, as a closed outline."""
    centre = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    return _closed(points[order])


def force_colors(forces, max_force: float) -> np.ndarray:
    """RGB per leg: blue for a pull (negative), grey at zero, red for a push, full at max_force."""
    s = np.clip(np.asarray(forces, dtype=float) / max_force, -1.0, 1.0)[:, None]
    grey, red, blue = np.array([150.0, 150.0, 150.0]), np.array([220.0, 30.0, 30.0]), np.array([30.0, 80.0, 220.0])
    colors = np.where(s >= 0, grey + s * (red - grey), grey - s * (blue - grey))
    return colors.round().astype(np.uint8)


def log_static_scene(platform: Platform, recording: rr.RecordingStream | None = None) -> None:
    """The base plate, the platform plate outline and the hinge points (static, logged once)."""
    log = lambda path, value: rr.log(path, value, static=True, recording=recording)  # noqa: E731
    log(ENTITIES["world"], rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    # The base frame and the platform frame (it moves with the platform's Transform3D) as axes.
    log(ENTITIES["world"], rr.TransformAxes3D(axis_length=0.08))
    log(ENTITIES["platform"], rr.TransformAxes3D(axis_length=0.05))
    log(ENTITIES["base_plate"], rr.LineStrips3D([_hinge_polygon(platform.base_points)], colors=[BASE_COLOR],
                                                radii=[0.002]))  # fmt: skip
    log(ENTITIES["base_hinges"], rr.Points3D(platform.base_points, radii=0.005, colors=LEG_COLORS,
                                             labels=[f"A{i}" for i in range(1, 7)]))  # fmt: skip
    outline = _hinge_polygon(platform.platform_points)
    log(ENTITIES["platform_plate"], rr.LineStrips3D([outline], colors=[PLATFORM_COLOR], radii=[0.002]))
    log(ENTITIES["platform_hinges"], rr.Points3D(platform.platform_points, radii=0.005, colors=LEG_COLORS,
                                                 labels=[f"B{i}" for i in range(1, 7)]))  # fmt: skip
    log(ENTITIES["desired_plate"], rr.LineStrips3D([outline], colors=[DESIRED_COLOR], radii=[0.001]))
    log(ENTITIES["leg_lengths"], rr.SeriesLines(names=LEG_NAMES, colors=LEG_COLORS))
    log(ENTITIES["leg_forces"], rr.SeriesLines(names=LEG_NAMES, colors=LEG_COLORS))
    log(ENTITIES["position_error"], rr.SeriesLines(names=["position error (mm)"], colors=[(230, 25, 75)]))
    log(ENTITIES["orientation_error"], rr.SeriesLines(names=["orientation error (deg)"], colors=[(0, 130, 200)]))


def log_state(t, position, rotation, lengths=None, forces=None, at_limit=None, platform: Platform | None = None,
              recording: rr.RecordingStream | None = None) -> None:  # fmt: skip
    """One measured state: the platform transform, the six legs (coloured by force, thicker at a
    stroke limit), force arrows along the legs, and leg lengths/forces as time series.

    position (3,) m and rotation (3, 3) are the platform pose in the base frame; lengths (6,) m and
    forces (6,) N are optional (lengths default to the pose's inverse kinematics; without forces
    the legs are grey and no arrows are drawn); at_limit (6,) bool defaults to the lengths against
    the platform's stroke limits. platform is required (the hinge points)."""
    if platform is None:
        raise ValueError("log_state needs the platform (its hinge points)")
    set_time(t, recording)
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    legs = inverse_kinematics(platform, position, rotation)
    lengths = legs.lengths if lengths is None else np.asarray(lengths, dtype=float)
    if at_limit is None:
        at_limit = (lengths <= platform.min_leg_length + 1e-9) | (lengths >= platform.max_leg_length - 1e-9)
    at_limit = np.asarray(at_limit, dtype=bool)
    tops = position + legs.offsets  # B_i in the base frame
    strips = np.stack([platform.base_points, tops], axis=1)
    colors = force_colors(forces, platform.max_force) if forces is not None else np.full((6, 3), 150, np.uint8)
    labels = [f"{name} at limit" if limit else name for name, limit in zip(LEG_NAMES, at_limit)]
    rr.log(ENTITIES["platform"], rr.Transform3D(translation=position, quaternion=_quaternion_xyzw(rotation)),
           recording=recording)  # fmt: skip
    rr.log(ENTITIES["legs"], rr.LineStrips3D(strips, colors=colors, labels=labels,
                                             radii=np.where(at_limit, AT_LIMIT_RADIUS, LEG_RADIUS)),
           recording=recording)  # fmt: skip
    rr.log(ENTITIES["leg_lengths"], rr.Scalars(lengths), recording=recording)
    if forces is not None:
        forces = np.asarray(forces, dtype=float)
        scale = ARROW_LENGTH_AT_MAX_FORCE / platform.max_force
        rr.log(ENTITIES["leg_force_arrows"], rr.Arrows3D(origins=tops, vectors=legs.directions * (forces * scale)[:, None],
                                                         colors=colors, radii=0.002),
               recording=recording)  # fmt: skip
        rr.log(ENTITIES["leg_forces"], rr.Scalars(forces), recording=recording)


def log_leg_series(t, lengths=None, forces=None, recording: rr.RecordingStream | None = None) -> None:
    """Only the time series of leg lengths (m) and/or forces (N), e.g. a joint state without a pose."""
    set_time(t, recording)
    if lengths is not None:
        rr.log(ENTITIES["leg_lengths"], rr.Scalars(np.asarray(lengths, dtype=float)), recording=recording)
    if forces is not None:
        rr.log(ENTITIES["leg_forces"], rr.Scalars(np.asarray(forces, dtype=float)), recording=recording)


def log_desired(t, position, rotation, recording: rr.RecordingStream | None = None) -> None:
    """The desired pose of the platform in the base frame (a ghost outline)."""
    set_time(t, recording)
    rr.log(ENTITIES["desired"], rr.Transform3D(translation=np.asarray(position, dtype=float),
                                               quaternion=_quaternion_xyzw(rotation)), recording=recording)  # fmt: skip


def log_tracking_error(t, mm: float, deg: float, recording: rr.RecordingStream | None = None) -> None:
    """Position error (mm) and orientation error (deg) of the measured pose against the desired one."""
    set_time(t, recording)
    rr.log(ENTITIES["position_error"], rr.Scalars(float(mm)), recording=recording)
    rr.log(ENTITIES["orientation_error"], rr.Scalars(float(deg)), recording=recording)


class PathTrail:
    """The path of a point as one line strip, growing with each sample (up to the last ``max_points``).
    The whole strip is logged every ``every`` samples rather than at each: a strip logged per sample
    would store the path again at every sample."""

    def __init__(self, entity: str, color, every: int = 10, max_points: int = 5000):
        self.entity, self.color, self.every, self.max_points = entity, color, every, max_points
        self.points: list = []

    def add(self, t, position, recording: rr.RecordingStream | None = None) -> None:
        self.points.append(np.asarray(position, dtype=float))
        del self.points[: -self.max_points]
        if len(self.points) % self.every == 1 or self.every == 1:
            set_time(t, recording)
            rr.log(self.entity, rr.LineStrips3D([np.array(self.points)], colors=[self.color], radii=0.0008),
                   recording=recording)  # fmt: skip

    def clear(self) -> None:
        self.points.clear()


def trails() -> tuple[PathTrail, PathTrail]:
    """The actual (platform colour) and desired (green) paths of the platform origin."""
    return PathTrail(ENTITIES["actual_path"], PLATFORM_COLOR), PathTrail(ENTITIES["desired_path"], DESIRED_COLOR)


def default_blueprint() -> rrb.Blueprint:
    """The 3D view of the platform beside the leg lengths, leg forces and tracking-error plots."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="platform"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin=ENTITIES["leg_lengths"], name="leg lengths (m)"),
                rrb.TimeSeriesView(origin=ENTITIES["leg_forces"], name="leg forces (N)"),
                rrb.TimeSeriesView(origin="plots/tracking_error", name="tracking error (mm, deg)"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=True,
    )
