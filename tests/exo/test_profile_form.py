"""The designed profile's forms: their limits hold on a dense grid, their Jacobians
match finite differences."""

import numpy as np
import pytest

from exosim.errors import SettingError
from exosim.exo.params import load_parameters
from exosim.exo.profile import setting_gauss5
from exosim.exo.profile_form import (
    Gauss5Form,
    PassiveLimits,
    SplineForm,
    device_settings,
    make_form,
)

DENSE_DEG = np.linspace(20.0, 200.0, 20001)
LIMITS = PassiveLimits(peak_Nm=6.0, max_slope_Nm_per_deg=0.2)


def _dense_violation(form, p, limits):
    torque = form.torque_Nm(p, DENSE_DEG)
    slope = np.gradient(torque, DENSE_DEG)  # independent of the form's own slope
    return max(
        -torque.min(),
        torque.max() - limits.peak_Nm,
        np.abs(slope).max() - limits.max_slope_Nm_per_deg,
    )


def test_spline_coefficients_within_the_limits_keep_the_whole_curve_within_them():
    form = SplineForm(9)
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = form.random_start(rng, LIMITS)
        assert (p >= 0).all() and (p <= LIMITS.peak_Nm).all()
        assert np.abs(form.difference @ p).max() <= LIMITS.max_slope_Nm_per_deg + 1e-12
        assert _dense_violation(form, p, LIMITS) <= 1e-6


def test_spline_constraints_are_the_slope_at_every_angle():
    """The linear constraints' coefficients bound dT/dθ (from SciPy's derivative)."""
    form = SplineForm(7)
    p = np.array([0.0, 1.0, 4.0, 6.0, 5.0, 2.0, 0.5])
    slope = form.slope_Nm_per_deg(p, DENSE_DEG)
    assert np.abs(slope).max() <= np.abs(form.difference @ p).max() + 1e-12
    np.testing.assert_allclose(
        slope, np.gradient(form.torque_Nm(p, DENSE_DEG), DENSE_DEG), atol=1e-4
    )


@pytest.mark.parametrize("covered", [(20.0, 126.0), (60.0, 126.0), (35.0, 200.0), (20.0, 200.0)])
def test_the_uncovered_coefficients_move_t_by_under_a_sixth_on_the_covered_angles(covered):
    """A coefficient is uncovered when a change in it moves T, anywhere in the covered
    range, by less than a sixth of that change (T linear in it; a dense grid)."""
    form = SplineForm(10)
    dense = np.linspace(*covered, 5001)
    p = np.full(form.size, 2.0)
    moved = []
    for j in range(form.size):
        step = np.zeros(form.size)
        step[j] = 1.0
        moved.append(np.abs(form.torque_Nm(p + step, dense) - form.torque_Nm(p, dense)).max())
    expected = [j for j, m in enumerate(moved) if m < 1.0 / 6.0]
    assert form.uncovered(covered) == expected
    if covered == (20.0, 200.0):
        assert expected == []
    if covered == (20.0, 126.0):
        assert expected == [7, 8, 9]  # the knots above 122.9°


def test_held_coefficients_stay_and_every_start_holds_the_limits():
    params = load_parameters()
    reference = SplineForm(10).start(setting_gauss5(device_settings(params)[7], params), LIMITS)
    held = {j: float(reference[j]) for j in (0, 7, 8, 9)}  # the fit meets the limits
    form = SplineForm(10).holding(held)
    assert form.bounds(LIMITS)[8] == (held[8], held[8]) and form.bounds(LIMITS)[3] == (0, 6.0)
    rng = np.random.default_rng(5)
    starts = [form.random_start(rng, LIMITS) for _ in range(30)]
    starts += [form.start(setting_gauss5(s, params), LIMITS) for s in device_settings(params)]
    for p in starts:
        assert [p[j] for j in held] == list(held.values())
        assert np.abs(form.difference @ p).max() <= LIMITS.max_slope_Nm_per_deg + 1e-12
        assert _dense_violation(form, p, LIMITS) <= 1e-6
        assert form.violation(p, LIMITS) <= 1e-9
    moved = starts[0].copy()
    moved[8] += 0.01
    assert form.violation(moved, LIMITS) == pytest.approx(0.01)


@pytest.mark.parametrize("form", [SplineForm(6), Gauss5Form()])
def test_jacobian_matches_finite_differences(form):
    params = load_parameters()
    p = form.start(setting_gauss5(device_settings(params)[2], params), LIMITS)
    angles = np.linspace(10.0, 210.0, 41)  # outside 20–200° the range's ends hold
    jacobian = form.jacobian(p, angles)
    h = 1e-6
    for j in range(form.size):
        step = np.zeros(form.size)
        step[j] = h
        numeric = (form.torque_Nm(p + step, angles) - form.torque_Nm(p - step, angles)) / (2 * h)
        np.testing.assert_allclose(jacobian[:, j], numeric, atol=1e-6)


def test_gauss5_slope_constraint_jacobian_matches_finite_differences():
    form = Gauss5Form()
    params = load_parameters()
    p = form.start(setting_gauss5(device_settings(params)[5], params), LIMITS)
    slope_constraint = form.constraints(LIMITS)[2]
    jacobian = slope_constraint["jac"](p)
    h = 1e-6
    for j in range(form.size):
        step = np.zeros(form.size)
        step[j] = h
        numeric = (slope_constraint["fun"](p + step) - slope_constraint["fun"](p - step)) / (2 * h)
        np.testing.assert_allclose(jacobian[:, j], numeric, atol=1e-6)


def test_device_limits_are_its_settings_largest_peak_and_slope():
    params = load_parameters()
    limits = PassiveLimits.of_device(params)
    grid = np.arange(20.0, 200.01, 0.25)
    fits = [setting_gauss5(s, params) for s in device_settings(params)]
    assert len(fits) == 8
    assert limits.peak_Nm == pytest.approx(max(f.torque_Nm(grid).max() for f in fits), rel=1e-3)
    slopes = [np.abs(np.gradient(f.torque_Nm(grid), grid)).max() for f in fits]
    assert limits.max_slope_Nm_per_deg == pytest.approx(max(slopes), rel=1e-2)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: make_form("pchip", knots=8), "Unknown --form 'pchip'"),
        (lambda: make_form("spline", knots=3), "--knots must be at least 4"),
        (
            lambda: PassiveLimits(peak_Nm=0.0, max_slope_Nm_per_deg=0.1),
            "--peak-Nm must be positive",
        ),
    ],
)
def test_bad_forms_and_limits_are_refused(make, message):
    with pytest.raises(SettingError, match=message.replace("(", r"\(")):
        make()
