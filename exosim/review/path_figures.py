"""Figures of the model's moment arms beside MoBL-ARMS's (OpenSim), against elevation."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.lines import Line2D

from exosim.files import atomic_path

if TYPE_CHECKING:
    from exosim.model.reference_report import ElevationCurves

__all__ = ["figure_name", "plot_elevation_curves", "write_elevation_figures"]

TITLES = {
    "elv_angle": "plane of elevation (elv_angle)",
    "shoulder_elv": "shoulder elevation (shoulder_elv)",
    "shoulder_rot": "axial rotation (shoulder_rot)",
    "elbow_flexion": "elbow flexion",
}


def figure_name(coordinate: str) -> str:
    """The file a figure of moment arms about `coordinate` is written to."""
    return f"moment_arm_{coordinate}.png"


def plot_elevation_curves(curves: ElevationCurves, path: Path) -> None:
    """One panel per muscle: exosim solid, the reference dashed, one colour per plane.

    Written atomically (a temporary file renamed into place).
    """
    figure, axes = plt.subplots(
        1, len(curves.muscles), figsize=(4.5 * len(curves.muscles), 4), squeeze=False, sharey=True
    )
    colours = plt.get_cmap("viridis")
    n = len(curves.planes_deg)
    for m, (ax, muscle) in enumerate(zip(axes[0], curves.muscles, strict=True)):
        for p in range(n):
            colour = colours(p / max(n - 1, 1))
            ax.plot(curves.model_elevation_deg, curves.model_mm[p, :, m], "-", color=colour)
            ax.plot(
                curves.reference_elevation_deg,
                curves.reference_mm[p, :, m],
                "--",
                marker=".",
                color=colour,
            )
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set_title(muscle)
        ax.set_xlabel("shoulder elevation [deg]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("moment arm [mm]")
    handles = [
        Line2D([], [], color=colours(p / max(n - 1, 1)), label=f"plane {plane:g}°")
        for p, plane in enumerate(curves.planes_deg)
    ]
    handles += [
        Line2D([], [], color="k", linestyle="-", label="exosim"),
        Line2D([], [], color="k", linestyle="--", marker=".", label="OpenSim"),
    ]
    axes[0][-1].legend(handles=handles, fontsize=7)
    figure.suptitle(
        f"Moment arm about {TITLES[curves.coordinate]}: exosim (solid) beside MoBL-ARMS in "
        "OpenSim (dashed); shoulder rotation 0°, elbow 0°",
        fontsize=10,
    )
    figure.tight_layout()
    try:
        with atomic_path(path) as temporary:
            figure.savefig(temporary, dpi=120, format="png")
    finally:
        plt.close(figure)


def write_elevation_figures(curves: Sequence[ElevationCurves], folder: Path) -> list[Path]:
    """One figure per coordinate in `folder` (created if absent); returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for c in curves:
        path = folder / figure_name(c.coordinate)
        plot_elevation_curves(c, path)
        paths.append(path)
    return paths
