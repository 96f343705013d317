"""The report of a bag's run: a text table (topics, tracking error, leg force ranges) and matplotlib
figures (PNG) of the pose, the tracking error and the leg forces. No ROS import.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from stewart_ros.bags.outputs import write_bytes_atomically
from stewart_ros.bags.series import RunSeries, TrackingError, run_series, tracking_error
from stewart_ros.bags.store import Bag, BagError, read_bag


def _statistics(values: np.ndarray) -> tuple[float, float]:
    return float(np.max(values)), float(np.sqrt(np.mean(np.square(values))))


def report_text(bag: Bag, series: RunSeries, error: TrackingError | None) -> str:
    lines = [
        f"bag {bag.path}: {len(bag.messages)} messages, "
        f"{(bag.messages[-1][1] - bag.messages[0][1]) * 1e-9 if bag.messages else 0.0:.3f} s of bag time"
    ]
    lines.append(f"  {'topic':34s} {'type':46s} {'messages':>8s}")
    for topic in sorted(bag.topics.values(), key=lambda t: t.name):
        lines.append(f"  {topic.name:34s} {topic.msgtype:46s} {topic.count:8d}")
    lines.append("")
    if error is None:
        lines.append("tracking error: no platform/pose and platform/desired_pose with common stamps")
    else:
        pmax, prms = _statistics(error.position_mm)
        omax, orms = _statistics(error.orientation_deg)
        lines += [
            f"tracking error ({series.topics['platform/pose']} vs {series.topics['platform/desired_pose']}, "
            f"{error.stamps.size} stamps matched, t = {error.stamps[0] * 1e-9:.3f} .. {error.stamps[-1] * 1e-9:.3f} s):",
            f"  {'':12s} {'max':>12s} {'RMS':>12s}",
            f"  {'position':12s} {pmax:9.4g} mm {prms:9.4g} mm",
            f"  {'orientation':12s} {omax:8.4g} deg {orms:8.4g} deg",
        ]
    lines.append("")
    forces, source = None, None
    if series.efforts is not None and np.all(np.isfinite(series.efforts)):
        forces, source = series.efforts, f"{series.topics['joint_states']} effort"
    elif series.commands is not None:
        forces, source = series.commands, f"{series.topics['leg_forces']}"
    if forces is None:
        lines.append("leg forces: no joint_states effort or leg_forces in the bag")
    else:
        lines += [
            f"leg forces (N, from {source}, {len(forces)} samples):",
            f"  {'leg':>5s} {'min':>10s} {'max':>10s} {'mean':>10s}",
        ]
        for leg in range(6):
            f = forces[:, leg]
            lines.append(f"  {leg + 1:5d} {f.min():10.4f} {f.max():10.4f} {f.mean():10.4f}")
    return "\n".join(lines)


AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")  # x, y, z and the Euler angles about them


def _draw_pose(ax_p, ax_o, series: RunSeries) -> None:
    """Position (mm, from the initial one) and Euler angles (deg): actual solid, desired dashed."""
    from stewart_ros.model.rotations import matrix_to_euler

    origin = series.pose.positions[0]  # mm-scale motion is invisible beside the 382.5 mm height
    for pose, style, width, what in ((series.desired, "--", 3.0, "desired"), (series.pose, "-", 1.4, "actual")):
        if pose is None:
            continue
        t = pose.stamps * 1e-9
        euler = np.degrees(matrix_to_euler(pose.rotations))
        alpha = 0.45 if what == "desired" else 1.0
        for k, axis in enumerate("xyz"):
            ax_p.plot(
                t,
                (pose.positions[:, k] - origin[k]) * 1e3,
                style,
                lw=width,
                alpha=alpha,
                color=AXIS_COLOURS[k],
                label=f"{axis} {what}",
            )
            ax_o.plot(t, euler[:, k], style, lw=width, alpha=alpha, color=AXIS_COLOURS[k], label=f"{'αβγ'[k]} {what}")
    where = ", ".join(f"{v * 1e3:.1f}" for v in origin)
    ax_p.set(ylabel="position - initial (mm)", title=f"platform position in the base frame (initial {where} mm)")
    ax_o.set(xlabel="simulation time (s)", ylabel="Euler angles α, β, γ (deg)", title="platform orientation")


def _draw_error(ax_p, ax_o, error: TrackingError) -> None:
    t = error.stamps * 1e-9
    ax_p.plot(t, error.position_mm, color="tab:red", label="position (mm)")
    ax_o.plot(t, error.orientation_deg, color="tab:blue", label="orientation (deg)")
    ax_p.set(ylabel="position error (mm)", title="tracking error: platform/pose vs platform/desired_pose")
    ax_o.set(xlabel="simulation time (s)", ylabel="orientation error (deg)")
    for ax in (ax_p, ax_o):  # errors of 1e-4 mm: an exponent above the axis, not 0.00012 on each tick
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))


def _draw_forces(ax_f, series: RunSeries) -> None:
    from stewart_ros.plot_style import plot_legs

    if series.efforts is not None and np.all(np.isfinite(series.efforts)):
        t, f, title = series.joint_stamps * 1e-9, series.efforts, "leg forces applied (joint_states effort)"
        if len(f) > 1 and not np.any(f[0]):  # the first state: no step has ended at it, nothing applied
            t, f = t[1:], f[1:]
        ax_f.set_xlabel("simulation time (s)")
    else:
        t, f, title = (
            (series.command_times - series.command_times[0]) * 1e-9,
            series.commands,
            "leg forces (leg_forces)",
        )
        ax_f.set_xlabel("bag time from the first command (s)")
    ax_f.set(ylabel="leg force (N)", title=title)
    plot_legs(ax_f, t, f)


def _figures(series: RunSeries, error: TrackingError | None, title: str) -> dict[str, bytes]:
    """The report's PNG files, rendered in memory (name -> bytes): overview.png (pose, tracking error
    and leg forces in one figure, titled title), then one figure for each."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stewart_ros.plot_style import plot_legs

    files = {}

    def render(figure, name, axes):
        for ax in axes:
            ax.grid(True, alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="small", ncol=3 if len(ax.get_lines()) > 4 else 1)
        FigureCanvasAgg(figure)
        figure.suptitle(title, fontsize="medium")
        figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
        files[name] = buffer.getvalue()

    has_forces = series.joint_stamps is not None or series.commands is not None
    if series.pose is not None or error is not None or has_forces:
        figure = Figure(figsize=(13, 8.5))
        (ax_p, ax_o), (ax_e, ax_f) = figure.subplots(2, 2)
        used = [ax_p, ax_o, ax_e, ax_f]
        if series.pose is not None:
            _draw_pose(ax_p, ax_o, series)
        if error is not None:
            ax_e2 = ax_e.twinx()
            _draw_error(ax_e, ax_e2, error)
            ax_e.set_xlabel("simulation time (s)")
            ax_e2.set_title("")
            ax_e.tick_params(axis="y", colors="tab:red")
            ax_e2.tick_params(axis="y", colors="tab:blue")
            lines = ax_e.get_lines() + ax_e2.get_lines()
            ax_e.legend(lines, [line.get_label() for line in lines], fontsize="small", loc="upper left")
            used.remove(ax_e)
            ax_e.grid(True, alpha=0.3)
        if has_forces:
            _draw_forces(ax_f, series)
        for ax in (ax_p, ax_o, ax_e, ax_f):
            if not ax.has_data():
                ax.set_axis_off()
        render(figure, "overview.png", used)
    if series.pose is not None:
        figure = Figure(figsize=(10, 6.5))
        ax_p, ax_o = figure.subplots(2, 1, sharex=True)
        _draw_pose(ax_p, ax_o, series)
        render(figure, "pose.png", (ax_p, ax_o))
    if error is not None:
        figure = Figure(figsize=(10, 5.5))
        ax_p, ax_o = figure.subplots(2, 1, sharex=True)
        _draw_error(ax_p, ax_o, error)
        render(figure, "tracking_error.png", (ax_p, ax_o))
    if has_forces:
        with_lengths = series.lengths is not None
        figure = Figure(figsize=(10, 7 if with_lengths else 4))
        axes = figure.subplots(2 if with_lengths else 1, 1)
        ax_f, ax_l = (axes[0], axes[1]) if with_lengths else (axes, None)
        _draw_forces(ax_f, series)
        if with_lengths:
            ax_l.set(
                xlabel="simulation time (s)", ylabel="leg length (mm)", title="leg lengths (joint_states position)"
            )
            plot_legs(ax_l, series.joint_stamps * 1e-9, series.lengths * 1e3)
        render(figure, "leg_forces.png", (ax_f, ax_l) if with_lengths else (ax_f,))
    return files


def overview(bag_path, out_png, title: str | None = None) -> Path:
    """The overview figure of a bag's run (desired vs actual pose, tracking error, leg forces) written
    to out_png; title defaults to one naming the bag."""
    bag = read_bag(bag_path)
    series = run_series(bag)
    files = _figures(series, tracking_error(series), title or _default_title(bag))
    if "overview.png" not in files:
        raise BagError(f"{bag.path}: no poses, joint states or leg forces to plot")
    write_bytes_atomically(Path(out_png), files["overview.png"])
    return Path(out_png)


def _default_title(bag: Bag) -> str:
    return f"run recorded in the bag {Path(bag.path).name}"


def report(bag_path, out_dir) -> tuple[str, list[Path]]:
    """The tracking-error and leg-force table of a bag, and PNG plots written to out_dir (each file
    written atomically, after the whole bag was read and every plot rendered)."""
    bag = read_bag(bag_path)
    series = run_series(bag)
    error = tracking_error(series)
    text = report_text(bag, series, error)
    files = _figures(series, error, _default_title(bag))
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise BagError(f"{out_dir}: exists and is not a directory")
    written = []
    for name, data in files.items():
        write_bytes_atomically(out_dir / name, data)
        written.append(out_dir / name)
    return text, written
