"""The design target read from gauss5.json and CSV files, and refused when ambiguous."""

import csv
import json

import numpy as np
import pytest

from exosim.app.profile_job import ProfileResult, gauss5_json
from exosim.errors import SettingError
from exosim.exo.design_target import read_target, target_grid_deg
from exosim.exo.params import load_parameters
from exosim.exo.profile import fit_gauss5, support_profile
from exosim.exo.skelex import DeviceSetting

SETTINGS = ((20, 160), (50, 200))


@pytest.fixture(scope="module")
def profiles():
    params = load_parameters()
    angles = np.arange(20.0, 201.0, 1.0)
    return [
        support_profile(DeviceSetting.from_mm(bc, ba), angles, params=params) for bc, ba in SETTINGS
    ]


def write_csv(path, profiles, *, settings=True, angles=None):
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            (["bc_mm", "ba_mm"] if settings else []) + ["shoulder_angle_deg", "support_torque_Nm"]
        )
        for p in profiles:
            for a, t in zip(p.angles_deg, p.support_torque_Nm, strict=True):
                if angles is None or angles[0] <= a <= angles[1]:
                    key = [f"{p.setting.bc_m * 1000:g}", f"{p.setting.ba_m * 1000:g}"]
                    writer.writerow((key if settings else []) + [f"{a:g}", f"{t:.6f}"])
    return path


def test_the_grid_runs_20_to_200_degrees():
    assert target_grid_deg(2.0).tolist() == list(range(20, 201, 2))
    with pytest.raises(SettingError, match="angle step must be positive"):
        target_grid_deg(0.0)


def test_gauss5_with_several_profiles_needs_an_index(tmp_path, profiles):
    path = tmp_path / "gauss5.json"
    fits = [ProfileResult(p, fit_gauss5(p.angles_deg, p.support_torque_Nm)) for p in profiles]
    path.write_text(gauss5_json(fits))
    with pytest.raises(SettingError, match=r"holds 2 profiles .*--setting-index 0–1"):
        read_target(path)
    target = read_target(path, setting_index=1)
    assert "B_c 50 mm, B_a 200 mm" in target.source
    # the five-term fit of the chain's torque, on the 2° grid
    chain = profiles[1].support_torque_Nm[::2]
    assert np.max(np.abs(target.torque_Nm - chain)) <= fits[1].fit.max_error_Nm + 1e-9
    with pytest.raises(SettingError, match="--setting-index 2 is not a profile"):
        read_target(path, setting_index=2)


def test_one_profile_needs_no_index(tmp_path, profiles):
    path = tmp_path / "one.json"
    fit = fit_gauss5(profiles[0].angles_deg, profiles[0].support_torque_Nm)
    path.write_text(json.dumps({"terms": fit.terms()}))
    assert read_target(path, step_deg=1.0).angles_deg.size == 181


def test_csv_by_setting_is_read_at_the_grid_angles(tmp_path, profiles):
    path = write_csv(tmp_path / "support_profile.csv", profiles)
    with pytest.raises(SettingError, match="holds 2 profiles"):
        read_target(path)
    target = read_target(path, setting_index=0)
    np.testing.assert_allclose(target.torque_Nm, profiles[0].support_torque_Nm[::2], atol=1e-6)


def test_a_csv_covering_part_of_the_range_gives_that_part(tmp_path, profiles):
    path = write_csv(tmp_path / "part.csv", profiles[:1], settings=False, angles=(60, 150))
    target = read_target(path)
    assert (target.angles_deg[0], target.angles_deg[-1]) == (60.0, 150.0)
    short = write_csv(tmp_path / "short.csv", profiles[:1], settings=False, angles=(60, 70))
    with pytest.raises(SettingError, match="only 6 angles"):
        read_target(short)


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("none.json", None, "does not exist"),
        ("empty.json", '{"bc_mm": 35}', "holds no profile"),
        ("broken.json", "{", "is not JSON"),
        ("bad.json", '{"terms": [{"a_Nm": 1}]}', "term 1 of the support profile"),
        ("columns.csv", "angle,torque\n20,1\n", "needs the columns shoulder_angle_deg"),
        (
            "twice.csv",
            "shoulder_angle_deg,support_torque_Nm\n20,1\n20,2\n",
            "gives one angle twice",
        ),
        ("word.csv", "shoulder_angle_deg,support_torque_Nm\n20,high\n", "'high' is not a finite"),
    ],
)
def test_a_bad_target_file_is_refused(tmp_path, name, text, message):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(SettingError, match=message):
        read_target(path)
