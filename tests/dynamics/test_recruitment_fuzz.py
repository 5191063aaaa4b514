"""Static optimisation on random frames of the whole model: every frame solved, checked.

600 poses drawn over every independent hinge's whole range (both arms, the lumbar
joint), with random velocities, accelerations and support torques, give 1200 arm
problems, each solved by every criterion with and without the stability constraint.
Every frame must end CONVERGED, FALLBACK or RELAXED, solved frame by frame
(`solve_frame`) or all at once (`solve_frames_from`, poly2 and poly3), and hold its
equations, bounds and facets to the solver's tolerances (a RELAXED frame its facets'
limits raised by its relaxation); a sample, and every RELAXED frame, is solved again by Clarabel
(through cvxpy), an independent conic solver, and the optima must agree. A frame may
be RELAXED only where Clarabel confirms that no activations meet the unrelaxed facets,
and by the least relaxation Clarabel finds.

This found two faults, fixed: the dual Newton method took its tolerance from the
facets' limits (hundreds of N) as well as the equations' target, so "converged"
frames missed the equations by up to 46 times their tolerance; and the interior
point stalled (MAX_ITERATIONS, cost up to 0.5 % above the optimum) where reserves
and facets fight with multipliers of ~1e4, or stopped on a numerically indefinite
system near a Σa³ solution. After the paths were refitted it found two more: a frame
whose facets no activations can meet (n = 1160: the glenohumeral force cannot be
brought into the cone, 24.2 N short, at 40 rad/s²; the interior point's multipliers
overflowed and the frame FAILED, now RELAXED), and a frame asking 2213 N·m of a
coordinate whose muscles give 56 (n = 575: the interior point needed 81 iterations
from its start at zero multipliers, now 16 from the reserves' share). After the paths'
shortest-path refit, a frame (n = 449) came out 4.5e-6 below Clarabel's cost, within
its equations' tolerance (1.5e-5 of 3.1e-5 N·m): Clarabel is now given the torques
the solution gives. After PECM3's refit, a frame (n = 849) came out 2.7e-6 below it,
5.5e-5 N past a facet's limit, within the facets' tolerance (2.4e-4 N): Clarabel is now
given, for each facet, the larger of its limit and the solution's value (then they
agree to 2e-10).
"""

from types import SimpleNamespace

import cvxpy as cp
import mujoco
import numpy as np
import pytest

from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import (
    Criterion,
    FrameProblem,
    RecruitmentSettings,
    SolveStatus,
    solve_frame,
)
from exosim.dynamics.recruitment_batch import FrameRun, solve_frames_from

N_POSES = 600
CHECKED_BY_CLARABEL = 25  # problems per setting
SPEED_RAD_S = 4.0  # velocities uniform in ±4 rad/s on every independent hinge
ACCELERATION_RAD_S2 = 40.0
SUPPORT_NM = 10.0  # support torque uniform in ±10 N·m about each shoulder's elevation


