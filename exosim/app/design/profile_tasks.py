"""`exosim design profile`'s starts on a Dask cluster, one task per start.

A worker cannot inherit the trials' evaluators by fork, and shipping them is dear:
the bundled screwing trial's (2000 frames) pickles to 277 MB, mostly the models it
holds (43 MB are its problems), in 0.7 s, and unpickles in 0.9–1.1 s, besides moving
the 277 MB to every worker, while rebuilding it from the trial file takes 0.9–1.2 s
(the compiled models cached). So a task is given what the local run builds them
from: the trials' paths (made absolute), the comparison's settings, the form, the
limits and the objective. It rebuilds them when it first computes an evaluation, once
per worker process (kept there for the next start of the same inputs); a start whose
every point is in the log builds nothing. The workers must read the trial files at
those paths and run the same exosim.

A task gets the log's records as they stood when the starts began and writes no file:
it returns what it added, and the client appends it to the log as each start finishes.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from exosim.app.design.profile_job import ProfileDesignJob, trial_evaluator
from exosim.comparison.profile_search import (
    DesignProblem,
    EvaluationLog,
    StartOutcome,
    StartRunner,
    run_start,
)
from exosim.errors import SolverError
from exosim.exo.profile_form import PassiveLimits

__all__ = ["ProblemSource", "dask_runner", "start_task"]

_prepared: dict[str, DesignProblem] = {}  # this worker process's problem, by inputs hash


@dataclasses.dataclass(frozen=True)
class ProblemSource:
    """What a worker rebuilds the design problem from.

    Attributes:
        job: the design (only its trials, settings, form, knots, held coefficients and
            objective are read).
        limits: the limits the client resolved.
        inputs: the evaluation log's inputs hash (`inputs_hash`).
    """

    job: ProfileDesignJob
    limits: PassiveLimits
    inputs: str

    @classmethod
    def of(cls, job: ProfileDesignJob, limits: PassiveLimits, inputs: str) -> ProblemSource:
        """The source of `job`, its files' paths made absolute for the workers."""
        calibration = job.settings.calibration
        settings = dataclasses.replace(
            job.settings, calibration=None if calibration is None else Path(calibration).resolve()
        )
        trials = tuple(Path(path).resolve() for path in job.trials)
        return cls(
            dataclasses.replace(job, trials=trials, holdout=(), settings=settings), limits, inputs
        )


class _ProblemOnDemand:
    """The design problem of a source as `run_start` uses it: the form and limits at
    once, the evaluators at the first evaluation computed."""

    def __init__(self, source: ProblemSource) -> None:
        self.source = source
        self.form = source.job.make_form()
        self.limits = source.limits
        self.problem: DesignProblem | None = None
        self.preparation_s = 0.0  # getting the evaluators (building them, or not)

    def evaluate(self, p: np.ndarray) -> dict:
        """`DesignProblem.evaluate` of the rebuilt problem."""
        if self.problem is None:
            start = time.perf_counter()
            self.problem = _problem(self.source)
            self.preparation_s = time.perf_counter() - start
        return self.problem.evaluate(p)


def _problem(source: ProblemSource) -> DesignProblem:
    """The source's problem, built in this process once (the last source's kept)."""
    if source.inputs not in _prepared:
        _prepared.clear()  # one problem held at a time: each trial's is hundreds of MB
        job = source.job
        evaluators = [trial_evaluator(path, job.settings) for path in job.trials]
        _prepared[source.inputs] = job.problem(evaluators, source.limits)
    return _prepared[source.inputs]


def start_task(
    source: ProblemSource,
    index: int,
    start: tuple[str, np.ndarray],
    scale: float,
    iterations: int,
    records: dict,
) -> tuple[int, StartOutcome]:
    """On a worker: start `index` of the search from a log of `records` that writes
    nothing (`run_start`'s arguments otherwise)."""
    log = EvaluationLog(None, source.inputs)
    log.records.update(records)
    problem = _ProblemOnDemand(source)
    outcome = run_start(problem, start, log, scale=scale, iterations=iterations)
    outcome.seconds -= problem.preparation_s  # counted in its first evaluation's
    outcome.preparation_s = problem.preparation_s
    return index, outcome


def dask_runner(client, source: ProblemSource) -> StartRunner:
    """A `StartRunner` submitting each start as a `start_task` to `client`'s cluster."""
    from distributed import KilledWorker

    from exosim.app.batch.dask_executor import map_completed

    def runner(
        starts: Sequence[tuple[str, np.ndarray]], scale: float, iterations: int, records: dict
    ) -> Iterator[tuple[int, StartOutcome]]:
        calls = [(source, k, start, scale, iterations, records) for k, start in enumerate(starts)]
        try:
            yield from map_completed(client, start_task, calls)
        except KilledWorker:
            raise SolverError(
                "A Dask worker died running a start of the search (out of memory?); the "
                "starts done are in the log: rerun to go on from them."
            ) from None

    return runner
