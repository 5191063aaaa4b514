"""`exosim batch`: the config's checks, the local and Dask executors, resume, isolation.

The batches run on one 250-frame cut of the bundled screwing trial's true angles and a
file of random bytes named .c3d, at two settings: four tasks, two of which fail.
"""

import contextlib
import csv
import io
import json
import os
import pickle
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exosim.app import cli
from exosim.app.batch import (
    Executor,
    TaskStatus,
    batch_lock,
    dask_executor,
    run_batch,
    run_batch_command,
)
from exosim.app.batch.config import load_batch_config
from exosim.app.batch.lock import LOCK_NAME
from exosim.app.batch.plan import (
    batch_inputs,
    code_sha256,
    inputs_hash,
    plan_tasks,
    task_inputs,
    tree_sha256,
    trial_hashes,
)
from exosim.app.batch.progress import BatchProgress
from exosim.app.batch.reports import LEADING_COLUMNS
from exosim.app.batch.tasks import KILL_ONCE_ENV, Prepared, prepare_task
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.dynamics.recruitment import Criterion
from exosim.errors import ExosimError, ModelError, SettingError
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from tests.opensim_cases import CASES_DIR
from tests.review.html_checks import assert_self_contained, cell_value, parse

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
CONFIG = """
[batch]
name = "probe"
trials = ["trials/*.mot", "bad.c3d"]
window_s = [8.2, 10.2]

[batch.device]
bc_mm = [20, 50]
ba_mm = [160]
support_mode = ["ideal"]
"""
BAD_C3D_ERROR = "is not a C3D file (its header lacks the key byte 0x50"
FILES = [
    "anterior_deltoid.png",
    "frames_exo.csv",
    "frames_free.csv",
    "gh_forces.png",
    "report.html",
    "shoulder_angle.png",
    "summary.json",
    "task.json",
]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A batch folder: batch.toml, trials/held_arms.mot (250 frames) and bad.c3d."""
    folder = tmp_path_factory.mktemp("batch")
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    frames = (truth.times_s >= 8.0) & (truth.times_s < 10.5)
    (folder / "trials").mkdir()
    write_mot(
        folder / "trials" / "held_arms.mot",
        JointAngles(names=truth.names, times_s=truth.times_s[frames], values=truth.values[frames]),
    )
    (folder / "bad.c3d").write_bytes(np.random.default_rng(0).bytes(4096))
    (folder / "batch.toml").write_text(CONFIG)
    return folder


class _Terminal(io.StringIO):
    """A captured stderr that says it is a terminal, so the batch draws its bar."""

    def isatty(self) -> bool:
        return True


@pytest.fixture(scope="module")
def local_run(folder):
    """The local batch on two workers, and what its progress bar wrote to stderr."""
    stderr = _Terminal()
    with contextlib.redirect_stderr(stderr):
        result = run_batch(folder / "batch.toml", out_dir=folder / "out-local-2", workers=2)
    return result, stderr.getvalue()


@pytest.fixture(scope="module")
def two_workers(local_run):
    return local_run[0]


def _config(folder: Path, text: str) -> Path:
    path = folder / "batch.toml"
    path.write_text(text)
    return path


def _assert_same_task_files(out: Path, reference: Path) -> None:
    """Every computed task's tables and summary are byte for byte the reference's."""
    for setting in ("bc20_ba160_ideal", "bc50_ba160_ideal"):
        for name in ("frames_free.csv", "frames_exo.csv", "summary.json"):
            path = Path("held_arms") / setting / name
            assert (out / path).read_bytes() == (reference / path).read_bytes(), path


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


# --- the config ---------------------------------------------------------------------------


def test_config_names_every_trial_and_setting(folder, tmp_path):
    text = CONFIG.replace('"trials/*.mot", "bad.c3d"', f'"trials/*.mot", "{folder}/bad.c3d"')
    text = text.replace("ba_mm = [160]", "ba_mm = [160, 200]")
    text = text.replace('name = "probe"', 'name = "probe"\ncriterion = "minmax"\nstability = false')
    text += '[batch.subject]\nheight_m = 1.62\nmass_kg = 58\nsex = "female"\n'
    (tmp_path / "trials").symlink_to(folder / "trials")
    config = load_batch_config(_config(tmp_path, text))
    assert [p.name for p in config.trials] == ["bad.c3d", "held_arms.mot"]
    assert all(p.is_absolute() for p in config.trials)
    assert [(s.bc_mm, s.ba_mm) for s in config.settings] == [
        (20.0, 160.0),
        (20.0, 200.0),
        (50.0, 160.0),
        (50.0, 200.0),
    ]
    assert {(s.criterion, s.stability, s.window_s) for s in config.settings} == {
        (Criterion.MINMAX, False, (8.2, 10.2))
    }
    assert (config.subject.height_m, config.subject.mass_kg, config.subject.sex) == (
        1.62,
        58.0,
        "female",
    )
    assert config.name == "probe" and config.marker_set is None and config.register


def test_config_defaults(tmp_path):
    (tmp_path / "a.mot").write_text("")
    config = load_batch_config(_config(tmp_path, '[batch]\ntrials = ["a.mot"]\n'))
    assert config.name == "batch"
    assert config.settings == (TrialSettings(),)


MOBL = '[batch]\ntrials = ["a.mot"]\n[batch.device]\nsupport_mode = ["ideal"]\n[batch.subject]\n'
BAD_CONFIGS = [
    (MOBL + 'body = "opensim"\n', "body in [batch.subject] of batch.toml must be 'subject' or"),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.subject]\nbody = "mobl-arms"\n',
        'body = "mobl-arms" in [batch.subject] of batch.toml compares in the ideal support',
    ),
    (
        MOBL + 'body = "mobl-arms"\nmass_kg = 80\n',
        "has MoBL-ARMS's own size and masses; leave out mass_kg.",
    ),
    (
        "[batch]\ntrials = []\n",
        "[batch] of batch.toml names no trials; list paths or globs, e.g. "
        'trials = ["mocap/*.c3d"].',
    ),
    (
        '[batch]\nname = "x"\n',
        "[batch] of batch.toml names no trials",
    ),
    (
        '[batch]\ntrials = ["trials/*.c4d"]\n',
        "The trial pattern 'trials/*.c4d' in [batch] of batch.toml matches no file",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.device]\nbcmm = [20]\n',
        "Unknown key 'bcmm' in [batch.device] of batch.toml; the known keys are bc_mm, ba_mm, "
        "support_mode.",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\nwindow = [1, 2]\n',
        "Unknown key 'window' in [batch] of batch.toml; the known keys are name, trials,",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[device]\nbc_mm = [20]\n',
        "Unknown key 'device' in top level of batch.toml; the known keys are batch.",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.device]\nbc_mm = "35"\n',
        "bc_mm in [batch.device] of batch.toml must be a non-empty list of numbers, e.g. "
        "[20, 35, 50], not '35' (a string).",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\nstability = "yes"\n',
        "stability in [batch] of batch.toml must be true or false, not 'yes' (a string).",
    ),
    (
        '[batch]\ntrials = "a.mot"\n',
        "trials in [batch] of batch.toml must be a list of paths or globs",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.device]\nbc_mm = [20, 500]\n',
        "[batch.device] of batch.toml: B_c = 500 mm is outside the device's range 20–50 mm; "
        "choose a value inside it.",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.device]\nsupport_mode = ["magic"]\n',
        "support_mode 'magic' in [batch.device] of batch.toml is not one of "
        + ", ".join(repr(m.value) for m in SupportMode)
        + ".",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\ncriterion = "poly4"\n',
        "criterion 'poly4' in [batch] of batch.toml is not one of 'poly3', 'poly2', 'minmax'.",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\nwindow_s = [5, 2]\n',
        "window_s in [batch] of batch.toml is empty (5–2 s); give [START, END] with START < END.",
    ),
    (
        '[batch]\ntrials = ["a.mot"]\n[batch.device]\nbc_mm = [20, 20]\n',
        "bc_mm in [batch.device] of batch.toml lists 20 twice; give each value once.",
    ),
    (
        '[batch]\ntrials = ["a.mot", "b/a.mot"]\n',
        "Two trials in [batch] of batch.toml are named 'a'",
    ),
    ('[batch\ntrials = ["a.mot"]\n', "is not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_CONFIGS)
def test_bad_config_is_refused_before_anything_is_written(tmp_path, text, message):
    (tmp_path / "a.mot").write_text("")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "a.mot").write_text("")
    out = tmp_path / "out"
    with pytest.raises(SettingError) as raised:
        run_batch_command(_config(tmp_path, text), out=out)
    assert message in str(raised.value)
    assert not out.exists()


def test_mobl_body_takes_joint_angle_trials_only(tmp_path):
    (tmp_path / "a.c3d").write_text("")
    text = MOBL.replace("a.mot", "a.c3d") + 'body = "mobl-arms"\n'
    with pytest.raises(
        SettingError, match=r"takes joint-angle trials \(\.mot or \.sto\), not a\.c3d"
    ):
        load_batch_config(_config(tmp_path, text))


def test_a_batch_on_mobl_arms_body_is_exosim_trial_on_it(tmp_path):
    rest = CASES_DIR / "rest.mot"
    text = MOBL.replace('"a.mot"', f'"{rest}"') + 'body = "mobl-arms"\n'
    config = load_batch_config(_config(tmp_path, text))
    assert config.mobl_body and config.to_json()["subject"]["body"] == "mobl-arms"
    result = run_batch(tmp_path / "batch.toml", out_dir=tmp_path / "batch", workers=1)
    assert [r.status for r in result.records] == [TaskStatus.OK]
    args = ["trial", str(rest), "--support-mode", "ideal", "--out", str(tmp_path / "trial")]
    assert cli.main([*args, "--body", "mobl-arms", "--quiet"]) == 0
    task = tmp_path / "batch" / "rest" / "bc35_ba160_ideal"
    for name in ("frames_free.csv", "frames_exo.csv"):
        assert (task / name).read_bytes() == (tmp_path / "trial" / name).read_bytes()


def test_bad_subject_is_refused(tmp_path):
    (tmp_path / "a.mot").write_text("")
    text = '[batch]\ntrials = ["a.mot"]\n[batch.subject]\nheight_m = 3.1\n'
    with pytest.raises(ModelError, match=r"Subject height 3\.1 m is not a human adult's"):
        load_batch_config(_config(tmp_path, text))


def test_bad_options_are_refused(folder, tmp_path):
    config = folder / "batch.toml"
    out = tmp_path / "out"
    with pytest.raises(SettingError, match=r"needs the dask executor \(--executor dask\)"):
        run_batch(config, out_dir=out, scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(SettingError, match="The number of workers must be at least 1, not 0"):
        run_batch(config, out_dir=out, workers=0)
    with pytest.raises(SettingError, match="The executor must be local or dask, not 'ray'"):
        run_batch(config, out_dir=out, executor="ray")
    with pytest.raises(SettingError, match="--workers sizes a cluster started for the run"):
        run_batch(config, out_dir=out, executor="dask", scheduler="tcp://x:1", workers=2)
    assert not out.exists()


def test_unreachable_scheduler_fails_fast(folder, tmp_path, monkeypatch):
    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "out"
    start = time.perf_counter()
    with pytest.raises(SettingError, match=r"Cannot reach the Dask scheduler at 'tcp://127\.0\."):
        run_batch(
            folder / "batch.toml", out_dir=out, executor="dask", scheduler="tcp://127.0.0.1:9"
        )
    assert time.perf_counter() - start < 10.0
    assert not out.exists()


def test_every_input_changes_the_hash(folder):
    config = load_batch_config(folder / "batch.toml")
    setting = config.settings[0]
    shared = batch_inputs(config)
    base = task_inputs(shared, "0" * 64, setting)
    variants = [
        task_inputs(shared, "1" * 64, setting),
        task_inputs(shared, "0" * 64, config.settings[1]),
    ]
    for key, value in [
        ("criterion", "poly2"),
        ("window_s", None),
        ("stability", False),
        ("register", False),
        ("marker_set", {"name": "x", "sha256": "0"}),
        ("subject", {**base["subject"], "mass_kg": 80.0}),
        ("model", "0" * 24),
        ("device_parameters", "0" * 64),
        ("code", "0" * 64),
        ("versions", {**base["versions"], "exosim": "0.2.0"}),
    ]:
        variants.append({**base, key: value})
    hashes = {inputs_hash(v) for v in [base, *variants]}
    assert len(hashes) == len(variants) + 1


def test_the_code_hash_follows_every_source_file(tmp_path):
    """Same sources, same hash; one byte more, a moved file or a new module, another."""
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "b.py").write_text("y = 2\n")
    (tmp_path / "pkg" / "notes.txt").write_text("not source")
    first = tree_sha256(tmp_path / "pkg")
    assert tree_sha256(tmp_path / "pkg") == first
    (tmp_path / "pkg" / "notes.txt").write_text("changed, still not source")
    assert tree_sha256(tmp_path / "pkg") == first
    changed = []
    (tmp_path / "pkg" / "a.py").write_text("x = 10\n")
    changed.append(tree_sha256(tmp_path / "pkg"))
    (tmp_path / "pkg" / "sub" / "b.py").rename(tmp_path / "pkg" / "b.py")
    changed.append(tree_sha256(tmp_path / "pkg"))
    (tmp_path / "pkg" / "c.py").write_text("")
    changed.append(tree_sha256(tmp_path / "pkg"))
    assert len({first, *changed}) == 4
    assert len(code_sha256()) == 64


# --- running ------------------------------------------------------------------------------


def test_local_batch_records_each_task(two_workers, folder):
    out = two_workers.out_dir
    statuses = {r.directory: (r.status, r.attempts) for r in two_workers.records}
    assert statuses == {
        "bad/bc20_ba160_ideal": (TaskStatus.FAILED, 0),
        "bad/bc50_ba160_ideal": (TaskStatus.FAILED, 0),
        "held_arms/bc20_ba160_ideal": (TaskStatus.OK, 1),
        "held_arms/bc50_ba160_ideal": (TaskStatus.OK, 1),
    }
    rows = _rows(out / "summary.csv")
    assert [(r["trial"], r["bc_mm"], r["status"]) for r in rows] == [
        ("bad", "20", "failed"),
        ("bad", "50", "failed"),
        ("held_arms", "20", "ok"),
        ("held_arms", "50", "ok"),
    ]
    assert list(rows[0])[:7] == list(LEADING_COLUMNS)
    assert all(BAD_C3D_ERROR in r["error"] for r in rows[:2])
    for row, setting in zip(rows[2:], ("bc20_ba160_ideal", "bc50_ba160_ideal"), strict=True):
        summary = json.loads((out / "held_arms" / setting / "summary.json").read_text())
        assert (
            float(row["anterior_deltoid_reduction_pct_mean"])
            == (summary["anterior_deltoid"]["reduction_pct_mean"])
        )
        assert (
            float(row["gh_antero_posterior_reduction_pct_sd"])
            == (summary["gh_antero_posterior"]["reduction_pct_sd"])
        )
        assert int(row["flagged_frames_exo"]) == summary["flagged_frames"]["exo"]
        assert row["frames"] == "201" and row["criterion"] == "poly3"
        assert sorted(p.name for p in (out / "held_arms" / setting).iterdir()) == FILES
    assert float(rows[3]["anterior_deltoid_reduction_pct_mean"]) > float(
        rows[2]["anterior_deltoid_reduction_pct_mean"]
    )  # B_c 50 mm supports more than 20 mm
    assert sorted(p.name for p in out.iterdir()) == [
        "batch.json",
        "held_arms",
        "report.html",
        "summary.csv",
    ]


def test_the_batch_report_links_every_finished_task(two_workers):
    """report.html: a row per task in config order, the numbers of each task's summary, a
    relative link to each finished task's report, the failed tasks' errors."""
    out = two_workers.out_dir
    page = parse(two_workers.report_html)
    assert_self_contained(page)
    assert len(page.scripts) == 1  # the inline sort
    header, *rows = page.tables["tasks"]
    columns = [text for _, text in header]
    assert columns[:5] == ["trial", "B_c mm", "B_a mm", "support", "status"]
    assert [(r[0][1], r[1][1], r[4][1]) for r in rows] == [
        ("bad", "20", "failed"),
        ("bad", "50", "failed"),
        ("held_arms", "20", "ok"),
        ("held_arms", "50", "ok"),
    ]
    assert all(BAD_C3D_ERROR in r[-1][1] for r in rows[:2])
    links = [attributes["href"] for tag, attributes in page.tags if tag == "a"]
    assert links == [f"held_arms/{s}/report.html" for s in ("bc20_ba160_ideal", "bc50_ba160_ideal")]
    deltoid = columns.index("deltoid red. % right")
    flagged = columns.index("flagged Exo")
    for link, row in zip(links, rows[2:], strict=True):
        assert (out / link).is_file()
        summary = json.loads((out / link).with_name("summary.json").read_text())
        assert cell_value(row[deltoid][0]) == summary["anterior_deltoid"]["reduction_pct_mean"]
        assert cell_value(row[flagged][0]) == summary["flagged_frames"]["exo"]
        assert parse(out / link).texts["pre"] == page.texts["pre"]  # the batch's command


def test_progress_bar_counts_tasks_and_failures(local_run):
    _, stderr = local_run
    assert "probe: 100%" in stderr and "4/4" in stderr and "failed=2" in stderr


def test_batch_json_records_config_versions_and_tasks(two_workers):
    data = json.loads(two_workers.batch_json.read_text())
    assert set(data["versions"]) >= {"exosim", "mujoco", "myo-sim", "numpy", "dask"}
    assert data["config"]["name"] == "probe" and data["config"]["window_s"] == [8.2, 10.2]
    assert data["executor"] == "local" and data["workers"] == 2
    assert data["counts"] == {"tasks": 4, "ok": 2, "failed": 2, "reused": 0}
    task = data["tasks"][2]
    assert task["directory"] == "held_arms/bc20_ba160_ideal" and task["status"] == "ok"
    assert set(task["timings_s"]) == {"prepare_s", "free_s", "model_s", "exo_s", "write_s"}


def test_workers_use_the_sessions_model_cache(two_workers):
    cache = Path(os.environ["EXOSIM_CACHE_DIR"]) / "models"
    workers = [r.worker for r in two_workers.records if r.status is TaskStatus.OK]
    assert {w["model_cache"] for w in workers} == {str(cache)}
    assert all(w["pid"] != os.getpid() for w in workers)


def test_task_json_holds_the_inputs_and_their_hash(two_workers, folder):
    task = json.loads((two_workers.out_dir / "held_arms/bc50_ba160_ideal/task.json").read_text())
    inputs = dict(task["inputs"])
    assert inputs.pop("trial_path") == str(folder / "trials" / "held_arms.mot")
    assert task["hash"] == inputs_hash(inputs)
    assert inputs["setting"] == {"bc_mm": 50.0, "ba_mm": 160.0, "support_mode": "ideal"}
    assert inputs["versions"]["exosim"] == "0.1.0"


def test_off_a_terminal_the_batch_logs_lines_instead_of_a_bar(capsys):
    """pytest's stderr is no terminal: no tqdm bar, a log line per task (a log file)."""
    progress = BatchProgress("probe", 4, 2, quiet=False)
    assert progress.bar is None
    progress.close()
    assert capsys.readouterr().err == "probe: 2 of 4 tasks already done, reused\n"


