"""A trial of any length, Free against Exo, a run of frames at a time, in bounded memory.

The motion's frames are compared (`exosim.comparison.pipeline.compare`) in runs of
`RUN_FRAMES`. Each run's whole result goes to a callback (which writes its rows) and
is then dropped; what the summary, the figures and the report read is kept for every
frame: the times, the inverse kinematics, each condition's statuses, reserves,
glenohumeral forces, elevations and flags, the activations of the anterior deltoids
and of the muscles asked for, and the device's flags. Memory then grows by about
0.6 kB a frame instead of the 5 kB of a whole-trial comparison.

Every run is the same comparison as the whole trial's: the kinematics of a run
equal the whole trial's (`exosim.mocap.kinematics.AngleMotion`), frames are
independent in the analysis, and the worn device's equilibrium, warm-started from
the run's first frame, converges to the same static equilibrium.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from exosim.comparison.pipeline import (
    ComparisonResult,
    DeviceFlags,
    TrialSettings,
    compare,
    comparison_frames,
    prepare_support,
    trial_window,
)
from exosim.dynamics.analysis import ConditionResult
from exosim.mocap.ik import IKResult
from exosim.mocap.kinematics import TrialKinematics
from exosim.model import HumanModel
from exosim.processes import forked_map

__all__ = [
    "MIN_RUN_FRAMES",
    "RUN_FRAMES",
    "Motion",
    "compare_in_runs",
    "kept_muscles",
    "run_bounds",
]

RUN_FRAMES = 10_000
"""Frames compared at once: 100 s at 100 Hz, about 60 MB of results and kinematics;
long enough that the kinematics' filter margins (`AngleMotion.margin`, 191 frames at
6 Hz and 100 Hz) add 4 % of the work."""
MIN_RUN_FRAMES = 500
"""The shortest run made to give every process one (chosen: a run's fixed costs, the
fork and its kinematics' margins at about 50 µs a frame, are then under 5 % of its
analysis at about 2 ms a frame)."""


class Motion(Protocol):
    """A trial's joint motion, given a run of frames at a time
    (`TrialKinematics`, `exosim.mocap.kinematics.AngleMotion`)."""

    @property
    def times_s(self) -> np.ndarray: ...

    def frames(self, start: int, stop: int) -> TrialKinematics: ...


def kept_muscles(sides: Sequence[str], extra: Sequence[str] = ()) -> tuple[str, ...]:
    """The muscles whose activations a compared-in-runs result keeps: each compared
    arm's anterior deltoid (DELT1, DELT1_l), then `extra` (e.g. those mapped to EMG)."""
    deltoids = tuple(name for side, name in (("r", "DELT1"), ("l", "DELT1_l")) if side in sides)
    return tuple(dict.fromkeys((*deltoids, *extra)))


def run_bounds(
    n_frames: int, *, workers: int = 1, run_frames: int = RUN_FRAMES
) -> list[tuple[int, int]]:
    """(start, stop) of each run: consecutive, every frame once, of equal length but
    the last: `run_frames`, or shorter (not below `MIN_RUN_FRAMES`) so that each of
    the `workers` processes has a run."""
    length = min(run_frames, max(MIN_RUN_FRAMES, -(-n_frames // workers)))
    return [(start, min(start + length, n_frames)) for start in range(0, n_frames, length)]


def compare_in_runs(
    human: HumanModel,
    motion: Motion,
    name: str,
    settings: TrialSettings,
    *,
    sides: tuple[str, ...] = ("r", "l"),
    ik: IKResult | None = None,
    muscles: Sequence[str] = ("DELT1", "DELT1_l"),
    on_run: Callable[[int, ComparisonResult], None] = lambda index, result: None,
    progress: Callable[[int], None] | None = None,
    run_frames: int = RUN_FRAMES,
    workers: int = 1,
) -> ComparisonResult:
    """Compare the motion run by run; return what is kept of every frame.

    Args:
        ik: the inverse kinematics' result of the whole trial, kept for the summary.
        muscles: the muscles whose activations are kept (`kept_muscles`).
        on_run: called with each run's index and whole result, in the process that
            compared it (with `workers` > 1 not this one, and in any order): it
            writes the run's rows where the caller will find them.
        progress: as `compare` calls it, run after run.
        workers: processes the runs are compared on (`exosim.processes`); runs are
            independent, so any number gives the same result.

    Returns:
        The comparison of the whole trial with only the `muscles`' activations, no
        device geometry, and kinematics of times only (`TrialKinematics.times_only`).

    Raises:
        TrialError: the settings' window holds no frame of the trial.
    """
    times = motion.times_s
    window = trial_window(times, settings.window_s)

    def compare_run(run: tuple[int, tuple[int, int]], report) -> ComparisonResult:
        index, (start, stop) = run
        result = compare(
            human,
            motion.frames(start, stop),
            name,
            settings,
            sides=sides,
            progress=report,
            window=window[start:stop],
        )
        on_run(index, result)
        return _kept(result, muscles)

    runs = list(enumerate(run_bounds(times.size, workers=workers, run_frames=run_frames)))
    if workers == 1 or len(runs) == 1:
        kept = [compare_run(run, progress) for run in runs]
    else:
        prepare_support(human, settings)  # made once, inherited by every process
        total = comparison_frames(times.size, settings)
        kept = forked_map(compare_run, runs, workers=workers, total=total, progress=progress)
    return _joined(kept, TrialKinematics.times_only(times, ik))


def _kept(result: ComparisonResult, muscles: Sequence[str]) -> ComparisonResult:
    """`result` with only the `muscles`' activations and no motion or device geometry."""
    columns = [result.free.muscles.index(m) for m in muscles]

    def condition(c: ConditionResult) -> ConditionResult:
        return dataclasses.replace(
            c, muscles=tuple(muscles), activations=c.activations[:, columns].copy()
        )

    return dataclasses.replace(
        result, free=condition(result.free), exo=condition(result.exo), kinematics=None, device=None
    )


def _joined(runs: list[ComparisonResult], kinematics: TrialKinematics) -> ComparisonResult:
    """The runs' kept results as one, frames in order."""
    first = runs[0]

    def condition(pick: Callable[[ComparisonResult], ConditionResult]) -> ConditionResult:
        parts = [pick(run) for run in runs]
        arrays = {
            field.name: np.concatenate([getattr(part, field.name) for part in parts])
            for field in dataclasses.fields(ConditionResult)
            if field.name != "muscles"
        }
        return ConditionResult(muscles=parts[0].muscles, **arrays)

    device_flag = None
    if first.device_flag is not None:
        chain = itertools.chain.from_iterable
        device_flag = DeviceFlags(
            status=tuple(chain(run.device_flag.status for run in runs)),
            reason=tuple(chain(run.device_flag.reason for run in runs)),
        )
    return dataclasses.replace(
        first,
        kinematics=kinematics,
        free=condition(lambda run: run.free),
        exo=condition(lambda run: run.exo),
        window=np.concatenate([run.window for run in runs]),
        device_flag=device_flag,
    )
