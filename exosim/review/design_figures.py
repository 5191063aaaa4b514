"""The figures of a design (matplotlib): a device design's target T(θ) beside the fitted
device's, and the miss; a designed support profile beside the device's settings."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_designed_profile", "plot_profile_fit"]


def plot_profile_fit(
    target_deg: np.ndarray,
    target_Nm: np.ndarray,
    fitted_deg: np.ndarray,
    fitted_Nm: np.ndarray,
    miss_Nm: np.ndarray,
    *,
    tolerance_Nm: float,
    unreached_deg: Sequence[tuple[float, float]],
    title: str,
    path: Path,
) -> None:
    """Two panels over shoulder flexion [deg]: the target (n,) and the fitted device's
    T(θ) (m,) [N·m]; the miss T_model − T_target (n,) [N·m] with the tolerance band.
    The unreached ranges are shaded in both."""
    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    top.plot(target_deg, target_Nm, "o", ms=3, color="0.3", label="target")
    top.plot(fitted_deg, fitted_Nm, color="tab:blue", label="fitted device")
    top.set_ylabel("support torque T [N·m]")
    top.set_title(title, fontsize=9)
    bottom.plot(target_deg, miss_Nm, color="tab:red")
    bottom.axhspan(-tolerance_Nm, tolerance_Nm, color="0.9", zorder=0)
    bottom.axhline(0.0, color="0.5", lw=0.6)
    bottom.set_ylabel("miss T − target [N·m]")
    bottom.set_xlabel("shoulder flexion [deg]")
    for ax in (top, bottom):
        for low, high in unreached_deg:
            ax.axvspan(low, high, color="tab:orange", alpha=0.2, lw=0)
        ax.grid(alpha=0.3)
    if unreached_deg:
        top.axvspan(np.nan, np.nan, color="tab:orange", alpha=0.2, label="unreached")
    top.legend(fontsize=8)
    _save(figure, path)


def plot_designed_profile(
    angles_deg: np.ndarray,
    designed_Nm: np.ndarray,
    settings: Sequence[tuple[str, np.ndarray]],
    path: Path,
    *,
    peak_Nm: float,
    covered_deg: Sequence[float],
) -> None:
    """T(θ) of the design (bold) and of each device setting (thin), with the peak limit
    and, shaded, the angles no optimised trial's frame reaches.

    Args:
        angles_deg: (n,) shoulder elevation [deg].
        designed_Nm: (n,) the designed T [N·m].
        settings: (label, (n,) T [N·m]) of each device setting.
        path: the PNG to write.
        peak_Nm: the peak torque the design was held under [N·m].
        covered_deg: (lowest, highest) elevation of the optimised trials [deg].
    """
    figure, ax = plt.subplots(figsize=(7, 4))
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(settings), 1)))
    for (label, torque), colour in zip(settings, colours, strict=False):
        ax.plot(angles_deg, torque, color=colour, linewidth=1.0, label=label)
    ax.plot(angles_deg, designed_Nm, color="crimson", linewidth=2.5, label="designed")
    ax.axhline(peak_Nm, color="grey", linestyle=":", linewidth=1.0, label="peak limit")
    low, high = covered_deg
    spans = [(a, b) for a, b in ((angles_deg[0], low), (high, angles_deg[-1])) if b > a]
    for k, (start, end) in enumerate(spans):
        label = "no trial's frames" if k == 0 else None
        ax.axvspan(start, end, color="grey", alpha=0.15, linewidth=0, label=label)
    ax.set_xlabel("shoulder elevation [deg]")
    ax.set_ylabel("support torque T [N·m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    _save(figure, path)


def _save(figure: plt.Figure, path: Path) -> None:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
