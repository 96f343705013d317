"""What ``stewart-ros workspace`` prints and plots of a stewart_ros.model.workspace.Workspace: its
extent and volume, and three slices through the home pose (horizontal at the home height, and the two
vertical ones through the home position) coloured by cond(J) and by the largest leg force that holds
the platform still there. Lengths in mm in the plots, forces in N."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stewart_ros.model.workspace import Workspace


def summary(workspace: Workspace, platform_name: str) -> str:
    extent = workspace.extent() * 1e3
    forces = np.abs(workspace.holding_forces[workspace.reachable])
    lines = [
        f"constant-orientation workspace of {platform_name} (grid {workspace.step * 1e3:g} mm; legs within their "
        f"stroke, cond(J) <= {workspace.max_condition:g}, platform above its base hinges):"
    ]
    lines += [f"  {axis}: {low:9.1f} .. {high:7.1f} mm" for axis, (low, high) in zip("xyz", extent)]
    lines.append(f"  volume: {workspace.volume * 1e6:.4g} cm^3 ({workspace.reachable.sum()} grid points)")
    lines.append(f"  cond(J): {np.nanmin(workspace.condition):.4g} .. {np.nanmax(workspace.condition):.4g}")
    lines.append(f"  holding force per leg (gravity, at rest): up to {forces.max():.4g} N")
    return "\n".join(lines)


def _slices(workspace: Workspace, home: np.ndarray):
    """(title, horizontal axis name, vertical axis name, h (m), v (m), index) of the three slices."""
    i, j, k = (int(np.argmin(np.abs(axis - home[n]))) for n, axis in enumerate((workspace.x, workspace.y, workspace.z)))
    return [
        (
            f"z = {workspace.z[k] * 1e3:.1f} mm (home height)",
            "x",
            "y",
            workspace.x,
            workspace.y,
            (slice(None), slice(None), k),
        ),
        (f"y = {workspace.y[j] * 1e3:.1f} mm", "x", "z", workspace.x, workspace.z, (slice(None), j, slice(None))),
        (f"x = {workspace.x[i] * 1e3:.1f} mm", "y", "z", workspace.y, workspace.z, (i, slice(None), slice(None))),
    ]


def figure(workspace: Workspace, home: np.ndarray, title: str):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 9))
    axes = fig.subplots(2, 3)
    largest = np.max(np.abs(workspace.holding_forces), axis=-1)  # nan where not reachable
    rows = ((workspace.condition, "cond(J)", "viridis"), (largest, "largest holding force |tau_i| (N)", "magma"))
    for row, (values, label, colours) in enumerate(rows):
        for column, (name, h_name, v_name, h, v, index) in enumerate(_slices(workspace, home)):
            ax = axes[row, column]
            image = ax.pcolormesh(h * 1e3, v * 1e3, values[index].T, cmap=colours, shading="nearest")
            ax.plot(home["xyz".index(h_name)] * 1e3, home["xyz".index(v_name)] * 1e3, "w+", markersize=12, mew=2)
            ax.set_aspect("equal")
            ax.set_xlabel(f"{h_name} (mm)")
            ax.set_ylabel(f"{v_name} (mm)")
            ax.set_title(f"{label}, {name}", fontsize=10)
            fig.colorbar(image, ax=ax, shrink=0.85)
    fig.suptitle(title + "\nwhite: not reachable; +: home", fontsize=11)
    return fig


def write(workspace: Workspace, home: np.ndarray, out: Path, title: str) -> list[Path]:
    """workspace.png and workspace.npz (the map's arrays) in out."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    out.mkdir(parents=True, exist_ok=True)
    fig = figure(workspace, home, title)
    FigureCanvasAgg(fig)
    fig.tight_layout()
    png, data = out / "workspace.png", out / "workspace.npz"
    fig.savefig(png, dpi=100)
    np.savez_compressed(
        data,
        x=workspace.x,
        y=workspace.y,
        z=workspace.z,
        rotation=workspace.rotation,
        reachable=workspace.reachable,
        condition=workspace.condition,
        holding_forces=workspace.holding_forces,
    )
    return [png, data]
