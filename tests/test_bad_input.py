"""Bad input to every command: one sentence, exit status 1, nothing written, before any work."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.app import cli
from exosim.app.batch.config import load_batch_config
from exosim.app.outputs import LOCK_NAME
from exosim.errors import ModelError, SettingError, TrialError
from exosim.exo.profile import read_gauss5
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot, write_trc
from exosim.mocap.trial import Trial
from exosim.mocap.vertical import UpAxis, check_not_on_side, orient_trial
from exosim.model import HumanOptions, load_human
from exosim.model.markerset import load_marker_set

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
SCREWING = MOCAP_DIR / "overhead_screwing.c3d"
ANGLES = MOCAP_DIR / "overhead_screwing_truth.mot"


def refused(capsys, args, message, *untouched: Path):
    """`exosim ARGS` exits 1 with one line holding `message`, and leaves `untouched` as found."""
    before = {p: sorted(p.rglob("*")) if p.is_dir() else p.read_bytes() for p in untouched}
    assert cli.main([str(a) for a in args]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("exosim: error: ") and captured.err.count("\n") == 1
    assert message in captured.err
    for path, state in before.items():
        assert (sorted(path.rglob("*")) if path.is_dir() else path.read_bytes()) == state


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "afile"
    path.write_text("keep me\n")
    return path


# --- --out an existing file, or under a file ----------------------------------------------

OUT_COMMANDS = {
    "trial": ["trial", ANGLES, "--support-mode", "ideal"],
    "ik": ["ik", SCREWING],
    "synthesize": ["synthesize"],
    "demo": ["demo"],
    "profile": ["profile"],
}


@pytest.mark.parametrize("command", sorted(OUT_COMMANDS))
@pytest.mark.parametrize(
    ("where", "message"),
    [("file", "is a file, not a folder"), ("under", "cannot be a folder: ")],
)
def test_out_that_is_or_lies_under_a_file(capsys, tmp_path, a_file, command, where, message):
    out = a_file if where == "file" else a_file / "results"
    refused(capsys, [*OUT_COMMANDS[command], "--out", out], message, tmp_path)


# --- exosim trial: every option checked before the work -----------------------------------


def _profile_file(folder: Path, terms) -> Path:
    path = folder / "profile.json"
    path.write_text(json.dumps([{"terms": terms}]))
    return path


GOOD_TERM = {"a_Nm": 5.0, "b_deg": 90.0, "c_deg": 40.0}
TRIAL_CASES = {
    "rerun every 0": (["--rerun-every", "0", "--rerun", "{tmp}/r.rrd"], "--rerun-every must be"),
    "rerun not rrd": (["--rerun", "{tmp}/r.c3d"], "does not end in .rrd"),
    "rerun under a file": (["--rerun", "{tmp}/afile/r.rrd"], "afile is a file, not a folder"),
    "mcap every 0": (["--mcap-every", "0", "--mcap", "{tmp}/s.mcap"], "--mcap-every must be"),
    "workers 0": (["--workers", "0"], "--workers must be at least 1, not 0."),
    "mcap not mcap": (["--mcap", "{tmp}/s.rrd"], "s.rrd does not end in .mcap; give a file"),
    "mcap under a file": (["--mcap", "{tmp}/afile/s.mcap"], "afile is a file, not a folder"),
    "bc negative": (
        ["--bc-mm", "-5"],
        "B_c (--bc-mm) = -5 mm is outside the device's range 20–50 mm",
    ),
    "ba too long": (["--ba-mm", "250"], "B_a (--ba-mm) = 250 mm is outside the device's range"),
    "window outside": (
        ["--window-s", "30", "40"],
        "holds no frame of the trial overhead_screwing_truth",
    ),
    "profile a_Nm text": (
        ["--support-mode", "ideal", "--support-profile", "{profile:a_text}"],
        "a_Nm of term 1 of the support profile must be a number, not 'five'.",
    ),
    "profile no terms": (
        ["--support-mode", "ideal", "--support-profile", "{profile:empty}"],
        "the support profile has no terms",
    ),
    "profile zero width": (
        ["--support-mode", "ideal", "--support-profile", "{profile:zero_width}"],
        "c_deg of term 1 of the support profile is 0; a width must be positive.",
    ),
    "profile missing": (
        ["--support-mode", "ideal", "--support-profile", "{tmp}/none.json"],
        "Cannot read the support profile",
    ),
    "profile without ideal": (
        ["--support-profile", "{profile:good}"],
        "use --support-mode ideal with it",
    ),
    "mobl body worn": (
        ["--body", "mobl-arms"],
        "--body mobl-arms compares in the ideal support mode only",
    ),
    "mobl body with a height": (
        ["--body", "mobl-arms", "--support-mode", "ideal", "--subject-height-m", "1.6"],
        "--body mobl-arms has MoBL-ARMS's own size and masses",
    ),
}
PROFILES = {
    "a_text": [{**GOOD_TERM, "a_Nm": "five"}],
    "empty": [],
    "zero_width": [{**GOOD_TERM, "c_deg": 0}],
    "good": [GOOD_TERM],
}


@pytest.mark.parametrize("case", sorted(TRIAL_CASES))
def test_trial_options_are_refused_before_the_work(capsys, tmp_path, a_file, case):
    options, message = TRIAL_CASES[case]
    args = []
    for option in options:
        if option.startswith("{profile:"):
            option = str(_profile_file(tmp_path, PROFILES[option[9:-1]]))
        args.append(option.replace("{tmp}", str(tmp_path)))
    out = tmp_path / "out"
    refused(capsys, ["trial", ANGLES, *args, "--out", out], message, tmp_path)


def test_the_mobl_body_is_refused_for_a_marker_trial(capsys, tmp_path):
    args = ["trial", SCREWING, "--body", "mobl-arms", "--support-mode", "ideal"]
    refused(capsys, [*args, "--out", tmp_path / "out"], "takes a joint-angle trial", tmp_path)


def test_ik_refuses_no_workers_before_the_work(capsys, tmp_path):
    args = ["ik", SCREWING, "--workers", "-1", "--out", tmp_path / "out"]
    refused(capsys, args, "--workers must be at least 1, not -1.", tmp_path)


def test_an_mcap_that_is_a_folder_or_a_trial_before_time_zero(capsys, tmp_path):
    folder = tmp_path / "scene.mcap"
    folder.mkdir()
    args = ["trial", ANGLES, "--out", tmp_path / "out", "--mcap", folder]
    refused(capsys, args, f"--mcap {folder} is a folder; give a file name inside it.", tmp_path)
    truth = read_mot(ANGLES)
    early = tmp_path / "early.mot"
    write_mot(early, dataclasses.replace(truth, times_s=truth.times_s - 0.5))
    args = ["trial", early, "--out", tmp_path / "out", "--mcap", tmp_path / "s.mcap"]
    message = "starts at -0.5 s and MCAP's times cannot be negative; shift its times"
    refused(capsys, args, message, tmp_path)


def test_a_folder_given_as_a_trial(capsys, tmp_path):
    folder = tmp_path / "walk.c3d"
    folder.mkdir()
    for command in ("trial", "ik"):
        refused(capsys, [command, folder, "--out", tmp_path / "out"], "is a folder, not a trial")


def test_a_missing_marker_set_file(capsys, tmp_path):
    missing = tmp_path / "lab.toml"
    args = [SCREWING, "--markerset", missing, "--out", tmp_path / "out"]
    refused(capsys, ["ik", *args], f"The marker set file {missing} does not exist", tmp_path)


def test_a_trial_folder_in_use_is_refused(capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_NAME).write_text(json.dumps({"pid": os.getpid(), "host": os.uname().nodename}))
    args = ["trial", ANGLES, "--support-mode", "ideal", "--out", out]
    refused(capsys, args, f"Another exosim run (PID {os.getpid()}", out)


def test_ctrl_c_is_one_line_and_status_130(capsys, tmp_path, monkeypatch):
    def interrupted(job, **_):
        raise KeyboardInterrupt

    monkeypatch.setattr("exosim.app.trial_job.prepare_trial", interrupted)
    out = tmp_path / "new" / "out"
    assert cli.main(["trial", str(ANGLES), "--support-mode", "ideal", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "exosim: interrupted; no unfinished result was written.\n"
    assert list(tmp_path.iterdir()) == []  # the folders made for the run are gone again


def test_stale_staging_is_removed_by_the_next_run(tmp_path):
    out = tmp_path / "out"
    for leftover in (".trial-x1y2", ".profile-abc"):
        (out / leftover).mkdir(parents=True)
    (out / ".summary.0123456789ab.tmp.json").write_text("{")
    (out / ".keep").write_text("not ours")
    args = ["profile", "--bc-mm", "35", "--ba-mm", "160", "--step-deg", "10", "--out", str(out)]
    assert cli.main(args) == 0
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".keep"]


# --- the other commands ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["profile", "--step-deg", "1e-9"], "more than the 100000 allowed; use a larger step."),
        (["profile", "--to-deg", "inf"], "the sweep needs finite angles"),
        (["device", "check", "--figure", "{tmp}/out.c3d"], "does not end in .png"),
        (["device", "check", "--figure", "{tmp}/afile/a1.png"], "afile is a file, not a folder"),
        (["device", "check", "--links", "0"], "--links must be at least 1, got 0."),
        (["model", "export", "{tmp}/afile/human.xml"], "is a file, not a folder"),
        (
            ["model", "export", "{tmp}/h.xml", "--device", "skelex", "--bc-mm", "5"],
            "B_c (--bc-mm) = 5 mm",
        ),
    ],
)
def test_other_commands_refuse_bad_options(capsys, tmp_path, a_file, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if args[0] == "profile":
        args += ["--out", str(tmp_path / "out")]
    refused(capsys, args, message, tmp_path)


def test_trial_help_describes_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["trial", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "poly2 squared (OpenSim's)" in text and ".sto" in text
    for default in ("(default 35)", "(default 160)", "(default 1.75)", "default auto"):
        assert default in text


# --- the files themselves --------------------------------------------------------------------


def test_a_mot_with_both_mobl_arms_thorax_tilt_and_pelvis_tilt_is_refused(capsys, tmp_path):
    truth = read_mot(ANGLES)  # it holds pelvis_tilt
    assert "pelvis_tilt" in truth.names
    names = (*truth.names, "r_z")
    values = np.column_stack([truth.values, np.zeros(truth.times_s.size)])
    path = tmp_path / "two_tilts.mot"
    write_mot(path, JointAngles(names=names, times_s=truth.times_s, values=values))
    args = ["trial", path, "--support-mode", "ideal", "--out", tmp_path / "out"]
    refused(capsys, args, "hold both r_z (MoBL-ARMS's thorax tilt) and pelvis_tilt", tmp_path)


def test_a_mot_with_nan_rows_is_refused_naming_column_and_times(capsys, tmp_path):
    truth = read_mot(ANGLES)
    values = truth.values[:300].copy()
    values[100:120, truth.names.index("shoulder_elv_r")] = np.nan
    path = tmp_path / "gappy.mot"
    write_mot(path, JointAngles(names=truth.names, times_s=truth.times_s[:300], values=values))
    args = ["trial", path, "--support-mode", "ideal", "--out", tmp_path / "out"]
    message = "column shoulder_elv_r is not a number in 20 rows (t = 1–1.19 s)"
    refused(capsys, args, message, tmp_path)


def test_inf_coordinates_are_missing_and_counted(tmp_path):
    trial = read_trial(SCREWING)
    markers = trial.markers_m[:20].copy()
    markers[3:8, 0, 1] = np.inf
    path = tmp_path / "inf.c3d"
    write_c3d(path, dataclasses.replace(trial, markers_m=markers, analogs=np.zeros((0, 0))))
    read = read_trial(path)
    assert np.isnan(read.markers_m[3:8, 0]).all() and np.isfinite(read.markers_m[:3]).all()
    assert read.notes == (
        "5 marker position(s) in inf.c3d have an infinite coordinate; they are treated as missing.",
    )


@pytest.fixture(scope="module")
def standing():
    return load_human(HumanOptions(marker_set="plugingait_upper"))


def _y_up(trial: Trial) -> Trial:
    """The trial as OpenSim writes it: x forward, y up, z right."""
    to_y_up = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    return dataclasses.replace(trial, markers_m=trial.markers_m @ to_y_up.T)


def test_a_y_up_trc_is_found_and_turned_z_up(tmp_path, standing):
    trial = read_trial(SCREWING)
    trial = dataclasses.replace(trial, markers_m=trial.markers_m[:50], analogs=np.zeros((0, 0)))
    path = tmp_path / "opensim.trc"
    write_trc(path, _y_up(trial))
    turned = orient_trial(read_trial(path), standing)
    np.testing.assert_allclose(turned.markers_m, trial.markers_m, atol=1e-6, equal_nan=True)
    assert "vertical axis is y (found from the markers)" in turned.notes[0]
    assert orient_trial(trial, standing) is trial  # z-up stays as it is
    given = orient_trial(_y_up(trial), standing, UpAxis.Y)
    np.testing.assert_allclose(given.markers_m, trial.markers_m, atol=1e-12, equal_nan=True)


def test_a_subject_lying_down_is_refused(standing):
    trial = _y_up(read_trial(SCREWING))
    with pytest.raises(TrialError, match=r"With z up the subject of overhead_screwing lies down"):
        orient_trial(trial, standing, UpAxis.Z)


def test_a_trunk_on_its_side_is_refused(standing):
    qpos = np.tile(standing.default_qpos(), (5, 1))
    check_not_on_side(standing, qpos, "upright")
    model = standing.model
    free = model.jnt_qposadr[list(model.jnt_type).index(mujoco.mjtJoint.mjJNT_FREE)]
    on_side = np.zeros(4)  # the pelvis turned 90° about the forward axis
    mujoco.mju_mulQuat(
        on_side, [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0], qpos[0, free + 3 :][:4]
    )
    qpos[:, free + 3 : free + 7] = on_side
    with pytest.raises(TrialError, match="lies on its side"):
        check_not_on_side(standing, qpos, "lying")


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ('body = "torso"\npos_m = ["a", 0.1, 0.0]', "needs pos_m = [x, y, z], three numbers"),
        ('body = "torso"\npos_m = [0.1, 0.0]', "needs pos_m = [x, y, z]"),
        ('body = "torso"\npos_m = [0.0, 0.1, 0.0]\nweight = "high"', "has weight 'high'"),
        ("site = 7", 'needs site = "NAME", a string'),
        ('body = "spine"\npos_m = [0.0, 0.1, 0.0]', "is on body 'spine'"),
    ],
)
def test_marker_set_file_errors(tmp_path, entry, message):
    path = tmp_path / "lab.toml"
    path.write_text(f"[marker_set]\nname = 'lab'\n\n[markers.T10]\n{entry}\n")
    spec = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body name="torso"><geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ModelError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_marker_set(path, spec)


def test_support_profile_of_non_finite_values(tmp_path):
    path = tmp_path / "p.json"
    path.write_text('{"terms": [{"a_Nm": 1.0, "b_deg": NaN, "c_deg": 30.0}]}')
    with pytest.raises(SettingError, match="b_deg of term 1 of the support profile must be finite"):
        read_gauss5(path)


# --- batches -----------------------------------------------------------------------------------


def _batch_config(tmp_path, body: str) -> Path:
    folder = tmp_path / "trials"
    folder.mkdir()
    truth = read_mot(ANGLES)
    write_mot(
        folder / "short.mot",
        JointAngles(names=truth.names, times_s=truth.times_s[:100], values=truth.values[:100]),
    )
    config = tmp_path / "batch.toml"
    config.write_text(textwrap.dedent(body))
    return config


def test_a_trial_listed_twice_is_an_error(tmp_path):
    config = _batch_config(tmp_path, '[batch]\ntrials = ["trials/*.mot", "trials/short.mot"]\n')
    with pytest.raises(SettingError, match=r"is listed twice in \[batch\] of batch\.toml"):
        load_batch_config(config)


def test_a_batch_window_outside_a_trial_is_found_before_any_task(capsys, tmp_path):
    config = _batch_config(tmp_path, '[batch]\ntrials = ["trials/*.mot"]\nwindow_s = [5, 6]\n')
    out = tmp_path / "out"
    args = ["batch", config, "--out", out]
    refused(capsys, args, "window_s 5–6 s of batch.toml holds no frame of short", tmp_path)
    assert not out.exists()


WORKER_SCRIPT = """
import sys, time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
import os
from exosim.app.batch.local_executor import start_worker

if __name__ == "__main__":
    pool = ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=start_worker,
                               initargs=(os.getpid(),))
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 600)
    time.sleep(600)
"""


def test_local_workers_exit_when_the_batch_dies(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(WORKER_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 10
        while _running(worker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _running(worker)
    finally:
        parent.kill()


def _running(pid: int) -> bool:
    """The process exists and is not a zombie waiting to be reaped."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "State:\tZ" not in status
