"""Newton's method on a stack of static-optimisation duals, with array operations.

`recruitment._DualNewton` for n problems at once: each problem's rows (its k equations,
then its held stability facets, padded with zero rows to the stack's longest set) and
right-hand sides, the same dual (value, gradient, curvature) and the same iteration
(Newton's step, Armijo backtracking, the same tolerances and limits). A problem leaves
the working stack as soon as it converges or fails, so the arrays shrink as the
iterations go. The backtracking tries the step's halvings a block at a time (the
block's candidates evaluated together): each problem keeps the first that passes
Armijo's test, as trying them one by one would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exosim.dynamics.recruitment import (
    RecruitmentSettings,
    activation_slope,
    primal_activations,
)

__all__ = ["StackedDual", "maximise_stack"]

# The step's halvings tried after the full step, in blocks, down to 2⁻³³ (the last
# above 1e-10); few at first: most steps pass after one or two.
_HALVINGS = tuple(
    0.5 ** np.arange(first, last) for first, last in ((1, 2), (2, 4), (4, 10), (10, 34))
)


@dataclass(frozen=True)
class StackedDual:
    """The duals of n problems.

    Attributes:
        rows: (n, K, m) the equations' gains, then minus the held facets (zero rows:
            padding) [N·m or N per unit activation].
        rhs: (n, K) the targets, then minus the held facets' limits [N·m, N].
        padding: (n, K) 1 on padded rows, 0 elsewhere.
        k: the number of equations (the first k rows).
        power: the criterion's exponent, 2 or 3.
        settings: reserves and tolerances.
    """

    rows: np.ndarray
    rhs: np.ndarray
    padding: np.ndarray
    k: int
    power: float
    settings: RecruitmentSettings

    def subset(self, keep: np.ndarray) -> StackedDual:
        """The problems `keep` (a mask or indices) alone."""
        return StackedDual(
            self.rows[keep], self.rhs[keep], self.padding[keep], self.k, self.power, self.settings
        )

    def primal(self, z: np.ndarray) -> np.ndarray:
        """(n, m) the activations minimising each Lagrangian at multipliers `z` (n, K)."""
        return primal_activations((z[:, None, :] @ self.rows)[:, 0], self.power)

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The duals' values (n, T), gradients (n, T, K) and primals (n, T, m) at T
        points `z` (n, T, K) of each problem."""
        r, w = self.settings.reserve_Nm, self.settings.reserve_weight
        a = primal_activations(z @ self.rows, self.power)
        x = r * z[..., : self.k] / (2.0 * w)
        gradient = self.rhs[:, None, :] - a @ self.rows.swapaxes(1, 2)
        gradient[..., : self.k] -= r * x
        cost = (a * a).sum(axis=-1) if self.power == 2.0 else (a * a * a).sum(axis=-1)
        value = cost + w * (x * x).sum(axis=-1) + (z * gradient).sum(axis=-1)
        return value, gradient, a

    def curvature(self, a: np.ndarray) -> np.ndarray:
        """(n, K, K) the duals' negative Hessians (positive definite) at primals `a`
        (n, m); 1 on the padded rows' diagonal."""
        slope = activation_slope(a, self.power)
        hessian = (self.rows * slope[:, None, :]) @ self.rows.swapaxes(1, 2)
        diagonal = np.einsum("nii->ni", hessian)  # a writable view
        diagonal[:, : self.k] += self.settings.reserve_Nm**2 / (2.0 * self.settings.reserve_weight)
        diagonal += 1e-12 + self.padding
        return hessian

    def tolerance(self) -> np.ndarray:
        """(n, K) the gradient's tolerance: each block (equations [N·m], facets [N]) to
        its own right-hand side's scale, as `recruitment._DualNewton` takes it."""
        k, base = self.k, self.settings.tolerance_Nm
        tolerance = np.empty_like(self.rhs)
        tolerance[:, :k] = base * np.maximum(1.0, np.abs(self.rhs[:, :k]).max(axis=1))[:, None]
        facets = np.abs(self.rhs[:, k:]).max(axis=1, initial=0.0)
        tolerance[:, k:] = base * np.maximum(1.0, facets)[:, None]
        return tolerance


