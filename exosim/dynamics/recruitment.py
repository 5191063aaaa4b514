"""Static optimisation: muscle activations that make the needed generalized forces.

Per frame and per arm, with muscle tension ``T = F0·(FL(l)·FV(v)·a + FP(l))`` (MuJoCo's
muscle model: force–length, force–velocity and passive force), the problem is

    minimise   Σ aᵢᵖ  + w Σ xⱼ²           (p = 3: AnyBody's polynomial criterion, AMMR's
                                            default; p = 2: OpenSim's default)
    subject to A a + r x = τ − b           (the arm's independent coordinates)
               C a ≤ h                     (glenohumeral stability, `reaction.py`)
               0 ≤ a ≤ 1,

where A and b are the generalized forces of unit activation and of the passive
forces, x are reserve actuators of strength r = 1 N·m on every equation, penalised
with w = 1000 (chosen: a 1 N·m reserve costs as much as a thousand fully active
muscles under p = 2, so reserves carry only what the muscles cannot).

It is convex and separable, so its dual has few unknowns (one per equation and per
active stability facet) and the primal minimiser is closed-form per muscle:
``aᵢ = clip((sᵢ/p)^(1/(p−1)), 0, 1)`` with ``s = Aᵀλ − Cᵀν``. The dual is maximised
by Newton's method with a backtracking line search, warm-started from the previous
frame; the stability facets are handled by an active set (a violated facet joins as
an equality, a facet whose multiplier turns negative leaves). Where that Newton system
is singular or ill-conditioned (a held facet no interior muscle moves, every muscle of
a coordinate saturated, multipliers of ~1e4 where reserves and the cone fight) the
frame falls back to an interior-point method (`interior.py`), whose system is
positive definite whatever the muscles do. The equations always have a solution
(every coordinate has an unbounded reserve); the stability facets may not: at an
extreme state no activations in [0, 1] bring the glenohumeral force into the cone.
Then (and only when the normal path has failed: the interior point's facet
multipliers prove it, or it stopped short) the least uniform relaxation of the
facets' limits is found by a linear programme,

    t* = min t   subject to   C a ≤ h + t,   0 ≤ a ≤ 1,   t ≥ 0     (HiGHS),

and the frame is solved again with limits h + t* + δ, δ = 1e-6 max(1, |h|) + 1e-6 t*
[N] (a sliver of interior for the interior point; the facets' own tolerance). The
frame is then RELAXED and `FrameSolution.relaxation_N` holds t* + δ: the amount the
reported activations' glenohumeral force lies outside the glenoid cone, at most.

Statuses: CONVERGED (dual Newton), FALLBACK (interior point, to the same
tolerances), RELAXED (either, to the same tolerances, with the facets' limits raised
by `relaxation_N`), MAX_ITERATIONS (interior point stopped short of optimality, the
equations and facets holding), FAILED (no solution: activations and reserves NaN;
only on non-finite input or a solver's breakdown). The min/max criterion (minimise
the largest activation) is a linear programme, solved by HiGHS, and relaxed the same
way.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field

import numpy as np

from exosim.dynamics.criterion import Criterion
from exosim.dynamics.interior import solve_interior
from exosim.errors import SettingError

__all__ = [
    "Criterion",
    "FrameProblem",
    "FrameSolution",
    "RecruitmentSettings",
    "SolveStatus",
    "activation_slope",
    "least_relaxation",
    "primal_activations",
    "solve_frame",
]


class SolveStatus(enum.Enum):
    """How a frame's optimisation ended (see the module docstring)."""

    CONVERGED = "converged"
    FALLBACK = "fallback"
    RELAXED = "relaxed"
    MAX_ITERATIONS = "max_iterations"
    FAILED = "failed"


