"""`exosim trial`: Free against Exo, its files, and its refusals."""

import json
from pathlib import Path

import numpy as np
import pytest

from exosim.cli import main
from exosim.mocap import JointAngles, read_mot, write_mot
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.pipeline import TrialSettings, compare, summary, support_torque

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"


@pytest.fixture(scope="module")
def held_arms_mot(tmp_path_factory):
    """Two seconds of the bundled screwing trial's true angles, arms raised."""
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    frames = (truth.times_s >= 8.0) & (truth.times_s < 10.0)
    path = tmp_path_factory.mktemp("mot") / "held_arms.mot"
    write_mot(
        path,
        JointAngles(names=truth.names, times_s=truth.times_s[frames], values=truth.values[frames]),
    )
    return path


def test_zero_support_gives_identical_conditions(human, held_arms_mot, tmp_path):
    flat = tmp_path / "zero.json"
    flat.write_text(json.dumps([{"terms": [{"a_Nm": 0.0, "b_deg": 90.0, "c_deg": 10.0}] * 5}]))
    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    result = compare(human, kinematics, "held", TrialSettings(support_profile=flat))
    np.testing.assert_array_equal(result.exo.activations, result.free.activations)
    np.testing.assert_array_equal(result.exo.gh_N, result.free.gh_N)


def test_the_device_lowers_the_deltoid_by_its_torque(human, held_arms_mot):
    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    settings = TrialSettings()
    result = compare(human, kinematics, "held", settings)
    fit = support_torque(settings)
    elevation = result.free.shoulder_elevation_deg
    np.testing.assert_allclose(result.exo.exo_torque_Nm, fit.torque_Nm(elevation), rtol=1e-12)
    assert (result.exo.exo_torque_Nm > 3.0).all()  # 100–120° of elevation: near the peak
    data = summary(result)
    assert data["anterior_deltoid"]["reduction_pct_mean"] > 5.0
    assert data["gh_magnitude"]["exo_mean"] < data["gh_magnitude"]["free_mean"]
    assert data["frames"] == 200 and data["setting"]["bc_mm"] == 35.0


def test_cli_writes_tables_summary_and_figures(held_arms_mot, tmp_path, capsys, human):
    out = tmp_path / "out"
    code = main(["trial", str(held_arms_mot), "--window-s", "8.5", "9.5", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "anterior deltoid" in printed and "flagged frames" in printed
    assert sorted(p.name for p in out.iterdir()) == [
        "anterior_deltoid.png",
        "frames_exo.csv",
        "frames_free.csv",
        "gh_forces.png",
        "shoulder_angle.png",
        "summary.json",
    ]
    data = json.loads((out / "summary.json").read_text())
    for key in ("anterior_deltoid", "gh_infero_superior", "gh_antero_posterior"):
        assert set(data[key]) == {"free_mean", "exo_mean", "reduction_pct_mean", "reduction_pct_sd"}
    assert {"anterior_deltoid_l", "gh_l_distraction", "flagged_frames"} <= set(data)
    assert data["window_s"][0] >= 8.5 and data["window_s"][1] <= 9.5
    header = (out / "frames_exo.csv").read_text().splitlines()[0].split(",")
    for column in ("time_s", "shoulder_flexion_deg", "DELT1", "DELT1_l", "gh_distraction_N"):
        assert column in header
    assert len((out / "frames_exo.csv").read_text().splitlines()) == 201


def test_mobl_names_drive_the_right_arm(human, held_arms_mot, tmp_path):
    truth = read_mot(held_arms_mot)
    keep = ["elv_angle_r", "shoulder_elv_r", "shoulder_rot_r", "elbow_flexion_r", "pro_sup_r"]
    path = tmp_path / "mobl.mot"
    write_mot(
        path,
        JointAngles(
            names=tuple(name.removesuffix("_r") for name in keep),
            times_s=truth.times_s,
            values=np.column_stack([truth.coordinate(name) for name in keep]),
        ),
    )
    out = tmp_path / "out"
    assert main(["trial", str(path), "--out", str(out)]) == 0
    data = json.loads((out / "summary.json").read_text())
    assert "anterior_deltoid" in data and "anterior_deltoid_l" not in data


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--window-s", "30", "40"], "holds no frame of the trial"),
        (["--bc-mm", "60"], "outside the device's range"),
        (["--window-s", "5", "4"], "is empty; give START < END"),
    ],
)
def test_bad_settings_are_refused_and_write_nothing(held_arms_mot, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["trial", str(held_arms_mot), *args, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_bad_support_profile_file_is_refused(held_arms_mot, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "out"
    assert (
        main(["trial", str(held_arms_mot), "--support-profile", str(bad), "--out", str(out)]) == 1
    )
    assert "Cannot read the support profile" in capsys.readouterr().err
    assert not out.exists()


def test_emg_mapping_compares_a_channel_and_refuses_a_missing_one(tmp_path, capsys, human):
    from exosim.mocap import Trial, read_trial, write_c3d

    source = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    frames = slice(800, 1000)  # arms raised
    rate = 1000.0
    t = np.arange(200 * 10) / rate
    rng = np.random.default_rng(0)
    emg = rng.standard_normal(t.size) * (1.0 + 0.5 * np.sin(2 * np.pi * 1.0 * t))
    trial = Trial(
        name="with_emg",
        marker_labels=source.marker_labels,
        markers_m=source.markers_m[frames],
        rate_hz=source.rate_hz,
        analog_labels=("Delt_ant",),
        analogs=emg[:, None],
        analog_rate_hz=rate,
    )
    path = tmp_path / "with_emg.c3d"
    write_c3d(path, trial)
    out = tmp_path / "missing"
    assert main(["trial", str(path), "--emg", "Delt_post=DELT3", "--out", str(out)]) == 1
    assert "channel 'Delt_post', which with_emg does not have (its analog channels: Delt_ant)" in (
        capsys.readouterr().err
    )
    assert not out.exists()
    out = tmp_path / "out"
    assert (
        main(["trial", str(path), "--emg", "Delt_ant=DELT1", "--no-register", "--out", str(out)])
        == 0
    )
    data = json.loads((out / "summary.json").read_text())
    row = data["emg"][0]
    assert (row["channel"], row["muscle"]) == ("Delt_ant", "DELT1")
    assert set(row["free"]) == {"correlation", "lag_s", "rms_difference"}
    assert -1.0 <= row["free"]["correlation"] <= 1.0 and abs(row["exo"]["lag_s"]) <= 0.2
