"""Figures of a Free-vs-Exo comparison, in the manner of the study's Figures 8–10."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

from exosim.review.figure_curves import FigureCurves, figure_curves

matplotlib.use("Agg")
import matplotlib.pyplot as plt

if TYPE_CHECKING:
    from exosim.comparison.pipeline import ComparisonResult

__all__ = ["draw_comparison", "plot_comparison"]

COMPONENTS = ("infero-superior", "antero-posterior", "distraction")
CONDITIONS = ("Free", "Exo")


def plot_comparison(result: ComparisonResult, folder: Path) -> list[str]:
    """Write shoulder_angle.png, anterior_deltoid.png and gh_forces.png; return their names."""
    return draw_comparison(figure_curves(result), folder)


def draw_comparison(curves: FigureCurves, folder: Path) -> list[str]:
    """`plot_comparison`'s figures from the curves (`figure_curves`)."""
    t = curves.times_s
    names = []

    figure, ax = plt.subplots(figsize=(7, 3.5))
    for i, side in enumerate(curves.sides):
        ax.plot(t, curves.elevation_deg[0, i], label=f"Free, {side}")
        ax.plot(t, curves.elevation_deg[1, i], "--", label=f"Exo, {side}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("shoulder elevation [deg]")
    _legend(ax)
    ax.grid(alpha=0.3)
    names.append(_save(figure, folder / "shoulder_angle.png"))

    figure, ax = plt.subplots(figsize=(7, 3.5))
    for i, side in enumerate(curves.sides):
        for c, condition in enumerate(CONDITIONS):
            ax.plot(t, curves.deltoid[c, i], label=f"{condition}, {side}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("anterior deltoid activation")
    ax.set_ylim(0, 1.05)
    _legend(ax)
    ax.grid(alpha=0.3)
    names.append(_save(figure, folder / "anterior_deltoid.png"))

    figure, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    for k, (ax, label) in enumerate(zip(axes, COMPONENTS, strict=True)):
        for i, side in enumerate(curves.sides):
            for c, condition in enumerate(CONDITIONS):
                ax.plot(t, curves.gh_N[c, i, k], label=f"{condition}, {side}")
        ax.set_ylabel(f"{label} [N]")
        ax.grid(alpha=0.3)
    _legend(axes[0])
    axes[-1].set_xlabel("time [s]")
    names.append(_save(figure, folder / "gh_forces.png"))
    return names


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
