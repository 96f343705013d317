"""The Rerun blueprint of the platform's recordings: the 3D view beside the plots, and its camera."""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from stewart_ros.model.platform import Platform
from stewart_ros.viz.scene import ENTITIES, TIMELINE

CAMERA_AZIMUTH = np.radians(-60.0)  # of the eye about z, from +x: in front (-y) and to the right
CAMERA_ELEVATION = np.radians(28.0)  # of the eye above the middle of the mechanism
CAMERA_DISTANCE = 2.9  # in radii of the sphere around both plates


def camera(platform: Platform) -> rrb.EyeControls3D:
    """A fixed three-quarter view from the front right and above, looking at the middle of the
    mechanism at home: both plates, all six legs and the labels fit the 3D view."""
    points = np.vstack([platform.base_points, platform.platform_points + platform.home_position])
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    radius = np.linalg.norm(points - centre, axis=1).max()
    direction = np.array(
        [
            np.cos(CAMERA_ELEVATION) * np.cos(CAMERA_AZIMUTH),
            np.cos(CAMERA_ELEVATION) * np.sin(CAMERA_AZIMUTH),
            np.sin(CAMERA_ELEVATION),
        ]
    )
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=centre + CAMERA_DISTANCE * radius * direction,
        look_target=centre,
        eye_up=[0.0, 0.0, 1.0],
    )


def default_blueprint(
    platform: Platform | None = None, end_time: float | None = None, trail_window: float | None = None
) -> rrb.Blueprint:
    """The 3D view of the platform beside the plots: leg forces (applied, commanded), leg lengths and
    the pose, velocities, tracking error; a row of tabs each.

    The camera is placed for platform (default: the paper's). The time cursor follows the newest
    data, so a recording opens at its end and a live run shows its latest state. With end_time (s)
    the plots' time axis spans 0 .. end_time, else the data they hold. With trail_window (s), the 3D
    view draws every path strip of the last trail_window before the cursor (paths logged as
    segments, PathTrail), else the latest strip of each."""
    if platform is None:
        from stewart_ros.model.platform import paper_platform

        platform = paper_platform()
    axis = None
    if end_time is not None:
        boundary = rrb.TimeRangeBoundary.absolute
        axis = rrb.TimeAxis(
            view_range=rrb.TimeRange(start=boundary(seconds=0.0), end=boundary(seconds=float(end_time)))
        )
    plot = lambda key, name: rrb.TimeSeriesView(origin=ENTITIES.get(key, key), name=name, axis_x=axis)  # noqa: E731
    overrides = {}
    if trail_window is not None:
        boundary = rrb.TimeRangeBoundary.cursor_relative
        window = rrb.VisibleTimeRanges(timeline=TIMELINE, start=boundary(seconds=-float(trail_window)), end=boundary())
        overrides = {ENTITIES["actual_path"]: window, ENTITIES["desired_path"]: window}
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="platform", eye_controls=camera(platform), overrides=overrides),
            rrb.Vertical(
                rrb.Tabs(plot("leg_forces", "leg forces (N)"), plot("leg_force_commands", "commanded (N)")),
                rrb.Tabs(
                    plot("leg_lengths", "leg lengths (mm)"),
                    plot("pose_position", "position (m)"),
                    plot("pose_orientation", "orientation (deg)"),
                ),
                rrb.Tabs(
                    plot("plots/velocity/linear", "velocity (m/s)"),
                    plot("plots/velocity/angular", "angular velocity (deg/s)"),
                ),
                plot("plots/tracking_error", "tracking error (mm, deg)"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following", state="collapsed"),
        collapse_panels=True,
    )
