"""PNG plots and CSV files of the paper reproduction (``stewart-ros paper``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewart_ros import csv_io
from stewart_ros.model.platform import Platform
from stewart_ros.model.trajectories import TrajectorySample
from stewart_ros.paper import PaperResults, rotation_about_x

LEG_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _legs(ax, times, values, ylabel, title):
    for leg in range(6):
        ax.plot(times, values[:, leg], color=LEG_COLOURS[leg], label=f"leg {leg + 1}")
    ax.set(xlabel="t (s)", ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", ncol=3)


def write_outputs(results: PaperResults, platform: Platform, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    r, t = results, results.times
    written = []

    def save(fig, name):
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

    def save_csv(name, columns):
        path = out / name
        csv_io.write_columns(path, columns)
        written.append(path)

    # Section III (Figs. 7 and 11).
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    _legs(axes[0], t, r.section3_lengths * 1e3, "leg length (mm)", "Sec. III: leg lengths (Fig. 7)")
    _legs(axes[1], t, r.section3_forces, "leg force (N)", "Sec. III: inverse-dynamics forces (Fig. 11)")
    save(fig, "section3_legs.png")
    columns = csv_io.trajectory_columns(t, r.section3)
    columns.update({f"l{k + 1}": r.section3_lengths[:, k] for k in range(6)})
    columns.update({f"f{k + 1}": r.section3_forces[:, k] for k in range(6)})
    save_csv("section3.csv", columns)

    # Section IV inverse dynamics.
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    _legs(axes[0], t, r.section4_lengths * 1e3, "leg length (mm)", "Sec. IV: leg lengths")
    _legs(axes[1], t, r.section4_forces, "leg force (N)", "Sec. IV: inverse-dynamics forces (eq. 22)")
    save(fig, "section4_inverse.png")
    columns = csv_io.trajectory_columns(t, r.section4)
    columns.update({f"l{k + 1}": r.section4_lengths[:, k] for k in range(6)})
    columns.update({f"f{k + 1}": r.section4_forces[:, k] for k in range(6)})
    save_csv("section4_trajectory.csv", columns)
    save_csv("section4_forces.csv", csv_io.force_columns(t, r.section4_forces))

    # Section IV forward dynamics (Figs. 14-17).
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    z0 = platform.home_position[2]
    axes[0, 0].plot(t, (r.section4.position[:, 2] - z0) * 1e3, "k", lw=3, alpha=0.3, label="given")
    axes[0, 1].plot(t, np.degrees(rotation_about_x(r.section4.rotation)), "k", lw=3, alpha=0.3, label="given")
    styles = {"paper-euler": ("tab:red", "--"), "rk4": ("tab:blue", "-")}
    for run in r.forward_runs:
        colour, style = styles.get(run.method, ("tab:gray", ":"))
        label = f"{run.method}, dt = {run.dt * 1e3:g} ms"
        axes[0, 0].plot(t, (run.solution.position[:, 2] - z0) * 1e3, color=colour, ls=style, label=label)
        axes[0, 1].plot(t, np.degrees(rotation_about_x(run.solution.rotation)), color=colour, ls=style, label=label)
        axes[1, 0].semilogy(t, np.maximum(run.position_error * 1e3, 1e-12), color=colour, ls=style, label=label)
        axes[1, 1].semilogy(t, np.maximum(np.degrees(run.orientation_error), 1e-12), color=colour, ls=style, label=label)
        sample = TrajectorySample(*run.solution[1:])
        save_csv(f"section4_forward_{run.method}.csv", csv_io.trajectory_columns(t, sample))
    axes[0, 0].set(ylabel="z - z0 (mm)", title="Sec. IV: position (Fig. 14)")
    axes[0, 1].set(ylabel="rotation about x (deg)", title="Sec. IV: attitude (Fig. 15)")
    axes[1, 0].set(ylabel="|position error| (mm)", title="position error (Fig. 17)")
    axes[1, 1].set(ylabel="orientation error (deg)", title="orientation error (Fig. 16)")
    for ax in axes.flat:
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    save(fig, "section4_forward.png")
    return written
