"""summary.png of a sweep (stewart_ros.sweep.summary), judged from the figure's content: a metric with
no finite value in any run gets a panel that says so in words, and no panel's labels run into
another panel.

The tables are written here by hand, so the figure is checked against values known in the test (not
against a simulation): a grid with random samples, and random samples alone.
"""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from stewart_ros.sweep import summary
from stewart_ros.sweep.metrics import columns
from stewart_ros.sweep.spec import resolve

GRID = {
    "trajectory": {"name": "quintic", "duration": 0.05, "target_position": [0.0, 0.0, 0.3925]},
    "duration": 0.06,
    "grid": {"kp": [400.0, 900.0, 2500.0, 4000.0]},
    "random": {"n": 25, "plant.payload.mass": {"uniform": [0.0, 1.0]}},
    "seed": 3,
}
# Three rows of panels (a histogram and one scatter per drawn parameter), one of them all NaN.
RANDOM_ONLY = dict(
    GRID,
    grid={},
    random={**GRID["random"], "sensor_position_noise": {"uniform": [0.0, 2e-6]}},
    metrics=["max_position_error", "peak_force", "settling_time", "failed"],
)


def _write_table(sweep, path, never_settles: bool) -> None:
    """A results table of the sweep's runs: every metric finite (a known ramp in the run's index) but
    settling_time, which is NaN in every run when never_settles."""
    runs = np.arange(sweep.runs)
    table = {"run": runs.tolist(), "seed_index": [sweep.seed_index(int(r)) for r in runs]}
    rows = sweep.rows(0, sweep.runs)
    for key in sweep.keys:
        table[key.text] = [row[key] for row in rows]
    for name in columns(sweep.metrics):
        if name == "failed":
            table[name] = [False] * sweep.runs
        elif name == "failure":
            table[name] = [""] * sweep.runs
        elif name == "end_stop_contacts":
            table[name] = [int(r % 3) for r in runs]
        elif name == "settling_time" and never_settles:
            table[name] = [float("nan")] * sweep.runs
        else:
            table[name] = (1e-3 * (1.0 + runs)).tolist()
    pq.write_table(pa.table(table), path)


@pytest.fixture(params=["grid", "random"])
def sweep(request, tmp_path):
    return resolve(GRID if request.param == "grid" else RANDOM_ONLY, tmp_path)


def _panels(figure):
    return [panel for panel in figure.axes if panel.get_visible()]


def _says_no_value(panel) -> bool:
    return any(summary.NO_VALUE in text.get_text() for text in panel.texts)


def _drawn(panel) -> int:
    """Lines, bands, points and bars drawn in the panel."""
    return len(panel.lines) + len(panel.collections) + len(panel.patches)


def _metric_of(panel, names) -> str:
    """The metric a panel shows: named in its title (grid) or in its x or y label (random)."""
    labels = (panel.get_title(), panel.get_xlabel(), panel.get_ylabel())
    return next(name for name in names if any(label.split(" (")[0] == name for label in labels))


def test_a_metric_that_is_nan_in_every_run_says_so_in_its_panel(sweep, tmp_path):
    _write_table(sweep, tmp_path / "results.parquet", never_settles=True)
    figure = summary.summary_figure(sweep, tmp_path / "results.parquet")
    try:
        plotted = [m for m in sweep.metrics if m != "failed"]
        by_metric: dict[str, list] = {}
        for panel in _panels(figure):
            by_metric.setdefault(_metric_of(panel, plotted), []).append(panel)
        assert set(by_metric) == set(plotted)
        for panel in by_metric["settling_time"]:
            assert _says_no_value(panel) and _drawn(panel) == 0
            assert not panel.get_yticks().size  # no empty axis to be read as values
        for name in set(plotted) - {"settling_time"}:
            assert all(not _says_no_value(panel) and _drawn(panel) > 0 for panel in by_metric[name]), name
    finally:
        plt.close(figure)


def test_a_metric_with_values_draws_them(sweep, tmp_path):
    _write_table(sweep, tmp_path / "results.parquet", never_settles=False)
    figure = summary.summary_figure(sweep, tmp_path / "results.parquet")
    try:
        assert not any(_says_no_value(panel) for panel in _panels(figure))
        assert all(_drawn(panel) > 0 for panel in _panels(figure))
    finally:
        plt.close(figure)


def test_no_panel_runs_into_another(sweep, tmp_path):
    """Each panel's whole extent (its title, tick labels and axis labels), as drawn, is apart from
    every other panel's and from the figure's title, and inside the figure."""
    _write_table(sweep, tmp_path / "results.parquet", never_settles=True)
    figure = summary.summary_figure(sweep, tmp_path / "results.parquet")
    try:
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        boxes = [panel.get_tightbbox(renderer) for panel in _panels(figure)]
        title = figure._suptitle.get_window_extent(renderer)
        page = figure.bbox
        for box in boxes:
            assert box.x0 >= page.x0 - 1 and box.x1 <= page.x1 + 1 and box.y0 >= page.y0 - 1 and box.y1 <= page.y1 + 1
            assert not box.overlaps(title)
        overlapping = [(a, b) for (a, ba), (b, bb) in itertools.combinations(enumerate(boxes), 2) if ba.overlaps(bb)]
        assert not overlapping, [(boxes[a], boxes[b]) for a, b in overlapping]
    finally:
        plt.close(figure)
