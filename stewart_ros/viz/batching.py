"""The per-state rows of a Rerun recording, sent as chunks of Arrow columns (``StateBatch``), and the
``log_*`` functions that log one row each. What is drawn, and where, is ``stewart_ros.viz.scene``.

whole run is known (``bag to-rrd``), else the largest logged so far to that recording (live).

Time: every row is on the ``sim_time`` timeline (a duration) at the time it is given: the message
stamp (simulation time), as seconds (float) or exactly as ``numpy.timedelta64`` nanoseconds. The
recording's own time (``rr.set_time``) is neither used nor changed.

Logging: ``StateBatch`` holds the rows of many states and sends each entity's as one chunk of
columns; each ``log_*`` function logs its rows at once (a batch of one). Both take an optional
``recording`` (a ``rr.RecordingStream``); the default is the global one of ``rr.init``.
"""

from __future__ import annotations

import datetime
import functools
import time
import weakref
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import rerun as rr

from stewart_ros.model.kinematics import inverse_kinematics
from stewart_ros.model.platform import Platform
from stewart_ros.model.rotations import rotation_angle_between
from stewart_ros.viz.scene import (
    ARROW_LENGTH_AT_SCALE,
    AT_LIMIT_RADIUS,
    ENTITIES,
    LEG_NAMES,
    LEG_RADIUS,
    LEGEND_OFFSET,
    TIMELINE,
    force_colors,
    force_scale,
)


class _GlobalRecording:
    """Stands for the global recording (recording=None) among the running peaks."""


_GLOBAL = _GlobalRecording()
# Per recording (gone with it): the largest |force| logged so far, and the scale its legend says.
_scales: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _scales_of(forces: np.ndarray, given: float | None, recording) -> tuple[np.ndarray, np.ndarray]:
    """For states logged in this order with forces (n, 6) N: the force scale of each (n,) N, and
    whether it differs from the one the legend says when that state comes (n,) bool."""
    key = _GLOBAL if recording is None else recording
    peak, said = _scales.get(key, (0.0, None))
    peaks = np.maximum.accumulate(np.maximum(np.abs(forces).max(axis=1), peak))
    if given is not None:
        scales = np.full(len(forces), float(given))
    else:
        scales = np.array([force_scale(p) for p in peaks.tolist()])
    before = np.concatenate([[np.nan if said is None else said], scales[:-1]])  # nan differs from every scale
    _scales[key] = (float(peaks[-1]), float(scales[-1]))
    return scales, scales != before


def _legend_text(scale: float) -> str:
    return (
        f"leg colour and arrow: red push, blue pull, grey 0; full colour and a "
        f"{ARROW_LENGTH_AT_SCALE * 1e3:.0f} mm arrow = {scale:g} N"
    )


def _legend_position(platform: Platform) -> np.ndarray:
    """Below the base plate's front edge (the camera's side, -y), out of the legs' way."""
    front = platform.base_points[np.argmin(platform.base_points[:, 1])]
    return np.array([0.0, front[1], front[2]]) + LEGEND_OFFSET


def _nanoseconds(t) -> int:
    """A time on the sim_time timeline, ns: t in seconds (float), or exactly as a numpy.timedelta64
    or datetime.timedelta."""
    if isinstance(t, np.timedelta64):
        return int(t.astype("timedelta64[ns]").astype(np.int64))
    if isinstance(t, datetime.timedelta):
        return ((t.days * 86_400 + t.seconds) * 1_000_000 + t.microseconds) * 1000
    return round(1e9 * float(t))


def _series_row(values) -> np.ndarray:
    """One row of a series, as a block (1, n) of rows."""
    return np.asarray(values, dtype=float).reshape(1, -1)


def _time_column(times_ns: list[int]) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.array(times_ns, dtype=np.int64).astype("timedelta64[ns]"))


# The rotations of a batch in closed form: scipy's Rotation costs ~0.2 ms per call whatever the
# batch, several times the rest of the arithmetic of a batch of ten states.


