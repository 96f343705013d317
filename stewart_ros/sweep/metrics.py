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

from typing import NamedTuple

import numpy as np

from stewart_ros.model.tracking import FIGURES, FIGURES_SIZE, run_figures_into

METRICS = (
    "max_position_error",
    "rms_position_error",
    "max_orientation_error",
    "rms_orientation_error",
    "peak_force",
    "rms_force",
    "peak_power",
    "end_stop_contacts",
    "settling_time",
    "failed",
)
UNITS = {
    "max_position_error": "m",
    "rms_position_error": "m",
    "max_orientation_error": "rad",
    "rms_orientation_error": "rad",
    "peak_force": "N",
    "rms_force": "N",
    "peak_power": "W",
    "end_stop_contacts": "",
    "settling_time": "s",
    "failed": "",
}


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
    """What the figures are computed from, (runs, rows, ...) arrays: base frame, SI units."""

    times: np.ndarray  # (B, N) s
    position: np.ndarray  # (B, N, 3)
    rotation: np.ndarray  # (B, N, 3, 3)
    applied: np.ndarray  # (B, N, 6) N
    leg_rates: np.ndarray  # (B, N, 6) m/s
    desired_position: np.ndarray  # (B, N, 3)
    desired_rotation: np.ndarray  # (B, N, 3, 3)


def _rows_array(array: np.ndarray, tail: tuple[int, ...]) -> np.ndarray:
    """float64 (B, N, *tail), a view where it can be: run_figures_into takes any layout."""
    return np.asarray(array, dtype=float).reshape(array.shape[:2] + tail)


def _desired(array: np.ndarray) -> np.ndarray:
    """One motion broadcast over the runs as that one motion (1, N, ...): not copied B times."""
    return array[:1] if array.shape[0] > 1 and array.strides[0] == 0 else array


def compute(
    names, rows: Rows, counts, reference_end: float, tolerance: tuple[float, float], contacts, failures
) -> dict[str, list]:
    """The metrics (columns(names)) of B runs: run b from its first counts[b] rows, with its end-stop
    contacts and failure ("" for none). One pass of run_figures_into over each run's rows, in order:
    the same bits for a run in a batch and alone (B = 1)."""
    counts = np.ascontiguousarray(counts, dtype=np.int64)
    failed = np.array([bool(f) for f in failures], dtype=bool)
    figures = np.empty((len(counts), FIGURES_SIZE))
    run_figures_into(
        _rows_array(rows.times, ()),
        _rows_array(rows.position, (3,)),
        _rows_array(rows.rotation, (3, 3)),
        _rows_array(_desired(rows.desired_position), (3,)),
        _rows_array(_desired(rows.desired_rotation), (3, 3)),
        _rows_array(rows.applied, (6,)),
        _rows_array(rows.leg_rates, (6,)),
        counts,
        float(reference_end),
        float(tolerance[0]),
        float(tolerance[1]),
        failed,
        figures,
    )
    n = counts.astype(float)
    out: dict[str, list] = {}
    with np.errstate(invalid="ignore", divide="ignore"):  # a run with no rows: NaN already
        for name in names:
            if name == "max_position_error":
                out[name] = figures[:, FIGURES.max_position]
            elif name == "rms_position_error":
                out[name] = np.sqrt(figures[:, FIGURES.sum_position] / n)
            elif name == "max_orientation_error":
                out[name] = figures[:, FIGURES.max_orientation]
            elif name == "rms_orientation_error":
                out[name] = np.sqrt(figures[:, FIGURES.sum_orientation] / n)
            elif name == "peak_force":
                legs = figures[:, FIGURES.peak_force : FIGURES.peak_force + 6]
                out[name] = np.max(legs, axis=1)
                out.update({f"peak_force_{i + 1}": legs[:, i] for i in range(6)})
            elif name == "rms_force":
                out[name] = np.sqrt(figures[:, FIGURES.sum_force] / (6.0 * n))
            elif name == "peak_power":
                out[name] = figures[:, FIGURES.max_power]
            elif name == "settling_time":
                out[name] = figures[:, FIGURES.settling_time]
    result: dict[str, list] = {name: [float(v) for v in values] for name, values in out.items()}
    if "end_stop_contacts" in names:
        result["end_stop_contacts"] = [int(c) for c in contacts]
    if "failed" in names:
        result["failed"], result["failure"] = failed.tolist(), list(failures)
    return {name: result[name] for name in columns(names)}
