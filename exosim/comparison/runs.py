"""A trial of any length, Free against Exo, a run of frames at a time, in bounded memory.

The motion's frames are compared (`exosim.comparison.pipeline.compare`) in runs of
`RUN_FRAMES`. Each run's whole result goes to a callback (which writes its rows) and
is then dropped; what the summary, the figures and the report read is kept for every
frame: the times, the inverse kinematics, each condition's statuses, reserves,
glenohumeral forces, elevations and flags, the activations of the anterior deltoids
and of the muscles asked for, and the device's flags, in arrays for the whole trial
(about 0.53 kB a frame, against the 5 kB of a whole-trial comparison).

Every run is the same comparison as the whole trial's: the kinematics of a run
equal the whole trial's (`exosim.mocap.kinematics.AngleMotion`, `MarkerMotion`), frames are
independent in the analysis, and the worn device's equilibrium, warm-started from
the run's first frame, converges to the same static equilibrium.
"""

from __future__ import annotations

import dataclasses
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

RUN_FRAMES = 5000
"""Frames compared at once (chosen): 50 s at 100 Hz, about 50 MB of a process's memory
for the run's results, kinematics and tables; the kinematics' filter margins
(`AngleMotion.margin`, 191 frames at 6 Hz and 100 Hz) then add 8 % to the
kinematics, which is about 3 % of a run's work."""
MIN_RUN_FRAMES = 500
"""The shortest run made to give every process one (chosen). Each process pays fixed
costs (the fork, its copy of the dynamics model, its first frames): the bundled trial's
2000 frames as two runs on two processes took 1.28 s of wall time, against 1.20 s of
CPU time on one (`benchmarks/bench_trial.py`), so a trial that short gains nothing; a
long one gains 1.8 times (`benchmarks/bench_scale.py`)."""


class Motion(Protocol):
    """A trial's joint motion, given a run of frames at a time
    (`TrialKinematics`, `exosim.mocap.kinematics.AngleMotion`, `MarkerMotion`)."""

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
            device_geometry=False,  # for the review files only, which need the whole trial
        )
        on_run(index, result)
        return _kept(result, muscles)

    runs = list(enumerate(run_bounds(times.size, workers=workers, run_frames=run_frames)))
    if workers == 1 or len(runs) == 1:
        results = (compare_run(run, progress) for run in runs)
    else:
        prepare_support(human, settings)  # made once, inherited by every process
        total = comparison_frames(times.size, settings)
        results = forked_map(compare_run, runs, workers=workers, total=total, progress=progress)
    kept = _KeptFrames(times.size)
    for (_, (start, _)), result in zip(runs, results, strict=True):
        kept.put(start, result)
    return kept.result(TrialKinematics.times_only(times, ik))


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


class _KeptFrames:
    """What is kept of every frame: arrays for the whole trial, made at the first run
    and filled run by run (no run's copy outlives its turn, nothing is concatenated)."""

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self.first: ComparisonResult | None = None
        self.arrays: dict[str, dict[str, np.ndarray]] = {}
        self.window = np.empty(n_frames, bool)
        self.device_status: list[str] = []
        self.device_reason: list[str] = []

    def put(self, start: int, run: ComparisonResult) -> None:
        """Keep `run`'s frames, which begin at frame `start` of the trial."""
        if self.first is None:
            self.first = run
            for key in _CONDITIONS:
                self.arrays[key] = {
                    name: np.empty((self.n_frames, *part.shape[1:]), part.dtype)
                    for name, part in _fields(getattr(run, key)).items()
                }
        rows = slice(start, start + run.window.size)
        for key in _CONDITIONS:
            for name, part in _fields(getattr(run, key)).items():
                self.arrays[key][name][rows] = part
        self.window[rows] = run.window
        if run.device_flag is not None:
            self.device_status += run.device_flag.status
            self.device_reason += run.device_flag.reason

    def result(self, kinematics: TrialKinematics) -> ComparisonResult:
        """The kept frames of every run as one comparison."""
        first = self.first
        device_flag = None
        if first.device_flag is not None:
            device_flag = DeviceFlags(tuple(self.device_status), tuple(self.device_reason))
        return dataclasses.replace(
            first,
            kinematics=kinematics,
            free=ConditionResult(muscles=first.free.muscles, **self.arrays["free"]),
            exo=ConditionResult(muscles=first.exo.muscles, **self.arrays["exo"]),
            window=self.window,
            device_flag=device_flag,
        )


_CONDITIONS = ("free", "exo")


def _fields(condition: ConditionResult) -> dict[str, np.ndarray]:
    """The per-frame arrays of a condition's result, by field name."""
    return {
        field.name: getattr(condition, field.name)
        for field in dataclasses.fields(ConditionResult)
        if field.name != "muscles"
    }
