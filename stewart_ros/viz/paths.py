"""The paths of the platform origin (actual and desired) as growing line strips."""

from __future__ import annotations

import numpy as np

from stewart_ros.viz.batching import StateBatch
from stewart_ros.viz.scene import DESIRED_COLOR, ENTITIES, PLATFORM_COLOR


class PathTrail:
    """The path of a point as one line strip, growing with each sample (up to the last ``max_points``).
    The whole strip is added to the batch every ``every`` samples (the 1st, the every+1-th, ...) rather
    than at each: a strip logged per sample would store the path again at every sample.

    With ``segments``, each strip added is only the path since the one before (from its last point
    on), so that a recording holds each point once, however long the run: a view shows the path as
    the strips within a time range (``default_blueprint``'s ``trail_window``). A live run logs this
    way: whole strips of 5000 points ten times a second were ~40 MB of .rrd a minute."""

    def __init__(self, entity: str, color, every: int = 10, max_points: int = 5000, segments: bool = False):
        self.entity, self.color, self.every, self.max_points = entity, color, every, max_points
        self.segments = segments
        self._added_at = 0  # the sample (1, 2, ...) the last strip added ends with
        # The newest points are _buffer[_start:_end]; twice max_points long, so that a full trail
        # moves its points to the front once per max_points samples rather than at each.
        self._buffer = np.empty((2 * max_points, 3))
        self._start = self._end = 0
        self.samples = 0  # added since the last clear

    @property
    def points(self) -> np.ndarray:
        """(k, 3) the path so far, oldest first (a view: copy to keep)."""
        return self._buffer[self._start : self._end]

    def add(self, t, position, batch: StateBatch) -> None:
        """A sample at t (as for ``StateBatch``): position (3,), m."""
        if self._end == len(self._buffer):
            keep = self.max_points - 1
            self._buffer[:keep] = self._buffer[self._end - keep : self._end]
            self._start, self._end = 0, keep
        self._buffer[self._end] = position
        self._end += 1
        self._start = max(self._start, self._end - self.max_points)
        self.samples += 1
        if (self.samples - 1) % self.every == 0:
            points = self.points
            if self.segments and self._added_at:
                points = points[-min(len(points), self.samples - self._added_at + 1) :]
            batch.add_strip(self.entity, t, points.copy(), self.color)
            self._added_at = self.samples

    def clear(self) -> None:
        self._start = self._end = self.samples = self._added_at = 0


TRAIL_WINDOW_S = 50.0  # s of simulation time of path a live view shows (5000 points at 100 Hz)


def trails(segments: bool = False) -> tuple[PathTrail, PathTrail]:
    """The actual (platform colour) and desired (green) paths of the platform origin (PathTrail)."""
    return (
        PathTrail(ENTITIES["actual_path"], PLATFORM_COLOR, segments=segments),
        PathTrail(ENTITIES["desired_path"], DESIRED_COLOR, segments=segments),
    )
