"""A trial compared a run of frames at a time gives the whole trial's files."""

import csv
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from exosim.app.ik_job import choose_marker_set
from exosim.app.provenance import provenance
from exosim.app.trial_job import (
    TrialJob,
    compare_and_write_in_runs,
    compare_prepared,
    prepare_trial,
    write_trial_outputs,
)
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.comparison.runs import compare_in_runs, run_bounds
from exosim.mocap.calibration import fit_subject
from exosim.mocap.ik import MarkerIK
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.kinematics import (
    MarkerMotion,
    angle_motion,
    clean_markers,
    differentiate,
    kinematics_from_angles,
)
from exosim.mocap.markers import lowpass
from exosim.mocap.opensim_files import read_mot
from exosim.mocap.vertical import UpAxis, orient_trial
from exosim.model import HumanOptions, load_human
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos, qpos_from_coordinates
from tests.test_trial import MOCAP_DIR, _screwing_truth_mot

# What the recruitment's tolerance leaves free between two solves of one frame from
# inputs 1e-13 apart (tests/dynamics/test_recruitment_batch.py holds batch and frame to
# the same): activations, reserves [N·m], forces [N], residuals [N·m].
ATOL = {"activation": 1e-5, "reserve": 1e-4, "force": 5e-3, "residual": 5e-5}
RTOL_SUMMARY = 1e-5
RUNS = ((0, 120), (120, 377), (377, 500), (250, 251), (0, 1), (499, 500))  # of 500 frames


@pytest.fixture(scope="module")
def lowering_mot(tmp_path_factory):
    """Five seconds of the bundled screwing trial's true angles: the arms rise and fall."""
    return _screwing_truth_mot(tmp_path_factory.mktemp("mot"), "lowering", 5.0, 10.0)


@pytest.fixture(scope="module")
def lowering_c3d(tmp_path_factory):
    """Five seconds of the bundled recording's markers (the arms rise and fall), as a C3D."""
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    path = tmp_path_factory.mktemp("c3d") / "lowering_markers.c3d"
    write_c3d(path, dataclasses.replace(trial, markers_m=trial.markers_m[500:1000]))
    return path


@pytest.fixture(scope="module")
def lowering_markers(lowering_c3d):
    """The marker trial prepared as `exosim trial` prepares one compared in runs."""
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    return prepare_trial(TrialJob(trial_path=lowering_c3d, settings=settings), keep_markers=False)


def test_a_run_of_the_motion_equals_the_same_frames_of_the_whole_motion(human, lowering_mot):
    angles = read_mot(lowering_mot)
    motion = angle_motion(human, angles)
    whole = kinematics_from_angles(human, angles)
    for start, stop in RUNS:
        run = motion.frames(start, stop)
        np.testing.assert_array_equal(run.times_s, whole.times_s[start:stop])
        for name in ("qpos", "qvel", "qacc"):
            expected = getattr(whole, name)
            np.testing.assert_allclose(
                getattr(run, name),
                expected[start:stop],
                rtol=0,
                atol=1e-12 * np.abs(expected).max(),
                err_msg=name,
            )


def _table(path: Path) -> tuple[list[str], list[list[str]]]:
    rows = list(csv.reader(path.open()))
    return rows[0], rows[1:]


def _column_tolerance(name: str) -> float | None:
    """The tolerance of a numeric column; None for text (compared exactly)."""
    if name.startswith(("status_", "device_flag_reason")):
        return None
    if name.startswith("reserve_"):
        return ATOL["reserve"]
    if name.startswith("residual_"):
        return ATOL["residual"]
    if name.endswith("_N"):
        return ATOL["force"]
    if name.endswith(("_deg", "_Nm")) or name in ("time_s", "flagged", "device_flagged"):
        return 1e-9
    return ATOL["activation"]


