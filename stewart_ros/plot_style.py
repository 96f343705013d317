"""How the PNG plots draw what a person has to tell apart: six legs whose curves may coincide (the
paper's platform is symmetric, and so are its motions), and errors on a log axis that reach the
precision of double arithmetic."""

from __future__ import annotations

import textwrap

import numpy as np

LEG_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
LEG_WIDTH = 1.6  # pt, a leg whose curve no other leg shares
BAND_STEP = 2.2  # pt, how much wider each coinciding curve is drawn than the one drawn over it
BAND_WIDTH = 9.0  # pt, at most, of a band of coinciding curves (the step shrinks for many legs)


def coinciding_legs(values: np.ndarray, tolerance: float = 1e-6) -> list[list[int]]:
    """Groups of legs (0-based, in order) whose curves values[:, i] agree to within tolerance times
    the range of all the values: a curve drawn over another would hide it."""
    values = np.asarray(values, dtype=float)
    span = float(np.ptp(values)) or 1.0
    groups: list[list[int]] = []
    for leg in range(values.shape[1]):
        for group in groups:
            if np.max(np.abs(values[:, leg] - values[:, group[0]])) <= tolerance * span:
                group.append(leg)
                break
        else:
            groups.append([leg])
    return groups


def describe_groups(groups: list[list[int]]) -> str:
    """``legs 1 = 2, 3 = 6`` for the groups of more than one leg (empty when none coincide)."""
    if len(groups) == 1 and len(groups[0]) > 2:
        return f"all {len(groups[0])} legs"
    shared = [" = ".join(str(leg + 1) for leg in group) for group in groups if len(group) > 1]
    return ("legs " + ", ".join(shared)) if shared else ""


def plot_legs(ax, times, values, why: str = "", **line) -> list[list[int]]:
    """The six legs' curves in their colours. Legs whose curves coincide are drawn as a band: the
    first widest, each next one narrower on top of it, so every colour shows; the title's second
    line says which legs coincide and, with why, why. Returns the groups of coinciding legs."""
    values = np.asarray(values, dtype=float)
    groups = coinciding_legs(values)
    for group in groups:
        step = min(BAND_STEP, (BAND_WIDTH - LEG_WIDTH) / max(len(group) - 1, 1))
        for k, leg in enumerate(group):
            width = LEG_WIDTH + step * (len(group) - 1 - k)
            label = f"leg {leg + 1}" + (f" (= leg {group[0] + 1})" if k else "")
            ax.plot(
                times,
                values[:, leg],
                color=LEG_COLOURS[leg],
                lw=width,
                label=label,
                zorder=2 + k / 10,
                solid_capstyle="butt",
                **line,
            )
    shared = describe_groups(groups)
    if shared:
        note = "\n".join(textwrap.wrap(f"{shared} coincide" + (f" ({why})" if why else "") + ": drawn as bands", 60))
        ax.set_title(f"{ax.get_title()}\n{note}" if ax.get_title() else note, fontsize="medium")
    return groups


def precision_floor(ax, floor: float, unit: str, what: str) -> None:
    """Mark the floor of a log-scale error axis: errors below floor (a few units in the last place
    of the quantity) are rounding, not the method's; they are drawn on the floor line."""
    ax.axhline(floor, color="0.45", lw=1.0, ls=":", zorder=1)
    ax.text(
        0.99,
        floor,
        f"floor: double precision of {what} ({floor:.0e} {unit}); smaller errors drawn on it",
        transform=ax.get_yaxis_transform(),
        ha="right",
        va="bottom",
        fontsize="x-small",
        color="0.3",
    )
    ax.set_ylim(bottom=floor / 5)


def clip_to_floor(values, floor: float) -> np.ndarray:
    return np.maximum(np.asarray(values, dtype=float), floor)
