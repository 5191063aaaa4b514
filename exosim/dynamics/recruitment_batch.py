"""Static optimisation of many frames at once: `recruitment.py`'s dual Newton method
run on a stack of problems with array operations over the stack.

The problems share their shapes (k equations, m muscles, n_c stability facets) and
differ in gains, targets and facets. Each keeps its own active set of facets, held as
a mask; a round of the active-set method solves every open problem's dual by Newton's
method at once, the held facets gathered into the first rows of a system padded to
the round's largest set (a padded row is zero, its multiplier stays 0). Problems that
converge drop out of the iterations; those whose Newton system is singular, whose line
search stalls, whose iterations run out or whose active set cycles are not finished
here: `solve_frames_from` hands them to `solve_frame` from the same warm start, so
their FALLBACK, RELAXED and FAILED outcomes are those of the frame-by-frame path. The
tolerances and the active set's tests are `solve_frame`'s; the problems are strictly
convex, so a frame finished here has `solve_frame`'s optimum to those tolerances.

Each problem starts from a warm start of its own, so its solution is the same whichever
problems it is solved with. From a start other than the frame-by-frame path's, a frame
at the edge of what the dual Newton method can finish may converge where `solve_frame`
would fall back to the interior point (FALLBACK), or the reverse; both at the same
optimum.

The min/max criterion is a linear programme (HiGHS, one frame at a time): its frames
go to `solve_frame` one by one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from exosim.dynamics.dual_batch import StackedDual, maximise_stack
from exosim.dynamics.recruitment import (
    Criterion,
    FrameProblem,
    RecruitmentSettings,
    SolveStatus,
    solve_frame,
)

__all__ = [
    "FrameRun",
    "NewtonBatch",
    "RunSolution",
    "solve_frames_from",
    "solve_newton_batch",
]


@dataclass(frozen=True)
class FrameRun:
    """One arm's problems over a run of c consecutive frames.

    Attributes:
        gain: (c, k, m) [N·m per unit activation]; target: (c, k) [N·m];
        facets: (c, n_c, m) [N per unit activation]; limits: (c, n_c) [N]: the facets
        ``facets @ a <= limits`` (`FrameProblem`'s fields, stacked).
    """

    gain: np.ndarray
    target: np.ndarray
    facets: np.ndarray
    limits: np.ndarray

    @classmethod
    def from_problems(cls, problems: Sequence[FrameProblem]) -> FrameRun:
        """The run of `problems` (each with its stability facets)."""
        return cls(
            gain=np.array([p.gain for p in problems]),
            target=np.array([p.target for p in problems]),
            facets=np.array([p.stability[0] for p in problems]),
            limits=np.array([p.stability[1] for p in problems]),
        )

    def problem(self, f: int) -> FrameProblem:
        """Frame `f` alone, on fresh copies (BLAS's results depend on alignment)."""
        stability = (self.facets[f].copy(), self.limits[f].copy())
        return FrameProblem(self.gain[f].copy(), self.target[f].copy(), stability)


@dataclass(frozen=True)
class RunSolution:
    """The solutions of a `FrameRun`, as `FrameSolution`'s fields stacked over frames.

    Attributes:
        activations: (c, m); reserves_Nm: (c, k); status: (c,) `SolveStatus` values;
        iterations: (c,); residual_Nm: (c,); relaxation_N: (c,).
        dual: (c, k) each frame's multipliers of the equations (NaN when FAILED).
        active: (c, n_c) the facets each frame held at its optimum (none with the
            stability off).
    """

    activations: np.ndarray
    reserves_Nm: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    residual_Nm: np.ndarray
    relaxation_N: np.ndarray
    dual: np.ndarray
    active: np.ndarray


@dataclass(frozen=True)
class NewtonBatch:
    """The dual Newton method's outcome on a stack of P problems.

    Attributes:
        finished: (P,) converged with a final active set; the other rows are NaN.
        activations: (P, m); reserves_Nm: (P, k); dual: (P, k) multipliers of the
            equations; active: (P, n_c) facets held at the end; iterations: (P,)
            Newton iterations; residual_Nm: (P,) largest equation error [N·m].
    """

    finished: np.ndarray
    activations: np.ndarray
    reserves_Nm: np.ndarray
    dual: np.ndarray
    active: np.ndarray
    iterations: np.ndarray
    residual_Nm: np.ndarray


def solve_frames_from(
    run: FrameRun,
    settings: RecruitmentSettings,
    *,
    warm_dual: np.ndarray,
    warm_active: np.ndarray,
) -> RunSolution:
    """Solve a run's frames in one batch, each from a warm start of its own (the frames
    `solve_frame` finishes too), so a frame's solution is the same whichever frames it
    is solved with.

    Args:
        warm_dual: (c, k) each frame's starting multipliers (zeros where not finite).
        warm_active: (c, n_c) the facets each frame holds first.
    """
    n_c = run.limits.shape[1] if settings.stability else 0
    starts = (np.where(np.isfinite(warm_dual), warm_dual, 0.0), warm_active[:, :n_c])
    if settings.criterion is Criterion.MINMAX:
        return _frame_by_frame(run, settings, starts)
    batch = solve_newton_batch(
        run.gain,
        run.target,
        run.facets[:, :n_c],
        run.limits[:, :n_c],
        settings,
        warm_dual=starts[0],
        warm_active=starts[1].copy(),
    )
    return _complete(run, settings, batch, starts)


def _complete(
    run: FrameRun,
    settings: RecruitmentSettings,
    batch: NewtonBatch,
    starts: tuple[np.ndarray, np.ndarray],
) -> RunSolution:
    """One run's results: the batch's, and `solve_frame`'s for the frames it left, each
    from its own start (`starts`' multipliers and held facets at that frame)."""
    c = run.gain.shape[0]
    n_c = run.limits.shape[1] if settings.stability else 0
    activations = batch.activations.copy()
    reserves = batch.reserves_Nm.copy()
    status = np.full(c, SolveStatus.CONVERGED, dtype=object)
    iterations = batch.iterations.copy()
    residual = batch.residual_Nm.copy()
    relaxation = np.zeros(c)
    dual = batch.dual.copy()
    active = np.zeros((c, n_c), dtype=bool)
    active[:, : batch.active.shape[1]] = batch.active
    for f in np.flatnonzero(~batch.finished):
        held = tuple(int(i) for i in np.flatnonzero(starts[1][f]))
        solution = solve_frame(run.problem(f), settings, warm_dual=starts[0][f], warm_active=held)
        activations[f], reserves[f], status[f] = (
            solution.activations,
            solution.reserves_Nm,
            solution.status,
        )
        iterations[f] += solution.iterations
        residual[f], relaxation[f] = solution.residual_Nm, solution.relaxation_N
        dual[f] = solution.dual if solution.status is not SolveStatus.FAILED else np.nan
        active[f] = False
        active[f, [i for i in solution.active if i < n_c]] = True
    return RunSolution(
        activations, reserves, status, iterations, residual, relaxation, dual, active
    )


def _frame_by_frame(
    run: FrameRun, settings: RecruitmentSettings, starts: tuple[np.ndarray, np.ndarray]
) -> RunSolution:
    """A run solved by `solve_frame` alone, each frame from `starts[f]`."""
    c, k, m = run.gain.shape
    nothing = NewtonBatch(
        finished=np.zeros(c, dtype=bool),
        activations=np.full((c, m), np.nan),
        reserves_Nm=np.full((c, k), np.nan),
        dual=np.zeros((c, k)),
        active=np.zeros((c, 0), dtype=bool),
        iterations=np.zeros(c, dtype=int),
        residual_Nm=np.full(c, np.nan),
    )
    return _complete(run, settings, nothing, starts)


def solve_newton_batch(
    gain: np.ndarray,
    target: np.ndarray,
    facets: np.ndarray,
    limits: np.ndarray,
    settings: RecruitmentSettings,
    *,
    warm_dual: np.ndarray,
    warm_active: np.ndarray,
) -> NewtonBatch:
    """`solve_frame`'s dual Newton method with its active set on P problems at once.

    Args:
        gain: (P, k, m); target: (P, k); facets: (P, n_c, m); limits: (P, n_c) (n_c
            may be 0: no stability).
        settings: poly2 or poly3 (the power of the criterion).
        warm_dual: (P, k) starting multipliers; warm_active: (P, n_c) facets held first.
    """
    P, k, m = gain.shape
    n_c = limits.shape[1]
    power = 3.0 if settings.criterion is Criterion.POLY3 else 2.0
    finite = [np.isfinite(a).reshape(P, -1).all(axis=1) for a in (gain, target, facets, limits)]
    open_ = np.logical_and.reduce(finite)
    dual, active = warm_dual.copy(), warm_active.copy()
    finished = np.zeros(P, dtype=bool)
    activations, reserves = np.full((P, m), np.nan), np.full((P, k), np.nan)
    iterations = np.zeros(P, dtype=int)
    facet_tolerance = 1e-6 * np.maximum(1.0, np.abs(limits).max(axis=1, initial=0.0))
    history: list[np.ndarray] = []
    for _ in range(2 * n_c + 4):
        live = np.flatnonzero(open_)
        cycled = np.zeros(live.size, dtype=bool)
        for past in history:
            cycled |= (past[live] == active[live]).all(axis=1)
        open_[live[cycled]] = False
        live = live[~cycled]
        if not live.size:
            break
        history.append(active.copy())
        held = active[live]
        count = held.sum(axis=1)
        order = np.argsort(~held, axis=1, kind="stable")[:, : count.max(initial=0)]
        padded = np.arange(order.shape[1]) >= count[:, None]  # (L, A) rows beyond the set
        held_facets = facets[live[:, None], order]  # (L, A, m)
        held_limits = limits[live[:, None], order]
        held_facets[padded], held_limits[padded] = 0.0, 0.0
        system = StackedDual(
            rows=np.concatenate([gain[live], -held_facets], axis=1),
            rhs=np.concatenate([target[live], -held_limits], axis=1),
            padding=np.concatenate([np.zeros((live.size, k)), padded], axis=1),
            k=k,
            power=power,
            settings=settings,
        )
        start = np.concatenate([dual[live], np.zeros(order.shape)], axis=1)
        z, spent, converged = maximise_stack(system, start)
        iterations[live] += spent
        open_[live[~converged]] = False
        live, z, order, padded = live[converged], z[converged], order[converged], padded[converged]
        dual[live] = z[:, :k]
        a = system.subset(converged).primal(z)
        multipliers = np.where(padded, np.inf, z[:, k:])
        leaving = multipliers.min(axis=1, initial=np.inf) < -1e-9
        if leaving.any():
            worst = order[leaving, np.argmin(multipliers[leaving], axis=1)]
            active[live[leaving], worst] = False
        live, a = live[~leaving], a[~leaving]
        violation = (facets[live] @ a[:, :, None])[:, :, 0] - limits[live]
        violation[active[live]] = -np.inf
        worst = np.argmax(violation, axis=1) if n_c else np.zeros(live.size, dtype=int)
        joining = np.zeros(live.size, dtype=bool)
        if n_c:
            joining = violation[np.arange(live.size), worst] > facet_tolerance[live]
            active[live[joining], worst[joining]] = True
        done = live[~joining]
        activations[done] = a[~joining]
        reserves[done] = settings.reserve_Nm**2 * dual[done] / (2.0 * settings.reserve_weight)
        finished[done], open_[done] = True, False
    torques = (gain @ np.nan_to_num(activations)[:, :, None])[:, :, 0]
    residual = np.abs(torques + reserves - target).max(axis=1)
    return NewtonBatch(finished, activations, reserves, dual, active, iterations, residual)
