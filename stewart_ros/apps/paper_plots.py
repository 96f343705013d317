"""PNG plots and CSV files of the paper reproduction (``stewart-ros paper``).

Each figure says what was run (its title), in SI units but for lengths in mm and angles in deg, and
the paper's figure it reproduces (Jing & Li 2022, IEEE Access) where there is one."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewart_ros import csv_io
from stewart_ros.apps.paper import PaperResults, rotation_about_x
from stewart_ros.model.platform import Platform
from stewart_ros.model.trajectories import TrajectorySample
from stewart_ros.plot_style import clip_to_floor, plot_legs, precision_floor

PAPER = "Jing & Li (2022)"
SECTION3 = "Sec. III: z = z0 + 5 mm sin(2\u03c0 t) for 1 s (eq. 23), the paper's platform"
SECTION4 = "Sec. IV: z + 30 mm and 10\u00b0 about x in 1 s (eqs. 27-28), the paper's platform"
# Why legs coincide in the paper's motions: the hinges are symmetric about the yz plane (1-2, 3-6,
# 4-5 are mirror images) and, pair to pair, under turns of 120 degrees about z.
SECTION3_SYMMETRY = "a vertical motion of symmetric hinges"
SECTION4_SYMMETRY = "mirror images about the yz plane"


def _legs(ax, times, values, ylabel: str, title: str, why: str) -> None:
    ax.set_title(title)
    plot_legs(ax, times, values, why)
    ax.set(xlabel="t (s)", ylabel=ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncol=2)


def section3_figure(times, lengths, forces):
    """Leg lengths (Fig. 7) and inverse-dynamics forces (Fig. 11) of the Section III sinusoid."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.6))
    axes = figure.subplots(1, 2)
    _legs(axes[0], times, np.asarray(lengths) * 1e3, "leg length (mm)", "leg lengths (paper Fig. 7)", SECTION3_SYMMETRY)
    _legs(
        axes[1],
        times,
        forces,
        "leg force (N)",
        "inverse-dynamics leg forces, eq. 22 (paper Fig. 11)",
        SECTION3_SYMMETRY,
    )
    figure.suptitle(f"{PAPER} {SECTION3}", fontsize="medium")
    return figure


def section4_inverse_figure(times, lengths, forces):
    """Leg lengths and inverse-dynamics forces of the Section IV example."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.6))
    axes = figure.subplots(1, 2)
    _legs(axes[0], times, np.asarray(lengths) * 1e3, "leg length (mm)", "leg lengths", SECTION4_SYMMETRY)
    _legs(axes[1], times, forces, "leg force (N)", "inverse-dynamics leg forces (eq. 22)", SECTION4_SYMMETRY)
    figure.suptitle(f"{PAPER} {SECTION4}", fontsize="medium")
    return figure


def section4_forward_figure(results: PaperResults, platform: Platform):
    """The Section IV forces integrated forward: pose (Figs. 14, 15) and errors (Figs. 16, 17)."""
    from matplotlib.figure import Figure

    r, t = results, results.times
    figure = Figure(figsize=(11, 8))
    axes = figure.subplots(2, 2)
    z0 = platform.home_position[2]
    axes[0, 0].plot(t, (r.section4.position[:, 2] - z0) * 1e3, "k", lw=4, alpha=0.3, label="given motion")
    axes[0, 1].plot(t, np.degrees(rotation_about_x(r.section4.rotation)), "k", lw=4, alpha=0.3, label="given motion")
    # Errors below a few units in the last place of the pose are rounding, not the integrator's.
    eps = np.finfo(float).eps
    position_floor = 4 * eps * np.abs(r.section4.position).max() * 1e3  # mm
    orientation_floor = 4 * eps * np.degrees(1.0)  # deg: rotation matrices hold entries of magnitude <= 1
    styles = {"paper-euler": ("tab:red", "--"), "rk4": ("tab:blue", "-")}
    for run in r.forward_runs:
        colour, style = styles.get(run.method, ("tab:gray", ":"))
        label = f"{run.method}, dt = {run.dt * 1e3:g} ms"
        axes[0, 0].plot(t, (run.solution.position[:, 2] - z0) * 1e3, color=colour, ls=style, label=label)
        axes[0, 1].plot(t, np.degrees(rotation_about_x(run.solution.rotation)), color=colour, ls=style, label=label)
        axes[1, 0].semilogy(
            t, clip_to_floor(run.position_error * 1e3, position_floor), color=colour, ls=style, label=label
        )
        axes[1, 1].semilogy(
            t, clip_to_floor(np.degrees(run.orientation_error), orientation_floor), color=colour, ls=style, label=label
        )
    axes[0, 0].set(ylabel="z - z0 (mm)", title="platform height (paper Fig. 14)")
    axes[0, 1].set(ylabel="rotation about x (deg)", title="platform attitude (paper Fig. 15)")
    axes[1, 0].set(ylabel="|position error| (mm)", title="position error vs the given motion (paper Fig. 17)")
    axes[1, 1].set(ylabel="orientation error (deg)", title="orientation error vs the given motion (paper Fig. 16)")
    precision_floor(axes[1, 0], position_floor, "mm", "the position")
    precision_floor(axes[1, 1], orientation_floor, "deg", "the rotation")
    for ax in axes.flat:
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="upper left")
    figure.suptitle(
        f"{PAPER} {SECTION4}:\nits inverse-dynamics forces integrated forward from the initial state "
        "(eq. 24), the paper's Euler scheme (eqs. 25-26) and RK4",
        fontsize="medium",
    )
    return figure


def write_outputs(results: PaperResults, platform: Platform, out: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out.mkdir(parents=True, exist_ok=True)
    r, t = results, results.times
    written = []

    def save(figure, name):
        path = out / name
        FigureCanvasAgg(figure)
        figure.tight_layout()
        figure.savefig(path, dpi=120)
        written.append(path)

    def save_csv(name, columns):
        path = out / name
        csv_io.write_columns(path, columns)
        written.append(path)

    save(section3_figure(t, r.section3_lengths, r.section3_forces), "section3_legs.png")
    columns = csv_io.trajectory_columns(t, r.section3)
    columns.update({f"l{k + 1}": r.section3_lengths[:, k] for k in range(6)})
    columns.update({f"f{k + 1}": r.section3_forces[:, k] for k in range(6)})
    save_csv("section3.csv", columns)

    save(section4_inverse_figure(t, r.section4_lengths, r.section4_forces), "section4_inverse.png")
    columns = csv_io.trajectory_columns(t, r.section4)
    columns.update({f"l{k + 1}": r.section4_lengths[:, k] for k in range(6)})
    columns.update({f"f{k + 1}": r.section4_forces[:, k] for k in range(6)})
    save_csv("section4_trajectory.csv", columns)
    save_csv("section4_forces.csv", csv_io.force_columns(t, r.section4_forces))

    save(section4_forward_figure(r, platform), "section4_forward.png")
    for run in r.forward_runs:
        save_csv(
            f"section4_forward_{run.method}.csv", csv_io.trajectory_columns(t, TrajectorySample(*run.solution[1:]))
        )
    return written
