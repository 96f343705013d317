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

from stewart_ros.model.tracking import tracking_figures_into

METRICS = ("max_position_error", "rms_position_error", "max_orientation_error", "rms_orientation_error", "peak_force",
           "rms_force", "peak_power", "end_stop_contacts", "settling_time", "failed")
UNITS = {"max_position_error": "m", "rms_position_error": "m", "max_orientation_error": "rad", "rms_orientation_error": "rad",
         "peak_force": "N", "rms_force": "N", "peak_power": "W", "end_stop_contacts": "", "settling_time": "s", "failed": ""}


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


def per_row(rows: Rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position error m, orientation error rad, power W), (B, N) each: tracking_figures_into on the rows."""
    shape = rows.times.shape
    n = int(np.prod(shape))

    def flat(array, tail):  # C order and writable: the one type the kernel is compiled for
        return np.require(np.broadcast_to(array, shape + tail).reshape((n,) + tail), dtype=float, requirements=("C", "W"))

    figures = np.empty((3, n))
    tracking_figures_into(flat(rows.position, (3,)), flat(rows.rotation, (3, 3)), flat(rows.desired_position, (3,)),
                          flat(rows.desired_rotation, (3, 3)), flat(rows.applied, (6,)), flat(rows.leg_rates, (6,)),
                          figures[0], figures[1], figures[2])
    return figures[0].reshape(shape), figures[1].reshape(shape), figures[2].reshape(shape)


def compute(names, rows: Rows, counts, reference_end: float, tolerance: tuple[float, float], contacts, failures) -> dict[str, list]:
    """The metrics (columns(names)) of B runs: run b from its first counts[b] rows, with its end-stop
    contacts and failure ("" for none). Runs of one count are reduced together, one reduction along
    the rows for each: the same bits as a run alone (B = 1)."""
    counts = np.asarray(counts)
    failed = np.array([bool(f) for f in failures])
    position, orientation, power = per_row(rows)
    out: dict[str, list] = {name: [None] * len(counts) for name in columns(names)}
    for n in np.unique(counts):
        runs = np.flatnonzero(counts == n)
        n = int(n)
        figures = _reduced(names, n, position[runs, :n], orientation[runs, :n], power[runs, :n],
                           np.ascontiguousarray(rows.applied[runs, :n]), rows.times[runs, :n], reference_end, tolerance,
                           failed[runs])
        for name, values in figures.items():
            for b, value in zip(runs, values):
                out[name][b] = value
    if "end_stop_contacts" in names:
        out["end_stop_contacts"] = [int(c) for c in contacts]
    if "failed" in names:
        out["failed"], out["failure"] = failed.tolist(), list(failures)
    return out


def _reduced(names, n: int, position, orientation, power, applied, times, reference_end, tolerance, failed) -> dict:
    """The figures of runs that all have n rows: (runs, n) arrays, one reduction along axis 1 each."""
    count = len(position)
    if n == 0:
        nan = [math.nan] * count
        return {name: nan for name in columns(names) if name not in ("end_stop_contacts", "failed", "failure")}
    out = {}
    for name in names:
        if name == "max_position_error":
            out[name] = np.max(position, axis=1)
        elif name == "rms_position_error":
            out[name] = np.sqrt(np.mean(position * position, axis=1))
        elif name == "max_orientation_error":
            out[name] = np.max(orientation, axis=1)
        elif name == "rms_orientation_error":
            out[name] = np.sqrt(np.mean(orientation * orientation, axis=1))
        elif name == "peak_force":
            legs = np.max(np.abs(applied), axis=1)
            out[name] = np.max(legs, axis=1)
            out.update({f"peak_force_{i + 1}": legs[:, i] for i in range(6)})
        elif name == "rms_force":
            out[name] = np.sqrt(np.mean((applied * applied).reshape(count, n * 6), axis=1))
        elif name == "peak_power":
            out[name] = np.max(power, axis=1)
        elif name == "settling_time":
            out[name] = _settling_times(times, position, orientation, reference_end, tolerance, failed)
    return {name: [float(v) for v in values] for name, values in out.items()}


def _settling_times(times, position, orientation, reference_end, tolerance, failed) -> np.ndarray:
    """s from the desired motion's end to the first row after which every row is within the tolerance;
    0 where all are from the end on; NaN where the last row is not, no row is after the end, or the run
    stopped early."""
    n = times.shape[1]
    after = times >= reference_end - 1e-9
    outside = after & ((position > tolerance[0]) | (orientation > tolerance[1]))
    last = np.where(outside.any(axis=1), n - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    settled = np.where(last < 0, 0.0, times[np.arange(len(times)), np.minimum(last + 1, n - 1)] - reference_end)
    never = failed | ~after.any(axis=1) | (last == n - 1)
    return np.where(never, math.nan, settled)
