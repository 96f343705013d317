"""The paper's plots read as they should: every leg of a pair that coincides by symmetry is there
and visible (drawn as a band), the log-scale errors sit on a labelled floor, and every figure says
what was run and the paper's figure it reproduces. Checked on the figures' matplotlib artists."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_ros import plot_style
from stewart_ros.apps import paper_plots
from stewart_ros.apps.paper import ForwardRun, PaperResults
from stewart_ros.model.dynamics import inverse_dynamics
from stewart_ros.model.integrators import Solution
from stewart_ros.model.kinematics import leg_lengths
from stewart_ros.model.platform import paper_platform
from stewart_ros.model.trajectories import PaperSectionIV, PaperSinusoid

TIMES = np.linspace(0.0, 1.0, 201)
# The paper's hinges (Table 1) are mirror images about the yz plane in these pairs (x -> -x).
MIRROR_PAIRS = [(1, 2), (3, 6), (4, 5)]


def _leg_lines(ax) -> dict[int, object]:
    """leg number -> its Line2D, by the legend label ``leg N`` or ``leg N (= leg M)``."""
    lines = {}
    for line in ax.get_lines():
        label = line.get_label()
        if label.startswith("leg "):
            lines[int(label.split()[1])] = line
    return lines


def _section4():
    platform = paper_platform()
    sample = PaperSectionIV(platform.home_position)(TIMES)
    return (
        platform,
        sample,
        leg_lengths(platform, sample.position, sample.rotation),
        inverse_dynamics(platform, *sample),
    )


def test_the_paper_platform_has_the_mirror_pairs_the_tests_assume():
    platform = paper_platform()
    mirror = np.array([-1.0, 1.0, 1.0])
    for i, j in MIRROR_PAIRS:
        np.testing.assert_allclose(platform.base_points[j - 1], platform.base_points[i - 1] * mirror, atol=1e-9)
        np.testing.assert_allclose(platform.platform_points[j - 1], platform.platform_points[i - 1] * mirror, atol=1e-9)


def test_each_leg_of_a_mirror_pair_is_drawn_and_shows():
    """Section IV (a rise and a turn about x) keeps the mirror symmetry: legs 1/2, 3/6, 4/5 have the
    same lengths and forces. Both of a pair are plotted with their data, in their own colours, the
    second narrower on top of the first; the title says which coincide."""
    _, _, lengths, forces = _section4()
    figure = paper_plots.section4_inverse_figure(TIMES, lengths, forces)
    ax_lengths, ax_forces = figure.axes[:2]
    for ax, values in ((ax_lengths, lengths * 1e3), (ax_forces, forces)):
        lines = _leg_lines(ax)
        assert sorted(lines) == [1, 2, 3, 4, 5, 6]
        for leg, line in lines.items():
            np.testing.assert_allclose(line.get_ydata(), values[:, leg - 1], rtol=0, atol=1e-12)
        assert len({line.get_color() for line in lines.values()}) == 6
        for first, second in MIRROR_PAIRS:
            np.testing.assert_allclose(values[:, first - 1], values[:, second - 1], rtol=1e-9)  # they coincide
            wide, narrow = lines[first], lines[second]
            assert wide.get_linewidth() > narrow.get_linewidth() + 1.0, (first, second)
            assert narrow.get_zorder() > wide.get_zorder()
        legend = [text.get_text() for text in ax.get_legend().get_texts()]
        assert sorted(legend) == sorted(line.get_label() for line in lines.values())
        assert "legs 1 = 2, 3 = 6, 4 = 5 coincide" in ax.get_title().replace("\n", " ")
    # Legs of different pairs are not banded together: 1, 3 and 4 differ.
    assert np.ptp(forces[:, [0, 2, 3]], axis=1).max() > 0.1


def test_six_coinciding_legs_are_six_bands():
    platform = paper_platform()
    sample = PaperSinusoid(platform.home_position)(TIMES)
    lengths = leg_lengths(platform, sample.position, sample.rotation)
    figure = paper_plots.section3_figure(TIMES, lengths, inverse_dynamics(platform, *sample))
    for ax in figure.axes[:2]:
        lines = _leg_lines(ax)
        widths = [lines[leg].get_linewidth() for leg in range(1, 7)]
        assert all(a > b for a, b in zip(widths, widths[1:])), widths  # each visible around the next
        assert "all 6 legs coincide" in ax.get_title().replace("\n", " ")
    assert "Fig. 7" in figure.axes[0].get_title() and "Fig. 11" in figure.axes[1].get_title()


def test_legs_that_differ_are_drawn_alike_and_unannotated():
    values = np.column_stack([np.sin(TIMES + k) for k in range(6)])
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    plot_style.plot_legs(ax, TIMES, values)
    widths = {line.get_linewidth() for line in ax.get_lines()}
    assert widths == {plot_style.LEG_WIDTH}
    assert ax.get_title() == ""


def _fake_results(position_errors: np.ndarray) -> tuple[PaperResults, object]:
    """Section IV results whose forward runs have the given position errors (m), some exactly 0."""
    platform, sample, lengths, forces = _section4()
    solution = Solution(TIMES, *sample)
    runs = [ForwardRun("rk4", 1e-3, solution, position_errors, position_errors * 10.0)]
    return PaperResults(TIMES, sample, lengths, forces, sample, lengths, forces, runs), platform


def test_errors_on_a_log_axis_sit_on_a_labelled_floor():
    errors = np.where(TIMES < 0.2, 0.0, 1e-12 * np.exp(20 * TIMES))  # exact zeros first, as RK4's
    results, platform = _fake_results(errors)
    figure = paper_plots.section4_forward_figure(results, platform)
    ax_position, ax_orientation = figure.axes[2], figure.axes[3]
    # Double precision of a position of ~0.41 m: a few ulps of 0.41 m, about 1e-13 mm.
    for ax, unit in ((ax_position, "mm"), (ax_orientation, "deg")):
        assert ax.get_yscale() == "log"
        notes = [text.get_text() for text in ax.texts if "floor" in text.get_text()]
        assert len(notes) == 1 and unit in notes[0], [t.get_text() for t in ax.texts]
        floor = min(line.get_ydata().min() for line in ax.get_lines() if line.get_label().startswith("rk4"))
        assert floor > 0 and ax.get_ylim()[0] < floor
    drawn = next(line for line in ax_position.get_lines() if line.get_label().startswith("rk4")).get_ydata()
    assert 1e-14 < drawn.min() < 1e-12  # mm
    np.testing.assert_allclose(drawn[TIMES > 0.5], errors[TIMES > 0.5] * 1e3)  # above the floor: the data
    titles = " ".join(ax.get_title() for ax in figure.axes)
    for number in (14, 15, 16, 17):
        assert f"Fig. {number}" in titles
    assert "Jing & Li" in figure._suptitle.get_text() and "Sec. IV" in figure._suptitle.get_text()


@pytest.mark.parametrize(
    "groups, text",
    [
        ([[0, 1], [2, 5], [3, 4]], "legs 1 = 2, 3 = 6, 4 = 5"),
        ([[0], [1], [2], [3], [4], [5]], ""),
        ([[0, 1, 2, 3, 4, 5]], "all 6 legs"),
    ],
)
def test_describe_groups(groups, text):
    assert plot_style.describe_groups(groups) == text
