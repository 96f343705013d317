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
                                   grey = 0, red = push, full at the force scale); legs at a
                                   stroke limit are thicker
``world/legs/force``               arrows along the legs at B_i, ``ARROW_LENGTH_AT_SCALE`` long at
                                   the force scale
``world/legend``                   a label beside the base that says the force scale (N)
``world/paths/actual``             the path of the platform origin so far (``PathTrail``)
``world/paths/desired``            the desired path so far
``plots/leg_lengths``              six series, mm
``plots/leg_forces``               six series, N: the force applied in the step that ends at the
                                   stamp (joint_states effort)
``plots/leg_force_commands``       six series, N: the commands (leg_forces, before clamping), at the
                                   start of the step the simulator applied them over (``CommandPlacer``)
``plots/pose/position``            x, y, z of the platform origin in the base frame, m
``plots/pose/orientation``         the paper's Euler angles alpha, beta, gamma (roll, pitch, yaw), deg
``plots/velocity/linear/actual``   velocity of the platform origin in the base frame, m/s
``plots/velocity/linear/desired``  the desired one (platform/desired_twist), m/s
``plots/velocity/angular/actual``  angular velocity in the base frame, deg/s
``plots/velocity/angular/desired``  the desired one, deg/s
``plots/tracking_error/position``  mm
``plots/tracking_error/orientation``  deg
=================================  ===========================================================

Force scale: the force that full colour and a full-length arrow stand for. It is the largest
|force| present, rounded up to 1, 2 or 5 times a power of ten: given to ``log_state`` when the
whole run is known (``bag to-rrd``), else the largest logged so far to that recording (live).

