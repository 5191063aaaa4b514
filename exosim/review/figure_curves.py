"""The curves a Free-vs-Exo comparison's figures draw, as small arrays (no matplotlib).

What `exosim.review.comparison_figures` plots, taken from a `ComparisonResult` and
reduced to at most 2·`PLOTTED_BINS` points a curve, so that a figure process of its own
(`exosim.review.figure_process`) receives a few hundred kilobytes however long the trial.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from exosim.comparison.pipeline import ComparisonResult

__all__ = ["PLOTTED_BINS", "FigureCurves", "figure_curves"]

PLOTTED_BINS = 4000
"""A curve of more frames is drawn as the least and the greatest value of each of this
many runs of frames: about five per pixel column of the 7-inch, 120-dpi figures, so
the drawing looks as the whole curve would, at a cost that does not grow with the
trial."""


@dataclass(frozen=True)
class FigureCurves:
    """The drawn curves of a comparison, Free then Exo on the first axis.

    Attributes:
        times_s: (T,) the points' times [s].
        sides: the arms drawn, "r" and/or "l".
        elevation_deg: (2, n_sides, T) shoulder elevation [deg].
        deltoid: (2, n_sides, T) anterior deltoid activation.
        gh_N: (2, n_sides, 3, T) glenohumeral force, infero-superior, antero-posterior,
            distraction [N].
    """

    times_s: np.ndarray
    sides: tuple[str, ...]
    elevation_deg: np.ndarray
    deltoid: np.ndarray
    gh_N: np.ndarray


def figure_curves(result: ComparisonResult) -> FigureCurves:
    """The curves of `result`'s figures, each reduced as `_decimated` draws it."""
    sides = [(i, s) for i, s in enumerate(("r", "l")) if s in result.sides]
    conditions = (result.free, result.exo)

    def deltoid(condition, side: str) -> np.ndarray:
        column = condition.muscles.index("DELT1" if side == "r" else "DELT1_l")
        return _decimated(condition.activations[:, column])

    return FigureCurves(
        times_s=_decimated_times(result.kinematics.times_s),
        sides=tuple(side for _, side in sides),
        elevation_deg=np.array(
            [[_decimated(c.shoulder_elevation_deg[:, i]) for i, _ in sides] for c in conditions]
        ),
        deltoid=np.array([[deltoid(c, side) for _, side in sides] for c in conditions]),
        gh_N=np.array(
            [
                [[_decimated(c.gh_N[:, i, k]) for k in range(3)] for i, _ in sides]
                for c in conditions
            ]
        ),
    )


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
