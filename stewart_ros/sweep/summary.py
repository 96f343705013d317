"""summary.png of a sweep: each metric against the swept parameters, readable without the table.

A grid: each metric against the first grid parameter, one line per combination of the others (with
random samples too: their mean, and the band from the least to the greatest). Random samples alone:
each metric's histogram, and the metric against each drawn parameter. Failed runs are counted in the
title and left out of the panels. A panel whose metric has no finite value in any run it shows
(settling_time of runs that never settle) says so in words, not with empty axes.

Each panel of a grid is titled with its metric and unit (a y-label that long would run into the
neighbouring panel), on constrained layout with a few ticks per axis.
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
MAX_TICKS = 5  # per axis: the tick labels of a small panel stay apart
NO_VALUE = "no value (all NaN)"
# Why a metric can be NaN in every run, said in the panel that has no value to show.
_WHY_NAN = {"settling_time": "no run settled within its duration"}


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


def _metric(table, name: str) -> np.ndarray:
    """A metric column as floats, None (a run without one) as NaN."""
    return np.array([np.nan if v is None else float(v) for v in table.column(name).to_pylist()])


def summary_figure(sweep: Sweep, results: Path):
    """The matplotlib Figure of summary.png, from the table at ``results`` (for a caller to save or to
    look into: write_summary saves it)."""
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
    # A metric that is NaN for every run of a group (settling_time: never) has no mean there: no warning.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if grid_keys:
            figure = _grid_figure(plt, table, plotted, grid_keys, sweep, failed, units)
            if sweep.samples > 1:
                title += f"; each point the mean of {sweep.samples} samples, the band their range"
        elif random_keys:
            figure = _random_figure(plt, table, plotted, random_keys, failed, units)
        else:
            figure = _single_figure(plt, table, plotted, failed, units)
    figure.suptitle(title)
    return figure


def write_summary(sweep: Sweep, results: Path, out: Path) -> None:
    """summary.png at ``out`` (through a temporary file and a rename) from the table at ``results``."""
    import matplotlib.pyplot as plt

    figure = summary_figure(sweep, results)
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.name}.tmp.png")
    figure.savefig(temporary, dpi=110)
    plt.close(figure)
    temporary.replace(out)


def _few_ticks(panel, whole_y: bool = False) -> None:
    """At most MAX_TICKS ticks an axis; whole numbers on y for counts."""
    from matplotlib.ticker import MaxNLocator

    panel.xaxis.set_major_locator(MaxNLocator(MAX_TICKS))
    panel.yaxis.set_major_locator(MaxNLocator(MAX_TICKS, integer=whole_y))


def _no_value(panel, name: str) -> None:
    """The panel of a metric with no finite value: that said in words, and no axes to misread."""
    why = _WHY_NAN.get(name, "in every run shown")
    panel.text(
        0.5, 0.5, f"{NO_VALUE}\n{why}", ha="center", va="center", transform=panel.transAxes, color="0.35", wrap=True
    )
    panel.set_xticks([])
    panel.set_yticks([])


def _grid_figure(plt, table, plotted, grid_keys, sweep: Sweep, failed, units):
    first, others = grid_keys[0], grid_keys[1:]
    x_values = [_value(v) for v in table.column(first).to_pylist()]
    numeric = all(isinstance(v, (int, float)) for v in x_values)
    choices = list(dict.fromkeys(x_values))
    positions = {v: (v if numeric else k) for k, v in enumerate(choices)}
    groups: dict[tuple, list[int]] = {}
    other_columns = [[_value(v) for v in table.column(k).to_pylist()] for k in others]
    for row, label in enumerate(zip(*other_columns) if others else [()] * table.num_rows):
        groups.setdefault(tuple(label), []).append(row)
    columns = min(3, max(len(plotted), 1))
    rows = max(1, math.ceil(len(plotted) / columns))
    figure, axes = plt.subplots(
        rows, columns, figsize=(4.6 * columns, 3.4 * rows + 0.4), squeeze=False, layout="constrained"
    )
    for panel, name in zip(axes.flat, plotted):
        y = _metric(table, name)
        panel.set_title(_label(name, units), fontsize="medium")  # the metric's name over it, not beside it
        panel.set_xlabel(_label(first, units))
        if not np.any(np.isfinite(y[~failed])):
            _no_value(panel, name)
            continue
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
        _few_ticks(panel, whole_y=name == "end_stop_contacts")
        if not numeric:
            panel.set_xticks(range(len(choices)), [str(c) for c in choices])
        elif len(choices) <= MAX_TICKS:  # the grid's own values
            panel.set_xticks(choices, [f"{c:g}" for c in choices])
        if others and len(groups) <= MAX_LINES:
            panel.legend(fontsize="small")
    for panel in list(axes.flat)[len(plotted) :]:
        panel.set_visible(False)
    return figure


def _random_figure(plt, table, plotted, random_keys, failed, units):
    keys = random_keys[:3]
    columns = 1 + len(keys)
    figure, axes = plt.subplots(
        max(len(plotted), 1),
        columns,
        figsize=(3.8 * columns, 2.9 * max(len(plotted), 1) + 0.4),
        squeeze=False,
        layout="constrained",
    )
    for row, name in enumerate(plotted):
        y = _metric(table, name)
        good = ~failed & np.isfinite(y)
        axes[row, 0].set_xlabel(_label(name, units))
        axes[row, 0].set_ylabel("runs")
        for column, key in enumerate(keys, start=1):
            axes[row, column].set_xlabel(_label(key, units))
            axes[row, column].set_ylabel(_label(name, units))
        if not good.any():
            for panel in axes[row]:
                _no_value(panel, name)
            continue
        axes[row, 0].hist(y[good], bins=min(40, max(5, int(np.sqrt(good.sum())))), color="#4c72b0")
        _few_ticks(axes[row, 0], whole_y=True)  # runs
        for column, key in enumerate(keys, start=1):
            x = _numbers(table.column(key))
            if x is not None:
                axes[row, column].scatter(x[good], y[good], s=6, alpha=0.6)
            _few_ticks(axes[row, column], whole_y=name == "end_stop_contacts")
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
