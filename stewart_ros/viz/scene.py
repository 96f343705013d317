"""The Rerun scene of the platform: the entity tree, the colours and sizes it is drawn in, the static
scene (plates, hinges, series styles) and the force colour scale; one place for the live visualiser
and ``stewart-ros bag to-rrd``, so a live run and a played-back bag look the same.


Entity tree (base frame {A} = ``world``, z up, metres):

=================================  ===========================================================
``world``                          ViewCoordinates RIGHT_HAND_Z_UP (static)
``world/base/plate``               outline of the base hinge polygon (static)
``world/base/hinges``              the base hinges A_i (static)
``world/platform``                 Transform3D: the pose of the platform in the base frame; its
                                   axes (static TransformAxes3D) show the platform frame
``world/platform/plate``           outline of the platform hinge polygon, platform frame (static)
``world/platform/hinges``          the platform hinges B_i, platform frame (static)
``world/desired``                  Transform3D: the desired pose (``StateBatch.add_desired``)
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
|force| present, rounded up to 1, 2 or 5 times a power of ten: given to ``StateBatch`` when the
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from stewart_ros.model.platform import Platform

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


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _hinge_polygon(points: np.ndarray) -> np.ndarray:
    """The hinge points in their angular order about the centre, as a closed outline."""
    centre = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    return _closed(points[order])


def force_colors(forces, scale) -> np.ndarray:
    """RGB per leg: blue for a pull (negative), grey at zero, red for a push, full at scale (N).
    forces (..., 6) N; scale a number or an array that broadcasts against forces."""
    s = np.clip(np.asarray(forces, dtype=float) / scale, -1.0, 1.0)[..., None]
    grey, red, blue = np.array([150.0, 150.0, 150.0]), np.array([220.0, 30.0, 30.0]), np.array([30.0, 80.0, 220.0])
    colors = np.where(s >= 0, grey + s * (red - grey), grey - s * (blue - grey))
    return colors.round().astype(np.uint8)


def force_scale(peak: float) -> float:
    """The scale (N) for a largest |force| of peak N: peak rounded up to 1, 2 or 5 times a power of
    ten, so that it reads as a round number and, logged live, changes only a few times in a run."""
    peak = max(abs(float(peak)), 0.01) if math.isfinite(peak) else 1.0
    decade = 10.0 ** math.floor(math.log10(peak))
    return next(step * decade for step in (1, 2, 5, 10) if step * decade >= peak * (1 - 1e-9))


def log_static_scene(platform: Platform, recording: rr.RecordingStream | None = None) -> None:
    """The base plate, the platform plate outline and the hinge points (static, logged once)."""
    log = lambda path, value: rr.log(path, value, static=True, recording=recording)  # noqa: E731
    log(ENTITIES["world"], rr.ViewCoordinates.RIGHT_HAND_Z_UP)
    # The base frame and the platform frame (it moves with the platform's Transform3D) as axes.
    log(ENTITIES["world"], rr.TransformAxes3D(axis_length=0.08))
    log(ENTITIES["platform"], rr.TransformAxes3D(axis_length=0.05))
    log(
        ENTITIES["base_plate"],
        rr.LineStrips3D([_hinge_polygon(platform.base_points)], colors=[BASE_COLOR], radii=[0.002]),
    )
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
    log(
        ENTITIES["pose_orientation"],
        rr.SeriesLines(names=["alpha (roll)", "beta (pitch)", "gamma (yaw)"], colors=AXIS_COLORS),
    )
    for key, names, colors in (
        ("linear_velocity", ["vx", "vy", "vz"], AXIS_COLORS),
        ("desired_linear_velocity", ["vx desired", "vy desired", "vz desired"], DESIRED_AXIS_COLORS),
        ("angular_velocity", ["wx", "wy", "wz"], AXIS_COLORS),
        ("desired_angular_velocity", ["wx desired", "wy desired", "wz desired"], DESIRED_AXIS_COLORS),
    ):
        log(ENTITIES[key], rr.SeriesLines(names=names, colors=colors))
    log(ENTITIES["position_error"], rr.SeriesLines(names=["position error (mm)"], colors=[(230, 25, 75)]))
    log(ENTITIES["orientation_error"], rr.SeriesLines(names=["orientation error (deg)"], colors=[(0, 130, 200)]))
