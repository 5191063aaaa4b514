"""`exosim design setting`: against an exhaustive `exosim batch` of the same grid, the combined
objective by hand, the refinement and its resuming, failed tasks and bad input.

The designs run on two 60-frame cuts of the bundled screwing trial's true angles (arms
held overhead, arms being lowered), ideal mode, one worker.
"""

import csv
import json
import math
from pathlib import Path

import pytest

from exosim.app.batch.tasks import TaskRecord, TaskStatus
from exosim.app.cli import main
from exosim.app.design.setting_job import (
    REFINE_TOLERANCE_MM,
    SettingDesign,
    run_design_setting,
)
from exosim.app.design.setting_table import COMBINED, best_settings, setting_rows
from exosim.comparison.objectives import OBJECTIVES
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
CUTS_S = {"held": (8.0, 8.6), "lowering": (16.6, 17.2)}
WEIGHTS = {"deltoid": 1.0, "opposition": 20.0, "gh_mean": 0.001}
BATCH_TOML = """
[batch]
name = "exhaustive"
trials = ["trials/*.mot"]

[batch.device]
bc_mm = [20, 50]
ba_mm = [160, 200]
support_mode = ["ideal"]
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("design")
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    (folder / "trials").mkdir()
    for name, (start, end) in CUTS_S.items():
        frames = (truth.times_s >= start) & (truth.times_s < end)
        cut = JointAngles(truth.names, truth.times_s[frames], truth.values[frames])
        write_mot(folder / "trials" / f"{name}.mot", cut)
    return folder


def _trials(folder: Path) -> tuple[Path, ...]:
    return tuple(folder / "trials" / f"{name}.mot" for name in CUTS_S)


@pytest.fixture(scope="module")
def design(folder):
    """The 2 × 2 grid on both trials, through the command line."""
    out = folder / "design"
    argv = ["design", "setting", *map(str, _trials(folder)), "--bc-mm", "20,50"]
    argv += ["--support-mode", "ideal", "--workers", "1", "--quiet", "--out", str(out)]
    argv += ["--objective", ",".join(f"{k}={v:g}" for k, v in WEIGHTS.items())]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def exhaustive(folder):
    """The same grid through `exosim batch` and its own TOML config: summary.csv's rows."""
    (folder / "batch.toml").write_text(BATCH_TOML)
    out = folder / "exhaustive"
    assert (
        main(["batch", str(folder / "batch.toml"), "--workers", "1", "--quiet", "--out", str(out)])
        == 0
    )
    return _rows(out / "summary.csv")


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def _per_setting_means(summary_rows: list[dict]) -> dict[tuple[float, float], dict[str, float]]:
    """Each objective column of summary.csv, the mean over the trials of each setting."""
    groups: dict[tuple[float, float], list[dict]] = {}
    for row in summary_rows:
        assert row["status"] == "ok"
        groups.setdefault((float(row["bc_mm"]), float(row["ba_mm"])), []).append(row)
    return {
        key: {
            name: sum(float(r[f"objectives_{name}"]) for r in rows) / len(rows)
            for name in OBJECTIVES
        }
        for key, rows in groups.items()
    }


def test_the_best_settings_are_those_of_the_exhaustive_batch(design, exhaustive):
    means = _per_setting_means(exhaustive)
    assert len(means) == 4
    best = json.loads((design / "best.json").read_text())["best"]
    for name in OBJECTIVES:
        expected = min(means, key=lambda key: means[key][name])
        assert (best[name]["bc_mm"], best[name]["ba_mm"]) == expected, name
        assert best[name]["value"] == pytest.approx(means[expected][name], rel=1e-12)
    combined = {k: sum(w * v[n] for n, w in WEIGHTS.items()) for k, v in means.items()}
    expected = min(combined, key=combined.get)
    assert (best[COMBINED]["bc_mm"], best[COMBINED]["ba_mm"]) == expected


def test_settings_csv_holds_the_batch_s_columns_averaged_over_the_trials(design, exhaustive):
    means = _per_setting_means(exhaustive)
    rows = _rows(design / "settings.csv")
    assert {(float(r["bc_mm"]), float(r["ba_mm"])) for r in rows} == set(means)
    for row in rows:
        expected = means[(float(row["bc_mm"]), float(row["ba_mm"]))]
        assert row["trials"] == "2" and row["failed"] == "0" and row["source"] == "grid"
        assert row["support_mode"] == "ideal"
        for name in OBJECTIVES:
            assert float(row[name]) == pytest.approx(expected[name], rel=1e-12), name


