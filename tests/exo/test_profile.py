"""Support profiles and the five-term Gaussian fit."""

import numpy as np
import pytest

from exosim.errors import SettingError
from exosim.exo.params import load_parameters
from exosim.exo.profile import (
    DEFAULT_ANGLES_DEG,
    Gauss5,
    fit_gauss5,
    setting_gauss5,
    support_profile,
)
from exosim.exo.skelex import DeviceSetting

ANGLES = np.arange(20.0, 201.0, 1.0)


def test_fit_recovers_an_exact_gauss5():
    truth = Gauss5(
        a_Nm=np.array([1.0, 4.0, 2.5, 1.5, 0.5]),
        b_deg=np.array([30.0, 70.0, 100.0, 140.0, 185.0]),
        c_deg=np.array([15.0, 25.0, 30.0, 20.0, 12.0]),
    )
    fit = fit_gauss5(ANGLES, truth.torque_Nm(ANGLES))
    assert fit.rms_error_Nm < 1e-6
    assert fit.torque_Nm(ANGLES) == pytest.approx(truth.torque_Nm(ANGLES), abs=1e-5)


def test_slope_matches_finite_differences():
    fit = Gauss5(
        a_Nm=np.array([1.0, -2.0, 3.0, 0.5, 1.0]),
        b_deg=np.array([40.0, 80.0, 90.0, 150.0, 170.0]),
        c_deg=np.array([10.0, 20.0, 35.0, 15.0, 40.0]),
    )
    h = 1e-5
    numeric = (fit.torque_Nm(ANGLES + h) - fit.torque_Nm(ANGLES - h)) / (2 * h)
    assert fit.torque_slope_Nm_per_deg(ANGLES) == pytest.approx(numeric, rel=1e-7, abs=1e-10)


def test_gauss5_fits_the_device_profile_closely():
    profile = support_profile(DeviceSetting.from_mm(35, 160), ANGLES)
    fit = fit_gauss5(ANGLES, profile.support_torque_Nm)
    peak = profile.support_torque_Nm.max()
    assert fit.rms_error_Nm < 0.01 * peak
    assert fit.max_error_Nm < 0.03 * peak
    fine = np.linspace(20, 200, 2001)  # smooth: no spikes between the fitted points
    assert np.max(np.abs(np.diff(fit.torque_Nm(fine)))) < 0.01 * peak


def test_a_settings_fit_is_computed_once_over_the_device_range():
    setting, params = DeviceSetting.from_mm(35, 160), load_parameters()
    fit = setting_gauss5(setting, params)
    profile = support_profile(setting, DEFAULT_ANGLES_DEG, params=params)
    expected = fit_gauss5(profile.angles_deg, profile.support_torque_Nm)
    assert fit.terms() == expected.terms()
    assert setting_gauss5(setting, params) is fit


def test_terms_round_trip():
    fit = Gauss5(np.arange(1.0, 6.0), np.arange(10.0, 60.0, 10.0), np.arange(5.0, 30.0, 5.0))
    again = Gauss5.from_terms(fit.terms())
    assert again.torque_Nm(ANGLES) == pytest.approx(fit.torque_Nm(ANGLES), rel=0, abs=0)


def test_profile_is_in_the_order_given():
    down = support_profile(DeviceSetting.from_mm(50, 160), ANGLES[::-1][:40])
    up = support_profile(DeviceSetting.from_mm(50, 160), ANGLES[::-1][:40][::-1])
    assert down.support_force_N[::-1] == pytest.approx(up.support_force_N, abs=1e-8)


def test_too_few_points_to_fit():
    with pytest.raises(SettingError, match=r"^a five-term Gaussian fit needs at least 15"):
        fit_gauss5(ANGLES[:10], ANGLES[:10])


def test_empty_sweep():
    with pytest.raises(SettingError, match=r"^the angle sweep is empty"):
        support_profile(DeviceSetting.from_mm(50, 160), [])