def maximise_stack(dual: StackedDual, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton's method from `z` (n, K): the maximisers (n, K), the iterations (n,) and
    whether each converged (n,) (not: its system singular, no ascent found along its
    step, or its iterations spent)."""
    n, max_iterations = z.shape[0], dual.settings.max_iterations
    z_out, iterations = z.copy(), np.full(n, max_iterations)
    converged = np.zeros(n, dtype=bool)
    value, g, a = (array[:, 0] for array in dual.evaluate(z[:, None, :]))
    # The problems still iterating (indices into the stack) and their arrays.
    work = _Working(np.arange(n), dual, dual.tolerance(), z.copy(), value, g, a)
    for iteration in range(1, max_iterations + 1):
        done = (np.abs(work.g) < work.tolerance).all(axis=1)
        z_out[work.index[done]], converged[work.index[done]] = work.z[done], True
        iterations[work.index[done]] = iteration - 1
        work = work.keep(~done)
        if not work.index.size:
            return z_out, iterations, converged
        step, solvable = _solve(work.dual.curvature(work.a), work.g)
        iterations[work.index[~solvable]] = iteration
        work, step = work.keep(solvable), step[solvable]
        stalled = _line_search(work.dual, work.z, work.value, work.g, work.a, step)
        iterations[work.index[stalled]] = iteration
        work = work.keep(~stalled)
    z_out[work.index] = work.z
    converged[work.index] = (np.abs(work.g) < work.tolerance).all(axis=1)
    return z_out, iterations, converged


@dataclass(frozen=True)
class _Working:
    """The problems still iterating: their indices in the stack, duals, tolerances
    (n, K), multipliers (n, K), dual values (n,), gradients (n, K) and primals (n, m)."""

    index: np.ndarray
    dual: StackedDual
    tolerance: np.ndarray
    z: np.ndarray
    value: np.ndarray
    g: np.ndarray
    a: np.ndarray

    def keep(self, keep: np.ndarray) -> _Working:
        """The problems `keep` (a mask) alone; itself when that is all of them."""
        if keep.all():
            return self
        arrays = (self.tolerance, self.z, self.value, self.g, self.a)
        return _Working(self.index[keep], self.dual.subset(keep), *(x[keep] for x in arrays))


def _line_search(
    dual: StackedDual,
    z: np.ndarray,
    value: np.ndarray,
    g: np.ndarray,
    a: np.ndarray,
    step: np.ndarray,
) -> np.ndarray:
    """Armijo backtracking along each `step`, updating z, value, g and a in place;
    (n,) where no step above 1e-10 of Newton's ascends (the system singular)."""
    slope = (g * step).sum(axis=1)
    # The full step for every problem, without gathering them.
    full = z + step
    values, gradients, primals = (x[:, 0] for x in dual.evaluate(full[:, None, :]))
    passes = values >= value + 1e-4 * slope
    wide = passes[:, None]
    np.copyto(z, full, where=wide)
    np.copyto(g, gradients, where=wide)
    np.copyto(a, primals, where=wide)
    np.copyto(value, values, where=passes)
    pending = np.flatnonzero(~passes)
    for t in _HALVINGS:
        if not pending.size:
            break
        candidates = z[pending, None, :] + t[None, :, None] * step[pending, None, :]
        values, gradients, primals = dual.subset(pending).evaluate(candidates)
        passes = values >= value[pending, None] + 1e-4 * t[None, :] * slope[pending, None]
        found = passes.any(axis=1)
        first = np.argmax(passes[found], axis=1)
        taken = pending[found]
        z[taken], value[taken] = candidates[found, first], values[found, first]
        g[taken], a[taken] = gradients[found, first], primals[found, first]
        pending = pending[~found]
    stalled = np.zeros(z.shape[0], dtype=bool)
    stalled[pending] = True
    return stalled


def _solve(matrices: np.ndarray, vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each system's solution (n, K), and which were solvable (n,): all at once, or
    one by one where LAPACK finds one singular."""
    try:
        solutions = np.linalg.solve(matrices, vectors[:, :, None])[:, :, 0]
        return solutions, np.ones(len(vectors), dtype=bool)
    except np.linalg.LinAlgError:
        solutions, solvable = np.zeros_like(vectors), np.ones(len(vectors), dtype=bool)
        for i, (matrix, vector) in enumerate(zip(matrices, vectors, strict=True)):
            try:
                solutions[i] = np.linalg.solve(matrix, vector)
            except np.linalg.LinAlgError:
                solvable[i] = False
        return solutions, solvable
