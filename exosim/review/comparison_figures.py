"""Figures of a Free-vs-Exo comparison, in the manner of the study's Figures 8–10."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

if TYPE_CHECKING:
    from exosim.comparison.pipeline import ComparisonResult

__all__ = ["plot_comparison"]

COMPONENTS = ("infero-superior", "antero-posterior", "distraction")
PLOTTED_BINS = 4000
"""A curve of more frames is drawn as the least and the greatest value of each of this
many runs of frames: about five per pixel column of the 7-inch, 120-dpi figures, so
the drawing looks as the whole curve would, at a cost that does not grow with the
trial."""


def plot_comparison(result: ComparisonResult, folder: Path) -> list[str]:
    """Write shoulder_angle.png, anterior_deltoid.png and gh_forces.png; return their names."""
    t = _decimated_times(result.kinematics.times_s)
    sides = [(i, s) for i, s in enumerate(("r", "l")) if s in result.sides]
    names = []

    figure, ax = plt.subplots(figsize=(7, 3.5))
    for i, side in sides:
        ax.plot(t, _decimated(result.free.shoulder_elevation_deg[:, i]), label=f"Free, {side}")
        ax.plot(t, _decimated(result.exo.shoulder_elevation_deg[:, i]), "--", label=f"Exo, {side}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("shoulder elevation [deg]")
    _legend(ax)
    ax.grid(alpha=0.3)
    names.append(_save(figure, folder / "shoulder_angle.png"))

    figure, ax = plt.subplots(figsize=(7, 3.5))
    for _, side in sides:
        column = result.free.muscles.index("DELT1" if side == "r" else "DELT1_l")
        ax.plot(t, _decimated(result.free.activations[:, column]), label=f"Free, {side}")
        ax.plot(t, _decimated(result.exo.activations[:, column]), label=f"Exo, {side}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("anterior deltoid activation")
    ax.set_ylim(0, 1.05)
    _legend(ax)
    ax.grid(alpha=0.3)
    names.append(_save(figure, folder / "anterior_deltoid.png"))

    figure, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for c, (ax, label) in enumerate(zip(axes, COMPONENTS, strict=True)):
        for i, side in sides:
            ax.plot(t, _decimated(result.free.gh_N[:, i, c]), label=f"Free, {side}")
            ax.plot(t, _decimated(result.exo.gh_N[:, i, c]), label=f"Exo, {side}")
        ax.set_ylabel(f"{label} [N]")
        ax.grid(alpha=0.3)
    _legend(axes[0])
    axes[-1].set_xlabel("time [s]")
    names.append(_save(figure, folder / "gh_forces.png"))
    return names


def _bin_starts(n_frames: int) -> np.ndarray | None:
    """The first frame of each of `PLOTTED_BINS` runs, None when a curve is drawn whole
    (up to 2·`PLOTTED_BINS` frames)."""
    if n_frames <= 2 * PLOTTED_BINS:
        return None
    return np.linspace(0, n_frames, PLOTTED_BINS + 1).astype(int)[:-1]


def _decimated_times(times_s: np.ndarray) -> np.ndarray:
    """The time axis for `_decimated` curves: each run's first and last time."""
    starts = _bin_starts(times_s.size)
    if starts is None:
        return times_s
    ends = np.append(starts[1:], times_s.size) - 1
    return np.column_stack([times_s[starts], times_s[ends]]).ravel()


def _decimated(values: np.ndarray) -> np.ndarray:
    """`values` as drawn: whole, or the least and the greatest of each run of frames
    (`_bin_starts`), NaN frames (failed) left out of their run."""
    starts = _bin_starts(values.size)
    if starts is None:
        return values
    low, high = np.fmin.reduceat(values, starts), np.fmax.reduceat(values, starts)
    return np.column_stack([low, high]).ravel()


def _legend(ax: plt.Axes) -> None:
    """The legend beside the axes, on the right: it hides no curve, and placing it costs
    nothing however many frames are drawn (matplotlib's "best" place searches them)."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))


def _save(figure: plt.Figure, path: Path) -> str:
    """The figure at 120 dpi, its margins fixed in inches (as `tight_layout` would place
    them for these labels, without its extra drawing pass, 40 ms a figure)."""
    height = figure.get_figheight()
    figure.subplots_adjust(left=0.1, right=0.82, bottom=0.5 / height, top=1 - 0.15 / height)
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path.name
