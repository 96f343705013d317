"""How well runs followed their desired motion, compiled: the figures a sweep's metrics are made of
(stewart_ros.sweep.metrics), run by run in one pass over the rows. A run's figures depend on its rows
alone, in their order, so they are the same bits whether its rows come from a batch or from its single
run."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from stewart_ros.model.jit import njit

_SQRT8 = np.sqrt(8.0)


class _Figures(NamedTuple):
    """Columns of run_figures_into's output, one row per run."""

    max_position: int  # m, the largest |p_d - p|
    sum_position: int  # m^2, sum of |p_d - p|^2 over the rows
    max_orientation: int  # rad, the largest angle of R_d R^T
    sum_orientation: int  # rad^2
    peak_force: int  # N, the largest |tau_i| of leg 1; legs 2 .. 6 follow
    sum_force: int = 0  # N^2, sum of tau_i^2 over the rows and legs
    max_power: int = 0  # W, the largest sum_i |tau_i l_i'|
    settling_time: int = 0  # s, see run_figures_into


FIGURES = _Figures(0, 1, 2, 3, 4, 10, 11, 12)
FIGURES_SIZE = 13


@njit
def _larger(value, than):
    """max(value, than), NaN once either is (as numpy's max)."""
    return value if (value > than or value != value) else than


def _signature(types):
    """Arrays of any layout, read-only but the output: the batch's rows are views of its packed
    arrays, and one desired motion is broadcast over the runs (copying them cost more than this)."""

    def rows(ndim: int, dtype=types.float64):
        return types.Array(dtype, ndim, "A", readonly=True)

    return types.void(
        rows(2),
        rows(3),
        rows(4),
        rows(3),
        rows(4),
        rows(3),
        rows(3),
        rows(1, types.int64),
        types.float64,
        types.float64,
        types.float64,
        rows(1, types.boolean),
        types.Array(types.float64, 2, "C"),
    )


@njit(signature=_signature)
def run_figures_into(
    times,
    position,
    rotation,
    desired_position,
    desired_rotation,
    applied,
    rates,
    counts,
    reference_end,
    position_tolerance,
    orientation_tolerance,
    failed,
    out,
):
    """For each run b of (B, N, ...) arrays (base frame, SI units), from its first counts[b] rows: out[b]
    (FIGURES_SIZE) <- the FIGURES columns. The desired motion is (1 or B, N, ...): one for every run or
    one each. Per row: the position error |p_d - p| (m); the orientation error, the angle of R_d R^T
    (rad, 2 asin(|R_d - R|_F / sqrt(8)), exact to the last bits near 0); the power sum_i |tau_i l_i'| (W)
    of the leg forces ``applied`` and the leg rates. Settling time: s from reference_end to the first row
    after which every row is within both tolerances (m, rad); 0 where all are from reference_end on;
    NaN where the last row is not, no row is at or after reference_end, or failed[b]. No rows: NaN."""
    for b in range(times.shape[0]):
        d = 0 if desired_position.shape[0] == 1 else b
        n = counts[b]
        max_p = sum_p = max_o = sum_o = sum_f = max_w = 0.0
        peaks = np.zeros(6)
        last_outside, after = -1, False
        for k in range(n):
            d0 = desired_position[d, k, 0] - position[b, k, 0]
            d1 = desired_position[d, k, 1] - position[b, k, 1]
            d2 = desired_position[d, k, 2] - position[b, k, 2]
            e_p = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            total = 0.0
            for r in range(3):
                for c in range(3):
                    e = desired_rotation[d, k, r, c] - rotation[b, k, r, c]
                    total += e * e
            e_o = 2.0 * np.arcsin(min(np.sqrt(total) / _SQRT8, 1.0))
            work = 0.0
            for i in range(6):
                tau = applied[b, k, i]
                work += abs(tau * rates[b, k, i])
                peaks[i] = _larger(abs(tau), peaks[i])
                sum_f += tau * tau
            max_p, max_o, max_w = _larger(e_p, max_p), _larger(e_o, max_o), _larger(work, max_w)
            sum_p += e_p * e_p
            sum_o += e_o * e_o
            if times[b, k] >= reference_end - 1e-9:  # the desired motion's end, to within rounding of the rows' times
                after = True
                if not (e_p <= position_tolerance and e_o <= orientation_tolerance):
                    last_outside = k
        if n == 0:
            out[b, :] = np.nan
            continue
        out[b, FIGURES.max_position], out[b, FIGURES.sum_position] = max_p, sum_p
        out[b, FIGURES.max_orientation], out[b, FIGURES.sum_orientation] = max_o, sum_o
        for i in range(6):
            out[b, FIGURES.peak_force + i] = peaks[i]
        out[b, FIGURES.sum_force], out[b, FIGURES.max_power] = sum_f, max_w
        if failed[b] or not after or last_outside == n - 1:
            out[b, FIGURES.settling_time] = np.nan
        elif last_outside < 0:
            out[b, FIGURES.settling_time] = 0.0
        else:
            out[b, FIGURES.settling_time] = times[b, last_outside + 1] - reference_end


def warm_tracking() -> None:
    """Load run_figures_into from numba's cache (it is compiled for its one signature at import)."""
    runs, rows = 1, 2
    run_figures_into(
        np.zeros((runs, rows)),
        np.zeros((runs, rows, 3)),
        np.zeros((runs, rows, 3, 3)),
        np.zeros((runs, rows, 3)),
        np.zeros((runs, rows, 3, 3)),
        np.zeros((runs, rows, 6)),
        np.zeros((runs, rows, 6)),
        np.full(runs, rows, dtype=np.int64),
        0.0,
        1e-4,
        1e-3,
        np.zeros(runs, dtype=bool),
        np.empty((runs, FIGURES_SIZE)),
    )
