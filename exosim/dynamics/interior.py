"""A primal–dual interior-point method for one frame's static optimisation.

The fallback of `recruitment.py` for frames its dual Newton method cannot finish: a
held stability facet no interior muscle can move, every muscle of a coordinate
saturated, multipliers of ~1e4 where reserves and the stability cone fight. The
problem is the same,

    minimise   Σ aᵢᵖ + w Σ xⱼ²
    subject to A a + r x = τ,   C a ≤ h,   0 ≤ a ≤ 1,

with the reserves eliminated (x = r λ / (2 w) at the equations' multipliers λ).
Mehrotra's predictor–corrector on the barrier's KKT conditions reduces each step to
one symmetric positive definite system with one unknown per equation and per facet,

    (G D⁻¹ Gᵀ + E) Δz = …,   G = [A; −C],   E = diag(r²/(2w), s/y),

where D is the objective's curvature plus the bounds' barrier terms and s, y the
facets' slacks and multipliers. E is positive on every row (the reserves' curvature
on the equations, the slacks on the facets), so the system is never singular,
whatever the muscles do (where rounding leaves it indefinite near a Σa³ solution, its
diagonal is shifted by at most 1e-8 of its largest entry). Facets are scaled to unit
row norm; primal and dual step lengths are taken apart; the stopping tests scale with
the multipliers' size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["InteriorResult", "facets_infeasible", "solve_interior"]

_STEP_TO_BOUNDARY = 0.995
MAX_ITERATIONS = 200
"""Interior-point iterations before a frame is given up (chosen). Where the reserves
carry part of the load and the stability cone binds, the multipliers reach ~1e3 and the
method needs more than its usual 20–60: a frame of the bundled arm-elevation sweep at
168° elevation took 98 (`tests/dynamics/test_interior.py`)."""


@dataclass(frozen=True)
class InteriorResult:
    """The interior-point solution.

    Attributes:
        activations: (m,) in [0, 1].
        dual: (k,) the equations' multipliers λ (reserves x = r λ / (2 w)).
        facet_multipliers: (n_c,) of ``C a ≤ h`` in the facets' units [per N].
        converged: the KKT conditions hold to tolerance.
        iterations: interior-point iterations.
        infeasible: stopped because the facets' multipliers y prove that no
            activations in [0, 1] satisfy ``C a ≤ h`` (see `facets_infeasible`).
    """

    activations: np.ndarray
    dual: np.ndarray
    facet_multipliers: np.ndarray
    converged: bool
    iterations: int
    infeasible: bool = False


def solve_interior(
    gain: np.ndarray,
    target: np.ndarray,
    facets: np.ndarray,
    limits: np.ndarray,
    *,
    power: float,
    reserve_curvature: float,
    tolerance: float,
    max_iterations: int = MAX_ITERATIONS,
) -> InteriorResult:
    """Solve the frame problem of the module docstring by interior point.

    Args:
        gain: (k, m) A [N·m per unit activation].
        target: (k,) τ [N·m].
        facets, limits: (n_c, m) and (n_c,): ``facets @ a <= limits`` [N].
        power: p, 2 or 3.
        reserve_curvature: r² / (2 w), the reserves' share of the equations.
        tolerance: the equations hold to this [N·m].
        max_iterations: interior-point iterations.
    """
    k, m = gain.shape
    norms = np.linalg.norm(facets, axis=1) if facets.size else np.zeros(0)
    norms = np.where(norms > 0.0, norms, 1.0)
    c_rows, h = facets / norms[:, None], limits / norms
    n_c = h.size
    rows = np.vstack([gain, -c_rows]) if n_c else gain
    a = np.full(m, 0.5)
    lam = _reserve_start(gain, target, reserve_curvature)
    s = np.maximum(h - c_rows @ a, 1.0)
    y = np.ones(n_c)
    up = 1.0 - a  # kept apart from a: near 1, 1 − a would round to 0
    # The bounds' multipliers balance the objective's gradient against the
    # equations' pull at the start, so the dual residual starts at zero.
    pull = power * a ** (power - 1.0) - rows.T @ np.concatenate([lam, y])
    z_low, z_up = np.maximum(pull, 0.0) + 1.0, np.maximum(-pull, 0.0) + 1.0
    scale = max(1.0, float(np.abs(target).max()))
    dual_scale = max(1.0, float(np.abs(gain).max()))
    converged = infeasible = False
    iteration = 0
    for iteration in range(1, max_iterations + 1):
        z = np.concatenate([lam, y])
        gradient = power * a ** (power - 1.0)
        curvature = power * (power - 1.0) * a ** (power - 2.0)
        r_dual = gradient - rows.T @ z - z_low + z_up
        r_eq = gain @ a + reserve_curvature * lam - target
        r_facet = -c_rows @ a + h - s  # = 0 when s is the slack of C a ≤ h
        mu = (z_low @ a + z_up @ up + y @ s) / (2 * m + n_c)
        if (
            np.abs(r_eq).max() <= tolerance * scale
            and (n_c == 0 or np.abs(r_facet).max() <= 1e-9 * scale)
            and np.abs(r_dual).max() <= 1e-9 * max(dual_scale, float(np.abs(rows.T @ z).max()))
            and mu <= 1e-11 * max(1.0, float(np.abs(z).max()))
        ):
            converged = True
            iteration -= 1
            break
        # Where the facets cannot be met, y grows without bound (1e25 ten iterations
        # on, overflow after) while the facets' residual stays put; its direction
        # proves it first.
        if n_c and facets_infeasible(c_rows, h, y, 1e-9 * scale):
            infeasible = True
            break
        diagonal = curvature + z_low / a + z_up / up
        extra = np.concatenate([np.full(k, reserve_curvature), s / y])
        system = (rows / diagonal) @ rows.T
        system[np.diag_indices_from(system)] += extra
        factor = _cholesky(system)
        if factor is None:
            break

        point = (a, up, s, y, z_low, z_up)
        residuals = (r_dual, r_eq, r_facet)

        def direction(rho_low, rho_up, rho_s, _args=(rows, factor, diagonal, point, residuals)):
            return _direction(*_args, rho_low, rho_up, rho_s)

        affine = direction(-z_low * a, -z_up * up, -y * s)
        da, dz, dzl, dzu, ds = affine
        alpha = _step_length(((a, da), (up, -da), (s, ds), (z_low, dzl), (z_up, dzu), (y, dz[k:])))
        mu_affine = (
            (z_low + alpha * dzl) @ (a + alpha * da)
            + (z_up + alpha * dzu) @ (up - alpha * da)
            + (y + alpha * dz[k:]) @ (s + alpha * ds)
        ) / (2 * m + n_c)
        sigma = min(1.0, (mu_affine / mu) ** 3)
        target_mu = sigma * mu
        step = direction(
            target_mu - z_low * a - dzl * da,
            target_mu - z_up * up + dzu * da,
            target_mu - y * s - dz[k:] * ds,
        )
        da, dz, dzl, dzu, ds = step
        if not all(np.isfinite(v).all() for v in step):
            break  # keep the last finite iterate, not converged
        # Primal and dual step lengths apart: with one common step, a multiplier
        # racing to its bound held the primal back and the complementarity stalled
        # (multipliers of ~1e4 where reserves and the facets fight).
        primal = _step_length(((a, da), (up, -da), (s, ds)))
        dual = _step_length(((z_low, dzl), (z_up, dzu), (y, dz[k:])))
        a, up, s = a + primal * da, up - primal * da, s + primal * ds
        lam, y = lam + dual * dz[:k], y + dual * dz[k:]
        z_low, z_up = z_low + dual * dzl, z_up + dual * dzu
    return InteriorResult(
        activations=np.clip(a, 0.0, 1.0),
        dual=lam,
        facet_multipliers=y / norms,
        converged=converged,
        iterations=iteration,
        infeasible=infeasible,
    )


def facets_infeasible(
    facets: np.ndarray, limits: np.ndarray, multipliers: np.ndarray, margin: float
) -> bool:
    """Whether multipliers y ≥ 0 prove that no a in [0, 1] satisfies ``facets @ a <=
    limits`` by more than `margin` (Farkas): every such a has yᵀC a ≤ yᵀh, while
    min over a in [0, 1] of yᵀC a = Σᵢ min(0, (Cᵀy)ᵢ). A gap between the two of
    more than ``margin · Σy`` means even limits raised by `margin` cannot be met
    (the gap over Σy is a lower bound on the least uniform relaxation)."""
    y = np.maximum(multipliers, 0.0)
    total = float(y.sum())
    if not total > 0.0 or not np.isfinite(total):
        return False
    gap = float(np.minimum(facets.T @ y, 0.0).sum() - y @ limits)
    return gap > margin * total


def _reserve_start(gain: np.ndarray, target: np.ndarray, reserve_curvature: float) -> np.ndarray:
    """(k,) the equations' multipliers at which the reserves carry what no activations
    in [0, 1] can: on each coordinate, the target beyond the sum of its muscles'
    positive (or negative) gains."""
    high = np.maximum(gain, 0.0).sum(axis=1)
    low = np.minimum(gain, 0.0).sum(axis=1)
    return (target - np.clip(target, low, high)) / reserve_curvature


def _cholesky(system: np.ndarray) -> np.ndarray | None:
    """The Cholesky factor of the positive definite `system`, its diagonal shifted by up
    to 1e-8 of its largest entry where rounding has left it numerically indefinite
    (near the solution, muscles at a ≈ 0 under Σa³ have almost no curvature)."""
    largest = float(np.abs(np.diag(system)).max())
    for shift in (0.0, 1e-14, 1e-12, 1e-10, 1e-8):
        try:
            return np.linalg.cholesky(system + shift * largest * np.eye(system.shape[0]))
        except np.linalg.LinAlgError:
            continue
    return None


@np.errstate(over="ignore", invalid="ignore")  # a non-finite step stops the iteration
def _direction(rows, factor, diagonal, point, residuals, rho_low, rho_up, rho_s):
    """The Newton step (Δa, Δz, Δz_low, Δz_up, Δs) to complementarities ρ."""
    a, up, s, y, z_low, z_up = point
    r_dual, r_eq, r_facet = residuals
    k = r_eq.size
    q = -r_dual + rho_low / a - rho_up / up
    b = np.concatenate([-r_eq, -r_facet + rho_s / y])
    rhs = b - rows @ (q / diagonal)
    dz = np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))
    da = (q + rows.T @ dz) / diagonal
    return da, dz, (rho_low - z_low * da) / a, (rho_up + z_up * da) / up, (rho_s - s * dz[k:]) / y


def _step_length(pairs) -> float:
    """The largest step ≤ 1 along each (value, change) pair that keeps every value positive,
    times the step-to-boundary factor."""
    alpha = 1.0
    for value, change in pairs:
        shrinking = change < 0.0
        if shrinking.any():
            alpha = min(alpha, float((-value[shrinking] / change[shrinking]).min()))
    return min(1.0, _STEP_TO_BOUNDARY * alpha)
