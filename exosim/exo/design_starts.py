"""The multi-start search for a device design, each start stored so that a rerun resumes.

start 0 is the calibrated device at the given B_c and B_a; starts 1–K
are scrambled Halton points of the box (seeded, so the same seed gives the same
starts, and a start's point does not depend on K). For a quasi-random start the cable
length is not drawn directly but as the angle, 150°–200°, at which the start's cable
goes slack with the frame unloaded (as reach.py samples it), so that its cable is taut
over most of the sweep; its E·I is then scaled to the target's size (T is
proportional to E·I, reach.py). Each start runs in a forked process, or wherever a
`StartRunner` sends it (a Dask cluster), and is stored as JSON under a key hashing
everything it depends on, so that a rerun skips it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from exosim.errors import SolverError
from exosim.exo.device_design import (
    DesignObjective,
    DesignProblem,
    device_from_values,
    least_squares_fit,
)
from exosim.exo.skelex import SkelexChain
from exosim.files import atomic_path
from exosim.processes import forked_map

__all__ = ["DesignResult", "StartResult", "StartRunner", "design_device", "fit_start", "start_key"]

SLACK_ANGLES_DEG = (150.0, 200.0)  # where a quasi-random start's cable goes slack
STORE_FORMAT = 1  # bumped when a stored start's meaning changes


@dataclasses.dataclass(frozen=True)
class StartResult:
    """One start's fit.

    Attributes:
        index: 0 for the calibrated device, 1–K the quasi-random starts.
        key: hash of everything the start depends on (its stored file's name).
        start: the free parameters where it started.
        values: the free parameters it ended at.
        rms_Nm, max_Nm: RMS and largest |T_model − T_target| at the end [N·m]; None
            if the chain did not close at the start.
        evaluations: model evaluations (profiles solved), the Jacobians' included.
        status: how the least squares ended, or why it did not run.
        seconds: wall time of the start [s].
    """

    index: int
    key: str
    start: dict[str, float]
    values: dict[str, float]
    rms_Nm: float | None
    max_Nm: float | None
    evaluations: int
    status: str
    seconds: float

    @property
    def closed(self) -> bool:
        """The start ended at a device whose chain closes over the sweep."""
        return self.rms_Nm is not None


def start_key(problem: DesignProblem, seed: int, index: int) -> str:
    """Hash of the target, the base device, the free set and its bounds, the seed and
    the start's index: a stored start with this key is this start's result."""
    blob = {
        "format": STORE_FORMAT,
        "angles_deg": problem.target.angles_deg.tolist(),
        "torque_Nm": problem.target.torque_Nm.tolist(),
        "base": dataclasses.asdict(problem.base),
        "fixed": problem.fixed,
        "bounds": [[b.key, b.low, b.high] for b in problem.bounds],
        "max_steps": problem.max_steps,
        "seed": seed if index else None,
        "index": index,
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:16]


def _start_point(objective: DesignObjective, seed: int, index: int) -> np.ndarray:
    """Start `index`'s scaled point: the calibrated device, or a Halton point with its
    cable set by a slack angle and its E·I scaled to the target."""
    problem = objective.problem
    if index == 0:
        return objective.scaled(problem.fixed)
    from scipy.stats import qmc  # SciPy's samplers for the design only

    engine = qmc.Halton(len(problem.free) + 1, scramble=True, seed=seed)
    engine.fast_forward(index - 1)
    *u, slack = engine.random(1)[0]
    u = np.array(u)
    values = objective.values(u)
    if "cable_length_m" in problem.free:
        params, setting = device_from_values(problem.base, values)
        low, high = SLACK_ANGLES_DEG
        angle_rad = math.radians(low + slack * (high - low))
        values["cable_length_m"] = SkelexChain(params)._unloaded_distance(setting, angle_rad)
        u = objective.scaled(values)
    torque = objective.torque(u)
    if "EI_Nm2" in problem.free and torque is not None and np.any(torque):
        scale = float(objective.target @ torque / (torque @ torque))
        values = objective.values(u)
        values["EI_Nm2"] *= max(scale, 0.0)
        u = objective.scaled(values)
    return u


def fit_start(problem: DesignProblem, seed: int, index: int) -> StartResult:
    """Fit start `index` of the seeded multi-start of `problem`."""
    began = time.perf_counter()
    objective = DesignObjective(problem)
    u0 = _start_point(objective, seed, index)
    free = problem.free

    def result(u: np.ndarray, status: str, error: np.ndarray | None) -> StartResult:
        return StartResult(
            index=index,
            key=start_key(problem, seed, index),
            start={k: objective.values(u0)[k] for k in free},
            values={k: objective.values(u)[k] for k in free},
            rms_Nm=None if error is None else float(np.sqrt(np.mean(error**2))),
            max_Nm=None if error is None else float(np.max(np.abs(error))),
            evaluations=objective.evaluations,
            status=status,
            seconds=time.perf_counter() - began,
        )

    if objective.torque(u0) is None:
        return result(u0, "the chain does not close at the start", None)
    fit = least_squares_fit(objective, u0)
    torque = objective.torque(fit.x)
    error = None if torque is None else torque - objective.target
    return result(fit.x, fit.message, error)


@dataclasses.dataclass(frozen=True)
class DesignResult:
    """Every start's fit and the best.

    Attributes:
        problem: what was fitted.
        seed: the quasi-random starts' seed.
        starts: (K+1,) each start's result, by index.
        best: the start with the least RMS miss (the lower index on a tie).
        reused: starts read from the store instead of run.
        evaluations_run: model evaluations of the starts run (not reused).
    """

    problem: DesignProblem
    seed: int
    starts: tuple[StartResult, ...]
    best: StartResult
    reused: int
    evaluations_run: int

    def best_values(self) -> dict[str, float]:
        """Every DESIGN_KEYS value of the best device, to 6 significant digits (as
        device.toml stores them)."""
        values = {**self.problem.fixed, **self.best.values}
        return {k: float(f"{v:.6g}") for k, v in values.items()}


def _store_path(store_dir: Path, index: int, key: str) -> Path:
    return store_dir / f"start-{index:03d}-{key}.json"


def _load(store_dir: Path, index: int, key: str) -> StartResult | None:
    path = _store_path(store_dir, index, key)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        stored = StartResult(**data)
    except (OSError, ValueError, TypeError):
        return None  # absent, or unreadable: run it again
    return stored if stored.key == key and stored.index == index else None


def _save(result: StartResult, store_dir: Path) -> None:
    with atomic_path(_store_path(store_dir, result.index, result.key)) as temporary:
        temporary.write_text(json.dumps(dataclasses.asdict(result), indent=1), encoding="utf-8")


StartRunner = Callable[[DesignProblem, int, list[int]], Iterable[StartResult]]
"""``runner(problem, seed, indices)``: `fit_start` of each index, run elsewhere, each
result yielded as it finishes (in any order)."""


def design_device(
    problem: DesignProblem,
    *,
    starts: int,
    seed: int,
    workers: int,
    store_dir: Path,
    progress: Callable[[int, int], None] | None = None,
    runner: StartRunner | None = None,
) -> DesignResult:
    """Fit start 0 (the calibrated device) and `starts` quasi-random starts, on
    `workers` forked processes or by `runner`; starts stored in `store_dir` with the
    same key are reused. `progress(n, total)` counts n of the `total` starts to fit done.

    Raises:
        SolverError: no start's chain closes.
    """
    store_dir.mkdir(parents=True, exist_ok=True)
    keys = [start_key(problem, seed, index) for index in range(starts + 1)]
    done = {i: _load(store_dir, i, key) for i, key in enumerate(keys)}
    todo = [i for i, stored in done.items() if stored is None]

    def work(index: int, report: Callable[[int], None]) -> StartResult:
        result = fit_start(problem, seed, index)
        _save(result, store_dir)
        report(1)
        return result

    if todo:
        report = None if progress is None else lambda n: progress(n, len(todo))
        if runner is None:
            results = forked_map(work, todo, workers=workers, total=len(todo), progress=report)
        else:
            results = runner(problem, seed, todo)
        for result in results:
            if runner is not None:
                _save(result, store_dir)
                if report is not None:
                    report(1)
            done[result.index] = result
    ordered = tuple(done[i] for i in range(starts + 1))
    closed = [r for r in ordered if r.closed]
    if not closed:
        raise SolverError(
            "no start gives a device whose chain closes over the target's angles; widen the "
            "bounds (--bound) or free more parameters (--free)."
        )
    best = min(closed, key=lambda r: (r.rms_Nm, r.index))
    return DesignResult(
        problem,
        seed,
        ordered,
        best,
        reused=len(ordered) - len(todo),
        evaluations_run=sum(done[i].evaluations for i in todo),
    )
