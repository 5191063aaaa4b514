"""The batched static optimisation (`recruitment_batch.py`, `dual_batch.py`) against
`solve_frame` frame by frame, closed forms and the frame-by-frame Newton iteration."""

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.dual_batch import StackedDual, maximise_stack
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import (
    Criterion,
    FrameProblem,
    RecruitmentSettings,
    SolveStatus,
    _DualNewton,
    solve_frame,
)
from exosim.dynamics.recruitment_batch import FrameRun, solve_frames_from, solve_newton_batch
from exosim.dynamics.segment_steps import SegmentSteps, SteppedSolver
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import read_mot

TRUTH = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing_truth.mot"
FRAMES = slice(300, 1100, 2)  # 400 frames: arms rising, screwing overhead, lowering
WIDTH = 64  # segments in step, as the pipeline has them
SOLVED = {SolveStatus.CONVERGED, SolveStatus.FALLBACK}


@pytest.fixture(scope="module")
def trial_problems(human) -> list[list[FrameProblem]]:
    """Both arms' problems (one list per arm) over part of the bundled trial."""
    kinematics = kinematics_from_angles(human, read_mot(TRUTH))
    qpos, qvel, qacc = (a[FRAMES] for a in (kinematics.qpos, kinematics.qvel, kinematics.qacc))
    model = dynamics_model(human)
    needed = inverse_dynamics(human, qpos, qvel, qacc, model=model)
    builder = FrameBuilder(human, model)
    arms: list[list[FrameProblem]] = [[], []]
    for frame in range(qpos.shape[0]):
        state = (qpos[frame], qvel[frame], qacc[frame])
        for i, arm_frame in enumerate(builder.arm_frames(state, needed[frame], frame)):
            arms[i].append(arm_frame.problem)
    return arms


@pytest.mark.parametrize("criterion", [Criterion.POLY3, Criterion.POLY2], ids=lambda c: c.value)
def test_the_trial_in_step_equals_solve_frame_frame_by_frame(trial_problems, criterion):
    settings = RecruitmentSettings(criterion=criterion)
    n = len(trial_problems[0])
    reference = []
    for problems in trial_problems:  # the frame-by-frame path, each frame warm from the last
        warm, solutions = (None, ()), []
        for problem in problems:
            solutions.append(solve_frame(problem, settings, warm_dual=warm[0], warm_active=warm[1]))
            warm = (solutions[-1].dual, solutions[-1].active)
        reference.append(solutions)
    segments = SegmentSteps.of(n, WIDTH)
    first = trial_problems[0][0]
    solver = SteppedSolver(segments, 2, first.target.size, first.stability[1].size)
    for step in range(segments.length):  # both arms in one batch, as the pipeline does
        live, frames = segments.step(step)
        runs = [
            FrameRun.from_problems([problems[f] for f in frames]) for problems in trial_problems
        ]
        for arm, solution in enumerate(solver.solve(live, runs, settings)):
            expected = [reference[arm][f] for f in frames]
            # A frame at the edge of what the dual Newton method finishes may converge
            # from its own start where the reference, from its predecessor's solution,
            # falls back to the interior point, or the reverse (the module's docstring);
            # both solve it, to the same optimum. No other status differs.
            statuses = [(a, b.status) for a, b in zip(solution.status, expected, strict=True)]
            assert all(a == b or {a, b} <= SOLVED for a, b in statuses), statuses
            same = np.array([a == b for a, b in statuses])
            # Both meet the equations to 1e-6 of their target (tens of N·m), which pins
            # the activations to about 1e-5; the interior point leaves an unneeded
            # muscle at ~1e-4 where Newton's has 0 (a cost of 1e-12): swapped frames
            # are compared by cost.
            activations = np.array([s.activations for s in expected])
            np.testing.assert_allclose(
                solution.activations[same], activations[same], rtol=0, atol=1e-5
            )
            power = 3.0 if criterion is Criterion.POLY3 else 2.0
            cost = (solution.activations**power).sum(axis=1)
            np.testing.assert_allclose(
                cost[~same], (activations[~same] ** power).sum(axis=1), rtol=1e-5
            )
            np.testing.assert_allclose(
                solution.reserves_Nm, [s.reserves_Nm for s in expected], rtol=0, atol=1e-8
            )
            targets = np.abs(runs[arm].target).max(axis=1)
            assert (solution.residual_Nm <= settings.tolerance_Nm * np.maximum(1, targets)).all()


