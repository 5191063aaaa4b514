"""The figure of a device design: the target T(θ) beside the fitted device's, and the miss."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_profile_fit"]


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
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
