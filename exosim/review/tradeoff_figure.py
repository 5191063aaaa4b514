"""The trade-off of device settings: anterior-deltoid reduction against opposition."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

__all__ = ["TradeoffPoint", "plot_tradeoff"]


@dataclass(frozen=True)
class TradeoffPoint:
    """One setting in the figure.

    Attributes:
        label: how the point is named beside it (e.g. "35/160").
        group: the series it is coloured by (e.g. "B_a 160 mm").
        deltoid_reduction_pct: the anterior-deltoid reduction [%] (x).
        opposition: the effort the device adds against the task (y).
        best: the best setting, marked.
    """

    label: str
    group: str
    deltoid_reduction_pct: float
    opposition: float
    best: bool = False


def plot_tradeoff(points: Sequence[TradeoffPoint], path: Path, *, title: str) -> None:
    """Write the figure to `path` (PNG): each point labelled, the best one starred."""
    figure, ax = plt.subplots(figsize=(7, 4.5))
    groups = list(dict.fromkeys(p.group for p in points))
    for group in groups:
        members = [p for p in points if p.group == group]
        ax.plot(
            [p.deltoid_reduction_pct for p in members],
            [p.opposition for p in members],
            "o",
            label=group,
        )
    for p in points:  # the groups' labels alternately above and below their points
        ax.annotate(
            p.label,
            (p.deltoid_reduction_pct, p.opposition),
            textcoords="offset points",
            xytext=(4, 4) if groups.index(p.group) % 2 == 0 else (4, -10),
            fontsize=7,
        )
    best = [p for p in points if p.best]
    if best:
        ax.plot(
            [p.deltoid_reduction_pct for p in best],
            [p.opposition for p in best],
            "*",
            markersize=16,
            markerfacecolor="none",
            markeredgecolor="black",
            label="best",
        )
    ax.set_xlabel("anterior-deltoid reduction [%] (higher is better)")
    ax.set_ylabel("opposition: effort added against the task (lower is better)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    if points:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    else:
        ax.text(0.5, 0.5, "no setting with every task done", ha="center", transform=ax.transAxes)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