@pytest.fixture(scope="module")
def random_problems(human) -> list[FrameProblem]:
    """Both arms' problems at `N_POSES` random states (seeded)."""
    model = human.model
    rng = np.random.default_rng(20240613)
    independent = list(human.coupling.independent_dofs)
    hinges = [
        d for d in independent if model.jnt_type[model.dof_jntid[d]] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    qpos = np.tile(model.qpos0, (N_POSES, 1))
    for dof in hinges:
        joint = model.dof_jntid[dof]
        low, high = model.jnt_range[joint] if model.jnt_limited[joint] else (-np.pi, np.pi)
        qpos[:, model.jnt_qposadr[joint]] = rng.uniform(low, high, N_POSES)
    qpos = human.coupling.apply(qpos)
    columns = [independent.index(d) for d in hinges]
    speed = np.zeros((N_POSES, len(independent)))
    acceleration = np.zeros((N_POSES, len(independent)))
    speed[:, columns] = rng.uniform(-SPEED_RAD_S, SPEED_RAD_S, (N_POSES, len(columns)))
    acceleration[:, columns] = rng.uniform(
        -ACCELERATION_RAD_S2, ACCELERATION_RAD_S2, (N_POSES, len(columns))
    )
    jacobians = np.array([human.coupling.jacobian(q) for q in qpos])  # (n, nv, n_ind)
    qvel = np.einsum("nij,nj->ni", jacobians, speed)
    qacc = np.einsum("nij,nj->ni", jacobians, acceleration)
    model_id = dynamics_model(human)
    needed = inverse_dynamics(human, qpos, qvel, qacc, model=model_id)
    builder = FrameBuilder(human, model_id)
    support = rng.uniform(-SUPPORT_NM, SUPPORT_NM, (N_POSES, len(builder.arms)))
    problems = []
    for frame in range(N_POSES):
        asked = needed[frame].copy()
        for i, arm in enumerate(builder.arms):
            asked[arm.elevation_row] -= support[frame, i]
        state = (qpos[frame], qvel[frame], qacc[frame])
        problems += [arm.problem for arm in builder.arm_frames(state, asked, frame)]
    return problems


def _clarabel_relaxation(problem: FrameProblem) -> float:
    """The least t ≥ 0 with some a in [0, 1] meeting ``C a ≤ h + t``, by Clarabel."""
    facets, limits = problem.stability
    a, t = cp.Variable(facets.shape[1]), cp.Variable()
    constraints = [facets @ a <= limits + t, a >= 0, a <= 1, t >= 0]
    optimum = cp.Problem(cp.Minimize(t), constraints)
    optimum.solve(solver=cp.CLARABEL)
    return float(optimum.value)


def _clarabel_cost(
    problem: FrameProblem, settings: RecruitmentSettings, target: np.ndarray, limits: np.ndarray
) -> float:
    """The optimum's cost by Clarabel, for the criterion's objective, the equations'
    right-hand side `target` and the facets' limits `limits`."""
    k, m = problem.gain.shape
    a, x = cp.Variable(m), cp.Variable(k)
    constraints = [problem.gain @ a + settings.reserve_Nm * x == target, a >= 0, a <= 1]
    if settings.stability:
        constraints.append(problem.stability[0] @ a <= limits)
    if settings.criterion is Criterion.MINMAX:
        cost = cp.max(a) + settings.reserve_weight * cp.norm1(x)
    else:
        power = 3 if settings.criterion is Criterion.POLY3 else 2
        cost = cp.sum(cp.power(a, power)) + settings.reserve_weight * cp.sum_squares(x)
    optimum = cp.Problem(cp.Minimize(cost), constraints)
    optimum.solve(solver=cp.CLARABEL)
    return float(optimum.value)


def _cost(solution, settings: RecruitmentSettings) -> float:
    x = solution.reserves_Nm / settings.reserve_Nm
    if settings.criterion is Criterion.MINMAX:
        return float(solution.activations.max() + settings.reserve_weight * np.abs(x).sum())
    power = 3 if settings.criterion is Criterion.POLY3 else 2
    return float(np.sum(solution.activations**power) + settings.reserve_weight * x @ x)


def _solutions(problems: list[FrameProblem], settings: RecruitmentSettings, path: str) -> list:
    """Each problem's solution: by `solve_frame` alone, or all in one batch
    (`solve_frames_from`, which hands the frames it cannot finish to `solve_frame`),
    each from zero multipliers."""
    if path == "frame":
        return [solve_frame(problem, settings) for problem in problems]
    run = FrameRun.from_problems(problems)
    solved = solve_frames_from(
        run,
        settings,
        warm_dual=np.zeros(run.target.shape),
        warm_active=np.zeros(run.limits.shape, dtype=bool),
    )
    fields = ("activations", "reserves_Nm", "status", "residual_Nm", "relaxation_N")
    return [
        SimpleNamespace(**{name: getattr(solved, name)[f] for name in fields})
        for f in range(len(problems))
    ]


SETTINGS = [
    (criterion, stability, path)
    for criterion in Criterion
    for stability in (True, False)
    for path in ("frame", "batch")
    if path == "frame" or criterion is not Criterion.MINMAX  # min/max: frame by frame
]


@pytest.mark.parametrize(
    ("criterion", "stability", "path"),
    SETTINGS,
    ids=[f"{c.value}-{'stability' if s else 'no_stability'}-{p}" for c, s, p in SETTINGS],
)
def test_every_random_frame_is_solved_and_holds_its_equations(
    random_problems, criterion, stability, path
):
    settings = RecruitmentSettings(criterion=criterion, stability=stability)
    assert len(random_problems) == 2 * N_POSES
    checked = set(np.linspace(0, len(random_problems) - 1, CHECKED_BY_CLARABEL, dtype=int))
    reserves_used = 0
    relaxed = []
    solutions = _solutions(random_problems, settings, path)
    for n, (problem, solution) in enumerate(zip(random_problems, solutions, strict=True)):
        assert isinstance(solution.status, SolveStatus)
        solved = (SolveStatus.CONVERGED, SolveStatus.FALLBACK, SolveStatus.RELAXED)
        assert solution.status in solved, n
        assert (solution.relaxation_N > 0.0) == (solution.status is SolveStatus.RELAXED), n
        a = solution.activations
        assert ((a >= 0.0) & (a <= 1.0)).all(), n
        equations = problem.gain @ a + solution.reserves_Nm - problem.target
        tolerance = settings.tolerance_Nm * max(1.0, float(np.abs(problem.target).max()))
        assert np.abs(equations).max() <= tolerance, n
        assert solution.residual_Nm == pytest.approx(np.abs(equations).max(), rel=1e-6, abs=1e-12)
        if stability:
            facets, limits = problem.stability
            limits = limits + solution.relaxation_N
            assert (facets @ a - limits).max() <= 1e-6 * max(1.0, np.abs(limits).max()), n
        if solution.status is SolveStatus.RELAXED:
            relaxed.append(n)
            # The unrelaxed facets cannot be met, and the relaxation is the least one
            # (plus its margin: 1e-6 of the limits and of itself, see recruitment.py).
            least = _clarabel_relaxation(problem)
            facet_tolerance = 1e-6 * max(1.0, np.abs(problem.stability[1]).max())
            assert least > facet_tolerance, n
            margin = facet_tolerance + 1e-6 * least
            assert solution.relaxation_N == pytest.approx(least + margin, abs=1e-6), n
        reserves_used += np.abs(solution.reserves_Nm).max() > 0.1
        if n in checked or solution.status is SolveStatus.RELAXED:
            # The optimum for the torques the solution gives, which meet the target
            # within the tolerance above, and for the facets' values it has where they
            # pass their limits within theirs: on a row whose muscles are weak, a
            # residual inside it moves the cost by more than the 1e-6 compared here.
            given = problem.target + equations
            limits = problem.stability[1] + solution.relaxation_N
            if stability:
                limits = np.maximum(limits, problem.stability[0] @ a)
            optimum = _clarabel_cost(problem, settings, given, limits)
            # Clarabel stops at a duality gap of 1e-8 (absolute and relative defaults).
            assert _cost(solution, settings) == pytest.approx(optimum, rel=1e-6, abs=1e-8), n
    # The draws reach the muscles' limits: many frames lean on the reserves.
    assert reserves_used > 0.1 * len(random_problems)
    # The draws reach the cone's limits too, rarely beyond them (n = 1160 only).
    assert len(relaxed) <= 0.01 * len(random_problems) and (stability or not relaxed)