def _quaternions_xyzw(rotations: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices -> (n, 4) unit quaternions x, y, z, w with w >= 0 (Shepperd's
    method, as rotations.matrix_to_quaternion: each from the largest of its four candidates)."""
    r = np.asarray(rotations, dtype=float)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = (r[:, i, j] for i in range(3) for j in range(3))
    candidates = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=1)
    largest = np.argmax(candidates, axis=1)
    s = 2.0 * np.sqrt(np.maximum(candidates[np.arange(len(r)), largest], 0.0))  # 4 |q_k| of the largest, >= 2
    w = np.choose(largest, [0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s])
    x = np.choose(largest, [(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s])
    y = np.choose(largest, [(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s])
    z = np.choose(largest, [(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s])
    q = np.stack([x, y, z, w], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, 3:] < 0, -q, q)


def _euler_degrees(rotations: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices R = Rz(gamma) Ry(beta) Rx(alpha) -> (n, 3) the paper's Euler angles
    alpha, beta, gamma in deg (as rotations.matrix_to_euler away from beta = +-90 deg, which the
    platform cannot reach)."""
    r = np.asarray(rotations, dtype=float)
    alpha = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    beta = np.arcsin(np.clip(-r[:, 2, 0], -1.0, 1.0))
    gamma = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    return np.degrees(np.stack([alpha, beta, gamma], axis=1))


def _rgba32(colors) -> np.ndarray:
    """(n, 3) RGB or (n, 4) RGBA, 0-255 -> (n,) uint32 0xRRGGBBAA, as Rerun packs a colour (alpha
    255 when not given)."""
    c = np.asarray(colors, dtype=np.uint32)
    alpha = c[:, 3] if c.shape[1] == 4 else np.uint32(255)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | alpha


# A one-row sample of each archetype StateBatch sends, made by the archetype's own columns(): the
# components' descriptors and Arrow types are read from these once, and the columns are then built
# from numpy arrays straight (the archetypes' converters cost ~0.1-0.3 ms per column, most of a
# batch's time).
_COMPONENT_SAMPLES = {
    "Scalars": lambda: rr.Scalars.columns(scalars=[0.0]),
    "Transform3D": lambda: rr.Transform3D.columns(translation=[[0.0, 0.0, 0.0]], quaternion=[[0.0, 0.0, 0.0, 1.0]]),
    "LineStrips3D": lambda: rr.LineStrips3D.columns(
        strips=[[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]], colors=[[0, 0, 0]], labels=["leg_1"], radii=[0.0]
    ),
    "Arrows3D": lambda: rr.Arrows3D.columns(
        origins=[[0.0, 0.0, 0.0]], vectors=[[1.0, 0.0, 0.0]], colors=[[0, 0, 0]], radii=[0.0]
    ),
}


@functools.cache
def _components(archetype: str) -> dict[str, tuple[rr.ComponentDescriptor, pa.DataType]]:
    """field name -> (descriptor, Arrow type) of an archetype's components that StateBatch sends."""
    components = {}
    for column in _COMPONENT_SAMPLES[archetype]():
        field = column.descriptor.component.split(":", 1)[1]
        components[field] = (column.descriptor, column.component_batch.as_arrow_array().type)
    return components


class _ArrowBatch:
    """An Arrow array as the component batch of a ``rr.ComponentColumn``."""

    def __init__(self, array: pa.Array):
        self.array = array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _points_array(points, points_type: pa.DataType) -> pa.Array:
    """(..., k) floats -> k-vectors of points_type (a fixed-size list of float32)."""
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).ravel())
    return pa.FixedSizeListArray.from_arrays(flat, type=points_type)