@dataclass(frozen=True)
class RecruitmentSettings:
    """Static optimisation settings.

    Attributes:
        criterion: the cost of activation.
        stability: keep the glenohumeral reaction inside the glenoid (`reaction.py`).
        passive_forces: the muscles' passive (parallel elastic) forces act on the joints
            and load the glenohumeral joint. Off by default, as in OpenSim's static
            optimisation, which "does not include contribution from muscles' parallel
            elastic element" (OpenSim documentation, How Static Optimization Works): the
            reference this model is checked against. MoBL-ARMS's passive curves then stay
            out of poses they were not made for (overhead with the elbow flexed its long
            triceps head stretches to 1.66 L0 and would pull 1.25 F0 passively).
        reserve_Nm: strength of the reserve actuator on each coordinate [N·m].
        reserve_weight: cost weight of a reserve's squared activation.
        tolerance_Nm: the equations hold to this [N·m].
        max_iterations: Newton iterations per active set.
    """

    criterion: Criterion = Criterion.POLY3
    stability: bool = True
    passive_forces: bool = False
    reserve_Nm: float = 1.0
    reserve_weight: float = 1e3
    tolerance_Nm: float = 1e-6
    max_iterations: int = 60

    def __post_init__(self) -> None:
        if not isinstance(self.criterion, Criterion):
            raise SettingError(
                f"criterion must be one of {', '.join(c.value for c in Criterion)}, "
                f"not {self.criterion!r}."
            )
        for name in ("reserve_Nm", "reserve_weight", "tolerance_Nm"):
            if not getattr(self, name) > 0:
                raise SettingError(f"{name} must be positive, not {getattr(self, name)}.")


@dataclass(frozen=True)
class FrameProblem:
    """One arm's static optimisation in one frame.

    Attributes:
        gain: (k, m) generalized force of each muscle's active force at full activation
            [N·m per unit activation].
        target: (k,) the generalized force needed less that of the muscles' passive
            forces [N·m].
        stability: (n_c, m) and (n_c,): the facets ``stability[0] @ a <= stability[1]``.
    """

    gain: np.ndarray
    target: np.ndarray
    stability: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class FrameSolution:
    """The solution of a `FrameProblem`.

    Attributes:
        activations: (m,) in [0, 1]; NaN when FAILED.
        reserves_Nm: (k,) reserve torques; NaN when FAILED.
        status: how the solve ended.
        iterations: Newton plus interior-point iterations (or HiGHS iterations).
        residual_Nm: largest error in the equations ``A a + r x − τ`` [N·m]; NaN
            when FAILED.
        dual: (k,) multipliers, to warm-start the next frame.
        active: facets that ended active.
        relaxation_N: how far the facets' limits were raised for the frame to have a
            solution (RELAXED, or MAX_ITERATIONS after relaxing) [N]; 0 otherwise.
    """

    activations: np.ndarray
    reserves_Nm: np.ndarray
    status: SolveStatus
    iterations: int
    residual_Nm: float
    dual: np.ndarray
    active: tuple[int, ...] = field(default=())
    relaxation_N: float = 0.0


def solve_frame(
    problem: FrameProblem,
    settings: RecruitmentSettings,
    *,
    warm_dual: np.ndarray | None = None,
    warm_active: tuple[int, ...] = (),
) -> FrameSolution:
    """Solve one frame; never raises for a frame, reports its status instead.

    The dual Newton method first; when it stalls (a singular or ill-conditioned
    system, its active set cycling, its iterations spent), the interior-point method
    of `interior.py` solves the frame instead (status FALLBACK). When that fails too
    and the stability facets cannot be met, the frame is solved with the facets'
    limits raised by the least uniform relaxation (status RELAXED, see the module
    docstring). A frame none of these finishes has NaN activations and reserves
    (status FAILED).
    """
    use_stability = settings.stability and problem.stability is not None
    given = (problem.gain, problem.target, *(problem.stability if use_stability else ()))
    if not all(np.isfinite(array).all() for array in given):
        return _failed(problem, 0)
    solution = _solve_unrelaxed(problem, settings, use_stability, warm_dual, warm_active)
    if solution.status is not SolveStatus.FAILED or not use_stability:
        return solution
    return _solve_relaxed(problem, settings, solution, warm_dual, warm_active)


def _solve_unrelaxed(
    problem: FrameProblem,
    settings: RecruitmentSettings,
    use_stability: bool,
    warm_dual: np.ndarray | None,
    warm_active: tuple[int, ...],
) -> FrameSolution:
    """The frame as given: dual Newton, then the interior point (or HiGHS)."""
    if settings.criterion is Criterion.MINMAX:
        return _solve_minmax(problem, settings)
    power = 3.0 if settings.criterion is Criterion.POLY3 else 2.0
    if warm_dual is not None and not np.isfinite(warm_dual).all():
        warm_dual = None
    try:
        solution, iterations = _solve_newton(
            problem, settings, power, use_stability, warm_dual, warm_active
        )
    except np.linalg.LinAlgError:
        solution, iterations = None, 0
    if solution is not None:
        return solution
    return _solve_fallback(problem, settings, power, use_stability, iterations)


