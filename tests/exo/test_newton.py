"""The damped Newton solver and the continuation, on problems with known answers."""

import numpy as np
import pytest

from exosim.exo.newton import solve_by_continuation, solve_newton


def test_newton_finds_a_known_root_of_a_coupled_system():
    def residual(x):  # circle of radius 2 meets the line y = x at (√2, √2)
        return np.stack([x[..., 0] ** 2 + x[..., 1] ** 2 - 4, x[..., 0] - x[..., 1]], axis=-1)

    x, status = solve_newton(residual, np.array([1.0, 0.5]))
    assert status.converged and status.iterations < 10
    assert x == pytest.approx([np.sqrt(2), np.sqrt(2)], abs=1e-12)


def test_newton_reports_failure_instead_of_raising():
    _, status = solve_newton(lambda x: x**2 + 1.0, np.array([0.3]))  # no real root
    assert not status.converged
    assert status.residual >= 1.0


def test_continuation_follows_a_moving_root():
    def residual_at(fraction):  # root moves from 0 to 10
        return lambda x: np.arctan(x - 10.0 * fraction)

    x, status = solve_by_continuation(residual_at, np.array([0.0]))
    assert status.converged
    assert x == pytest.approx([10.0], abs=1e-10)


def test_continuation_respects_accept():
    x, status = solve_by_continuation(
        lambda f: lambda x: x - f, np.array([0.0]), accept=lambda x: x[0] < 0.5
    )
    assert not status.converged
    assert x[0] < 0.5
