"""The `exosim` command line: outputs, and one clear sentence for bad input."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exosim.app.cli import main
from exosim.app.profile_job import CSV_COLUMNS
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.opensim_files import read_mot
from exosim.mocap.trial import Trial


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "exosim.app.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_profile_writes_table_fits_and_figures(tmp_path, capsys):
    out = tmp_path / "profile"
    code = main(
        [
            "profile",
            "--bc-mm",
            "20,50",
            "--ba-mm",
            "160",
            "--step-deg",
            "5",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert [(s["bc_mm"], s["ba_mm"]) for s in summary] == [(20, 160), (50, 160)]
    for key in (
        "max_support_force_N",
        "max_support_angle_deg",
        "max_support_torque_Nm",
        "gauss5_rms_error_Nm",
    ):
        assert all(isinstance(s[key], float) for s in summary)
    with (out / "support_profile.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == 2 * 37  # 20°..200° every 5°
    peak_row = max(
        (r for r in rows if r["bc_mm"] == "50"), key=lambda r: float(r["support_force_N"])
    )
    assert float(peak_row["support_force_N"]) == pytest.approx(
        summary[1]["max_support_force_N"], abs=1e-5
    )
    fits = json.loads((out / "gauss5.json").read_text())
    assert len(fits) == 2 and len(fits[0]["terms"]) == 5
    assert set(fits[0]["terms"][0]) == {"a_Nm", "b_deg", "c_deg"}
    assert (out / "support_force.png").stat().st_size > 0
    assert (out / "beam_shapes.png").stat().st_size > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging left


def test_profile_prints_a_table(tmp_path, capsys):
    assert main(["profile", "--bc-mm", "35", "--ba-mm", "160", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "max F_a N" in text and "wrote" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--bc-mm", "60"],
            "B_c (--bc-mm) = 60 mm is outside the device's range 20–50 mm; choose a value "
            "inside it.",
        ),
        (
            ["--ba-mm", "100"],
            "B_a (--ba-mm) = 100 mm is outside the device's range 160–200 mm; choose a value "
            "inside it.",
        ),
        (
            ["--from-deg", "10"],
            "shoulder angle 10° is outside the device's reachable range 20°–200°.",
        ),
        (["--step-deg", "0"], "the angle step must be positive, got 0°."),
        (
            ["--step-deg", "30"],
            "the sweep has 7 angles but the five-term Gaussian fit needs "
            "at least 15; use a smaller step.",
        ),
    ],
)
def test_bad_input_is_one_sentence_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "never"
    result = run("profile", *args, "--out", str(out))
    assert result.returncode == 1
    assert result.stderr == f"exosim: error: {message}\n"
    assert result.stdout == ""
    assert not out.exists()


def test_malformed_list_is_a_usage_error(tmp_path):
    result = run("profile", "--bc-mm", "twenty", "--out", str(tmp_path))
    assert result.returncode == 2
    assert "is not a comma-separated list of numbers" in result.stderr
    assert "Traceback" not in result.stderr


def test_calibrate_rejects_bad_counts():
    result = run("calibrate", "--workers", "0")
    assert result.returncode == 1
    assert result.stderr == "exosim: error: --workers must be at least 1, got 0.\n"


MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def test_ik_writes_angles_and_residuals(tmp_path, capsys, human):
    out = tmp_path / "ik"
    trial = MOCAP_DIR / "arm_elevation_sweep.c3d"
    assert main(["ik", str(trial), "--out", str(out), "--no-register"]) == 0
    text = capsys.readouterr().out
    assert "2100 frames at 100 Hz, marker set plugingait_upper" in text
    assert "0 frames flagged" in text
    angles = read_mot(out / "arm_elevation_sweep_ik.mot")
    truth = read_mot(MOCAP_DIR / "arm_elevation_sweep_truth.mot")
    assert angles.names == truth.names
    elevation = np.degrees(angles.coordinate("shoulder_elv_r"))
    assert elevation.min() == pytest.approx(20.0, abs=2.0)
    assert elevation.max() == pytest.approx(180.0, abs=3.0)
    with (out / "arm_elevation_sweep_ik_residuals.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == ("time_s", "rms_mm", "max_mm", "flagged")
    assert len(rows) == 2100 and float(rows[-1]["time_s"]) == pytest.approx(20.99)
    assert max(float(r["rms_mm"]) for r in rows) < 5.0


def _trial_without(labels, tmp_path):
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    keep = [i for i, label in enumerate(trial.marker_labels) if label not in labels]
    path = tmp_path / "trimmed.c3d"
    write_c3d(
        path,
        Trial(
            name="trimmed",
            marker_labels=tuple(trial.marker_labels[i] for i in keep),
            markers_m=trial.markers_m[:50, keep],
            rate_hz=trial.rate_hz,
        ),
    )
    return path


@pytest.mark.parametrize(
    ("make_input", "message"),
    [
        (lambda d: _write(d / "notes.c3d", b"not a c3d file at all" * 40), "not a C3D file"),
        (lambda d: SHARED_DATA / "c3d_formats" / "pc_real.c3d", "No bundled marker set"),
        (
            lambda d: _trial_without({"RWRA", "RWRB", "RFRM", "RFIN"}, d),
            "Markers RFRM, RWRA, RWRB, RFIN of the marker set 'Plug-in Gait upper body' are "
            "missing from the whole trial",
        ),
        (
            lambda d: _write(
                d / "zero_rate.trc",
                b"PathFileType\t4\t(X/Y/Z)\tzero_rate.trc\n"
                b"DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
                b"OrigDataStartFrame\tOrigNumFrames\n0\t0\t2\t1\tmm\t0\t1\t2\n"
                b"Frame#\tTime\tC7\t\t\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n2\t0\t1\t2\t3\n",
            ),
            "rate",
        ),
    ],
)
def test_ik_bad_input_is_one_sentence_and_writes_nothing(tmp_path, capsys, make_input, message):
    source = tmp_path / "in"
    source.mkdir()
    path = make_input(source)
    if not path.exists():
        pytest.skip(f"{path} not available")
    out = tmp_path / "out"
    assert main(["ik", str(path), "--out", str(out), "--no-register"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("exosim: error: ") and message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists() or list(out.iterdir()) == []


def _write(path, data):
    path.write_bytes(data)
    return path


def test_device_check_json_has_the_documented_keys(capsys):
    assert main(["device", "check", "--bc-mm", "35", "--ba-mm", "160", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [set(row) for row in rows] == [
        {
            "bc_mm",
            "chain_error_pct_max",
            "single_revolute_error_pct_max",
            "mechanism_vs_profile_pct_max",
            "energy_error_pct",
        }
    ]
    assert rows[0]["chain_error_pct_max"] < 1.0 < rows[0]["single_revolute_error_pct_max"]
    assert rows[0]["mechanism_vs_profile_pct_max"] < 5.0
    assert main(["device", "check", "--bc-mm", "70"]) == 1
    assert "outside the device's range" in capsys.readouterr().err


def test_the_demo_finds_its_bundled_trial():
    """Regression: after exosim/demo.py moved to exosim/app/, the demo looked for its trial
    under exosim/mocap/ and `make demo` failed."""
    from exosim.app.demo import DEMO_TRIAL

    assert DEMO_TRIAL == MOCAP_DIR / "overhead_screwing.c3d"
    assert DEMO_TRIAL.is_file()