def _solve_newton(
    problem: FrameProblem,
    settings: RecruitmentSettings,
    power: float,
    use_stability: bool,
    warm_dual: np.ndarray | None,
    warm_active: tuple[int, ...],
) -> tuple[FrameSolution | None, int]:
    """The dual Newton method with an active set; None when it did not finish."""
    facets, limits = problem.stability if use_stability else (np.zeros((0, 0)), np.zeros(0))
    active = [i for i in warm_active if i < len(limits)]
    dual = np.zeros(problem.target.size) if warm_dual is None else warm_dual
    total_iterations = 0
    seen: set[tuple[int, ...]] = set()
    for _ in range(2 * len(limits) + 4):
        if tuple(sorted(active)) in seen:  # the active set cycles
            return None, total_iterations
        seen.add(tuple(sorted(active)))
        solver = _DualNewton(problem, facets[active], limits[active], power, settings)
        start = np.concatenate([dual, np.zeros(len(active))])
        z, iterations, converged = solver.maximise(start)
        total_iterations += iterations
        if not converged:
            return None, total_iterations
        dual, multipliers = z[: problem.target.size], z[problem.target.size :]
        activations = solver.primal(z)
        if multipliers.size and multipliers.min() < -1e-9:
            active.pop(int(np.argmin(multipliers)))
            continue
        if use_stability:
            violation = facets @ activations - limits
            violation[active] = -np.inf
            worst = int(np.argmax(violation)) if violation.size else -1
            if worst >= 0 and violation[worst] > _facet_tolerance(limits):
                active.append(worst)
                continue
        reserves = settings.reserve_Nm * solver.reserve(dual)
        residual = problem.gain @ activations + reserves - problem.target
        solution = FrameSolution(
            activations=activations,
            reserves_Nm=reserves,
            status=SolveStatus.CONVERGED,
            iterations=total_iterations,
            residual_Nm=float(np.abs(residual).max()),
            dual=dual,
            active=tuple(active),
        )
        return solution, total_iterations
    return None, total_iterations


def _solve_fallback(
    problem: FrameProblem,
    settings: RecruitmentSettings,
    power: float,
    use_stability: bool,
    newton_iterations: int,
) -> FrameSolution:
    """The frame by the interior-point method (`interior.py`)."""
    m = problem.gain.shape[1]
    facets, limits = problem.stability if use_stability else (np.zeros((0, m)), np.zeros(0))
    result = solve_interior(
        problem.gain,
        problem.target,
        facets,
        limits,
        power=power,
        reserve_curvature=settings.reserve_Nm**2 / (2.0 * settings.reserve_weight),
        tolerance=settings.tolerance_Nm,
    )
    iterations = newton_iterations + result.iterations
    if not np.isfinite(result.activations).all():
        return _failed(problem, iterations)
    reserves = settings.reserve_Nm**2 * result.dual / (2.0 * settings.reserve_weight)
    residual = problem.gain @ result.activations + reserves - problem.target
    tolerance = settings.tolerance_Nm * max(1.0, float(np.abs(problem.target).max()))
    violation = (facets @ result.activations - limits).max(initial=0.0)
    if result.converged:
        status = SolveStatus.FALLBACK
    elif (
        not result.infeasible
        and np.abs(residual).max() <= tolerance
        and violation <= _facet_tolerance(limits)
    ):  # feasible, not proven optimal
        status = SolveStatus.MAX_ITERATIONS
    else:
        return _failed(problem, iterations)
    # Facets the solution holds, to warm-start the next frame's active set.
    multipliers = result.facet_multipliers
    held = multipliers > 1e-9 * max(1.0, float(multipliers.max(initial=0.0)))
    return FrameSolution(
        activations=result.activations,
        reserves_Nm=reserves,
        status=status,
        iterations=iterations,
        residual_Nm=float(np.abs(residual).max()),
        dual=result.dual,
        active=tuple(int(i) for i in np.flatnonzero(held)),
    )


def _facet_tolerance(limits: np.ndarray) -> float:
    """How far the facets may be exceeded [N]: 1e-6 of their largest limit, at least
    1e-6 N (the active set's test)."""
    return 1e-6 * max(1.0, float(np.abs(limits).max(initial=0.0)))


