"""How well a run followed its desired motion, row by row, compiled: the figures a sweep's metrics
reduce (stewart_ros.sweep.metrics). One row's numbers depend on that row alone, so a run's figures are
the same bits whether its rows come from a batch or from its single run."""

from __future__ import annotations

import numpy as np

from stewart_ros.model.jit import njit

_SQRT8 = np.sqrt(8.0)


@njit
def tracking_figures_into(position, rotation, desired_position, desired_rotation, applied, rates, position_error,
                          orientation_error, power):
    """For each row k of (N, ...) arrays (base frame, SI units): position_error[k] <- |p_d - p| (m),
    orientation_error[k] <- the angle of R_d R^T (rad, 2 asin(|R_d - R|_F / sqrt(8)), exact to the last bits
    near 0), power[k] <- sum_i |tau_i l_i'| (W) of the leg forces ``applied`` and the leg rates."""
    for k in range(position.shape[0]):
        d0 = desired_position[k, 0] - position[k, 0]
        d1 = desired_position[k, 1] - position[k, 1]
        d2 = desired_position[k, 2] - position[k, 2]
        position_error[k] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        total = 0.0
        for a in range(3):
            for c in range(3):
                d = desired_rotation[k, a, c] - rotation[k, a, c]
                total += d * d
        orientation_error[k] = 2.0 * np.arcsin(min(np.sqrt(total) / _SQRT8, 1.0))
        work = 0.0
        for i in range(6):
            work += abs(applied[k, i] * rates[k, i])
        power[k] = work


def warm_tracking() -> None:
    """Compile tracking_figures_into, or load it from numba's cache, for the one signature the sweep calls
    (C-ordered float64 rows)."""
    rows = 2
    out = [np.empty(rows) for _ in range(3)]
    tracking_figures_into(np.zeros((rows, 3)), np.zeros((rows, 3, 3)), np.zeros((rows, 3)), np.zeros((rows, 3, 3)),
                          np.zeros((rows, 6)), np.zeros((rows, 6)), *out)
