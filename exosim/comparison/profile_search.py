"""The support profile that minimises a design objective over trials: SLSQP, multi-start.

The objective is the mean over the trials of the combined objective
(`ProfileEvaluator.evaluate`) with T(θ) of a form's parameters (`exosim.exo.profile_form`),
its gradient by the chain rule, d f/d p = Σ over frames and arms of
(d f/d T)·(d T/d p) at the frame's elevation. SciPy's SLSQP takes the gradient and the
form's limits as constraints (linear for the spline): a quasi-Newton method that stays
on the limits it meets, where a peak torque or a slope is what the optimum presses
against. SLSQP sees the objective in a unit set by the first start's gradient, so
that its first step (along the gradient, its Hessian estimate still the identity)
spans half the peak torque rather than a sliver of it: on a 300-frame slice of the
bundled trial two starts converged in 18 evaluations instead of 33 (deltoid). Each
start (the device settings' profiles, then seeded random ones) runs its own SLSQP;
the result is the evaluated point with the lowest objective among those that hold the
limits (to `FEASIBLE_TOLERANCE`).

Every evaluation goes through an `EvaluationLog`, a JSON-lines file keyed by the
inputs' hash and the parameters, so that a rerun replays what was done without
computing it and goes on from there (the search is deterministic: it asks for the
same points in the same order). SLSQP runs with BLAS on one thread: SciPy's SLSQP
steps differ in their last bits with OpenBLAS on one thread or two (the evaluations do
not), so a start asks for the same points wherever it runs, forked here or on a Dask
worker (which runs BLAS on one thread).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exosim.comparison.objectives import Objective
from exosim.comparison.profile_design import ProfileEvaluator
from exosim.errors import SolverError
from exosim.exo.profile_form import PassiveLimits, ProfileForm
from exosim.processes import forked_map

__all__ = [
    "FEASIBLE_TOLERANCE",
    "DesignProblem",
    "EvaluationLog",
    "SearchResult",
    "StartOutcome",
    "StartRunner",
    "run_start",
    "search",
]

FEASIBLE_TOLERANCE = 1e-6
"""How far T may break the limits at a point kept as the optimum [N·m, N·m/deg]."""


class EvaluationLog:
    """Evaluations stored as JSON lines in `path`, each keyed by `inputs` and its own key.

    A line cut short (a run killed while writing it) is ignored.
    """

    def __init__(self, path: Path | None, inputs: str) -> None:
        self.path, self.inputs = path, inputs
        self.records: dict[str, dict] = {}
        self.new = self.replayed = 0
        self.seconds = 0.0  # spent on the new evaluations
        if path is not None and path.exists():
            for line in path.read_text(encoding="utf-8").splitlines():
                try:
                    record = json.loads(line)
                except ValueError:
                    continue
                if isinstance(record, dict) and "key" in record:
                    self.records[record["key"]] = record

    def get(self, what: list, compute: Callable[[], dict]) -> dict:
        """The record of `what` (JSON-able): stored, or computed now and stored."""
        key = json.dumps([self.inputs, what])
        if key in self.records:
            self.replayed += 1
            return self.records[key]
        start = time.perf_counter()
        record = {"key": key, **compute()}
        self.seconds += time.perf_counter() - start
        self.new += 1
        self.records[key] = record
        self._append(record)
        return record

    def take(self, outcome: StartOutcome, *, write: bool) -> None:
        """What a start run elsewhere added: its records, counted, and with `write`
        appended to the file here (the start's own log had none)."""
        for key, record in outcome.records.items():
            if write and key not in self.records:
                self._append(record)
            self.records[key] = record
        self.new += outcome.new
        self.replayed += outcome.evaluations - outcome.new
        self.seconds += outcome.seconds

    def _append(self, record: dict) -> None:
        """One write of the whole line: starts on forked processes append to the same file."""
        if self.path is None:
            return
        line = (json.dumps(record) + "\n").encode("utf-8")
        descriptor = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(descriptor, line)
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


@dataclass(frozen=True)
class DesignProblem:
    """What to minimise: the objective over `evaluators`' trials, T of `form`'s
    parameters within `limits`; each evaluation on `workers` processes."""

    evaluators: Sequence[ProfileEvaluator]
    form: ProfileForm
    limits: PassiveLimits
    objective: Objective
    workers: int = 1

    def evaluate(self, p: np.ndarray) -> dict:
        """The mean objective, its gradient in p and each trial's values at p."""
        values, total, gradient = [], 0.0, np.zeros(self.form.size)
        for evaluator in self.evaluators:
            angles = evaluator.angles_deg
            torque = self.form.torque_Nm(p, angles)
            result = evaluator.evaluate(torque, self.objective, gradient=True, workers=self.workers)
            values.append(result.values)
            total += result.objective
            gradient += result.gradient_Nm.reshape(-1) @ self.form.jacobian(p, angles)
        count = len(self.evaluators)
        return {
            "p": [float(x) for x in p],
            "objective": total / count,
            "gradient": [float(g) for g in gradient / count],
            "values": values,
        }


@dataclass(frozen=True)
class SearchResult:
    """The search's outcome.

    Attributes:
        p: the best parameters holding the limits.
        objective: the mean objective there.
        values: each trial's objectives there.
        start: the label of the start it was reached from.
        starts: per start, its label, objective at the start and at its end, and the
            SLSQP message.
        evaluations: the points evaluated (replayed ones included).
        preparation_s: the seconds the starts run elsewhere spent building their
            problem [s].
    """

    p: np.ndarray
    objective: float
    values: list[dict]
    start: str
    starts: list[dict]
    evaluations: int
    preparation_s: float = 0.0


StartRunner = Callable[
    [Sequence[tuple[str, np.ndarray]], float, int, dict], Iterable[tuple[int, "StartOutcome"]]
]
"""``runner(starts, scale, iterations, records)``: `run_start` of every start, run
elsewhere, each on a log holding `records` that writes nothing, with the objective's
unit `scale` and at most `iterations`; each (index, outcome) yielded as it finishes, in
any order."""


def search(
    problem: DesignProblem,
    starts: Sequence[tuple[str, np.ndarray]],
    log: EvaluationLog,
    *,
    iterations: int,
    on_evaluation: Callable[[], None] | None = None,
    workers: int = 1,
    runner: StartRunner | None = None,
) -> SearchResult:
    """SLSQP from each start, at most `iterations` iterations each; `on_evaluation` is
    called after every evaluation. With `workers` > 1 the starts run at once on forked
    processes (each evaluation then on one), or with `runner` wherever it runs them
    (this process then the log's one writer); their outcomes are taken in the starts'
    order: the same points are evaluated, and the result is the one-process search's."""
    # the objective's unit for SLSQP, from the first start's gradient: its first step,
    # along the gradient with a unit Hessian, then spans half the peak torque
    p0 = np.asarray(starts[0][1], dtype=float)
    first = log.get(["p", [float(x) for x in p0]], lambda: problem.evaluate(p0))
    scale = max(np.abs(first["gradient"]).max() / (0.5 * problem.limits.peak_Nm), 1e-12)

    def take(outcome: StartOutcome, *, write: bool) -> StartOutcome:
        log.take(outcome, write=write)
        if on_evaluation is not None:
            for _ in range(outcome.evaluations):
                on_evaluation()
        return outcome

    if runner is not None:
        finished = {
            index: take(outcome, write=True)
            for index, outcome in runner(starts, scale, iterations, dict(log.records))
        }
        outcomes = [finished[k] for k in range(len(starts))]
    elif workers > 1 and len(starts) > 1:
        alone = dataclasses.replace(problem, workers=1)

        def work(k: int, report: Callable[[int], None]) -> StartOutcome:
            return run_start(alone, starts[k], log, scale=scale, iterations=iterations)

        pieces = forked_map(work, range(len(starts)), workers=workers, total=0)
        outcomes = [take(outcome, write=False) for outcome in pieces]
    else:
        outcomes = [
            run_start(
                problem,
                start,
                log,
                scale=scale,
                iterations=iterations,
                on_evaluation=on_evaluation,
            )
            for start in starts
        ]
    best = None
    for outcome in outcomes:
        end = outcome.end
        if end is not None and (best is None or end["objective"] < best[0]["objective"]):
            best = (end, outcome.summary["start"])
    if best is None:
        raise SolverError(
            "No start reached a support profile within the limits; raise --peak-Nm or "
            "--max-slope-Nm-per-deg, or give more --starts."
        )
    return SearchResult(
        p=np.array(best[0]["p"]),
        objective=best[0]["objective"],
        values=best[0]["values"],
        start=best[1],
        starts=[o.summary for o in outcomes],
        evaluations=sum(o.evaluations for o in outcomes),
        preparation_s=sum(o.preparation_s for o in outcomes),
    )


@dataclass
class StartOutcome:
    """One start's SLSQP: its summary, its best point within the limits (None if it
    found none), its evaluations, what it added to its log (the records, how many were
    computed and in how many seconds), and the seconds spent elsewhere building its
    problem, apart from the evaluations'."""

    summary: dict
    end: dict | None
    evaluations: int
    records: dict = field(default_factory=dict)
    new: int = 0
    seconds: float = 0.0
    preparation_s: float = 0.0


def run_start(
    problem: DesignProblem,
    start: tuple[str, np.ndarray],
    log: EvaluationLog,
    *,
    scale: float,
    iterations: int,
    on_evaluation: Callable[[], None] | None = None,
) -> StartOutcome:
    """SLSQP from `start` (its label and parameters), the objective divided by `scale`,
    at most `iterations` iterations, every evaluation through `log`."""
    from scipy.optimize import minimize  # SciPy's optimisers for the search only
    from threadpoolctl import threadpool_limits

    label, p0 = start
    seen: list[dict] = []
    known, new, seconds = set(log.records), log.new, log.seconds

    def record(p: np.ndarray) -> dict:
        result = log.get(["p", [float(x) for x in p]], lambda: problem.evaluate(p))
        seen.append(result)
        if on_evaluation is not None:
            on_evaluation()
        return result

    first = record(np.asarray(p0, dtype=float))

    def fun(p: np.ndarray) -> tuple[float, np.ndarray]:
        result = record(p)
        return result["objective"] / scale, np.array(result["gradient"]) / scale

    with threadpool_limits(limits=1, user_api="blas"):  # SLSQP's steps, bit for bit
        outcome = minimize(
            fun,
            np.asarray(p0, dtype=float),
            jac=True,
            method="SLSQP",
            bounds=problem.form.bounds(problem.limits),
            constraints=problem.form.constraints(problem.limits),
            options={"maxiter": iterations, "ftol": 1e-7},
        )
    feasible = [
        r
        for r in seen
        if problem.form.violation(np.array(r["p"]), problem.limits) <= FEASIBLE_TOLERANCE
    ]
    end = min(feasible, key=lambda r: r["objective"]) if feasible else None
    summary = {
        "start": label,
        "objective_start": first["objective"],
        "objective_end": end["objective"] if end else None,
        "message": str(outcome.message),
    }
    added = {key: r for key, r in log.records.items() if key not in known}
    return StartOutcome(summary, end, len(seen), added, log.new - new, log.seconds - seconds)