def least_relaxation(facets: np.ndarray, limits: np.ndarray) -> tuple[float, int]:
    """The least t ≥ 0 for which some a in [0, 1] satisfies ``facets @ a <= limits +
    t`` [N], by HiGHS, and HiGHS's iterations (always feasible: a = 0, t = max(0, −h))."""
    from scipy.optimize import linprog  # SciPy for the linear programmes only

    n_c, m = facets.shape
    result = linprog(
        np.concatenate([np.zeros(m), [1.0]]),
        A_ub=np.hstack([facets, -np.ones((n_c, 1))]),
        b_ub=limits,
        bounds=[(0.0, 1.0)] * m + [(0.0, None)],
        method="highs",
    )
    if result.status != 0:
        return float("nan"), int(result.nit)
    return float(result.x[m]), int(result.nit)


def _solve_relaxed(
    problem: FrameProblem,
    settings: RecruitmentSettings,
    failed: FrameSolution,
    warm_dual: np.ndarray | None,
    warm_active: tuple[int, ...],
) -> FrameSolution:
    """A frame whose normal path failed: when its facets cannot be met, solved with
    their limits raised by the least uniform relaxation and a margin (RELAXED)."""
    facets, limits = problem.stability
    relaxation, lp_iterations = least_relaxation(facets, limits)
    iterations = failed.iterations + lp_iterations
    tolerance = _facet_tolerance(limits)
    if not relaxation > tolerance:  # the facets can be met: the failure is another
        return dataclasses.replace(failed, iterations=iterations)
    relaxation += tolerance + 1e-6 * relaxation
    relaxed = FrameProblem(problem.gain, problem.target, (facets, limits + relaxation))
    solution = _solve_unrelaxed(relaxed, settings, True, warm_dual, warm_active)
    iterations += solution.iterations
    if solution.status is SolveStatus.FAILED:
        return dataclasses.replace(solution, iterations=iterations)
    status = SolveStatus.MAX_ITERATIONS
    if solution.status in (SolveStatus.CONVERGED, SolveStatus.FALLBACK):
        status = SolveStatus.RELAXED
    return dataclasses.replace(
        solution, status=status, iterations=iterations, relaxation_N=relaxation
    )


def _failed(problem: FrameProblem, iterations: int) -> FrameSolution:
    """A frame without a solution: NaN activations and reserves."""
    k, m = problem.gain.shape
    return FrameSolution(
        activations=np.full(m, np.nan),
        reserves_Nm=np.full(k, np.nan),
        status=SolveStatus.FAILED,
        iterations=iterations,
        residual_Nm=float("nan"),
        dual=np.zeros(k),
    )


def primal_activations(s: np.ndarray, power: float) -> np.ndarray:
    """The activations minimising ``aᵖ − s a`` over [0, 1], muscle by muscle: the
    Lagrangian's minimiser at ``s = Aᵀλ − Cᵀν`` (any shape)."""
    if power == 2.0:
        return np.clip(0.5 * s, 0.0, 1.0)
    return np.minimum(np.sqrt(np.maximum(s, 0.0) / 3.0), 1.0)


def activation_slope(a: np.ndarray, power: float) -> np.ndarray:
    """da/ds of `primal_activations` at activations `a`: 0 where a bound holds."""
    interior = (a > 0.0) & (a < 1.0)
    if power == 2.0:
        return np.where(interior, 0.5, 0.0)
    # a = sqrt(s / 3): da/ds = 1 / (6 a), capped where a is near 0
    return np.where(interior, 1.0 / (6.0 * np.maximum(a, 1e-4)), 0.0)


