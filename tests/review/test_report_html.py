"""report.html of `exosim trial` and of a batch, read back with Python's HTML parser.

The trial is three seconds of the bundled screwing trial's markers, arms raised, in a
C3D file whose name holds HTML (``<script>``, ``&``, quotes), so that every place the
name reaches is checked for escaping.
"""

import dataclasses
import json
import platform
import shlex
import urllib.parse
from pathlib import Path

import mujoco
import numpy as np
import pytest
import scipy

from exosim.app.batch import run_batch
from exosim.app.cli import main
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, summary
from exosim.comparison.study import STUDY_REDUCTIONS_PCT
from exosim.dynamics.recruitment import SolveStatus
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot
from exosim.mocap.trial import Trial
from exosim.review.html_page import Provenance
from exosim.review.report_html import frame_intervals, trial_report_html
from tests.review.html_checks import Page, assert_self_contained, cell_value, parse, png_images

ROOT = Path(__file__).resolve().parents[2]
MOCAP_DIR = ROOT / "mocap"
NAME = 'held <script>alert("x&y")<script>\''  # no slash: it is a file name
SUMMARY_FIELDS = (
    "free_mean",
    "exo_mean",
    "reduction_pct_mean",
    "reduction_pct_sd",
    "reduction_pct_of_means",
    "below_floor",
)


@pytest.fixture(scope="module")
def marker_trial(tmp_path_factory) -> Path:
    """The screwing trial's markers from 8 to 11 s, as a C3D named `NAME`."""
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    frames = slice(800, 1100)
    path = tmp_path_factory.mktemp("trial") / f"{NAME}.c3d"
    write_c3d(
        path,
        Trial(
            name=path.stem,
            marker_labels=trial.marker_labels,
            markers_m=trial.markers_m[frames],
            rate_hz=trial.rate_hz,
        ),
    )
    return path


@pytest.fixture(scope="module")
def trial_run(marker_trial, tmp_path_factory, human):
    """`exosim trial` on the marker trial (ideal support): its folder and command line."""
    out = tmp_path_factory.mktemp("out") / "trial"
    argv = ["trial", str(marker_trial), "--support-mode", "ideal", "--no-register"]
    argv += ["--out", str(out), "--quiet"]
    assert main(argv) == 0
    return out, ["exosim", *argv]


@pytest.fixture(scope="module")
def report(trial_run) -> Page:
    return parse(trial_run[0] / "report.html")


@pytest.fixture(scope="module")
def written_summary(trial_run) -> dict:
    return json.loads((trial_run[0] / "summary.json").read_text())


def test_the_report_needs_nothing_from_outside(report, trial_run):
    assert_self_contained(report)
    images = png_images(report)
    figures = ("shoulder_angle.png", "anterior_deltoid.png", "gh_forces.png")
    assert images == [(trial_run[0] / name).read_bytes() for name in figures]
    links = [a["href"] for tag, a in report.tags if tag == "a"]
    assert links == ["frames_free.csv", "frames_exo.csv", "summary.json"]
    assert all((trial_run[0] / link).is_file() for link in links)


def test_the_summary_table_holds_summary_json_numbers(report, written_summary):
    rows = report.tables["summary"][1:]
    keys = [attributes["data-key"] for attributes in report.row_attrs["summary"][1:]]
    objects = [k for k, v in written_summary.items() if isinstance(v, dict) and "exo_mean" in v]
    assert keys == objects and len(keys) == 10  # both arms, five quantities each
    for key, row in zip(keys, rows, strict=True):
        expected = written_summary[key]
        for (attributes, shown), field in zip(row[1:7], SUMMARY_FIELDS, strict=True):
            value = cell_value(attributes)
            if expected[field] is None or np.isnan(expected[field]):
                assert value is None and shown == "—"
            else:
                assert value == expected[field], (key, field)
                digits = (
                    3 if key.startswith("anterior") and field in ("free_mean", "exo_mean") else 1
                )
                text = str(expected[field]) if field == "below_floor" else None
                assert shown == (text or f"{expected[field]:.{digits}f}"), (key, field)


def test_the_study_column_shows_the_published_values(report):
    shown = {
        attributes["data-key"]: row[7][1]
        for attributes, row in zip(
            report.row_attrs["summary"][1:], report.tables["summary"][1:], strict=True
        )
    }
    for key, study in STUDY_REDUCTIONS_PCT.items():
        for side_key in (key, key.replace("gh", "gh_l") if key.startswith("gh") else f"{key}_l"):
            assert shown[side_key] == f"{study.mean_pct:.2f} (SD {study.sd_pct:.2f})"
    assert shown["gh_magnitude"] == "—"  # the study gives no magnitude


def test_the_ik_residuals_are_summary_json_s(report, written_summary):
    ik = written_summary["inverse_kinematics"]
    table = {row[0][1]: cell_value(row[1][0]) for row in report.tables["ik"]}
    assert table == {
        "mean marker RMS [mm]": ik["marker_rms_mean_mm"],
        "largest marker RMS [mm]": ik["marker_rms_max_mm"],
        "at [s]": ik["marker_rms_max_at_s"],
        "largest marker error [mm]": ik["marker_error_max_mm"],
        "flagged frames": ik["flagged_frames"],
        "frames": 300,
    }