def test_rerun_reuses_finished_tasks_and_reruns_the_rest(two_workers, folder, capsys):
    out = two_workers.out_dir
    summary_before = (out / "summary.csv").read_text()
    task_json = out / "held_arms/bc20_ba160_ideal/task.json"
    stamp = task_json.stat().st_mtime_ns
    again = run_batch(folder / "batch.toml", out_dir=out, workers=2, quiet=True)
    assert [r.reused for r in again.records] == [False, False, True, True]
    assert task_json.stat().st_mtime_ns == stamp
    assert (out / "summary.csv").read_text() == summary_before
    logged = capsys.readouterr().err.splitlines()
    assert logged[0] == "probe: 2 of 4 tasks already done, reused"
    assert sorted(line.split(":")[0] for line in logged[1:]) == [
        "[3/4] bad/bc20_ba160_ideal",
        "[4/4] bad/bc50_ba160_ideal",
    ]

    # A task folder without task.json is not a result: that task alone runs again.
    (out / "held_arms/bc50_ba160_ideal/task.json").unlink()
    third = run_batch(folder / "batch.toml", out_dir=out, workers=2, quiet=True)
    assert [r.reused for r in third.records] == [False, False, True, False]
    assert (out / "summary.csv").read_text() == summary_before


def test_one_worker_with_a_killed_task_equals_two_workers(
    two_workers, folder, tmp_path, monkeypatch
):
    """The local pool is rebuilt after a worker dies; the task runs again, same numbers."""
    marker = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE_ENV, str(marker))
    out = tmp_path / "out"
    lines = []
    code = run_batch_command(
        folder / "batch.toml", out=out, workers=1, quiet=True, record=lines.append
    )
    assert code == 1  # the bad trial fails
    assert marker.exists()
    assert (out / "summary.csv").read_text() == two_workers.summary_csv.read_text()
    _assert_same_task_files(out, two_workers.out_dir)
    data = json.loads((out / "batch.json").read_text())
    assert sorted(t["attempts"] for t in data["tasks"] if t["status"] == "ok") == [1, 2]


