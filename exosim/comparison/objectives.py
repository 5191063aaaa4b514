"""What a device setting or a support profile is judged by: a trial's design objectives.

Each objective is a number of the Exo condition, lower is better, over both arms:

- ``deltoid``: mean anterior-deltoid (DELT1) activation over the frames the summary
  takes (each arm's task phase, or every frame of the window;
  `exosim.comparison.pipeline.selected_frames`), both arms' frames together.
- ``gh_mean``: mean glenohumeral force magnitude over the same frames [N].
- ``gh_peak``: the largest glenohumeral force magnitude over the same frames [N].
- ``effort``: mean Σ a³ of the muscles crossing the shoulder (poly3's cost restricted
  to them, `ConditionResult.shoulder_effort`) over the same frames.
- ``opposition``: the effort the device adds where it works against the task. At each
  frame of the window and each arm where the arm is below the horizontal (elevation
  under 90°) or is being lowered (elevation falling faster than 5°/s), the added effort
  max(0, effort_Exo − effort_Free); elsewhere 0; the mean over the window's frames of
  both arms. Every frame of the window counts, not only the task phase: below the
  device's range is where it works against the worker most.

Frames whose optimisation FAILED (NaN) are left out of the means. A combination
``name=weight,...`` is the weighted sum Σ wᵢ·fᵢ of the objectives in their own units
(activations, N), so the weights carry the exchange rate the designer chooses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from exosim.errors import SettingError

if TYPE_CHECKING:
    from exosim.comparison.pipeline import ComparisonResult

__all__ = [
    "OBJECTIVES",
    "Objective",
    "combined",
    "design_objectives",
    "opposing_frames",
    "parse_objective",
]

OBJECTIVES = ("deltoid", "gh_mean", "gh_peak", "effort", "opposition")
HORIZONTAL_DEG = 90.0  # elevation of the arm at the horizontal
LOWERING_DEG_PER_S = 5.0  # chosen: above the drift of a held arm's filtered angle
_SIDES = {"r": 0, "l": 1}

Objective = dict[str, float]
"""Objective name -> weight."""


def _finite_mean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else float("nan")


def _finite_max(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else float("nan")


def opposing_frames(result: ComparisonResult) -> np.ndarray:
    """(n, 2) where the arm is below the horizontal or being lowered."""
    elevation = result.free.shoulder_elevation_deg
    times = result.free.times_s
    rate = np.gradient(elevation, times, axis=0) if times.size > 1 else np.zeros_like(elevation)
    return (elevation < HORIZONTAL_DEG) | (rate < -LOWERING_DEG_PER_S)


def design_objectives(result: ComparisonResult, selected: np.ndarray) -> dict[str, float]:
    """Every objective of `OBJECTIVES` for `result` (see the module's docstring).

    Args:
        selected: (n, 2) the frames each arm's figures are taken over
            (`exosim.comparison.pipeline.selected_frames`).
    """
    arms = [_SIDES[side] for side in result.sides]
    selected = selected[:, arms]
    columns = [
        result.exo.muscles.index("DELT1" if side == "r" else "DELT1_l") for side in result.sides
    ]
    gh = result.exo.gh_magnitude_N[:, arms]
    added = np.maximum(
        result.exo.shoulder_effort[:, arms] - result.free.shoulder_effort[:, arms], 0.0
    )
    against = opposing_frames(result)[:, arms] & result.window[:, None]
    opposed = np.where(against, added, 0.0)[result.window]
    return {
        "deltoid": _finite_mean(result.exo.activations[:, columns][selected]),
        "gh_mean": _finite_mean(gh[selected]),
        "gh_peak": _finite_max(gh[selected]),
        "effort": _finite_mean(result.exo.shoulder_effort[:, arms][selected]),
        "opposition": _finite_mean(opposed),
    }


def combined(values: dict[str, float], objective: Objective) -> float:
    """The weighted sum of `values` under `objective`."""
    return float(sum(weight * values[name] for name, weight in objective.items()))


def parse_objective(text: str) -> Objective:
    """``deltoid`` or ``deltoid=1,opposition=20`` -> {name: weight}.

    Raises:
        SettingError: an unknown objective, a weight that is not a number, or none given.
    """
    objective: Objective = {}
    for part in text.split(","):
        name, _, weight = part.strip().partition("=")
        if name not in OBJECTIVES:
            raise SettingError(
                f"Unknown objective {name!r}; choose from {', '.join(OBJECTIVES)} "
                "(combine them as name=weight,...)."
            )
        try:
            objective[name] = float(weight) if weight else 1.0
        except ValueError:
            raise SettingError(
                f"The weight of {name} is {weight!r}, not a number; write e.g. {name}=2."
            ) from None
    return objective