Time: every ``log_*`` call with a time sets the ``sim_time`` timeline (a duration) to it. Pass the
message stamp (simulation time), as seconds (float) or exactly as ``numpy.timedelta64`` nanoseconds.
Every function takes an optional ``recording`` (a ``rr.RecordingStream``); the default is the
global one of ``rr.init``.
"""

from __future__ import annotations

import collections
import datetime
import math
import subprocess
import weakref
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import matrix_to_euler, matrix_to_quaternion

TIMELINE = "sim_time"
LEG_NAMES = [f"leg_{i}" for i in range(1, 7)]
LEG_COLORS = [(230, 25, 75), (60, 180, 75), (255, 200, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180)]
# Legs that mirror each other (on the paper's platform 1-2, 3-6 and 4-5, about the yz plane) have
# the same series in a motion symmetric about that plane, and a series is drawn over the ones before
# it: the first of each pair wide, the second narrow on top, so that both colours show.
LEG_SERIES_WIDTHS = [4.0, 1.5, 4.0, 4.0, 1.5, 1.5]  # px
BASE_COLOR = (120, 120, 120)
PLATFORM_COLOR = (40, 120, 220)
DESIRED_COLOR = (60, 200, 90, 160)
LEG_RADIUS = 0.003  # m
AT_LIMIT_RADIUS = 0.007  # m
ARROW_LENGTH_AT_SCALE = 0.1  # m
LEGEND_OFFSET = np.array([0.0, -0.08, -0.03])  # m, from the base plate's nearest point to the camera side
AXIS_COLORS = [(230, 25, 75), (60, 180, 75), (0, 130, 200)]  # x, y, z
DESIRED_AXIS_COLORS = [(240, 150, 170), (160, 220, 170), (140, 190, 235)]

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
    "legend": "world/legend",
    "actual_path": "world/paths/actual",
    "desired_path": "world/paths/desired",
    "leg_lengths": "plots/leg_lengths",
    "leg_forces": "plots/leg_forces",
    "leg_force_commands": "plots/leg_force_commands",
    "pose_position": "plots/pose/position",
    "pose_orientation": "plots/pose/orientation",
    "linear_velocity": "plots/velocity/linear/actual",
    "desired_linear_velocity": "plots/velocity/linear/desired",
    "angular_velocity": "plots/velocity/angular/actual",
    "desired_angular_velocity": "plots/velocity/angular/desired",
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


def force_colors(forces, scale: float) -> np.ndarray:
    """RGB per leg: blue for a pull (negative), grey at zero, red for a push, full at scale (N)."""
    s = np.clip(np.asarray(forces, dtype=float) / scale, -1.0, 1.0)[:, None]
    grey, red, blue = np.array([150.0, 150.0, 150.0]), np.array([220.0, 30.0, 30.0]), np.array([30.0, 80.0, 220.0])
    colors = np.where(s >= 0, grey + s * (red - grey), grey - s * (blue - grey))
    return colors.round().astype(np.uint8)


def force_scale(peak: float) -> float:
    """The scale (N) for a largest |force| of peak N: peak rounded up to 1, 2 or 5 times a power of
    ten, so that it reads as a round number and, logged live, changes only a few times in a run."""
    peak = max(abs(float(peak)), 0.01) if math.isfinite(peak) else 1.0
    decade = 10.0 ** math.floor(math.log10(peak))
    return next(step * decade for step in (1, 2, 5, 10) if step * decade >= peak * (1 - 1e-9))


class _GlobalRecording:
    """Stands for the global recording (recording=None) among the running peaks."""


_GLOBAL = _GlobalRecording()
# Per recording (gone with it): the largest |force| logged so far, and the scale its legend says.
_scales: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _scale_of(forces: np.ndarray, given: float | None, recording) -> tuple[float, bool]:
    """The force scale for these forces, and whether it differs from the one the legend says."""
    key = _GLOBAL if recording is None else recording
    peak, said = _scales.get(key, (0.0, None))
    peak = max(peak, float(np.max(np.abs(forces))))
    scale = float(given) if given is not None else force_scale(peak)
    _scales[key] = (peak, scale)
    return scale, scale != said


def _legend_text(scale: float) -> str:
    return (f"leg colour and arrow: red push, blue pull, grey 0; full colour and a "
            f"{ARROW_LENGTH_AT_SCALE * 1e3:.0f} mm arrow = {scale:g} N")


def log_static_scene(platform: Platform, recording: rr.RecordingStream | None = None) -> None:
    """The base plate, the platform plate outline and the hinge points (static, logged once)."""
    log = lambda path, value: rr.log(path, value, static=True, recording=recording)  # noqa: E731
    log(ENTITIES["world"], rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    # The base frame and the platform frame (it moves with the platform's Transform3D) as axes.
    log(ENTITIES["world"], rr.TransformAxes3D(axis_length=0.08))
    log(ENTITIES["platform"], rr.TransformAxes3D(axis_length=0.05))
    log(ENTITIES["base_plate"], rr.LineStrips3D([_hinge_polygon(platform.base_points)], colors=[BASE_COLOR],
                                                radii=[0.002]))  # fmt: skip
    # The hinges in the colours of their legs' plot series; unlabelled, as labels at both ends of
    # each leg and at its middle overlap in most views.
    log(ENTITIES["base_hinges"], rr.Points3D(platform.base_points, radii=0.005, colors=LEG_COLORS))
    outline = _hinge_polygon(platform.platform_points)
    log(ENTITIES["platform_plate"], rr.LineStrips3D([outline], colors=[PLATFORM_COLOR], radii=[0.002]))
    log(ENTITIES["platform_hinges"], rr.Points3D(platform.platform_points, radii=0.005, colors=LEG_COLORS))
    log(ENTITIES["desired_plate"], rr.LineStrips3D([outline], colors=[DESIRED_COLOR], radii=[0.001]))
    legs = dict(colors=LEG_COLORS, widths=LEG_SERIES_WIDTHS)
    log(ENTITIES["leg_lengths"], rr.SeriesLines(names=[f"{n} (mm)" for n in LEG_NAMES], **legs))
    log(ENTITIES["leg_forces"], rr.SeriesLines(names=LEG_NAMES, **legs))
    log(ENTITIES["leg_force_commands"], rr.SeriesLines(names=[f"{n} command" for n in LEG_NAMES], **legs))
    log(ENTITIES["pose_position"], rr.SeriesLines(names=["x", "y", "z"], colors=AXIS_COLORS))
    log(ENTITIES["pose_orientation"], rr.SeriesLines(names=["alpha (roll)", "beta (pitch)", "gamma (yaw)"],
                                                     colors=AXIS_COLORS))  # fmt: skip
    for key, names, colors in (("linear_velocity", ["vx", "vy", "vz"], AXIS_COLORS),
                               ("desired_linear_velocity", ["vx desired", "vy desired", "vz desired"], DESIRED_AXIS_COLORS),
                               ("angular_velocity", ["wx", "wy", "wz"], AXIS_COLORS),
                               ("desired_angular_velocity", ["wx desired", "wy desired", "wz desired"], DESIRED_AXIS_COLORS)):  # fmt: skip
        log(ENTITIES[key], rr.SeriesLines(names=names, colors=colors))
    log(ENTITIES["position_error"], rr.SeriesLines(names=["position error (mm)"], colors=[(230, 25, 75)]))
    log(ENTITIES["orientation_error"], rr.SeriesLines(names=["orientation error (deg)"], colors=[(0, 130, 200)]))


def log_state(t, position, rotation, lengths=None, forces=None, at_limit=None, platform: Platform | None = None,
              recording: rr.RecordingStream | None = None, force_scale: float | None = None) -> None:  # fmt: skip
    """One measured state: the platform transform, the six legs (coloured by force, thicker at a
    stroke limit), force arrows along the legs, and the pose, leg lengths and forces as time series.

    position (3,) m and rotation (3, 3) are the platform pose in the base frame; lengths (6,) m and
    forces (6,) N are optional (lengths default to the pose's inverse kinematics; without forces
    the legs are grey and no arrows are drawn); at_limit (6,) bool defaults to the lengths against
    the platform's stroke limits. platform is required (the hinge points). force_scale (N) is the
    force drawn as full colour and a full arrow (see the module's notes on the default)."""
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
    if forces is not None:
        forces = np.asarray(forces, dtype=float)
        scale, rescaled = _scale_of(forces, force_scale, recording)
        colors = force_colors(forces, scale)
    else:
        colors = np.full((6, 3), 150, np.uint8)
    labels = [f"{name} at limit" if limit else name for name, limit in zip(LEG_NAMES, at_limit)]
    rr.log(ENTITIES["platform"], rr.Transform3D(translation=position, quaternion=_quaternion_xyzw(rotation)),
           recording=recording)  # fmt: skip
    rr.log(ENTITIES["legs"], rr.LineStrips3D(strips, colors=colors, labels=labels,
                                             radii=np.where(at_limit, AT_LIMIT_RADIUS, LEG_RADIUS)),
           recording=recording)  # fmt: skip
    rr.log(ENTITIES["leg_lengths"], rr.Scalars(lengths * 1e3), recording=recording)
    rr.log(ENTITIES["pose_position"], rr.Scalars(position), recording=recording)
    rr.log(ENTITIES["pose_orientation"], rr.Scalars(np.degrees(matrix_to_euler(rotation))), recording=recording)
    if forces is not None:
        arrows = legs.directions * (forces * (ARROW_LENGTH_AT_SCALE / scale))[:, None]
        rr.log(ENTITIES["leg_force_arrows"], rr.Arrows3D(origins=tops, vectors=arrows, colors=colors, radii=0.002),
               recording=recording)  # fmt: skip
        rr.log(ENTITIES["leg_forces"], rr.Scalars(forces), recording=recording)
        if rescaled:
            rr.log(ENTITIES["legend"], rr.Points3D([_legend_position(platform)], radii=0.0,
                                                   labels=[_legend_text(scale)], colors=[(90, 90, 90)]),
                   recording=recording)  # fmt: skip


def _legend_position(platform: Platform) -> np.ndarray:
    """Below the base plate's front edge (the camera's side, -y), out of the legs' way."""
    front = platform.base_points[np.argmin(platform.base_points[:, 1])]
    return np.array([0.0, front[1], front[2]]) + LEGEND_OFFSET


def log_leg_series(t, lengths=None, forces=None, recording: rr.RecordingStream | None = None) -> None:
    """Only the time series of leg lengths (given in m, plotted in mm) and/or forces (N), e.g. a
    joint state without a pose."""
    set_time(t, recording)
    if lengths is not None:
        rr.log(ENTITIES["leg_lengths"], rr.Scalars(np.asarray(lengths, dtype=float) * 1e3), recording=recording)
    if forces is not None:
        rr.log(ENTITIES["leg_forces"], rr.Scalars(np.asarray(forces, dtype=float)), recording=recording)


def log_twist(t, linear, angular, desired: bool = False, recording: rr.RecordingStream | None = None) -> None:
    """A twist in the base frame: linear (3,) m/s of the platform origin and angular (3,) rad/s
    (plotted in deg/s); the measured one, or with desired the one the controller tracks."""
    set_time(t, recording)
    prefix = "desired_" if desired else ""
    rr.log(ENTITIES[prefix + "linear_velocity"], rr.Scalars(np.asarray(linear, dtype=float)), recording=recording)
    rr.log(ENTITIES[prefix + "angular_velocity"], rr.Scalars(np.degrees(np.asarray(angular, dtype=float))),
           recording=recording)  # fmt: skip


def log_leg_force_commands(t, forces, recording: rr.RecordingStream | None = None) -> None:
    """Six commanded leg forces (N), at t = the stamp of the state the command answers."""
    set_time(t, recording)
    rr.log(ENTITIES["leg_force_commands"], rr.Scalars(np.asarray(forces, dtype=float)), recording=recording)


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


class CommandPlacer:
    """Puts leg force commands, which carry no stamp, on the simulation timeline.

    A command's time is that of the state it answers, but it arrives interleaved with the states of
    other publishers in no fixed order, and on a busy viewer several states late. The simulator
    reports, with each joint state, the force it applied over the step that ends at that stamp
    (effort, after clamping to max_force). So a command is placed where it shows up as applied: at
    the start of the first step whose effort equals it (clamped; exactly, as the bytes are the
    command's). A step is taken to be the smallest interval seen between two joint states (the
    physics step when every step is published; a joint state lost on the way does not widen it,
    once two consecutive ones have come in).
    Commands and steps are matched in either arrival order, among the last ``keep`` of each; each
    step places one command. A command the simulator never applied (rejected, or replaced before
    its step) is not placed."""

    def __init__(self, max_force: float, keep: int = 200):
        self.max_force = max_force
        self.commands: collections.deque = collections.deque(maxlen=keep)  # waiting: (forces, clamped)
        self.steps: collections.deque = collections.deque(maxlen=keep)  # unmatched: (start ns, effort)
        self.last_stamp_ns: int | None = None
        self.step_ns: int | None = None

    def clear(self) -> None:
        self.commands.clear(), self.steps.clear()
        self.last_stamp_ns = self.step_ns = None

    def command(self, forces) -> tuple[int, np.ndarray] | None:
        """A command arrived: (stamp ns, forces) if a step already shows it applied, else None."""
        forces = np.asarray(forces, dtype=float)
        clamped = np.clip(forces, -self.max_force, self.max_force)
        for k, (start, effort) in enumerate(self.steps):
            if np.array_equal(effort, clamped):
                for _ in range(k + 1):  # the older steps' commands came before this one, or never
                    self.steps.popleft()
                return start, forces
        self.commands.append((forces, clamped))
        return None

    def joint_state(self, stamp_ns: int, effort) -> tuple[int, np.ndarray] | None:
        """A joint state arrived: (stamp ns, forces) of the waiting command its step shows applied."""
        last, self.last_stamp_ns = self.last_stamp_ns, stamp_ns
        if last is None or last >= stamp_ns:  # the first state, a re-sent one, or time went back
            return None
        self.step_ns = stamp_ns - last if self.step_ns is None else min(self.step_ns, stamp_ns - last)
        start = stamp_ns - self.step_ns
        effort = np.asarray(effort, dtype=float)
        for k, (forces, clamped) in enumerate(self.commands):
            if np.array_equal(clamped, effort):
                for _ in range(k + 1):  # the older ones were replaced before they were applied
                    self.commands.popleft()
                return start, forces
        self.steps.append((start, effort))
        return None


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


CAMERA_AZIMUTH = np.radians(-60.0)  # of the eye about z, from +x: in front (-y) and to the right
CAMERA_ELEVATION = np.radians(28.0)  # of the eye above the middle of the mechanism
CAMERA_DISTANCE = 2.9  # in radii of the sphere around both plates


def camera(platform: Platform) -> rrb.EyeControls3D:
    """A fixed three-quarter view from the front right and above, looking at the middle of the
    mechanism at home: both plates, all six legs and the labels fit the 3D view."""
    points = np.vstack([platform.base_points, platform.platform_points + platform.home_position])
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    radius = np.linalg.norm(points - centre, axis=1).max()
    direction = np.array([np.cos(CAMERA_ELEVATION) * np.cos(CAMERA_AZIMUTH),
                          np.cos(CAMERA_ELEVATION) * np.sin(CAMERA_AZIMUTH), np.sin(CAMERA_ELEVATION)])  # fmt: skip
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + CAMERA_DISTANCE * radius * direction,
                             look_target=centre, eye_up=[0.0, 0.0, 1.0])  # fmt: skip