def test_dask_batch_equals_the_local_one_and_survives_a_killed_worker(
    two_workers, folder, tmp_path, monkeypatch
):
    marker = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE_ENV, str(marker))
    out = tmp_path / "out"
    result = run_batch(folder / "batch.toml", out_dir=out, executor=Executor.DASK, workers=2)
    assert marker.exists()
    assert (out / "summary.csv").read_text() == two_workers.summary_csv.read_text()
    _assert_same_task_files(out, two_workers.out_dir)
    assert sorted(r.attempts for r in result.records if r.status is TaskStatus.OK) == [1, 2]
    assert json.loads((out / "batch.json").read_text())["executor"] == "dask"


def test_the_prepare_task_ships_the_motion_and_free_not_the_model(folder, tmp_path):
    config = load_batch_config(folder / "batch.toml")
    plans, _ = plan_tasks(config, trial_hashes(config), tmp_path)
    spec = next(p.prepare for p in plans if p.prepare.trial_path.suffix == ".mot")
    prepared = prepare_task(spec)
    assert isinstance(prepared, Prepared), prepared
    assert len(pickle.dumps(prepared)) < 1_000_000  # the model alone pickles to ~75 MB
    assert prepared.kinematics.qpos.shape[0] == 250 and prepared.sides == ("r", "l")


