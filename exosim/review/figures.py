"""Figures of the device model, in the manner of the paper's Figures 6 and A1."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from exosim.exo.profile import SupportProfile

__all__ = ["plot_beam_shapes", "plot_support_profiles", "save_frame_panels"]


def plot_support_profiles(profiles: Sequence[SupportProfile], path: Path) -> None:
    """Support force over shoulder angle, one curve per B_c, one panel per B_a."""
    ba_values = sorted({p.setting.ba_m for p in profiles})
    figure, axes = plt.subplots(
        1, len(ba_values), figsize=(5.5 * len(ba_values), 4), squeeze=False, sharey=True
    )
    for ax, ba in zip(axes[0], ba_values, strict=True):
        for profile in sorted(profiles, key=lambda p: p.setting.bc_m):
            if profile.setting.ba_m != ba:
                continue
            label = f"B_c = {profile.setting.bc_m * 1000:g} mm"
            ax.plot(profile.angles_deg, profile.support_force_N, label=label)
        ax.set_title(f"B_a = {ba * 1000:g} mm")
        ax.set_xlabel("shoulder flexion [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel("support force F_a [N]")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def plot_beam_shapes(
    profiles: Sequence[SupportProfile], path: Path, *, every_deg: float = 20.0
) -> None:
    """Deformed back-frame shapes over shoulder angle, one panel per profile.

    The frame is drawn in the trunk's sagittal plane (x anterior, y superior) [mm],
    with the shoulder element and cable at each drawn angle.
    """
    figure, axes = plt.subplots(
        1, len(profiles), figsize=(4 * len(profiles), 5), squeeze=False, sharey=True
    )
    colours = plt.get_cmap("viridis")
    for ax, profile in zip(axes[0], profiles, strict=True):
        angles = profile.angles_deg
        marks = [i for i, a in enumerate(angles) if np.isclose(a % every_deg, 0.0)] or [0]
        lo, hi = angles.min(), angles.max()
        for i in marks:
            state = profile.states[i]
            colour = colours((angles[i] - lo) / max(hi - lo, 1e-9))
            outline = state.beam.outline_m * 1000
            ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=1.5)
            centre, cable = state.shoulder_centre_m * 1000, state.cable_point_m * 1000
            ax.plot([centre[0], cable[0]], [centre[1], cable[1]], color=colour, lw=0.8)
            ax.plot(*centre, "o", color=colour, ms=3)
        ax.set_title(profile.setting.label, fontsize=9)
    save_frame_panels(figure, axes, colours, (lo, hi), "shoulder flexion [deg]", path)


def save_frame_panels(
    figure, axes, colours, angle_range_deg: tuple[float, float], label: str, path: Path
) -> None:
    """Finish a row of back-frame panels (trunk frame, mm, equal axes), add the colour bar
    of the shoulder angle over `angle_range_deg` [deg], write `path` and close."""
    for ax in axes[0]:
        ax.set_xlabel("anterior [mm]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("superior [mm]")
    mappable = plt.cm.ScalarMappable(cmap=colours, norm=plt.Normalize(*angle_range_deg))
    figure.colorbar(mappable, ax=axes[0].tolist(), label=label)
    figure.savefig(path, dpi=120)
    plt.close(figure)