def default_blueprint(platform: Platform | None = None, end_time: float | None = None) -> rrb.Blueprint:
    """The 3D view of the platform beside the plots: leg forces (applied, commanded), leg lengths and
    the pose, velocities, tracking error; a row of tabs each.

    The camera is placed for platform (default: the paper's). The time cursor follows the newest
    data, so a recording opens at its end and a live run shows its latest state. With end_time (s)
    the plots' time axis spans 0 .. end_time, else the data they hold."""
    if platform is None:
        from stewart_ros.model.platform import paper_platform

        platform = paper_platform()
    axis = None
    if end_time is not None:
        boundary = rrb.TimeRangeBoundary.absolute
        axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=boundary(seconds=0.0), end=boundary(seconds=float(end_time))))
    plot = lambda key, name: rrb.TimeSeriesView(origin=ENTITIES.get(key, key), name=name, axis_x=axis)  # noqa: E731
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="platform", eye_controls=camera(platform)),
            rrb.Vertical(
                rrb.Tabs(plot("leg_forces", "leg forces (N)"), plot("leg_force_commands", "commanded (N)")),
                rrb.Tabs(plot("leg_lengths", "leg lengths (mm)"), plot("pose_position", "position (m)"),
                         plot("pose_orientation", "orientation (deg)")),  # fmt: skip
                rrb.Tabs(plot("plots/velocity/linear", "velocity (m/s)"),
                         plot("plots/velocity/angular", "angular velocity (deg/s)")),  # fmt: skip
                plot("plots/tracking_error", "tracking error (mm, deg)"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following", state="collapsed"),
        collapse_panels=True,
    )


def optimize_rrd(source: Path, destination: Path) -> None:
    """Write source compacted to destination (``rerun rrd optimize``): a recording logged state by
    state holds a chunk per entity and state, which the viewer then loads one by one."""
    from stewart_ros.screenshot import rerun_executable

    result = subprocess.run([rerun_executable(), "rrd", "optimize", str(source), "-o", str(destination)],
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    if result.returncode != 0 or not Path(destination).exists():
        raise RuntimeError(f"rerun rrd optimize {source} failed: {result.stderr[-2000:]}")
