"""summary.png of a sweep: each metric against the swept parameters, readable without the table.

A grid: each metric against the first grid parameter, one line per combination of the others (with
random samples too: their mean, and the band from the least to the greatest). Random samples alone:
each metric's histogram, and the metric against each drawn parameter. Failed runs are counted in the
title and left out of the panels.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from stewart_ros.sweep.metrics import UNITS
from stewart_ros.sweep.parameters import unit
from stewart_ros.sweep.spec import Sweep

MAX_METRICS = 9
MAX_LINES = 8


def _numbers(column) -> np.ndarray | None:
    """A parameter column as numbers (None for words or arrays)."""
    values = column.to_pylist()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=float)
    return None


def _label(name: str, units: dict[str, str]) -> str:
    """The axis label of a metric or a parameter, with its unit."""
    text = UNITS.get(name) or units.get(name, "")
    return f"{name} ({text})" if text else name


def write_summary(sweep: Sweep, results: Path, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {key.text: unit(key) for key in sweep.keys}
    plotted = [m for m in sweep.metrics if m != "failed"][:MAX_METRICS]
    table = pq.read_table(
        results,
        columns=sorted(
            {"run", *(k.text for k in sweep.keys), *plotted, *(["failed"] if "failed" in sweep.metrics else [])}
        ),
    )
    failed = (
        np.array(table.column("failed").to_pylist(), dtype=bool)
        if "failed" in sweep.metrics
        else np.zeros(table.num_rows, bool)
    )
    title = f"sweep of {sweep.runs} runs ({sweep.duration:g} s each)" + (
        f", {int(failed.sum())} failed" if failed.any() else ""
    )
    grid_keys = [key.text for key, _ in sweep.grid]
    random_keys = [key.text for key, *_ in sweep.random]
    with (
        warnings.catch_warnings()
    ):  # a metric that is NaN for every run of a group (settling_time: never) is left blank
        warnings.simplefilter("ignore", RuntimeWarning)
        figure = _figure(plt, table, plotted, grid_keys, random_keys, sweep, failed, units)
    figure.suptitle(title)
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.name}.tmp.png")
    figure.savefig(temporary, dpi=110)
    plt.close(figure)
    temporary.replace(out)


def _figure(plt, table, plotted, grid_keys, random_keys, sweep: Sweep, failed, units):
    if grid_keys:
        figure = _grid_figure(plt, table, plotted, grid_keys, sweep, failed, units)
    elif random_keys:
        figure = _random_figure(plt, table, plotted, random_keys, failed, units)
    else:
        figure = _single_figure(plt, table, plotted, failed, units)
    return figure


def _grid_figure(plt, table, plotted, grid_keys, sweep: Sweep, failed, units):
    first, others = grid_keys[0], grid_keys[1:]
    x_values = [_value(v) for v in table.column(first).to_pylist()]
    numeric = all(isinstance(v, (int, float)) for v in x_values)
    choices = list(dict.fromkeys(x_values))
    positions = {v: (v if numeric else k) for k, v in enumerate(choices)}
    groups: dict[tuple, list[int]] = {}
    for row in range(table.num_rows):
        groups.setdefault(tuple(_value(table.column(k)[row].as_py()) for k in others), []).append(row)
    columns = min(3, max(len(plotted), 1))
    rows = max(1, math.ceil(len(plotted) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.8 * rows), squeeze=False)
    for panel, name in zip(axes.flat, plotted):
        y = np.array([np.nan if v is None else float(v) for v in table.column(name).to_pylist()])
        for n, (label, members) in enumerate(groups.items()):
            members = [m for m in members if not failed[m]]
            by_x: dict = {}
            for m in members:
                by_x.setdefault(x_values[m], []).append(y[m])
            xs = [x for x in choices if x in by_x]
            means = [np.nanmean(by_x[x]) for x in xs]
            text = ", ".join(f"{k} = {v}" for k, v in zip(others, label)) or None
            line = panel.plot([positions[x] for x in xs], means, marker="o", label=text if n < MAX_LINES else None)[0]
            if sweep.samples > 1:
                panel.fill_between(
                    [positions[x] for x in xs],
                    [np.nanmin(by_x[x]) for x in xs],
                    [np.nanmax(by_x[x]) for x in xs],
                    color=line.get_color(),
                    alpha=0.2,
                )
        panel.set_xlabel(_label(first, units))
        panel.set_ylabel(
            _label(name, units) + (f", mean of {sweep.samples} samples, band: their range" if sweep.samples > 1 else "")
        )
        if not numeric:
            panel.set_xticks(range(len(choices)), [str(c) for c in choices])
        if others and len(groups) <= MAX_LINES:
            panel.legend(fontsize="small")
    for panel in list(axes.flat)[len(plotted) :]:
        panel.set_visible(False)
    figure.tight_layout(rect=(0, 0, 1, 0.95))
    return figure


def _random_figure(plt, table, plotted, random_keys, failed, units):
    keys = random_keys[:3]
    columns = 1 + len(keys)
    figure, axes = plt.subplots(
        max(len(plotted), 1), columns, figsize=(4.2 * columns, 3.2 * max(len(plotted), 1)), squeeze=False
    )
    for row, name in enumerate(plotted):
        y = np.array([np.nan if v is None else float(v) for v in table.column(name).to_pylist()])
        good = ~failed & np.isfinite(y)
        axes[row, 0].hist(y[good], bins=min(40, max(5, int(np.sqrt(good.sum())))), color="#4c72b0")
        axes[row, 0].set_xlabel(_label(name, units))
        axes[row, 0].set_ylabel("runs")
        for column, key in enumerate(keys, start=1):
            x = _numbers(table.column(key))
            panel = axes[row, column]
            if x is not None:
                panel.scatter(x[good], y[good], s=6, alpha=0.6)
            panel.set_xlabel(_label(key, units))
            panel.set_ylabel(_label(name, units))
    figure.tight_layout(rect=(0, 0, 1, 0.95))
    return figure


def _single_figure(plt, table, plotted, failed, units):
    figure, panel = plt.subplots(figsize=(6.0, 0.5 + 0.35 * max(len(plotted), 1)))
    panel.axis("off")
    lines = [f"{_label(name, units)}: {table.column(name)[0].as_py()!r}" for name in plotted]
    panel.text(0.0, 1.0, "\n".join(lines) or "no metrics", va="top", family="monospace")
    return figure


def _value(value):
    """A table cell as something to group by: numbers and words as they are, JSON arrays as tuples."""
    if isinstance(value, str) and value.startswith("["):
        try:
            return tuple(json.loads(value))
        except ValueError:
            return value
    return value
