"""Static optimisation against closed forms and a general convex solver."""

from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import brentq

from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.interior import facets_infeasible, solve_interior
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import (
    Criterion,
    FrameProblem,
    RecruitmentSettings,
    SolveStatus,
    least_relaxation,
    solve_frame,
)
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import kinematics_from_markers

GAINS = np.array([[30.0, 10.0]])  # N·m per unit activation of two muscles on one joint


def test_two_muscles_poly3_closed_form():
    # min a1³ + a2³ + w x²  s.t.  g·a + r x = τ:  aᵢ = sqrt(λ gᵢ / 3), x = r λ / (2 w).
    settings = RecruitmentSettings(criterion=Criterion.POLY3, stability=False)
    tau = 12.0
    g = GAINS[0]
    r, w = settings.reserve_Nm, settings.reserve_weight

    def total(lam):
        return g @ np.sqrt(lam * g / 3) + r * r * lam / (2 * w) - tau

    lam = brentq(total, 0.0, 1e3, xtol=1e-15)
    solution = solve_frame(FrameProblem(gain=GAINS, target=np.array([tau])), settings)
    assert solution.status is SolveStatus.CONVERGED
    np.testing.assert_allclose(solution.activations, np.sqrt(lam * g / 3), rtol=1e-8)
    assert solution.activations[0] / solution.activations[1] == pytest.approx(np.sqrt(3.0))


def test_two_muscles_poly2_closed_form():
    settings = RecruitmentSettings(criterion=Criterion.POLY2, stability=False)
    tau, g = 12.0, GAINS[0]
    r, w = settings.reserve_Nm, settings.reserve_weight
    lam = tau / (g @ g / 2 + r * r / (2 * w))
    solution = solve_frame(FrameProblem(gain=GAINS, target=np.array([tau])), settings)
    np.testing.assert_allclose(solution.activations, lam * g / 2, rtol=1e-9)
    np.testing.assert_allclose(solution.reserves_Nm, r * r * lam / (2 * w), rtol=1e-9)


def test_a_saturated_muscle_stops_at_one_and_the_reserve_takes_the_rest():
    settings = RecruitmentSettings(criterion=Criterion.POLY3, stability=False)
    solution = solve_frame(FrameProblem(gain=GAINS, target=np.array([45.0])), settings)
    np.testing.assert_allclose(solution.activations, [1.0, 1.0])
    assert solution.reserves_Nm[0] == pytest.approx(5.0, rel=1e-6)
    # Inside capacity: poly3 loads the stronger muscle more, so it reaches 1 first and
    # the weaker one takes the rest: 36 = 30·1 + 10·0.6.
    inside = solve_frame(FrameProblem(gain=GAINS, target=np.array([36.0])), settings)
    assert inside.activations[0] == pytest.approx(1.0, abs=1e-9)
    assert inside.activations[1] == pytest.approx(0.6, abs=1e-4)


def test_minmax_closed_form():
    settings = RecruitmentSettings(criterion=Criterion.MINMAX, stability=False)
    solution = solve_frame(FrameProblem(gain=GAINS, target=np.array([12.0])), settings)
    np.testing.assert_allclose(solution.activations, [0.3, 0.3], atol=1e-9)


def test_a_stability_facet_is_kept():
    settings = RecruitmentSettings(criterion=Criterion.POLY2, stability=True)
    facet = (np.array([[1.0, -1.0]]), np.array([0.0]))  # a1 ≤ a2
    problem = FrameProblem(gain=GAINS, target=np.array([12.0]), stability=facet)
    solution = solve_frame(problem, settings)
    # Held at a1 = a2 = a: min 2a² + w x², 40 a + r x = 12, so a = 10 λ with
    # λ = 12 / (400 + r² / (2 w)).
    r, w = settings.reserve_Nm, settings.reserve_weight
    expected = 10 * 12 / (400 + r * r / (2 * w))
    np.testing.assert_allclose(solution.activations, [expected, expected], rtol=1e-9)
    assert solution.active == (0,)


def _cvxpy_solution(problem, settings, power):
    a = cp.Variable(problem.gain.shape[1])
    x = cp.Variable(problem.gain.shape[0])
    cost = cp.sum(cp.power(a, power)) + settings.reserve_weight * cp.sum_squares(x)
    constraints = [problem.gain @ a + settings.reserve_Nm * x == problem.target, a >= 0, a <= 1]
    if settings.stability:
        constraints.append(problem.stability[0] @ a <= problem.stability[1])
    optimum = cp.Problem(cp.Minimize(cost), constraints)
    optimum.solve(solver=cp.CLARABEL)
    return a.value, optimum.value


def _cost(solution, settings, power):
    reserves = solution.reserves_Nm / settings.reserve_Nm
    return np.sum(solution.activations**power) + settings.reserve_weight * reserves @ reserves


