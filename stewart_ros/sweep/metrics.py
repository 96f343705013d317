"""A run's figures of merit, by name, in SI units (the README's table defines each).

    max_position_error, rms_position_error        m, |p_d - p| over the rows
    max_orientation_error, rms_orientation_error  rad, the angle of R_d R^T
    peak_force, rms_force                         N, |tau_i| of the command held, over all legs; and
                                                  peak_force_1 .. peak_force_6 per leg
    peak_power                                    W, the largest sum_i |tau_i l_i'|
    end_stop_contacts                             times a leg reached a stroke limit
    settling_time                                 s after the desired motion's end until both errors
                                                  stay within the tolerance (NaN: never, within the run)
    failed                                        the run stopped early (with the reason in "failure")

Rows are stewart_ros.simulate's: the state at each control period and the command (clamped to
max_force) held over it. Computed from the rows alone, one operation per element and then one
reduction per run, so a run's figures are the same bits from a batch and from its single run.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

METRICS = ("max_position_error", "rms_position_error", "max_orientation_error", "rms_orientation_error", "peak_force",
           "rms_force", "peak_power", "end_stop_contacts", "settling_time", "failed")
UNITS = {"max_position_error": "m", "rms_position_error": "m", "max_orientation_error": "rad", "rms_orientation_error": "rad",
         "peak_force": "N", "rms_force": "N", "peak_power": "W", "end_stop_contacts": "", "settling_time": "s", "failed": ""}
_SQRT8 = math.sqrt(8.0)


def columns(names) -> list[str]:
    """The table's columns of these metrics: peak_force with its legs', failed with its reason."""
    out = []
    for name in names:
        out.append(name)
        if name == "peak_force":
            out += [f"peak_force_{i}" for i in range(1, 7)]
        elif name == "failed":
            out.append("failure")
    return out


class Rows(NamedTuple):
    """What the figures are computed from, a leading axis of rows (or (runs, rows) for the elementwise
    part): base frame, SI units."""

    times: np.ndarray  # s
    position: np.ndarray  # (..., 3)
    rotation: np.ndarray  # (..., 3, 3)
    velocity: np.ndarray  # (..., 3)
    angular_velocity: np.ndarray  # (..., 3)
    applied: np.ndarray  # (..., 6) N
    desired_position: np.ndarray  # (..., 3)
    desired_rotation: np.ndarray  # (..., 3, 3)


def position_errors(rows: Rows) -> np.ndarray:
    """|p_d - p| per row, m (sums written out: the same bits for any leading shape)."""
    d = rows.desired_position - rows.position
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])


def orientation_errors(rows: Rows) -> np.ndarray:
    """The angle of R_d R^T per row, rad: 2 asin(|R_d - R|_F / sqrt(8)), exact to the last bits near 0."""
    d = (rows.desired_rotation - rows.rotation).reshape(rows.rotation.shape[:-2] + (9,))
    total = d[..., 0] * d[..., 0]
    for k in range(1, 9):
        total = total + d[..., k] * d[..., k]
    return 2.0 * np.arcsin(np.minimum(np.sqrt(total) / _SQRT8, 1.0))


def leg_rates(rows: Rows, base_points: np.ndarray, platform_points: np.ndarray) -> np.ndarray:
    """l_i' (..., 6), m/s: s_i . (v + w x b_i), b_i = R B_i, s_i along p + b_i - A_i (eqs. 1-6), for the
    hinge points (..., 6, 3) broadcast against the rows."""
    R = rows.rotation[..., None, :, :]
    B, A = platform_points, base_points
    b = [R[..., a, 0] * B[..., 0] + R[..., a, 1] * B[..., 1] + R[..., a, 2] * B[..., 2] for a in range(3)]
    p, v, w = (x[..., None, :] for x in (rows.position, rows.velocity, rows.angular_velocity))
    d = [p[..., a] + b[a] - A[..., a] for a in range(3)]
    length = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    hinge = [v[..., 0] + (w[..., 1] * b[2] - w[..., 2] * b[1]), v[..., 1] + (w[..., 2] * b[0] - w[..., 0] * b[2]),
             v[..., 2] + (w[..., 0] * b[1] - w[..., 1] * b[0])]
    return (d[0] * hinge[0] + d[1] * hinge[1] + d[2] * hinge[2]) / length


def powers(rows: Rows, rates: np.ndarray) -> np.ndarray:
    """sum_i |tau_i l_i'| per row, W."""
    terms = np.abs(rows.applied * rates)
    total = terms[..., 0]
    for i in range(1, 6):
        total = total + terms[..., i]
    return total


class Elementwise(NamedTuple):
    """The per-row figures a run's metrics reduce."""

    position: np.ndarray
    orientation: np.ndarray
    power: np.ndarray


def elementwise(rows: Rows, base_points: np.ndarray, platform_points: np.ndarray) -> Elementwise:
    return Elementwise(position_errors(rows), orientation_errors(rows), powers(rows, leg_rates(rows, base_points, platform_points)))


def reduce_run(names, rows: Rows, per_row: Elementwise, count: int, reference_end: float, tolerance: tuple[float, float],
               contacts: int, failure: str) -> dict:
    """The metrics of one run from its first ``count`` rows (``rows`` and ``per_row`` of this run alone)."""
    n = count
    out: dict = {}
    position, orientation = per_row.position[:n], per_row.orientation[:n]
    applied = np.ascontiguousarray(rows.applied[:n])
    for name in names:
        if name == "max_position_error":
            out[name] = float(np.max(position)) if n else math.nan
        elif name == "rms_position_error":
            out[name] = float(np.sqrt(np.mean(position * position))) if n else math.nan
        elif name == "max_orientation_error":
            out[name] = float(np.max(orientation)) if n else math.nan
        elif name == "rms_orientation_error":
            out[name] = float(np.sqrt(np.mean(orientation * orientation))) if n else math.nan
        elif name == "peak_force":
            legs = np.max(np.abs(applied), axis=0) if n else np.full(6, math.nan)
            out[name] = float(np.max(legs))
            out.update({f"peak_force_{i + 1}": float(legs[i]) for i in range(6)})
        elif name == "rms_force":
            out[name] = float(np.sqrt(np.mean(applied * applied))) if n else math.nan
        elif name == "peak_power":
            out[name] = float(np.max(per_row.power[:n])) if n else math.nan
        elif name == "end_stop_contacts":
            out[name] = int(contacts)
        elif name == "settling_time":
            out[name] = _settling_time(rows.times[:n], position, orientation, reference_end, tolerance, bool(failure))
        elif name == "failed":
            out[name], out["failure"] = bool(failure), failure
    return out


def _settling_time(times, position, orientation, reference_end, tolerance, failed: bool) -> float:
    """s from the desired motion's end to the first row after which every row is within the tolerance;
    0 where all are from the end on; NaN where the last row is not, no row is after the end, or the run
    stopped early."""
    after = times >= reference_end - 1e-9
    if failed or not after.any():
        return math.nan
    outside = after & ((position > tolerance[0]) | (orientation > tolerance[1]))
    if not outside.any():
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    return math.nan if last + 1 == len(times) else float(times[last + 1] - reference_end)
