"""The study's measure: which frames a Free-vs-Exo reduction is taken over, and how.

The study reports, per quantity, the mean and SD over the task's frames of the
per-frame relative reduction 100·(|Free| − |Exo|)/|Free| (its section 3.2). Two
choices make that measure mean what it says:

- **The task phase** (the default selection): per arm, the frames whose shoulder
  elevation lies inside the device's range, 20°–200° (paper 3.1: below 20° the
  device rests on its mechanical stop and gives no support). With the arm hanging
  (9–11° in the bundled screwing trial) the device does nothing useful and the
  per-frame ratio mostly measures the stop's small push. An explicit time window
  (``--window-s``) replaces this selection and takes every frame inside it.
- **A floor on Free** for the per-frame ratio: frames where |Free| is below
  `FLOOR_ACTIVATION` (activations) or `FLOOR_FORCE_N` (reaction components) are left
  out of the per-frame mean and SD, since a ratio over a near-zero denominator is
  noise (a reaction component passing through zero gives ±1000 %). They still count
  in the means.

Beside the mean of per-frame ratios, the ratio of means 100·(mean|Free| −
mean|Exo|)/mean|Free| over the same frames, which no single frame can dominate.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FLOOR_ACTIVATION", "FLOOR_FORCE_N", "reduction", "task_phase"]

FLOOR_ACTIVATION = 0.01  # chosen: 1 % of full activation
FLOOR_FORCE_N = 10.0  # chosen: about 2 % of the bundled trial's Free reaction, arms raised


def task_phase(elevation_deg: np.ndarray, range_deg: tuple[float, float]) -> np.ndarray:
    """(n, 2) True where each arm's shoulder elevation (n, 2) [deg] is inside `range_deg`."""
    low, high = range_deg
    return (elevation_deg >= low) & (elevation_deg <= high)


def reduction(free: np.ndarray, exo: np.ndarray, *, floor: float) -> dict[str, float | int]:
    """A quantity's means and reductions over the given frames, Free (n,) against Exo (n,).

    Frames where either condition FAILED (NaN) are left out of everything; frames where
    |Free| < `floor` are left out of the per-frame ratio only.

    Returns:
        ``free_mean``, ``exo_mean`` (signed); ``reduction_pct_mean``, ``reduction_pct_sd``
        of the per-frame relative reduction [%]; ``reduction_pct_of_means``, of the mean
        magnitudes [%]; ``frames`` (solved frames used for the means) and
        ``below_floor`` (of those, left out of the per-frame ratio).
    """
    nan = float("nan")
    solved = np.isfinite(free) & np.isfinite(exo)
    free, exo = free[solved], exo[solved]
    free_abs, exo_abs = np.abs(free), np.abs(exo)
    above = free_abs >= floor
    per_frame = 100.0 * (free_abs[above] - exo_abs[above]) / free_abs[above]
    mean_free_abs = float(np.mean(free_abs)) if free.size else nan
    return {
        "free_mean": float(np.mean(free)) if free.size else nan,
        "exo_mean": float(np.mean(exo)) if free.size else nan,
        "reduction_pct_mean": float(np.mean(per_frame)) if per_frame.size else nan,
        "reduction_pct_sd": float(np.std(per_frame, ddof=1)) if per_frame.size > 1 else nan,
        "reduction_pct_of_means": (
            100.0 * (mean_free_abs - float(np.mean(exo_abs))) / mean_free_abs
            if free.size and mean_free_abs > 0
            else nan
        ),
        "frames": int(free.size),
        "below_floor": int(free.size - per_frame.size),
    }