def test_a_failed_frame_leaves_its_segment_s_warm_start():
    # Two segments of one problem each step; segment 1's second frame is NaN (FAILED):
    # its third starts from its first's solution, as solve_frame from that start gives.
    settings = RecruitmentSettings(stability=False)
    gain = np.array([[30.0, 10.0, 0.0], [0.0, 5.0, 20.0]])
    targets = [[12.0, 1.0], [14.0, 2.0], [13.0, 1.5], [12.5, 1.2], [np.nan, 1.0], [15.0, 3.0]]
    problems = [FrameProblem(gain, np.array(t)) for t in targets]  # frames 0-2, 3-5
    segments = SegmentSteps(6, np.array([0, 3]), 3)
    solver = SteppedSolver(segments, 1, 2, 0)
    solutions = []
    for step in range(segments.length):
        live, frames = segments.step(step)
        run = FrameRun(
            np.array([problems[f].gain for f in frames]),
            np.array([problems[f].target for f in frames]),
            np.zeros((frames.size, 0, 3)),
            np.zeros((frames.size, 0)),
        )
        (solution,) = solver.solve(live, [run], settings)
        solutions.append(solution)
    assert solutions[1].status[1] is SolveStatus.FAILED
    first = solve_frame(problems[3], settings)
    expected = solve_frame(problems[5], settings, warm_dual=first.dual)
    np.testing.assert_allclose(solutions[2].activations[1], expected.activations, atol=1e-9)
    assert solutions[2].iterations[1] == expected.iterations


def test_a_segment_s_third_frame_starts_from_its_first_two_extrapolated():
    settings = RecruitmentSettings(stability=False)
    gain = np.array([[30.0, 10.0, 0.0], [0.0, 5.0, 20.0]])
    targets = [[12.0, 1.0], [14.0, 2.0], [13.0, 1.5]]
    no_facets = (np.zeros((0, 3)), np.zeros(0))
    problems = [FrameProblem(gain, np.array(t), no_facets) for t in targets]
    segments = SegmentSteps(3, np.array([0]), 3)
    solver = SteppedSolver(segments, 1, 2, 0)
    solutions = []
    for step in range(segments.length):
        live, frames = segments.step(step)
        if step == 2:
            start = solver.starts(live)
        run = FrameRun.from_problems([problems[f] for f in frames])
        solutions.append(solver.solve(live, [run], settings)[0])
    first = solve_frame(problems[0], settings)
    second = solve_frame(problems[1], settings, warm_dual=first.dual)
    np.testing.assert_allclose(solutions[1].dual[0], second.dual, rtol=1e-12)
    np.testing.assert_allclose(start[0], 2.0 * second.dual - first.dual, rtol=1e-12)
    expected = solve_frame(problems[2], settings, warm_dual=2.0 * second.dual - first.dual)
    np.testing.assert_allclose(solutions[2].activations[0], expected.activations, atol=1e-12)
    assert solutions[2].iterations[0] == expected.iterations


