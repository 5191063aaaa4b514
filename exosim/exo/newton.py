"""Damped Newton iteration for small dense systems, with a batched Jacobian.

The residual functions of the device model accept a batch of states (leading axes)
and evaluate them together, so the finite-difference Jacobian of an m-unknown system
costs one batched call of m + 1 states instead of m + 1 calls.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

__all__ = ["NewtonStatus", "solve_by_continuation", "solve_newton"]


@dataclasses.dataclass(frozen=True)
class NewtonStatus:
    """Outcome of a Newton solve.

    Attributes:
        converged: the residual fell below the tolerance.
        iterations: Newton steps taken.
        residual: final max-norm of the residual (units of the residual).
    """

    converged: bool
    iterations: int
    residual: float


def solve_newton(
    residual: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    *,
    tol: float = 1e-11,
    max_iterations: int = 40,
    relative_step: float = 1e-7,
) -> tuple[np.ndarray, NewtonStatus]:
    """Solve residual(x) = 0 from x0 by Newton's method with backtracking.

    Args:
        residual: maps states (..., m) to residuals (..., m); must accept a batch.
        x0: (m,) starting point.
        tol: convergence tolerance on the residual's max-norm.
        max_iterations: Newton steps before giving up.
        relative_step: finite-difference step, relative to max(1, |x_j|).

    Returns:
        The last iterate and its status; never raises for non-convergence.
    """
    x = np.array(x0, dtype=float)
    h = relative_step * np.maximum(1.0, np.abs(x))
    r = residual(x)
    norm = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else np.inf
    for iteration in range(max_iterations + 1):
        if norm < tol:
            return x, NewtonStatus(True, iteration, norm)
        if iteration == max_iterations or not np.isfinite(norm):
            break
        h = relative_step * np.maximum(1.0, np.abs(x))
        batch = x + np.diag(h)
        jacobian = ((residual(batch) - r) / h[:, None]).T
        try:
            step = np.linalg.solve(jacobian, -r)
        except np.linalg.LinAlgError:
            break
        for _ in range(30):  # backtrack until the residual decreases
            x_new = x + step
            r_new = residual(x_new)
            norm_new = float(np.max(np.abs(r_new))) if np.all(np.isfinite(r_new)) else np.inf
            if norm_new < norm or norm_new < tol:
                break
            step = step / 2
        else:
            break
        x, r, norm = x_new, r_new, norm_new
    return x, NewtonStatus(False, iteration, norm)


def solve_by_continuation(
    residual_at: Callable[[float], Callable[[np.ndarray], np.ndarray]],
    x0: np.ndarray,
    *,
    accept: Callable[[np.ndarray], bool] = lambda x: True,
    first_step: float = 0.25,
    smallest_step: float = 1e-4,
) -> tuple[np.ndarray, NewtonStatus]:
    """Follow the solution of residual_at(λ)(x) = 0 from λ = 0 (solved by x0) to 1.

    Steps grow by half after a success and halve after a failure (or after a
    solution that accept() refuses); gives up when the step falls below
    smallest_step.

    Returns:
        The solution at λ = 1 and its status; on failure, the last accepted point
        and a status with converged False.
    """
    x, done, step = np.array(x0, dtype=float), 0.0, first_step
    status = NewtonStatus(False, 0, np.inf)
    while step >= smallest_step:
        target = min(1.0, done + step)
        x_try, status = solve_newton(residual_at(target), x)
        if status.converged and accept(x_try):
            x, done = x_try, target
            if done == 1.0:
                return x, status
            step *= 1.5
        else:
            step /= 2
    return x, NewtonStatus(False, status.iterations, status.residual)