def test_the_frame_counts_are_summary_json_s(report, written_summary):
    counts = {
        (row[0][1], row[1][1].split(":")[0]): int(row[2][1]) for row in report.tables["frames"][1:]
    }
    for condition in ("free", "exo"):
        source = condition.capitalize()
        assert counts[source, "flagged"] == written_summary["flagged_frames"][condition]
        assert counts[source, "failed"] == written_summary["failed_frames"][condition]
        assert counts[source, "relaxed"] == written_summary["relaxed_frames"][condition]
    ik = written_summary["inverse_kinematics"]["flagged_frames"]
    assert counts["inverse kinematics", "flagged"] == ik
    assert ("device", "device equilibrium not converged") not in counts  # ideal: no device


def test_input_strings_are_escaped(report, trial_run):
    source = (trial_run[0] / "report.html").read_text(encoding="utf-8")
    assert "<script>" not in source and 'alert("' not in source
    assert [tag for tag, _ in report.tags if tag == "script"] == []
    stem = Path(trial_run[1][2]).stem
    assert report.texts["h1"] == f"exosim: {stem}" and report.texts["title"] == f"exosim: {stem}"
    facts = {row[0][1]: row[1][1] for row in report.tables["provenance"]}
    assert facts["trial file"] == trial_run[1][2]


def test_the_command_and_versions_are_those_that_ran(report, trial_run):
    assert report.texts["pre"] == shlex.join(trial_run[1])
    facts = {row[0][1]: row[1][1] for row in report.tables["provenance"]}
    assert facts["python"] == platform.python_version()
    assert facts["mujoco"] == mujoco.__version__ and facts["numpy"] == np.__version__
    assert facts["scipy"] == scipy.__version__ and facts["exosim"] == "0.1.0"
    assert len(facts["exosim commit"].split()[0]) == 40  # this checkout's commit


def test_frame_intervals_join_consecutive_frames():
    mask = np.array([0, 1, 1, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    times = np.arange(10) * 0.1
    assert frame_intervals(mask, times) == ((0.1, 0.2), (0.4, 0.4), (0.7000000000000001, 0.9))
    assert frame_intervals(np.zeros(4, dtype=bool), times[:4]) == ()


def test_failed_and_relaxed_frames_are_listed_as_time_ranges(human):
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    frames = (truth.times_s >= 8.0) & (truth.times_s < 9.0)
    angles = JointAngles(truth.names, truth.times_s[frames], truth.values[frames])
    result = compare(
        human,
        kinematics_from_angles(human, angles),
        "held",
        TrialSettings(support_mode=SupportMode.IDEAL),
    )
    status = result.exo.status.copy()
    status[10:15, 0] = SolveStatus.RELAXED
    status[40, 1] = SolveStatus.RELAXED
    status[60:72:2, 0] = SolveStatus.FAILED  # six single frames: five listed
    result = dataclasses.replace(result, exo=dataclasses.replace(result.exo, status=status))
    page = Page(trial_report_html(result, summary(result), {}, Provenance(command=("exosim",))))
    rows = {(r[0][1], r[1][1].split(":")[0]): (r[2][1], r[3][1]) for r in page.tables["frames"][1:]}
    t = result.exo.times_s
    assert rows["Exo", "relaxed"] == ("6", f"{t[10]:.2f}–{t[14]:.2f} s; {t[40]:.2f} s")
    listed = "; ".join(f"{t[i]:.2f} s" for i in range(60, 70, 2))
    assert rows["Exo", "failed"] == ("6", f"{listed}; and 1 more")
    assert rows["Free", "failed"] == ("0", "—")


def test_a_batch_of_a_marker_trial_reports_its_residuals(marker_trial, trial_run, tmp_path):
    """A batch task's summary keeps the inverse kinematics (the prepare task ships it); the
    batch report links to the task's report through the escaped, URL-quoted folder name."""
    config = tmp_path / "batch.toml"
    config.write_text(
        f'[batch]\nname = "marker"\ntrials = [{json.dumps(str(marker_trial))}]\nregister = false\n'
        '[batch.device]\nbc_mm = [35]\nba_mm = [160]\nsupport_mode = ["ideal"]\n'
    )
    out = tmp_path / "out"
    result = run_batch(config, out_dir=out, workers=1, quiet=True, command=("exosim", "batch"))
    assert not result.failed
    task_summary = result.records[0].summary
    alone = json.loads((trial_run[0] / "summary.json").read_text())
    assert task_summary["inverse_kinematics"] == alone["inverse_kinematics"]
    page = parse(result.report_html)
    assert_self_contained(page)
    links = [attributes["href"] for tag, attributes in page.tags if tag == "a"]
    assert len(links) == 1
    task_report = out / urllib.parse.unquote(links[0])
    assert task_report == out / marker_trial.stem / "bc35_ba160_ideal" / "report.html"
    task_page = parse(task_report)
    assert task_page.texts["pre"] == "exosim batch"
    facts = {row[0][1]: row[1][1] for row in task_page.tables["provenance"]}
    assert (
        facts["trial SHA-256"]
        == json.loads((task_report.parent / "task.json").read_text())["inputs"]["trial_sha256"]
    )