def test_a_running_scheduler_is_used_by_address(two_workers, folder):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        address = cluster.scheduler_address
        result = run_batch(
            folder / "batch.toml", out_dir=two_workers.out_dir, executor="dask", scheduler=address
        )
    assert [r.reused for r in result.records] == [False, False, True, True]
    assert all(BAD_C3D_ERROR in r.error for r in result.failed)
    data = json.loads(result.batch_json.read_text())
    assert (data["scheduler"], data["workers"]) == (address, None)


def test_command_reports_and_returns_the_status(two_workers, folder):
    lines = []
    code = run_batch_command(
        folder / "batch.toml", out=two_workers.out_dir, quiet=True, record=lines.append
    )
    assert code == 1
    assert lines[-1].startswith("4 tasks: 2 ok (2 reused), 2 failed; wrote ")
    assert lines[-1].endswith(f"and {two_workers.out_dir / 'report.html'}")
    assert lines[1].startswith("bad/bc20_ba160_ideal") and BAD_C3D_ERROR in lines[1]


# --- the lock -----------------------------------------------------------------------------


def test_a_second_batch_into_the_same_folder_is_refused(tmp_path):
    lock = tmp_path / LOCK_NAME
    with batch_lock(tmp_path):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
        with pytest.raises(ExosimError, match=rf"Another batch \(PID {os.getpid()} on "):
            with batch_lock(tmp_path):
                pass
    assert not lock.exists()


