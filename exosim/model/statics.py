"""Static equilibrium of a MuJoCo mechanism with rigid closures (Newton on the KKT system).

MuJoCo's constraints are soft, with a stiffness per unit of effective mass (solref is a
time constant), so the closures of a light mechanism (a cable, a cuff weld) would
stretch by an amount its chosen masses set. These statics take the model's joints,
springs and geometry from the compiled MJCF and enforce the closures rigidly with
Lagrange multipliers, the limit MuJoCo's soft constraints tend to:

    force(q) + Σ_k J_f,k(q)ᵀ λ_k = 0        on the solved coordinates,
    g_k(q) = 0                              for the active closures,

force(q) being what acts without the closures (springs, applied torques), J_f,k the
direction a multiplier acts in (the closure's gradient for a reaction, its negative
for a cable's tension) and one-sided closures (cables: g ≤ 0, λ ≥ 0) in an active
set. A problem (StaticsProblem) supplies the evaluation; exosim.model.standalone_device
and exosim.model.compose define theirs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np

from exosim.errors import ModelError

__all__ = [
    "CLOSURE_TOL",
    "FORCE_TOL",
    "LENGTH_WEIGHT",
    "MAX_ITERATIONS",
    "MAX_STEP",
    "SECANT_MAX_STEP",
    "STALE_MERIT_RATIO",
    "ConstraintRows",
    "JointSprings",
    "StaticsProblem",
    "StaticsSolution",
    "StaticsStatus",
    "cable_row",
    "fixed_tendon_row",
    "site_jacobians",
    "solve_statics",
    "spring_energy_J",
]

FORCE_TOL = 1e-8  # chosen: force residual [N or N·m], far below any load of interest
CLOSURE_TOL = 1e-10  # chosen: closure violation [m or rad]
MAX_ITERATIONS = 40  # chosen: Newton steps per active-set pass
MAX_STEP = 0.2  # chosen: largest change of one coordinate in one step [rad or m]
STALE_MERIT_RATIO = 1e-2  # chosen: a secant step that leaves more of the merit refreshes
SECANT_MAX_STEP = 0.02  # chosen: a longer step [rad or m] is taken with a fresh stiffness
LENGTH_WEIGHT = 1e6  # (1 / 1e-3)²: in the merit, a closure error of 1 mm weighs as 1 N
_FD_STEP = 1e-7  # finite-difference step of the stiffness [rad or m]
_SPRUNG_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclasses.dataclass(frozen=True)
class StaticsStatus:
    """Outcome of a static solve.

    Attributes:
        converged: force residual and closure violation below their tolerances, with
            every one-sided constraint (cable) taut and pulling or slack and short.
        iterations: Newton steps taken, over all active-set passes.
        residual: max |Σ generalized force| on the solved coordinates [N or N·m].
        violation: max |closure residual| of the active constraints [m or rad].
        message: why it did not converge; empty when it did.
    """

    converged: bool
    iterations: int
    residual: float
    violation: float
    message: str = ""


@dataclasses.dataclass(frozen=True)
class ConstraintRows:
    """A statics problem evaluated at one configuration (n coordinates, m constraints).

    Attributes:
        force: (n,) generalized force on the solved coordinates without the
            constraints: springs, applied torques [N or N·m].
        value: (m,) constraint residuals g(q) [m or rad]; a one-sided one is g ≤ 0.
        gradient: (m, n) ∂g/∂q.
        force_jacobian: (m, n): multiplier λ_k adds force_jacobian[k]·λ_k to the force
            (the gradient for a reaction, its negative for a cable's tension λ ≥ 0).
    """

    force: np.ndarray
    value: np.ndarray
    gradient: np.ndarray
    force_jacobian: np.ndarray


class StaticsProblem(Protocol):
    """What solve_statics needs: a model, the coordinates solved, and an evaluation.

    A problem may also evaluate many configurations at once, `evaluate_around(qpos)`
    for qpos (k, nq) returning the rows' fields with a leading (k,), in place of k
    calls of `evaluate` (the finite differences of the stiffness).

    Attributes:
        model: the compiled model (its qpos layout; mj_integratePos moves along dofs).
        dofs: (n,) indices into qvel of the solved coordinates; the others are held.
        one_sided: (m,) True for a constraint that only pulls (a cable).
    """

    model: mujoco.MjModel
    dofs: np.ndarray
    one_sided: np.ndarray

    def evaluate(self, qpos: np.ndarray) -> ConstraintRows:
        """The forces and closures at configuration qpos (nq,)."""
        ...


@dataclasses.dataclass(frozen=True)
class StaticsSolution:
    """Configuration, multipliers (m,), active set (m,) and status of a static solve, and
    the last stiffness (n, n) it used, to start a neighbouring solve from."""

    qpos: np.ndarray
    multipliers: np.ndarray
    active: np.ndarray
    status: StaticsStatus
    stiffness: np.ndarray | None = None


class _Mover:
    """A configuration moved by a step (n,) along the solved dofs (`mj_integratePos`),
    through a reused velocity whose entries outside `dofs` stay zero."""

    def __init__(self, model: mujoco.MjModel, dofs: np.ndarray) -> None:
        self.model, self.dofs = model, dofs
        self.velocity = np.zeros(model.nv)

    def __call__(self, qpos: np.ndarray, step: np.ndarray) -> np.ndarray:
        self.velocity[self.dofs] = step
        out = qpos.copy()
        mujoco.mj_integratePos(self.model, out, self.velocity, 1.0)
        return out


def solve_statics(
    problem: StaticsProblem,
    qpos: np.ndarray,
    multipliers: np.ndarray,
    active: np.ndarray,
    *,
    force_tol: float = FORCE_TOL,
    closure_tol: float = CLOSURE_TOL,
    max_iterations: int = MAX_ITERATIONS,
    max_step: float = MAX_STEP,
    stiffness: np.ndarray | None = None,
) -> StaticsSolution:
    """Static equilibrium with rigid closures: Newton on the KKT system.

    Solves force(q) + Σ force_jacobian_kᵀ λ_k = 0 and g_k(q) = 0 for the active
    constraints, with the stiffness ∂/∂q by forward differences and the closure
    rows from the analytic gradients; backtracking on the scaled residual. A
    one-sided constraint is released when its multiplier turns negative (the cable
    would push) and taken up when its residual turns positive (the cable would be
    longer than L_c), and the solve repeats.

    Given a `stiffness` (a neighbouring solve's, e.g. the previous frame's), the
    steps use it instead, corrected after each step by Broyden's secant update, and
    it is recomputed by finite differences when a step stops reducing the residual
    tenfold (`STALE_MERIT_RATIO`) or would move a coordinate more than
    `SECANT_MAX_STEP` (far from the solution the steps are Newton's own, so that a
    distant start reaches the equilibrium Newton's method reaches): a step near the
    solution costs one evaluation of the problem instead of n + 1. The solution meets
    the same tolerances.

    Args:
        problem: model, solved coordinates, and evaluation.
        qpos: (nq,) starting configuration; the coordinates not solved are held.
        multipliers: (m,) starting multipliers.
        active: (m,) starting active set (two-sided constraints are always active).
        force_tol: tolerance on the force residual [N or N·m].
        closure_tol: tolerance on the closure violation [m or rad].
        max_iterations: Newton steps per active-set pass.
        max_step: largest change of one coordinate in one step [rad or m].

    Returns:
        The solution and its status; never raises for non-convergence.
    """
    dofs = np.asarray(problem.dofs)
    one_sided = np.asarray(problem.one_sided, dtype=bool)
    active = np.asarray(active, dtype=bool) | ~one_sided
    lam = np.where(active, np.asarray(multipliers, dtype=float), 0.0)
    q = np.array(qpos, dtype=float)
    n = dofs.size
    total = 0
    status = StaticsStatus(False, 0, math.inf, math.inf, "no iteration")
    for _ in range(4):  # active-set passes
        q, lam, status, steps, stiffness = _newton(
            problem, q, lam, active, n, force_tol, closure_tol, max_iterations, max_step, stiffness
        )
        total += steps
        if not status.converged:
            break
        rows = problem.evaluate(q)
        release = one_sided & active & (lam < 0.0)
        take_up = one_sided & ~active & (rows.value > closure_tol)
        if not (release.any() or take_up.any()):
            break
        active = (active & ~release) | take_up
        lam = np.where(active, lam, 0.0)
    else:
        status = dataclasses.replace(
            status, converged=False, message="the cable kept switching between taut and slack"
        )
    status = StaticsStatus(  # not dataclasses.replace: 10 µs a frame
        status.converged, total, status.residual, status.violation, status.message
    )
    return StaticsSolution(q, lam, active, status, stiffness)


def _stiffness(problem, q, r1, lam_on, rows_on) -> np.ndarray:
    """(n, n) ∂r1/∂q by forward differences, the multipliers lam_on of the rows rows_on
    held: the n moved configurations evaluated one at a time, or at once where the
    problem evaluates many (an `evaluate_around` method, as `WornStatics` has)."""
    n = r1.size
    moved = _Mover(problem.model, np.asarray(problem.dofs))
    configurations = [moved(q, _FD_STEP * unit) for unit in np.eye(n)]
    around = getattr(problem, "evaluate_around", None)
    if around is not None:
        rows = around(np.array(configurations))
        forces = rows.force + lam_on @ rows.force_jacobian[:, rows_on]
    else:
        forces = []
        for configuration in configurations:
            rows = problem.evaluate(configuration)
            forces.append(rows.force + lam_on @ rows.force_jacobian[rows_on])
    return ((np.array(forces) - r1) / _FD_STEP).T


def _newton(
    problem, q, lam, active, n, force_tol, closure_tol, max_iterations, max_step, stiffness
):
    """Newton's method (stiffness None: recomputed every step) or the secant-updated one
    from a given stiffness; returns the stiffness last used."""
    moved = _Mover(problem.model, np.asarray(problem.dofs))
    from scipy.linalg import lapack  # here: a trial without the worn device imports no SciPy

    secant = stiffness is not None
    if secant:
        stiffness = stiffness.copy()  # updated in place below; the caller's stays
    fresh, refresh = False, not secant
    rows_on = np.flatnonzero(active)
    every_row = rows_on.size == active.size
    m = rows_on.size

    def on(matrix: np.ndarray) -> np.ndarray:
        return matrix if every_row else matrix[rows_on]

    def residual(rows: ConstraintRows, lam_on: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return rows.force + lam_on @ on(rows.force_jacobian), on(rows.value)

    def merit(r1, r2) -> float:  # Python's floats overflow to inf quietly: refused
        return float(r1 @ r1) + LENGTH_WEIGHT * float(r2 @ r2)

    def largest(v: np.ndarray) -> float:
        return float(np.abs(v).max(initial=0.0))

    lam_on = lam[rows_on].copy()
    rows = problem.evaluate(q)
    r1, r2 = residual(rows, lam_on)
    kkt = np.zeros((n + m, n + m))
    rhs = np.empty(n + m)
    for iteration in range(max_iterations + 1):
        res, viol = largest(r1), largest(r2)
        if not (math.isfinite(res) and math.isfinite(viol)):
            break
        if res < force_tol and viol < closure_tol:
            lam = lam.copy()
            lam[rows_on] = lam_on
            return q, lam, StaticsStatus(True, iteration, res, viol), iteration, stiffness
        if iteration == max_iterations:
            break
        if refresh or not secant:
            stiffness = _stiffness(problem, q, r1, lam_on, rows_on)
            fresh, refresh = True, False
        kkt[:n, :n] = stiffness
        kkt[:n, n:] = on(rows.force_jacobian).T
        kkt[n:, :n] = on(rows.gradient)
        np.negative(r1, out=rhs[:n])
        np.negative(r2, out=rhs[n:])
        _, _, delta, info = lapack.dgesv(kkt, rhs)
        if info != 0:
            delta = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        dq, dlam = delta[:n], delta[n:]
        longest = largest(dq)
        if not fresh and longest > SECANT_MAX_STEP:
            refresh = True  # far from the solution: Newton's own steps find the same one
            continue
        alpha = min(1.0, max_step / max(longest, 1e-300))
        current = merit(r1, r2)
        for _ in range(30 if fresh else 2):  # a stale stiffness is refreshed, not searched
            q_try = moved(q, alpha * dq)
            rows_try = problem.evaluate(q_try)
            r1_try, r2_try = residual(rows_try, lam_on + alpha * dlam)
            if merit(r1_try, r2_try) < current * (1 - 1e-4 * alpha):
                break
            alpha /= 2
        else:
            if fresh:
                break
            refresh = True  # this point again, with the stiffness recomputed
            continue
        if secant:  # Broyden: the stiffness maps this step to the change of r1 it made
            lam_try = lam_on + alpha * dlam
            step = alpha * dq
            change = r1_try - (rows.force + lam_try @ on(rows.force_jacobian))
            stiffness += np.multiply.outer(change - stiffness @ step, step / (step @ step))
            fresh = False
            refresh = merit(r1_try, r2_try) > STALE_MERIT_RATIO * current
        q, lam_on, rows, r1, r2 = q_try, lam_on + alpha * dlam, rows_try, r1_try, r2_try
    lam = lam.copy()
    lam[rows_on] = lam_on
    res, viol = largest(r1), largest(r2)
    message = (
        f"no static equilibrium after {iteration} Newton steps (force residual {res:.1e}, "
        f"closure violation {viol:.1e})"
    )
    return q, lam, StaticsStatus(False, iteration, res, viol, message), iteration, stiffness


class JointSprings:
    """Spring force −k(q − q_spring) on the hinge and slide dofs among `dofs`.

    Read from the compiled model (jnt_stiffness, qpos_spring): what mj_passive puts in
    qfrc_spring for joint springs.

    Attributes:
        n: the number of `dofs`.
        columns: (s,) the sprung dofs' places among `dofs`.
        qadr: (s,) their addresses in qpos.
        stiffness: (s,) k [N·m/rad or N/m].
        spring: (s,) q_spring [rad or m].
    """

    def __init__(self, model: mujoco.MjModel, dofs: np.ndarray) -> None:
        dofs = np.asarray(dofs)
        self.n = dofs.size
        position = {int(model.jnt_dofadr[j]): j for j in range(model.njnt)}
        columns, qadr, stiffness, spring = [], [], [], []
        for column, dof in enumerate(dofs):
            joint = position.get(int(dof))
            if joint is None or model.jnt_stiffness[joint] == 0.0:
                continue
            if model.jnt_type[joint] not in _SPRUNG_JOINTS:
                raise ModelError(
                    f"joint {model.joint(joint).name!r} has a spring but is not a hinge or "
                    f"slide; the device statics support hinge and slide springs only."
                )
            columns.append(column)
            qadr.append(int(model.jnt_qposadr[joint]))
            stiffness.append(float(model.jnt_stiffness[joint]))
            spring.append(float(model.qpos_spring[model.jnt_qposadr[joint]]))
        self.columns, self.qadr = np.array(columns, dtype=int), np.array(qadr, dtype=int)
        self.stiffness, self.spring = np.array(stiffness), np.array(spring)

    def __call__(self, qpos: np.ndarray) -> np.ndarray:
        """The force (..., n) at configurations qpos (..., nq)."""
        out = np.zeros((*qpos.shape[:-1], self.n))
        out[..., self.columns] = -self.stiffness * (qpos[..., self.qadr] - self.spring)
        return out


def spring_energy_J(model: mujoco.MjModel, qpos: np.ndarray, joints: Sequence[str]) -> float:
    """½Σk(q − q_spring)² over the named hinge or slide joints [J]."""
    total = 0.0
    for name in joints:
        j = model.joint(name).id
        strain = qpos[model.jnt_qposadr[j]] - model.qpos_spring[model.jnt_qposadr[j]]
        total += 0.5 * float(model.jnt_stiffness[j]) * float(strain) ** 2
    return total


def site_jacobians(model, data, site: int, dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational Jacobians (3, n) of a site on the columns `dofs`."""
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    return jacp[:, dofs], jacr[:, dofs]


def fixed_tendon_row(model, qpos: np.ndarray, tendon: int, dofs) -> tuple[float, np.ndarray]:
    """A fixed tendon's length change from qpos0, Σ coef·(q − q0) [rad or m], and its
    gradient (n,) on `dofs`: the residual of an mjEQ_TENDON equality that holds the
    tendon at its rest length (a tendon of hinge and slide joints only)."""
    column = {int(dof): i for i, dof in enumerate(dofs)}
    value, gradient = 0.0, np.zeros(len(column))
    first = int(model.tendon_adr[tendon])
    for wrap in range(first, first + int(model.tendon_num[tendon])):
        joint, coef = int(model.wrap_objid[wrap]), float(model.wrap_prm[wrap])
        address = int(model.jnt_qposadr[joint])
        value += coef * (qpos[address] - model.qpos0[address])
        gradient[column[int(model.jnt_dofadr[joint])]] += coef
    return value, gradient


def cable_row(model, data, point: int, anchor: int, dofs) -> tuple[float, np.ndarray]:
    """Length [m] of the straight two-site cable and its gradient (n,) on `dofs`.

    The MJCF tendon runs straight between these two sites, so this is ten_length.
    """
    jp, _ = site_jacobians(model, data, point, dofs)
    ja, _ = site_jacobians(model, data, anchor, dofs)
    span = data.site_xpos[point] - data.site_xpos[anchor]
    length = float(np.linalg.norm(span))
    return length, (span / length) @ (jp - ja)
