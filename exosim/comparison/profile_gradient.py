"""How a trial's design objectives change with the ideal support torque at each frame.

The support T lowers the target of the shoulder elevation's equation. At an optimum
of the static optimisation the held stability facets are equalities, and the
optimum moves smoothly with the targets: the dual's stationarity
g(z) = rhs − R a(z) − r x(z) = 0 (R the equations' gains and the held facets, x the
reserves) differentiates to H dz = d rhs, H the dual's curvature
(`StackedDual.curvature`, the matrix its Newton steps solve with), and the activations
follow as da = slope(a) ⊙ Rᵀ dz. So da/dT = −slope ⊙ Rᵀ H⁻¹ e, e the elevation's row:
one small solve per frame and arm, at the optimum already found. The multiplier of
that row is the derivative of the whole recruitment cost (the envelope theorem); the
objectives are parts of that cost or other quantities, hence the activations'
derivatives instead.

From da/dT follow, frame by frame, the anterior deltoid's, the shoulder effort's
(Σ 3a²·da over the muscles crossing the shoulder) and the glenohumeral force's
(its direction · K da), and each objective's as `design_objectives` takes it. They
are exact where the active set stays; where a facet joins or a muscle reaches a bound
the objective has a kink and this is one side's derivative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exosim.comparison.objectives import Objective, opposing_frames
from exosim.comparison.pipeline import ComparisonResult
from exosim.dynamics.analysis import SHOULDER_MUSCLES
from exosim.dynamics.dual_batch import StackedDual
from exosim.dynamics.recruitment import Criterion, RecruitmentSettings, activation_slope
from exosim.dynamics.recruitment_batch import FrameRun

__all__ = ["ObjectiveFrames", "activation_sensitivity", "objective_gradient"]


@dataclass(frozen=True)
class ObjectiveFrames:
    """What the objectives take from a trial besides Exo's results.

    Attributes:
        selected: (n, 2) the frames the means are taken over, on the arms compared.
        opposing: (n, 2) the window's frames where the device may oppose the task, on
            the arms compared (`opposing_frames`).
        counted: (n, 2) the window's frames on the arms compared (the opposition's mean).
        deltoid: per arm, DELT1's place among the arm's muscles.
        shoulder: per arm, (m,) which of its muscles cross the shoulder.
        free_effort: (n, 2) the Free condition's shoulder effort.
    """

    selected: np.ndarray
    opposing: np.ndarray
    counted: np.ndarray
    deltoid: tuple[int, ...]
    shoulder: tuple[np.ndarray, ...]
    free_effort: np.ndarray

    @classmethod
    def of(cls, result: ComparisonResult, selected: np.ndarray, arms) -> ObjectiveFrames:
        """From a comparison of the trial (its Free condition read) and its selected
        frames; `arms` the `FrameBuilder`'s, in the columns' order."""
        used = np.zeros_like(selected)
        used[:, [("r", "l").index(side) for side in result.sides]] = True
        window = result.window[:, None] & used
        names = result.free.muscles
        return cls(
            selected=selected & used,
            opposing=opposing_frames(result) & window,
            counted=window,
            deltoid=tuple(
                list(arm.muscles).index(names.index("DELT1" + ("_l" if arm.side == "l" else "")))
                for arm in arms
            ),
            shoulder=tuple(
                np.array([names[a].removesuffix("_l") in SHOULDER_MUSCLES for a in arm.muscles])
                for arm in arms
            ),
            free_effort=result.free.shoulder_effort,
        )


def activation_sensitivity(
    run: FrameRun,
    active: np.ndarray,
    activations: np.ndarray,
    settings: RecruitmentSettings,
    *,
    row: int,
) -> np.ndarray:
    """(P, m) da/dT at each optimum: T subtracted from equation `row`'s target.

    Args:
        run: the P problems (as solved).
        active: (P, n_c) the facets held at each optimum.
        activations: (P, m) the optimum (NaN rows: FAILED; NaN out).
        settings: poly2 or poly3, and the reserves.
    """
    P, k = run.target.shape
    power = 3.0 if settings.criterion is Criterion.POLY3 else 2.0
    finite = np.isfinite(activations).all(axis=1)
    a = np.where(finite[:, None], activations, 0.0)
    count = active.sum(axis=1)
    order = np.argsort(~active, axis=1, kind="stable")[:, : count.max(initial=0)]
    padded = np.arange(order.shape[1]) >= count[:, None]
    held = np.take_along_axis(run.facets[:, : active.shape[1]], order[:, :, None], axis=1)
    held[padded] = 0.0
    rows = np.concatenate([run.gain, -held], axis=1)
    dual = StackedDual(
        rows=rows,
        rhs=np.zeros(rows.shape[:2]),
        padding=np.concatenate([np.zeros((P, k)), padded], axis=1),
        k=k,
        power=power,
        settings=settings,
    )
    unit = np.zeros((*rows.shape[:2], 1))
    unit[:, row] = 1.0
    curvature = dual.curvature(a)
    try:
        dz = np.linalg.solve(curvature, unit)[:, :, 0]
    except np.linalg.LinAlgError:  # a singular system: its least-squares solution
        dz = (np.linalg.pinv(curvature) @ unit)[:, :, 0]
    rate = -activation_slope(a, power) * (dz[:, None, :] @ rows)[:, 0]
    return np.where(finite[:, None], rate, np.nan)


def objective_gradient(
    frames: ObjectiveFrames,
    objective: Objective,
    *,
    activations: np.ndarray,
    gh_N: np.ndarray,
    effort: np.ndarray,
    activation_rate: np.ndarray,
    gh_rate: np.ndarray,
) -> np.ndarray:
    """(n, 2) d objective / d T at each frame and arm (zero on arms not compared).

    Args:
        activations: (n, 2, m) Exo's activations of each arm's muscles.
        gh_N: (n, 2, 3) Exo's glenohumeral force; effort: (n, 2) its shoulder effort.
        activation_rate: (n, 2, m) da/dT; gh_rate: (n, 2, 3) its glenohumeral force's.
    """
    da = np.nan_to_num(activation_rate)
    effort_rate = np.stack(
        [
            (3 * activations[:, i] ** 2 * da[:, i])[:, mask].sum(axis=1)
            for i, mask in enumerate(frames.shoulder)
        ],
        axis=1,
    )
    magnitude = np.linalg.norm(gh_N, axis=2)
    magnitude_rate = (gh_N * np.nan_to_num(gh_rate)).sum(axis=2) / np.where(
        magnitude > 0, magnitude, np.inf
    )
    deltoid = np.stack([activations[:, i, d] for i, d in enumerate(frames.deltoid)], axis=1)
    deltoid_rate = np.stack([da[:, i, d] for i, d in enumerate(frames.deltoid)], axis=1)
    selected = frames.selected
    rates = {
        "deltoid": _mean_rate(deltoid, deltoid_rate, selected),
        "gh_mean": _mean_rate(magnitude, magnitude_rate, selected),
        "effort": _mean_rate(effort, effort_rate, selected),
        "gh_peak": np.zeros_like(magnitude),
    }
    peak = np.where(selected & np.isfinite(magnitude), magnitude, -np.inf)
    if np.isfinite(peak.max()):
        at = np.unravel_index(np.argmax(peak), peak.shape)
        rates["gh_peak"][at] = magnitude_rate[at]
    added = effort - frames.free_effort
    opposed = np.where(frames.opposing, np.maximum(added, 0.0), 0.0)
    counted = frames.counted & np.isfinite(opposed)
    rates["opposition"] = np.where(counted & frames.opposing & (added > 0), effort_rate, 0.0) / max(
        int(counted.sum()), 1
    )
    return sum(weight * rates[name] for name, weight in objective.items())


def _mean_rate(values: np.ndarray, rates: np.ndarray, selected: np.ndarray) -> np.ndarray:
    """(n, 2) d mean(values[selected], the finite ones) / d T."""
    counted = selected & np.isfinite(values)
    return np.where(counted, rates, 0.0) / max(int(counted.sum()), 1)
