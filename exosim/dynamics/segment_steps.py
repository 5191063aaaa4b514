"""A trial's static optimisations in step over consecutive segments of its frames.

The frames are cut into at most `width` consecutive segments; a step takes the next
frame of every segment, and its problems (every condition and arm) are solved in one
batch (`recruitment_batch.solve_frames_from`), each warm-started from its segment's
previous frames of the same condition and arm: the last two solutions' multipliers
extrapolated linearly (the last alone where the one before is missing: a segment's
second frame, or after a FAILED frame), its facets held as the last solution held them
(a segment's first frame starts from none). Runs of consecutive frames solved together
would all start from the one solution before the run, further from most of them: the
bundled trial's problems (both arms, with the stability constraint) take 9.8 Newton
iterations each in runs of 64 frames, and over 64 segments in step 5.2 from the last
frame, 4.7 from the last two (`benchmarks/bench_trial.py`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from exosim.dynamics.recruitment import RecruitmentSettings
from exosim.dynamics.recruitment_batch import FrameRun, RunSolution, solve_frames_from

__all__ = ["MIN_SEGMENT_FRAMES", "SegmentSteps", "SteppedSolver"]

MIN_SEGMENT_FRAMES = 8
"""Frames a segment holds at least (chosen: a segment's first frame starts from no
solution, its others from their predecessor's). The bundled trial's 8000 problems (Free
and Exo, both arms), cut into pieces of 250 frames, took 0.60 s in segments of 9
frames, 0.71 s in segments of 17 and 0.99 s in segments of 36 (best of two)."""


@dataclass(frozen=True)
class SegmentSteps:
    """n frames cut into at most `width` consecutive segments of at least
    `MIN_SEGMENT_FRAMES` (the last may be shorter), walked through in step.

    Attributes:
        n: the frames.
        firsts: (s,) each segment's first frame.
        length: frames a segment holds (the steps).
    """

    n: int
    firsts: np.ndarray
    length: int

    @classmethod
    def of(cls, n: int, width: int) -> SegmentSteps:
        """n frames in at most `width` segments."""
        count = max(1, min(width, n // MIN_SEGMENT_FRAMES))
        length = -(-n // count)
        return cls(n, np.arange(0, n, length), length)

    def step(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Step t: the segments still running (indices into `firsts`) and their frames."""
        live = np.flatnonzero(self.firsts + t < self.n)
        return live, self.firsts[live] + t


class SteppedSolver:
    """The warm starts of `pairs` sequences of problems (a condition's arm each) over
    `segments`, and the solve of each step.

    Args:
        k: equations per problem; n_c: stability facets per problem.
    """

    def __init__(self, segments: SegmentSteps, pairs: int, k: int, n_c: int) -> None:
        self.pairs = pairs
        # each segment's last two solutions' multipliers (NaN: none yet)
        self.dual = np.full((pairs, segments.firsts.size, k), np.nan)
        self.before = np.full_like(self.dual, np.nan)
        self.active = np.zeros((pairs, segments.firsts.size, n_c), dtype=bool)

    def starts(self, live: np.ndarray) -> np.ndarray:
        """(pairs · live, k) the live segments' starting multipliers: the last two
        frames' extrapolated where both were solved, else the last frame's (NaN where
        none was: `solve_frames_from` starts those from zeros)."""
        last, before = self.dual[:, live], self.before[:, live]
        start = np.where(np.isfinite(before), 2.0 * last - before, last)
        return start.reshape(self.pairs * live.size, -1)

    def solve(
        self, live: np.ndarray, problems: Sequence, settings: RecruitmentSettings
    ) -> list[RunSolution]:
        """Step's problems, one run per pair (`FrameRun`'s fields over the live
        segments' frames), solved in one batch: each pair's solution. A frame that
        FAILED leaves its segment's last solution as it was, and starts the next frame
        from it alone."""
        run = FrameRun(
            *(np.concatenate([getattr(p, f.name) for p in problems]) for f in fields(FrameRun))
        )
        solved = solve_frames_from(
            run,
            settings,
            warm_dual=self.starts(live),
            warm_active=self.active[:, live].reshape(self.pairs * live.size, -1),
        )
        solutions = []
        for pair in range(self.pairs):
            at = slice(pair * live.size, (pair + 1) * live.size)
            solution = _rows(solved, at)
            finite = np.isfinite(solution.dual).all(axis=1)
            kept = live[finite]
            self.before[pair, live[~finite]] = np.nan
            self.before[pair, kept] = self.dual[pair, kept]
            self.dual[pair, kept] = solution.dual[finite]
            self.active[pair, kept] = False
            self.active[pair, kept, : solution.active.shape[1]] = solution.active[finite]
            solutions.append(solution)
        return solutions


def _rows(solution: RunSolution, rows: slice) -> RunSolution:
    """The frames `rows` of a run's solution (every field is per frame)."""
    return replace(solution, **{f.name: getattr(solution, f.name)[rows] for f in fields(solution)})