def test_the_combined_objective_is_the_weighted_sum_of_the_table(design):
    for row in _rows(design / "settings.csv"):
        by_hand = sum(weight * float(row[name]) for name, weight in WEIGHTS.items())
        assert float(row[COMBINED]) == pytest.approx(by_hand, rel=1e-12)


def test_the_deltoid_reduction_is_the_tasks_mean_over_arms_and_trials(design):
    for row in _rows(design / "settings.csv"):
        folder = f"bc{row['bc_mm']}_ba{row['ba_mm']}_ideal"
        per_trial = []
        for trial in CUTS_S:
            summary = json.loads((design / "batch" / trial / folder / "summary.json").read_text())
            arms = [
                summary[k]["reduction_pct_mean"] for k in ("anterior_deltoid", "anterior_deltoid_l")
            ]
            per_trial.append(sum(arms) / 2)
        assert float(row["deltoid_reduction_pct"]) == pytest.approx(sum(per_trial) / 2, rel=1e-12)


def test_the_design_writes_its_files_and_the_batch_s(design):
    names = {p.name for p in design.iterdir()}
    assert {"settings.csv", "best.json", "tradeoff.png", "batch"} <= names
    assert not [n for n in names if n.startswith(".")]  # no staging left, no lock
    assert (design / "tradeoff.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    batch = json.loads((design / "batch" / "batch.json").read_text())
    assert batch["counts"] == {"tasks": 8, "ok": 8, "failed": 0, "reused": 0}
    data = json.loads((design / "best.json").read_text())
    assert data["objective"] == WEIGHTS and data["refine"] is None and data["settings"] == 4


def _task_files(batch_dir: Path) -> dict[str, int]:
    return {
        str(p.relative_to(batch_dir)): p.stat().st_mtime_ns for p in batch_dir.rglob("task.json")
    }


def test_refine_searches_inside_the_bracket_and_a_rerun_starts_no_task(folder):
    held = (folder / "trials" / "held.mot",)
    design = SettingDesign(
        held, bc_mm=(44.0, 50.0), ba_mm=(160.0,), support_mode=SupportMode.IDEAL, refine=True
    )
    out = folder / "refine"
    first = run_design_setting(design, out_dir=out, workers=1, quiet=True)
    refined = [r for r in first.rows if r.source == "refine"]
    assert refined and all(44.0 < r.bc_mm < 50.0 for r in refined)
    best = first.best[COMBINED]
    assert best.combined == min(r.combined for r in first.rows)
    evaluated = [r.bc_mm for r in first.rows]
    below = max((x for x in evaluated if x < best.bc_mm), default=44.0)
    above = min((x for x in evaluated if x > best.bc_mm), default=50.0)
    assert above - below <= REFINE_TOLERANCE_MM  # the search's last bracket round the best
    summary = _rows(out / "batch" / "summary.csv")  # the batch's reports list every setting
    assert len(summary) == len(first.rows)
    assert json.loads((out / "best.json").read_text())["refine"]["evaluated"] == len(refined)

    tasks = _task_files(out / "batch")
    again = run_design_setting(design, out_dir=out, workers=1, quiet=True)
    assert _task_files(out / "batch") == tasks  # every task reused, none written again
    assert [(r.bc_mm, r.combined) for r in again.rows] == [
        (r.bc_mm, r.combined) for r in first.rows
    ]


def _record(bc_mm, trial, objectives, *, failed=False, reduction=(50.0, 30.0)):
    settings = TrialSettings(bc_mm=bc_mm, ba_mm=160.0, support_mode=SupportMode.IDEAL)
    if failed:
        return TaskRecord(trial, f"{trial}/x", settings, TaskStatus.FAILED, error="bad")
    summary = {
        "objectives": objectives,
        "anterior_deltoid": {"reduction_pct_mean": reduction[0]},
        "anterior_deltoid_l": {"reduction_pct_mean": reduction[1]},
    }
    return TaskRecord(trial, f"{trial}/x", settings, TaskStatus.OK, summary=summary)


def test_a_setting_with_a_failed_trial_is_reported_and_cannot_be_best():
    values = dict.fromkeys(OBJECTIVES, 0.5)
    better = dict.fromkeys(OBJECTIVES, 0.1)
    records = [
        _record(20.0, "a", values),
        _record(20.0, "b", dict.fromkeys(OBJECTIVES, 0.3), reduction=(10.0, 20.0)),
        _record(50.0, "a", better),
        _record(50.0, "b", better, failed=True),
    ]
    rows = setting_rows(records, {"deltoid": 2.0}, source="grid")
    assert [r.failed for r in rows] == [0, 1]
    assert rows[0].objectives["deltoid"] == pytest.approx(0.4)  # each trial weighs the same
    assert rows[0].combined == pytest.approx(0.8)
    assert rows[0].deltoid_reduction_pct == pytest.approx((40.0 + 15.0) / 2)
    assert all(math.isnan(v) for v in rows[1].objectives.values()) and not rows[1].complete
    assert all(row is rows[0] for row in best_settings(rows).values())


def test_with_every_setting_failed_the_command_reports_and_exits_1(folder, capsys):
    bad = folder / "bad.c3d"
    bad.write_bytes(b"\0" * 2048)
    out = folder / "failing"
    argv = ["design", "setting", str(bad), "--bc-mm", "35", "--ba-mm", "160"]
    assert (
        main([*argv, "--support-mode", "ideal", "--workers", "1", "--quiet", "--out", str(out)])
        == 1
    )
    row = _rows(out / "settings.csv")[0]
    assert row["failed"] == "1" and row["deltoid"] == "" and row[COMBINED] == ""
    data = json.loads((out / "best.json").read_text())
    assert all(value is None for value in data["best"].values())
    assert data["failed_settings"] == [{"bc_mm": 35.0, "ba_mm": 160.0, "failed": 1}]
    assert "best combined: none" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--objective", "fatigue"], "Unknown objective 'fatigue'; choose from deltoid"),
        (["--objective", "deltoid=lots"], "The weight of deltoid is 'lots', not a number"),
        (["--bc-mm", ","], "--bc-mm lists no value"),
        (["--ba-mm", "160,160"], "--ba-mm lists 160 twice"),
        (["--bc-mm", "15"], "B_c (--bc-mm) = 15 mm is outside the device's range 20–50 mm"),
        (["--ba-mm", "250"], "B_a (--ba-mm) = 250 mm is outside the device's range 160–200 mm"),
        (["--bc-mm", "2O"], "--bc-mm '2O' is not a comma-separated list of numbers"),
        (["--window-s", "30", "40"], "The window 30–40 s holds no frame of the trial held.mot"),
        (["--workers", "0"], "The number of workers must be at least 1, not 0."),
        (["--scheduler", "tcp://127.0.0.1:1"], "A scheduler address needs the dask executor"),
    ],
)
def test_bad_input_is_one_sentence_and_writes_nothing(folder, tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    argv = ["design", "setting", str(folder / "trials" / "held.mot"), "--out", str(out), *extra]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"exosim: error: {message}") and err.count("\n") == 1
    assert not out.exists()