def test_a_stack_of_two_muscle_problems_meets_the_closed_form():
    # min a1³ + a2³ + w x²  s.t.  g·a + r x = τ:  aᵢ = sqrt(λ gᵢ / 3), x = r λ / (2 w).
    settings = RecruitmentSettings(stability=False)
    g, r, w = np.array([30.0, 10.0]), settings.reserve_Nm, settings.reserve_weight
    targets = np.array([5.0, 12.0, 20.0, 30.0])  # below 35.8: no muscle saturated
    batch = solve_newton_batch(
        np.tile(g, (targets.size, 1, 1)),
        targets[:, None],
        np.zeros((targets.size, 0, 2)),
        np.zeros((targets.size, 0)),
        settings,
        warm_dual=np.zeros((targets.size, 1)),
        warm_active=np.zeros((targets.size, 0), dtype=bool),
    )
    assert batch.finished.all()
    for tau, activations in zip(targets, batch.activations, strict=True):
        lam = brentq(
            lambda lam, tau=tau: g @ np.sqrt(lam * g / 3) + r * r * lam / (2 * w) - tau,
            0.0,
            1e3,
            xtol=1e-15,
        )
        # The equations hold to 1e-6 N·m: 2e-7 of the smallest target.
        np.testing.assert_allclose(activations, np.sqrt(lam * g / 3), rtol=1e-6)


@pytest.mark.parametrize("power", [2.0, 3.0])
def test_the_stacked_newton_iteration_is_the_frame_by_frame_one(trial_problems, power):
    # The trial's problems without their facets, each from the previous frame's start.
    settings = RecruitmentSettings(stability=False)
    problems = trial_problems[1][::10]
    n, (k, m) = len(problems), problems[0].gain.shape
    gain = np.array([p.gain for p in problems])
    target = np.array([p.target for p in problems])
    stacked = StackedDual(gain, target, np.zeros((n, k)), k, power, settings)
    start = np.zeros((n, k))
    z, iterations, converged = maximise_stack(stacked, start)
    assert converged.all()
    for i, problem in enumerate(problems):
        one = _DualNewton(problem, np.zeros((0, m)), np.zeros(0), power, settings)
        z_one, iterations_one, converged_one = one.maximise(start[i].copy())
        assert (iterations[i], converged[i]) == (iterations_one, converged_one), i
        np.testing.assert_allclose(z[i], z_one, rtol=1e-9, atol=1e-12)


def test_frames_the_batch_cannot_finish_are_solve_frame_s():
    # A facet holding muscle 2, the only muscle of coordinate 1, beside a saturated
    # coordinate 0: the dual Newton method stalls, the interior point solves it
    # (test_recruitment.py). Between two ordinary frames, with a NaN frame after.
    settings = RecruitmentSettings()
    gain = np.array([[30.0, 10.0, 0.0], [0.0, 0.0, 20.0]])
    facets = np.array([[0.0, 0.0, 1.0]])
    targets = [[12.0, 1.0], [45.0, 5.0], [12.0, 1.5], [np.nan, 1.0]]
    problems = [FrameProblem(gain, np.array(t), (facets, np.array([0.1]))) for t in targets]
    solution = _from_nothing(problems, settings)
    assert list(solution.status) == [
        SolveStatus.CONVERGED,
        SolveStatus.FALLBACK,
        SolveStatus.CONVERGED,
        SolveStatus.FAILED,
    ]
    # The stalled frame is solve_frame's from the same start.
    second = solve_frame(problems[1], settings, warm_dual=np.zeros(2))
    np.testing.assert_array_equal(solution.activations[1], second.activations)
    np.testing.assert_array_equal(solution.reserves_Nm[1], second.reserves_Nm)
    assert np.isnan(solution.activations[3]).all() and np.isnan(solution.reserves_Nm[3]).all()


def test_min_max_runs_are_solved_frame_by_frame(trial_problems):
    settings = RecruitmentSettings(criterion=Criterion.MINMAX)
    problems = trial_problems[0][:8]
    solution = _from_nothing(problems, settings)
    for f, problem in enumerate(problems):
        expected = solve_frame(problem, settings)
        assert solution.status[f] is expected.status
        np.testing.assert_array_equal(solution.activations[f], expected.activations)


def _from_nothing(problems: list[FrameProblem], settings: RecruitmentSettings):
    """The problems in one batch, each from zero multipliers and no held facet."""
    run = FrameRun.from_problems(problems)
    n, k = run.target.shape
    start = np.zeros((n, k)), np.zeros(run.limits.shape, dtype=bool)
    return solve_frames_from(run, settings, warm_dual=start[0], warm_active=start[1])