class _DualNewton:
    """The dual of the poly-p problem with some stability facets held as equalities."""

    def __init__(
        self,
        problem: FrameProblem,
        facets: np.ndarray,
        limits: np.ndarray,
        power: float,
        settings: RecruitmentSettings,
    ) -> None:
        self.rows = np.vstack([problem.gain, -facets]) if facets.size else problem.gain
        self.rhs = np.concatenate([problem.target, -limits])
        self.k = problem.target.size
        self.power = power
        self.settings = settings
        # Reserves: x = r λ / (2 w), contributing r² / (2 w) to the dual curvature.
        self.reserve_curvature = settings.reserve_Nm**2 / (2.0 * settings.reserve_weight)

    def primal(self, z: np.ndarray) -> np.ndarray:
        """(m,) the activations minimising the Lagrangian at multipliers `z`."""
        return self._activations(self.rows.T @ z)

    def _activations(self, s: np.ndarray) -> np.ndarray:
        return primal_activations(s, self.power)

    def reserve(self, dual: np.ndarray) -> np.ndarray:
        """(k,) reserve activations at the equations' multipliers."""
        return self.settings.reserve_Nm * dual / (2.0 * self.settings.reserve_weight)

    def _evaluate(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The dual's value, the equations' residual (its gradient) and the primal."""
        a = self._activations(self.rows.T @ z)
        x = self.reserve(z[: self.k])
        gradient = self.rhs - self.rows @ a
        gradient[: self.k] -= self.settings.reserve_Nm * x
        cost = a @ a if self.power == 2.0 else a @ (a * a)
        value = float(cost + self.settings.reserve_weight * (x @ x) + z @ gradient)
        return value, gradient, a

    def curvature(self, z: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Negative Hessian of the dual at `z` (positive definite); `a` its primal."""
        hessian = (self.rows * activation_slope(a, self.power)) @ self.rows.T
        hessian[np.diag_indices(self.k)] += self.reserve_curvature
        hessian[np.diag_indices_from(hessian)] += 1e-12
        return hessian

    def maximise(self, z: np.ndarray) -> tuple[np.ndarray, int, bool]:
        # Each block to its own scale: the equations [N·m] to the target's, the held
        # facets [N] to their limits' (a common scale let the facets' hundreds of N
        # loosen the equations a hundredfold).
        k, base = self.k, self.settings.tolerance_Nm
        tolerance = np.empty(self.rhs.size)
        tolerance[:k] = base * max(1.0, float(np.abs(self.rhs[:k]).max(initial=0.0)))
        tolerance[k:] = base * max(1.0, float(np.abs(self.rhs[k:]).max(initial=0.0)))
        value, g, a = self._evaluate(z)
        for iteration in range(1, self.settings.max_iterations + 1):
            if (np.abs(g) < tolerance).all():
                return z, iteration - 1, True
            step = np.linalg.solve(self.curvature(z, a), g)
            t, slope = 1.0, float(g @ step)
            while True:  # Armijo backtracking on the concave dual
                candidate = z + t * step
                candidate_value, candidate_g, candidate_a = self._evaluate(candidate)
                if candidate_value >= value + 1e-4 * t * slope:
                    break
                t *= 0.5
                if t < 1e-10:  # no ascent along the step: the system is singular
                    return z, iteration, False
            z, value, g, a = candidate, candidate_value, candidate_g, candidate_a
        return z, self.settings.max_iterations, bool((np.abs(g) < tolerance).all())


def _solve_minmax(problem: FrameProblem, settings: RecruitmentSettings) -> FrameSolution:
    """min t + w Σ|x| subject to the equations, a ≤ t, stability; a linear programme."""
    from scipy.optimize import linprog

    k, m = problem.gain.shape
    r = settings.reserve_Nm
    # variables: a (m), t (1), x+ (k), x- (k)
    cost = np.concatenate([np.zeros(m), [1.0], np.full(2 * k, settings.reserve_weight)])
    equality = np.hstack([problem.gain, np.zeros((k, 1)), r * np.eye(k), -r * np.eye(k)])
    upper = [np.hstack([np.eye(m), -np.ones((m, 1)), np.zeros((m, 2 * k))])]
    bound = [np.zeros(m)]
    if settings.stability and problem.stability is not None:
        facets, limits = problem.stability
        upper.append(np.hstack([facets, np.zeros((facets.shape[0], 1 + 2 * k))]))
        bound.append(limits)
    bounds = [(0.0, 1.0)] * m + [(0.0, None)] + [(0.0, None)] * (2 * k)
    result = linprog(
        cost,
        A_ub=np.vstack(upper),
        b_ub=np.concatenate(bound),
        A_eq=equality,
        b_eq=problem.target,
        bounds=bounds,
        method="highs",
    )
    if result.status != 0:
        return _failed(problem, int(result.nit))
    a = np.clip(result.x[:m], 0.0, 1.0)  # HiGHS keeps bounds only to its tolerance
    reserves = r * (result.x[m + 1 : m + 1 + k] - result.x[m + 1 + k :])
    residual = problem.gain @ a + reserves - problem.target
    return FrameSolution(
        activations=a,
        reserves_Nm=reserves,
        status=SolveStatus.CONVERGED,
        iterations=int(result.nit),
        residual_Nm=float(np.abs(residual).max()),
        dual=np.zeros(k),
    )