def _assert_same_tables(expected: Path, found: Path) -> None:
    header, rows = _table(expected)
    found_header, found_rows = _table(found)
    assert found_header == header and len(found_rows) == len(rows)
    for column, name in enumerate(header):
        tolerance = _column_tolerance(name)
        left = [row[column] for row in rows]
        right = [row[column] for row in found_rows]
        if tolerance is None:
            assert right == left, name
        else:
            np.testing.assert_allclose(
                np.array(right, float), np.array(left, float), rtol=0, atol=tolerance, err_msg=name
            )


def _numbers(data: dict, prefix: str = ""):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from _numbers(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def _assert_same_summaries(expected: Path, found: Path) -> None:
    left = dict(_numbers(json.loads(expected.read_text())))
    right = dict(_numbers(json.loads(found.read_text())))
    assert right.keys() == left.keys()
    for key, value in left.items():
        if isinstance(value, float):
            assert right[key] == pytest.approx(value, rel=RTOL_SUMMARY, abs=1e-9), key
        else:
            assert right[key] == value, key


def test_a_marker_trial_in_runs_writes_the_files_of_its_whole_comparison(
    lowering_markers, tmp_path
):
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    made_by = provenance(["exosim", "trial"])
    whole = compare_prepared(lowering_markers, settings)
    write_trial_outputs(whole, tmp_path / "whole", provenance=made_by)
    compare_and_write_in_runs(
        lowering_markers, settings, tmp_path / "runs", provenance=made_by, run_frames=180
    )
    for name in ("frames_free.csv", "frames_exo.csv"):
        _assert_same_tables(tmp_path / "whole" / name, tmp_path / "runs" / name)
    _assert_same_summaries(tmp_path / "whole" / "summary.json", tmp_path / "runs" / "summary.json")
    assert "inverse_kinematics" in json.loads((tmp_path / "runs" / "summary.json").read_text())


@pytest.mark.parametrize(
    ("mode", "window_s", "run_frames"),
    [(SupportMode.IDEAL, None, 180), (SupportMode.PROFILE, (6.0, 7.0), 90)],
)
def test_runs_write_the_files_the_whole_comparison_writes(
    lowering_mot, tmp_path, mode, window_s, run_frames
):
    settings = TrialSettings(support_mode=mode, window_s=window_s)
    prepared = prepare_trial(TrialJob(trial_path=lowering_mot, settings=settings))
    if mode is SupportMode.PROFILE:  # the worn device costs: 2 s of the trial, 3 runs
        prepared = type(prepared)(
            prepared.name,
            prepared.human,
            prepared.kinematics.frames(50, 250),
            prepared.sides,
            None,
        )
    made_by = provenance(["exosim", "trial"])
    whole = compare_prepared(prepared, settings)
    write_trial_outputs(whole, tmp_path / "whole", provenance=made_by)
    outcome, written = compare_and_write_in_runs(
        prepared, settings, tmp_path / "runs", provenance=made_by, run_frames=run_frames
    )
    assert sorted(p.name for p in written) == sorted(p.name for p in (tmp_path / "whole").iterdir())
    for name in ("frames_free.csv", "frames_exo.csv"):
        _assert_same_tables(tmp_path / "whole" / name, tmp_path / "runs" / name)
    _assert_same_summaries(tmp_path / "whole" / "summary.json", tmp_path / "runs" / "summary.json")
    assert outcome.comparison.free.muscles == ("DELT1", "DELT1_l")
    assert not any(p.name.startswith(".trial-") for p in (tmp_path / "runs").iterdir())


def test_each_run_is_at_most_run_frames_long_and_the_kept_result_covers_every_frame(
    human, lowering_mot
):
    motion = angle_motion(human, read_mot(lowering_mot))
    lengths = []
    kept = compare_in_runs(
        human,
        motion,
        "lowering",
        TrialSettings(support_mode=SupportMode.IDEAL),
        muscles=("DELT1", "SUPSP"),
        on_run=lambda index, result: lengths.append((index, result.free.times_s.size)),
        run_frames=200,
    )
    assert lengths == [(0, 200), (1, 200), (2, 100)]
    np.testing.assert_array_equal(kept.kinematics.times_s, motion.times_s)
    assert kept.free.activations.shape == (500, 2) and kept.exo.gh_N.shape == (500, 2, 3)
    assert kept.kinematics.qpos.shape == (500, 0) and kept.device is None


def test_two_processes_write_the_files_one_process_writes(lowering_mot, tmp_path):
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    prepared = prepare_trial(TrialJob(trial_path=lowering_mot, settings=settings))
    made_by = provenance(["exosim", "trial"])
    counted = []
    for workers in (1, 2):
        compare_and_write_in_runs(
            prepared,
            settings,
            tmp_path / str(workers),
            provenance=made_by,
            run_frames=120,
            workers=workers,
            progress=counted.append,
        )
    for name in ("frames_free.csv", "frames_exo.csv", "summary.json"):
        assert (tmp_path / "2" / name).read_text() == (tmp_path / "1" / name).read_text(), name
    assert sum(counted) == 2 * 500  # every frame counted once in each run


@pytest.mark.parametrize(
    ("n_frames", "workers", "lengths"),
    [
        (2000, 2, [1000, 1000]),
        (2000, 1, [2000]),
        (600, 2, [500, 100]),
        (12_000, 2, [5000] * 2 + [2000]),
    ],
)
def test_runs_cover_every_frame_once_and_give_each_process_one(n_frames, workers, lengths):
    bounds = run_bounds(n_frames, workers=workers)
    assert [stop - start for start, stop in bounds] == lengths
    assert bounds[0][0] == 0 and bounds[-1][1] == n_frames
    assert all(a[1] == b[0] for a, b in itertools.pairwise(bounds))


def _whole_kinematics(human, qpos, rate_hz):
    """q, q̇, q̈ of a whole trial's poses as the trial's motion was made before its runs:
    every coordinate of every frame filtered at once, then differentiated."""
    model = human.model
    coordinates = coordinates_from_qpos(model, qpos)
    coordinates[:, 3:6] = np.unwrap(coordinates[:, 3:6], axis=0)  # the pelvis angles
    filtered = lowpass(coordinates, rate_hz=rate_hz, cutoff_hz=6.0)
    names = coordinate_names(model)
    smoothed = qpos_from_coordinates(model, human.coupling, names, filtered, default_qpos=qpos[0])
    return (smoothed, *differentiate(model, smoothed, rate_hz))


def test_a_run_of_a_marker_motion_is_the_whole_inverse_kinematics_motion_bit_for_bit(
    lowering_c3d, lowering_markers
):
    # The steps as the job took them before it cleaned the markers once, let the
    # recording's go and made the motion run by run: each on the whole trial.
    trial = read_trial(lowering_c3d)
    options = HumanOptions(marker_set=choose_marker_set(trial.marker_labels))
    trial = orient_trial(trial, load_human(options), UpAxis.AUTO)
    fit = fit_subject(options, clean_markers(trial), scale=False)
    ik = MarkerIK(fit.human, trial.marker_labels).solve(clean_markers(trial).markers_m)
    expected = _whole_kinematics(fit.human, ik.qpos, trial.rate_hz)
    motion = lowering_markers.motion
    assert isinstance(motion, MarkerMotion) and lowering_markers.trial.markers_m.size == 0
    np.testing.assert_array_equal(motion.ik.qpos, ik.qpos)
    np.testing.assert_array_equal(motion.ik.marker_error_m, ik.marker_error_m)
    for start, stop in RUNS:
        run = motion.frames(start, stop)
        np.testing.assert_array_equal(run.times_s, trial.times_s[start:stop])
        for name, whole in zip(("qpos", "qvel", "qacc"), expected, strict=True):
            np.testing.assert_array_equal(getattr(run, name), whole[start:stop], err_msg=name)
    assert lowering_markers.kinematics.ik is motion.ik