def test_no_trial_a_missing_one_or_two_of_one_name_are_refused(folder, tmp_path, capsys):
    held = folder / "trials" / "held.mot"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "held.mot").write_bytes(held.read_bytes())
    cases = [
        ([], "No trial given"),
        ([str(tmp_path / "missing.mot")], f"trial file {tmp_path / 'missing.mot'} does not exist"),
        ([str(held), str(tmp_path / "other" / "held.mot")], "Two trials are named 'held'"),
    ]
    for trials, message in cases:
        assert main(["design", "setting", *trials, "--out", str(tmp_path / "out")]) == 1
        assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_on_dask_the_design_equals_the_batch_s_tasks(folder, exhaustive):
    held = (folder / "trials" / "held.mot",)
    design = SettingDesign(held, bc_mm=(20.0, 50.0), ba_mm=(160.0,), support_mode=SupportMode.IDEAL)
    result = run_design_setting(
        design, out_dir=folder / "dask", executor="dask", workers=1, quiet=True
    )
    tasks = {
        float(r["bc_mm"]): r for r in exhaustive if r["trial"] == "held" and r["ba_mm"] == "160"
    }
    assert [row.bc_mm for row in result.rows] == [20.0, 50.0]
    for row in result.rows:
        for name in OBJECTIVES:
            assert row.objectives[name] == float(tasks[row.bc_mm][f"objectives_{name}"]), name