@pytest.mark.parametrize(("criterion", "power"), [(Criterion.POLY3, 3), (Criterion.POLY2, 2)])
def test_real_frames_match_a_general_convex_solver(human, criterion, power):
    trial = read_trial(Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing.c3d")
    frames = slice(300, 1300, 97)  # arms rising, raised, forearm turning
    kinematics = kinematics_from_markers(human, trial)
    qpos, qvel, qacc = kinematics.qpos[frames], kinematics.qvel[frames], kinematics.qacc[frames]
    model = dynamics_model(human)
    needed = inverse_dynamics(human, qpos, qvel, qacc, model=model)
    builder = FrameBuilder(human, model)
    settings = RecruitmentSettings(criterion=criterion, stability=True)
    compared = 0
    for frame in range(qpos.shape[0]):
        state = (qpos[frame], qvel[frame], qacc[frame])
        for arm_frame in builder.arm_frames(state, needed[frame], frame):
            ours = solve_frame(arm_frame.problem, settings)
            assert ours.status is SolveStatus.CONVERGED
            activations, optimum = _cvxpy_solution(arm_frame.problem, settings, power)
            # Clarabel stops at a duality gap of 1e-8 (absolute and relative defaults).
            assert _cost(ours, settings, power) == pytest.approx(optimum, rel=1e-6, abs=1e-8)
            if np.abs(ours.reserves_Nm).max() < 0.1:
                # Where reserves carry load the cost is flat in the small activations,
                # so they are compared only where the muscles carry it all. A muscle near
                # the foot of its force-length curve (ANC at 0.4 L0: 0.13 N·m at full
                # activation) changes the equations by less than their tolerance over
                # 1e-3 of activation, so its activation is only as exact as that.
                strong = np.abs(arm_frame.problem.gain).max(axis=0) >= 1.0
                # Below 1e-3 the cost's slope p·a^(p−1) (3e-6 for Σa³) is under what the
                # equations' tolerance pins, so activations that small are only compared
                # as small, against 1e-3 below.
                shown = strong & ((ours.activations > 1e-3) | (activations > 1e-3))
                np.testing.assert_allclose(ours.activations[shown], activations[shown], atol=2e-4)
                np.testing.assert_allclose(ours.activations[strong], activations[strong], atol=1e-3)
                np.testing.assert_allclose(
                    ours.activations[~strong], activations[~strong], atol=1e-3
                )
                compared += 1
    assert compared >= 10


def test_a_held_facet_beside_a_saturated_coordinate_falls_back_and_matches_clarabel():
    # Coordinate 0's only muscles are saturated (45 N·m asked, 40 available), and a
    # facet holds muscle 2, the only muscle of coordinate 1, at 0.1: the reserves
    # and the facet fight with multipliers of ~6e3, where the dual Newton stalls.
    settings = RecruitmentSettings(criterion=Criterion.POLY3, stability=True)
    gain = np.array([[30.0, 10.0, 0.0], [0.0, 0.0, 20.0]])
    problem = FrameProblem(
        gain=gain,
        target=np.array([45.0, 5.0]),
        stability=(np.array([[0.0, 0.0, 1.0]]), np.array([0.1])),
    )
    solution = solve_frame(problem, settings, warm_active=(0,))
    assert solution.status is SolveStatus.FALLBACK
    assert solution.residual_Nm <= settings.tolerance_Nm * 45.0
    np.testing.assert_allclose(solution.activations, [1.0, 1.0, 0.1], atol=1e-8)
    np.testing.assert_allclose(solution.reserves_Nm, [5.0, 3.0], atol=1e-6)
    activations, optimum = _cvxpy_solution(problem, settings, 3)
    np.testing.assert_allclose(solution.activations, activations, atol=1e-6)
    assert _cost(solution, settings, 3) == pytest.approx(optimum, rel=1e-7)
    assert solution.active == (0,)


# One facet two muscles cannot meet: a1 − a2 ≤ −2, while a1 − a2 ≥ −1 on [0, 1]².
# The least uniform relaxation is t* = Σ min(0, cᵢ) − h = −1 − (−2) = 1 N, met only at
# a = (0, 1); with the gains (1, 1) that point makes the target 1 N·m on its own.
UNMET_FACET = (np.array([[1.0, -1.0]]), np.array([-2.0]))
UNMET = FrameProblem(gain=np.array([[1.0, 1.0]]), target=np.array([1.0]), stability=UNMET_FACET)


def test_the_least_relaxation_of_an_unmet_facet_is_its_closed_form():
    relaxation, _ = least_relaxation(*UNMET_FACET)
    assert relaxation == pytest.approx(1.0, abs=1e-9)
    assert least_relaxation(np.array([[1.0, -1.0]]), np.array([0.0]))[0] == pytest.approx(0.0)
    # Farkas: y = 1 proves it (min (a1 − a2) = −1 > −2 by 1 per unit of y), with a
    # margin up to that 1 N and no further.
    assert facets_infeasible(*UNMET_FACET, np.array([1.0]), 0.999)
    assert not facets_infeasible(*UNMET_FACET, np.array([1.0]), 1.001)
    assert not facets_infeasible(np.array([[1.0, -1.0]]), np.array([0.0]), np.array([1.0]), 0.0)


def test_the_interior_point_stops_on_an_unmet_facet_without_overflow():
    # It used to run its 80 iterations, the facet's multiplier overflowing to inf and
    # the iterate to NaN (RuntimeWarnings are errors in this suite).
    result = solve_interior(
        UNMET.gain, UNMET.target, *UNMET_FACET, power=3.0, reserve_curvature=5e-4, tolerance=1e-6
    )
    assert result.infeasible and not result.converged
    assert result.iterations < 30
    assert np.isfinite(result.activations).all() and np.isfinite(result.dual).all()


@pytest.mark.parametrize("criterion", list(Criterion), ids=lambda c: c.value)
def test_a_frame_whose_facet_cannot_be_met_is_relaxed_by_the_least_amount(criterion):
    settings = RecruitmentSettings(criterion=criterion, stability=True)
    solution = solve_frame(UNMET, settings)
    assert solution.status is SolveStatus.RELAXED
    # t* plus the margin: the facets' tolerance 1e-6·max(1, |h|) and 1e-6·t*.
    assert solution.relaxation_N == pytest.approx(1.0 + 2e-6 + 1e-6, abs=1e-12)
    facets, limits = UNMET_FACET
    assert (facets @ solution.activations - limits).max() <= solution.relaxation_N + 1e-9
    np.testing.assert_allclose(solution.activations, [0.0, 1.0], atol=1e-5)
    assert solution.residual_Nm <= settings.tolerance_Nm
    assert abs(solution.reserves_Nm[0]) < 1e-4
    # Without the stability constraint nothing is relaxed.
    free = solve_frame(UNMET, RecruitmentSettings(criterion=criterion, stability=False))
    assert free.status is SolveStatus.CONVERGED and free.relaxation_N == 0.0


def test_a_facet_that_can_be_met_is_not_relaxed():
    settings = RecruitmentSettings(criterion=Criterion.POLY3, stability=True)
    problem = FrameProblem(UNMET.gain, UNMET.target, (UNMET_FACET[0], np.array([-0.5])))
    solution = solve_frame(problem, settings)
    assert solution.status is SolveStatus.CONVERGED and solution.relaxation_N == 0.0
    assert solution.activations[0] - solution.activations[1] <= -0.5 + 1e-6


@pytest.mark.parametrize("criterion", [Criterion.POLY3, Criterion.POLY2, Criterion.MINMAX])
def test_a_frame_with_a_nan_target_fails_with_nan_activations(criterion):
    settings = RecruitmentSettings(criterion=criterion, stability=False)
    solution = solve_frame(FrameProblem(gain=GAINS, target=np.array([np.nan])), settings)
    assert solution.status is SolveStatus.FAILED
    assert np.isnan(solution.activations).all() and np.isnan(solution.reserves_Nm).all()
    assert np.isnan(solution.residual_Nm)


def test_arm_elevation_sweep_overhead_frames_all_solve(human):
    # At 160–180° of elevation the dual Newton method used to end `failed` or
    # `max_iterations` on most frames, at 0.4 s each.
    trial = read_trial(Path(__file__).resolve().parents[2] / "mocap" / "arm_elevation_sweep.c3d")
    kinematics = kinematics_from_markers(human, trial)
    model = dynamics_model(human)
    builder = FrameBuilder(human, model)
    elevation = np.degrees(kinematics.qpos[:, [arm.elevation_qpos for arm in builder.arms]])
    overhead = np.flatnonzero((elevation >= 160.0).any(axis=1))
    assert overhead.size >= 50
    frames = overhead[:: max(1, overhead.size // 12)]
    qpos, qvel, qacc = kinematics.qpos[frames], kinematics.qvel[frames], kinematics.qacc[frames]
    needed = inverse_dynamics(human, qpos, qvel, qacc, model=model)
    settings = RecruitmentSettings()
    statuses = set()
    for frame in range(frames.size):
        state = (qpos[frame], qvel[frame], qacc[frame])
        for arm_frame in builder.arm_frames(state, needed[frame], frame):
            problem = arm_frame.problem
            solution = solve_frame(problem, settings)
            statuses.add(solution.status)
            assert solution.status in (SolveStatus.CONVERGED, SolveStatus.FALLBACK)
            equations = problem.gain @ solution.activations + solution.reserves_Nm
            tolerance = settings.tolerance_Nm * max(1.0, np.abs(problem.target).max())
            np.testing.assert_allclose(equations, problem.target, rtol=0, atol=tolerance)
            assert solution.residual_Nm <= tolerance
            facets, limits = problem.stability
            assert (facets @ solution.activations - limits).max() <= 1e-6 * np.abs(limits).max()
            assert ((solution.activations >= 0) & (solution.activations <= 1)).all()
    assert SolveStatus.FALLBACK in statuses
