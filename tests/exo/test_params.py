"""Reading the device parameters, and the calibration's bookkeeping."""

import math
import shutil

import numpy as np
import pytest

from exosim.errors import ModelError
from exosim.exo.calibrate import TARGETS, _refined_peak_deg, write_calibration
from exosim.exo.params import DEFAULT_PARAMS_PATH, load_parameters
from exosim.exo.profile import SupportProfile
from exosim.exo.skelex import DeviceSetting


def test_published_values_carry_through():
    p = load_parameters()
    assert p.beam_length_m == 0.400 and p.n_elements == 10
    assert (p.clamped_base_m, p.clamped_top_m) == (0.028, 0.029)
    assert math.degrees(p.v_angle_rad) == pytest.approx(140.0)
    assert p.bc_range_m == (0.020, 0.050) and p.ba_range_m == (0.160, 0.200)


def test_calibration_file_round_trips(tmp_path):
    params = load_parameters()
    shutil.copy(DEFAULT_PARAMS_PATH, tmp_path / "params.toml")
    write_calibration(params, [], path=tmp_path / "calibrated.toml")
    again = load_parameters(tmp_path / "params.toml")
    for name in ("EI_Nm2", "initial_curvature_per_m", "base_tilt_rad", "cable_length_m"):
        assert getattr(again, name) == pytest.approx(getattr(params, name), rel=1e-5)
    assert not list(tmp_path.glob("*.tmp"))


def test_missing_calibration_says_how_to_make_it(tmp_path):
    shutil.copy(DEFAULT_PARAMS_PATH, tmp_path / "params.toml")
    (tmp_path / "calibrated.toml").write_text("[calibrated]\nEI_Nm2 = 10\n")
    with pytest.raises(ModelError, match=r"Run `exosim calibrate` to write them\.$"):
        load_parameters(tmp_path / "params.toml")


def test_unknown_calibrated_key_is_refused(tmp_path):
    params = load_parameters()
    shutil.copy(DEFAULT_PARAMS_PATH, tmp_path / "params.toml")
    write_calibration(params, [], path=tmp_path / "calibrated.toml")
    path = tmp_path / "calibrated.toml"
    path.write_text(path.read_text().replace("[calibrated]\n", "[calibrated]\nEI_nm2 = 3\n"))
    with pytest.raises(ModelError, match=r"unknown \['EI_nm2'\]"):
        load_parameters(tmp_path / "params.toml")


def test_non_positive_stiffness_is_refused():
    with pytest.raises(
        ModelError, match=r"^Skelex parameter EI_Nm2 must be positive, got -1\.0\.$"
    ):
        load_parameters().with_values(EI_Nm2=-1.0)


def test_refined_peak_of_a_parabola_is_exact():
    angles = np.arange(20.0, 201.0, 2.0)
    force = 40.0 - 0.01 * (angles - 87.3) ** 2
    profile = SupportProfile(
        DeviceSetting(0.05, 0.16), angles, force, force, force, force, force, ()
    )
    assert _refined_peak_deg(profile) == pytest.approx(87.3, abs=1e-9)


def test_targets_name_their_source():
    assert all(t.source for t in TARGETS)