def test_a_stale_lock_is_taken_over(tmp_path):
    code = "import os; print(os.getpid())"
    dead = subprocess.run([sys.executable, "-c", code], text=True, capture_output=True, check=True)
    lock = tmp_path / LOCK_NAME
    lock.write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname()}))
    with batch_lock(tmp_path):
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()


def test_chosen_tasks_write_a_rerun_recording(folder, tmp_path):
    text = CONFIG.replace(
        'trials = ["trials/*.mot", "bad.c3d"]',
        'trials = ["trials/*.mot"]\nrecord = ["*/bc20_*"]',
    )
    config = folder / "record.toml"  # beside the trials; batch.toml stays as it is
    config.write_text(text)
    result = run_batch(config, out_dir=tmp_path / "out", workers=1, quiet=True)
    assert not result.failed
    recorded = sorted(p.parent.name for p in (tmp_path / "out").rglob("review.rrd"))
    assert recorded == ["bc20_ba160_ideal"]
    assert (tmp_path / "out" / "held_arms" / "bc20_ba160_ideal" / "review.rrd").read_bytes()[
        :3
    ] == (b"RRF")


def test_record_patterns_must_be_strings(folder, tmp_path):
    config = tmp_path / "record.toml"
    config.write_text(
        CONFIG.replace("window_s = [8.2, 10.2]", "window_s = [8.2, 10.2]\nrecord = [35]")
    )
    with pytest.raises(SettingError, match=r"record in .* must list task-folder patterns"):
        load_batch_config(config)
