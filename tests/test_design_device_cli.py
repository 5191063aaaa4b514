"""`exosim design device`: the device it writes is the one other commands read, a rerun
resumes, and bad input is refused in one sentence with nothing written."""

import json
import shutil
import tomllib

import numpy as np
import pytest

from exosim.app import cli
from exosim.app.profile_job import ProfileResult, gauss5_json
from exosim.exo.params import load_parameters
from exosim.exo.profile import fit_gauss5, read_gauss5, support_profile
from exosim.exo.skelex import DeviceSetting
from tests.test_cli_imports import imported_by

CALIBRATED = load_parameters()
TRUE = CALIBRATED.with_values(
    EI_Nm2=CALIBRATED.EI_Nm2 * 1.12, cable_length_m=CALIBRATED.cable_length_m * 0.985
)


def gauss5_file(path, *settings_mm):
    """gauss5.json of the known device (TRUE) at each setting, as `exosim profile` writes it."""
    fits = []
    for bc, ba in settings_mm:
        profile = support_profile(DeviceSetting.from_mm(bc, ba), params=TRUE)
        fits.append(
            ProfileResult(profile, fit_gauss5(profile.angles_deg, profile.support_torque_Nm))
        )
    path.write_text(gauss5_json(fits))
    return path


def design_args(target, out):
    return [
        "design",
        "device",
        "--target",
        str(target),
        "--free",
        "EI_Nm2,cable_length_m",
        "--bc-mm",
        "40",
        "--ba-mm",
        "180",
        "--starts",
        "1",
        "--workers",
        "1",
        "--steps",
        "20",
        "--out",
        str(out),
        "--quiet",
    ]


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """One design run in a fresh interpreter: (its target, its output folder, its modules)."""
    folder = tmp_path_factory.mktemp("design")
    target = gauss5_file(folder / "target.json", (40, 180))
    out = folder / "out"
    return target, out, imported_by(*design_args(target, out))


def test_design_device_imports_no_mujoco(designed):
    _, _, modules = designed
    assert {"numpy", "scipy", "matplotlib"} <= modules
    assert not modules & {"mujoco", "myo_sim", "rerun", "dask"}


def test_the_written_device_is_the_known_one_and_what_profile_reads(designed, tmp_path):
    _, out, _ = designed
    assert sorted(p.name for p in out.iterdir()) == [
        "device.toml",
        "fit.json",
        "gauss5.json",
        "profile_fit.png",
        "starts",
    ]
    device = load_parameters(calibration=out / "device.toml")
    # the target is the five-term fit of the known device's profile, 1e-4 N·m off it
    assert device.EI_Nm2 == pytest.approx(TRUE.EI_Nm2, rel=1e-3)
    assert device.cable_length_m == pytest.approx(TRUE.cable_length_m, rel=1e-4)
    setting = tomllib.loads((out / "device.toml").read_text())["setting"]
    assert setting == {"bc_mm": 40, "ba_mm": 180}
    fit = json.loads((out / "fit.json").read_text())
    assert [s["index"] for s in fit["starts"]] == [0, 1] and set(fit["bounds"]) == {
        "EI_Nm2",
        "cable_length_m",
    }
    assert fit["best"]["rms_Nm"] < 1e-3 and fit["unreached"] == []
    # the device read back gives the torque fit.json reports
    angles = np.array(fit["target"]["angles_deg"])
    again = support_profile(DeviceSetting.from_mm(40, 180), angles, params=device)
    np.testing.assert_allclose(again.support_torque_Nm, fit["best"]["torque_Nm"], atol=1e-12)
    written = read_gauss5(out / "gauss5.json").torque_Nm(angles)
    np.testing.assert_allclose(written, again.support_torque_Nm, atol=1e-3)
    assert (out / "profile_fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    profile_out = tmp_path / "profile"
    args = ["profile", "--calibration", str(out / "device.toml"), "--bc-mm", "40", "--ba-mm"]
    assert cli.main([*args, "180", "--out", str(profile_out), "--json"]) == 0
    # `exosim profile` of device.toml writes the T(θ) the design wrote
    assert json.loads((profile_out / "gauss5.json").read_text()) == json.loads(
        (out / "gauss5.json").read_text()
    )


def test_a_rerun_reuses_the_stored_starts(designed, tmp_path, capsys):
    target, out, _ = designed
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    assert cli.main(design_args(target, copy)) == 0
    printed = capsys.readouterr().out
    assert "starts: 2 (2 reused from starts/)" in printed and "(0 in this run)" in printed
    assert (
        json.loads((copy / "fit.json").read_text())["best"]
        == json.loads((out / "fit.json").read_text())["best"]
    )


def test_a_dask_run_equals_the_local_one(designed, tmp_path):
    target, out, _ = designed
    args = design_args(target, tmp_path / "dask")
    args[args.index("--workers") + 1] = "2"  # a LocalCluster of two workers
    assert cli.main([*args, "--executor", "dask"]) == 0

    def fitted(folder):
        fit = json.loads((folder / "fit.json").read_text())
        starts = [{k: v for k, v in s.items() if k != "seconds"} for s in fit["starts"]]
        return fit["best"], starts

    assert fitted(tmp_path / "dask") == fitted(out)
    assert sorted(p.name for p in (tmp_path / "dask" / "starts").iterdir()) == sorted(
        p.name for p in (out / "starts").iterdir()
    )


@pytest.fixture(scope="module")
def two_profiles(tmp_path_factory):
    return gauss5_file(tmp_path_factory.mktemp("two") / "two.json", (20, 160), (50, 200))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--target": "missing.json"}, "does not exist"),
        ({"--target": "empty.json"}, "holds no profile"),
        ({"--target": "TWO"}, "holds 2 profiles"),
        ({"--free": "EI_Nm2,stiffness"}, "unknown: stiffness"),
        ({"--bound": "EI_Nm2=1:30"}, "not a range inside the manufacturable 3–60"),
        ({"--bc-mm": "60"}, "B_c (--bc-mm) = 60 mm is outside"),
        ({"--starts": "-1"}, "--starts must be at least 0"),
        ({"--workers": "0"}, "--workers must be at least 1"),
        ({"--scheduler": "tcp://127.0.0.1:1"}, "needs the dask executor"),
    ],
    ids=lambda v: next(iter(v)) if isinstance(v, dict) else None,
)
def test_bad_input_is_one_sentence_and_nothing_written(
    tmp_path, capsys, two_profiles, change, message
):
    (tmp_path / "empty.json").write_text('[{"bc_mm": 35}]')
    target = gauss5_file(tmp_path / "target.json", (40, 180))
    args = design_args(target, tmp_path / "out")
    for option, value in change.items():
        value = {"TWO": str(two_profiles)}.get(value, value)
        if value.endswith(".json"):
            value = str(tmp_path / value)
        if option in args:
            args[args.index(option) + 1] = value
        else:
            args += [option, value]
    assert cli.main(args) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert captured.err.startswith("exosim: error: ") and message in captured.err
    assert not (tmp_path / "out").exists()