def _column(archetype: str, field: str, values, per_row: int = 1) -> rr.ComponentColumn:
    """A column of rows of per_row instances each, of the archetype's component field: values are
    the instances, in order (vectors as (..., k) floats, colours as packed uint32, line strips as
    (..., points, 3) floats or a list of (points, 3) arrays, one strip each)."""
    descriptor, arrow_type = _components(archetype)[field]
    if pa.types.is_list(arrow_type):  # line strips: a list of points each
        if isinstance(values, np.ndarray):
            points_per_strip = np.full(values.size // (values.shape[-2] * 3), values.shape[-2])
        else:
            points_per_strip = np.array([len(strip) for strip in values])
            values = np.concatenate(values) if len(values) else np.zeros((0, 3))
        strip_offsets = np.concatenate([[0], np.cumsum(points_per_strip)]).astype(np.int32)
        array = pa.ListArray.from_arrays(
            pa.array(strip_offsets), _points_array(values, arrow_type.value_type), type=arrow_type
        )
    elif pa.types.is_fixed_size_list(arrow_type):
        array = _points_array(values, arrow_type)
    elif pa.types.is_string(arrow_type):
        array = pa.array(values, type=arrow_type)
    else:
        array = pa.array(np.ascontiguousarray(values, dtype=arrow_type.to_pandas_dtype()).ravel())
    offsets = np.arange(0, len(array) + 1, per_row, dtype=np.int32)
    return rr.ComponentColumn(descriptor, _ArrowBatch(array), offsets=offsets)


_AT_LIMIT_LABELS = [f"{name} at limit" for name in LEG_NAMES]


class _State(NamedTuple):
    """One measured state as given to ``StateBatch.add_state``; None where it was not given."""

    time_ns: int
    position: np.ndarray
    rotation: np.ndarray
    lengths: np.ndarray | None
    forces: np.ndarray | None
    at_limit: np.ndarray | None


class StateBatch:
    """The per-state rows of a recording, held and sent by ``flush`` as one chunk of columns per
    entity (``rr.send_columns``): a ``rr.log`` per entity and state costs ~0.1-0.5 ms of CPU, a chunk
    about as much whatever its length. What a state is drawn from (its legs, colours, Euler angles)
    is computed at the flush, for all its states at once.

    Rows are the same as the ``log_*`` functions log (which are a batch of one each), on the
    ``sim_time`` timeline at their t (seconds as a float, or exactly as ``numpy.timedelta64``). They
    reach the recording only at ``flush``, each entity's in the order they were added (the series of
    ``add_leg_series`` after those of the states held with them). platform (its hinge points) is
    needed for ``add_state``; force_scale (N) as in ``stewart_ros.viz.scene``'s notes. With max_rows, an add that
    finds max_rows rows held flushes them first (a bound on the memory held)."""

    def __init__(
        self,
        platform: Platform | None = None,
        recording: rr.RecordingStream | None = None,
        force_scale: float | None = None,
        max_rows: int | None = None,
    ):
        self.platform, self.recording, self.force_scale, self.max_rows = platform, recording, force_scale, max_rows
        self._states: list[_State] = []
        # entity -> times (ns) and the rows: scalars (blocks of rows, 2-D arrays), transforms
        # (position, rotation), strips ((k, 3) points, colour)
        self._scalars: dict[str, tuple[list[int], list[np.ndarray]]] = {}
        self._transforms: dict[str, tuple[list[int], list[tuple[np.ndarray, np.ndarray]]]] = {}
        self._strips: dict[str, tuple[list[int], list[tuple[np.ndarray, tuple]]]] = {}
        self._pose_errors: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.rows = 0  # add_* calls held
        self.held_since: float | None = None  # time.monotonic() (s) of the oldest row held
        self._time_columns: dict[tuple, rr.TimeColumn] = {}  # of the flush going on, by its times (ns)

    def __len__(self) -> int:
        """The states held."""
        return len(self._states)

    def _count_row(self) -> None:
        if self.max_rows is not None and self.rows >= self.max_rows:
            self.flush()
        if self.held_since is None:
            self.held_since = time.monotonic()
        self.rows += 1

    @staticmethod
    def _append(store: dict, entity: str, t_ns: int, row) -> None:
        times, rows = store.setdefault(entity, ([], []))
        times.append(t_ns)
        rows.append(row)

    def add_state(self, t, position, rotation, lengths=None, forces=None, at_limit=None) -> None:
        """One measured state: the platform transform, the six legs (coloured by force, thicker at a
        stroke limit), force arrows along the legs, and the pose, leg lengths and forces as series.

        position (3,) m and rotation (3, 3) are the platform pose in the base frame; lengths (6,) m and
        forces (6,) N are optional (lengths default to the pose's inverse kinematics; without forces
        the legs are grey and no arrows are drawn); at_limit (6,) bool defaults to the lengths against
        the platform's stroke limits."""
        if self.platform is None:
            raise ValueError("add_state needs the platform (its hinge points)")
        self._count_row()
        self._states.append(
            _State(
                _nanoseconds(t),
                np.asarray(position, dtype=float),
                np.asarray(rotation, dtype=float),
                None if lengths is None else np.asarray(lengths, dtype=float),
                None if forces is None else np.asarray(forces, dtype=float),
                None if at_limit is None else np.asarray(at_limit, dtype=bool),
            )
        )

    def add_leg_series(self, t, lengths=None, forces=None) -> None:
        """Only the series of leg lengths (given in m, plotted in mm) and/or forces (N), e.g. a joint
        state without a pose."""
        self._count_row()
        t_ns = _nanoseconds(t)
        if lengths is not None:
            self._append(self._scalars, ENTITIES["leg_lengths"], t_ns, _series_row(lengths) * 1e3)
        if forces is not None:
            self._append(self._scalars, ENTITIES["leg_forces"], t_ns, _series_row(forces))

    def add_twist(self, t, linear, angular, desired: bool = False) -> None:
        """A twist in the base frame: linear (3,) m/s of the platform origin and angular (3,) rad/s
        (plotted in deg/s); the measured one, or with desired the one the controller tracks."""
        self._count_row()
        t_ns, prefix = _nanoseconds(t), "desired_" if desired else ""
        self._append(self._scalars, ENTITIES[prefix + "linear_velocity"], t_ns, _series_row(linear))
        self._append(self._scalars, ENTITIES[prefix + "angular_velocity"], t_ns, np.degrees(_series_row(angular)))

    def add_leg_force_commands(self, t, forces) -> None:
        """Six commanded leg forces (N), at t = the stamp of the state the command answers."""
        self._count_row()
        self._append(self._scalars, ENTITIES["leg_force_commands"], _nanoseconds(t), _series_row(forces))

    def add_desired(self, t, position, rotation) -> None:
        """The desired pose of the platform in the base frame (a ghost outline): position (3,) m,
        rotation (3, 3)."""
        self._count_row()
        self._append(
            self._transforms,
            ENTITIES["desired"],
            _nanoseconds(t),
            (np.asarray(position, dtype=float), np.asarray(rotation, dtype=float)),
        )

    def add_tracking_error(self, t, mm: float, deg: float) -> None:
        """Position error (mm) and orientation error (deg) of the measured pose against the desired one."""
        self._count_row()
        t_ns = _nanoseconds(t)
        self._append(self._scalars, ENTITIES["position_error"], t_ns, np.array([[float(mm)]]))
        self._append(self._scalars, ENTITIES["orientation_error"], t_ns, np.array([[float(deg)]]))

    def add_pose_error(self, t, desired_position, desired_rotation, position, rotation) -> None:
        """The tracking error of a measured pose against the desired one, as add_tracking_error logs
        it (position error mm, angle of R_d R^T deg), computed at the flush for the whole batch (a
        rotation's log costs ~40 us one at a time): positions (3,) m, rotations (3, 3), base frame."""
        self._count_row()
        self._pose_errors.append(
            (
                _nanoseconds(t),
                np.asarray(desired_position, dtype=float),
                np.asarray(desired_rotation, dtype=float),
                np.asarray(position, dtype=float),
                np.asarray(rotation, dtype=float),
            )
        )

    def add_strip(self, entity: str, t, points, color) -> None:
        """One line strip through points (k, 3) m, in the base frame (a path so far, ``PathTrail``)."""
        self._count_row()
        self._append(self._strips, entity, _nanoseconds(t), (np.asarray(points, dtype=float), color))

    def flush(self) -> None:
        """Send every row held to the recording (a chunk per entity) and hold none."""
        states, scalars, transforms, strips = self._states, self._scalars, self._transforms, self._strips
        pose_errors, self._pose_errors = self._pose_errors, []
        self._states, self._scalars, self._transforms, self._strips = [], {}, {}, {}
        self.rows, self.held_since = 0, None
        self._time_columns = {}  # most entities of a batch share their times
        if states:
            self._send_states(states, scalars)
        if pose_errors:
            times = [e[0] for e in pose_errors]
            desired_p, desired_r, p, r = (np.array([e[k] for e in pose_errors]) for k in range(1, 5))
            for key, values in (
                ("position_error", np.linalg.norm(desired_p - p, axis=1) * 1e3),
                ("orientation_error", np.degrees(rotation_angle_between(r, desired_r))),
            ):
                held_times, held_blocks = scalars.setdefault(ENTITIES[key], ([], []))
                held_times.extend(times)
                held_blocks.append(values.reshape(-1, 1))
        for entity, (times, blocks) in scalars.items():
            values = np.concatenate(blocks)
            self._send(entity, times, _column("Scalars", "scalars", values.ravel(), values.shape[1]))
        for entity, (times, rows) in transforms.items():
            self._send(
                entity,
                times,
                _column("Transform3D", "translation", np.array([p for p, _ in rows])),
                _column("Transform3D", "quaternion", _quaternions_xyzw(np.array([r for _, r in rows]))),
            )
        for entity, (times, rows) in strips.items():
            self._send(
                entity,
                times,
                _column("LineStrips3D", "strips", [points for points, _ in rows]),
                _column("LineStrips3D", "colors", _rgba32([color for _, color in rows])),
                _column("LineStrips3D", "radii", np.full(len(rows), 0.0008)),
            )

    def _send(self, entity: str, times: list[int], *columns: rr.ComponentColumn) -> None:
        key = tuple(times)
        if (time_column := self._time_columns.get(key)) is None:
            time_column = self._time_columns[key] = _time_column(times)
        rr.send_columns(entity, indexes=[time_column], columns=columns, recording=self.recording)

    def _send_states(self, states: list[_State], scalars: dict) -> None:
        """The states' own entities; their series go into scalars, ahead of the rows held there."""
        platform, n = self.platform, len(states)
        times = [s.time_ns for s in states]
        positions = np.array([s.position for s in states])
        rotations = np.array([s.rotation for s in states])
        legs = inverse_kinematics(platform, positions, rotations)
        lengths = np.array([legs.lengths[k] if s.lengths is None else s.lengths for k, s in enumerate(states)])
        limits = (lengths <= platform.min_leg_length + 1e-9) | (lengths >= platform.max_leg_length - 1e-9)
        at_limit = np.array([limits[k] if s.at_limit is None else s.at_limit for k, s in enumerate(states)])
        tops = positions[:, None, :] + legs.offsets  # (n, 6, 3) B_i in the base frame
        strips = np.stack([np.broadcast_to(platform.base_points, tops.shape), tops], axis=2)  # (n, 6, 2, 3)
        colors = np.full((n, 6, 3), 150, np.uint8)
        forced = [k for k, s in enumerate(states) if s.forces is not None]
        if forced:
            forces = np.array([states[k].forces for k in forced])
            scales, rescaled = _scales_of(forces, self.force_scale, self.recording)
            colors[forced] = force_colors(forces, scales[:, None])
        rgba = _rgba32(colors.reshape(6 * n, 3)).reshape(n, 6)
        labels = np.where(at_limit, _AT_LIMIT_LABELS, LEG_NAMES).ravel().tolist()
        self._send(
            ENTITIES["platform"],
            times,
            _column("Transform3D", "translation", positions),
            _column("Transform3D", "quaternion", _quaternions_xyzw(rotations)),
        )
        self._send(
            ENTITIES["legs"],
            times,
            _column("LineStrips3D", "strips", strips, 6),
            _column("LineStrips3D", "colors", rgba, 6),
            _column("LineStrips3D", "labels", labels, 6),
            _column("LineStrips3D", "radii", np.where(at_limit, AT_LIMIT_RADIUS, LEG_RADIUS), 6),
        )
        series = [
            ("leg_lengths", times, lengths * 1e3),
            ("pose_position", times, positions),
            ("pose_orientation", times, _euler_degrees(rotations)),
        ]
        if forced:
            forced_times = [times[k] for k in forced]
            arrows = legs.directions[forced] * (forces * (ARROW_LENGTH_AT_SCALE / scales[:, None]))[..., None]
            self._send(
                ENTITIES["leg_force_arrows"],
                forced_times,
                _column("Arrows3D", "origins", tops[forced], 6),
                _column("Arrows3D", "vectors", arrows, 6),
                _column("Arrows3D", "colors", rgba[forced], 6),
                _column("Arrows3D", "radii", np.full(len(forced), 0.002)),
            )
            series.append(("leg_forces", forced_times, forces))
            if rescaled.any():  # rare: a new scale
                said = np.flatnonzero(rescaled)
                legend = rr.Points3D.columns(
                    positions=np.tile(_legend_position(platform), (len(said), 1)),
                    radii=np.zeros(len(said)),
                    labels=[_legend_text(scales[k]) for k in said],
                    colors=np.tile(np.array([90, 90, 90], np.uint8), (len(said), 1)),
                )
                self._send(ENTITIES["legend"], [forced_times[k] for k in said], *legend)
        for key, key_times, values in series:
            held_times, held_blocks = scalars.pop(ENTITIES[key], ([], []))
            scalars[ENTITIES[key]] = (key_times + held_times, [values] + held_blocks)


def log_state(
    t,
    position,
    rotation,
    lengths=None,
    forces=None,
    at_limit=None,
    platform: Platform | None = None,
    recording: rr.RecordingStream | None = None,
    force_scale: float | None = None,
) -> None:
    """One measured state (``StateBatch.add_state``), logged now. platform is required (the hinge
    points). force_scale (N) is the force drawn as full colour and a full arrow (see the notes of
    ``stewart_ros.viz.scene`` on the default)."""
    if platform is None:
        raise ValueError("log_state needs the platform (its hinge points)")
    batch = StateBatch(platform, recording, force_scale)
    batch.add_state(t, position, rotation, lengths, forces, at_limit)
    batch.flush()


def _logged_now(recording, add: str, *args, **kwargs) -> None:
    batch = StateBatch(recording=recording)
    getattr(batch, add)(*args, **kwargs)
    batch.flush()


def log_leg_series(t, lengths=None, forces=None, recording: rr.RecordingStream | None = None) -> None:
    """``StateBatch.add_leg_series``, logged now."""
    _logged_now(recording, "add_leg_series", t, lengths, forces)


def log_twist(t, linear, angular, desired: bool = False, recording: rr.RecordingStream | None = None) -> None:
    """``StateBatch.add_twist``, logged now."""
    _logged_now(recording, "add_twist", t, linear, angular, desired)


def log_leg_force_commands(t, forces, recording: rr.RecordingStream | None = None) -> None:
    """``StateBatch.add_leg_force_commands``, logged now."""
    _logged_now(recording, "add_leg_force_commands", t, forces)


def log_desired(t, position, rotation, recording: rr.RecordingStream | None = None) -> None:
    """``StateBatch.add_desired``, logged now."""
    _logged_now(recording, "add_desired", t, position, rotation)


def log_tracking_error(t, mm: float, deg: float, recording: rr.RecordingStream | None = None) -> None:
    """``StateBatch.add_tracking_error``, logged now."""
    _logged_now(recording, "add_tracking_error", t, mm, deg)
