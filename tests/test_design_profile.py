"""`exosim design profile`: the fast evaluator against `compare`, its gradient against
finite differences, the search's optimum, resuming, processes, and refusals."""

import json
from pathlib import Path

import numpy as np
import pytest

from exosim.app.cli import main
from exosim.comparison import profile_design
from exosim.comparison.objectives import design_objectives
from exosim.comparison.pipeline import (
    SupportMode,
    TrialSettings,
    compare,
    selected_frames,
    support_torque,
)
from exosim.comparison.profile_design import ProfileEvaluator
from exosim.comparison.profile_search import DesignProblem, EvaluationLog, search
from exosim.errors import SolverError
from exosim.exo.profile import read_gauss5
from exosim.exo.profile_form import PassiveLimits, SplineForm
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
IDEAL = TrialSettings(support_mode=SupportMode.IDEAL)
LIMITS = PassiveLimits(peak_Nm=6.8, max_slope_Nm_per_deg=0.21)


def _slice(folder: Path, name: str, start_s: float, end_s: float) -> Path:
    """A bundled trial's true angles over [start_s, end_s), as a .mot."""
    truth = read_mot(MOCAP_DIR / f"{name}.mot")
    frames = (truth.times_s >= start_s) & (truth.times_s < end_s)
    path = folder / f"{name}_{start_s:g}.mot"
    write_mot(path, JointAngles(truth.names, truth.times_s[frames], truth.values[frames]))
    return path


@pytest.fixture(scope="module")
def raising_mot(tmp_path_factory):
    """1.5 s of the screwing trial: the arms rise through the device's range."""
    return _slice(tmp_path_factory.mktemp("mot"), "overhead_screwing_truth", 5.5, 7.0)


@pytest.fixture(scope="module")
def kinematics(human, raising_mot):
    return kinematics_from_angles(human, read_mot(raising_mot))


@pytest.fixture(scope="module")
def evaluator(human, kinematics):
    return ProfileEvaluator(human, kinematics, "raising", IDEAL)


def test_the_reused_evaluation_equals_compare(human, kinematics, evaluator):
    result = compare(human, kinematics, "raising", IDEAL)
    fit = support_torque(IDEAL)  # the setting's own T, as compare takes it
    torque = fit.torque_Nm(evaluator.angles_deg)
    evaluation = evaluator.evaluate(torque, {"deltoid": 1.0})
    np.testing.assert_array_equal(evaluation.comparison.free.activations, result.free.activations)
    np.testing.assert_allclose(evaluation.comparison.exo.exo_torque_Nm, result.exo.exo_torque_Nm)
    np.testing.assert_allclose(
        evaluation.comparison.exo.activations, result.exo.activations, atol=1e-4
    )
    np.testing.assert_allclose(evaluation.comparison.exo.gh_N, result.exo.gh_N, atol=0.05)
    expected = design_objectives(result, selected_frames(result))
    for name, value in expected.items():
        assert evaluation.values[name] == pytest.approx(value, rel=1e-5, abs=1e-9), name


@pytest.mark.parametrize(
    "objective",
    [{"deltoid": 1.0}, {"effort": 1.0}, {"gh_mean": 1.0}, {"opposition": 1.0, "gh_peak": 1e-3}],
)
def test_the_dual_gradient_equals_finite_differences(evaluator, objective):
    form = SplineForm(5)
    problem = DesignProblem([evaluator], form, LIMITS, objective)
    p = np.array([0.5, 2.0, 4.0, 3.0, 1.0])
    gradient = np.array(problem.evaluate(p)["gradient"])
    h = 1e-3
    numeric = []
    for j in range(form.size):
        step = np.zeros(form.size)
        step[j] = h
        up, down = problem.evaluate(p + step), problem.evaluate(p - step)
        numeric.append((up["objective"] - down["objective"]) / (2 * h))
    assert np.abs(gradient).max() > 0
    np.testing.assert_allclose(gradient, numeric, rtol=2e-3, atol=2e-3 * np.abs(numeric).max())


def test_two_processes_give_the_result_of_one(human, kinematics, monkeypatch):
    monkeypatch.setattr(profile_design, "PIECE_FRAMES", 40)  # four pieces of the 150 frames
    evaluator = ProfileEvaluator(human, kinematics, "raising", IDEAL)
    assert len(evaluator.pieces) == 4
    torque = np.full_like(evaluator.angles_deg, 3.0)
    one = evaluator.evaluate(torque, {"effort": 1.0}, gradient=True, workers=1)
    two = evaluator.evaluate(torque, {"effort": 1.0}, gradient=True, workers=2)
    np.testing.assert_array_equal(one.comparison.exo.activations, two.comparison.exo.activations)
    np.testing.assert_array_equal(one.gradient_Nm, two.gradient_Nm)


def test_starts_on_two_processes_search_as_on_one(evaluator, tmp_path):
    form = SplineForm(5)
    problem = DesignProblem([evaluator], form, LIMITS, {"deltoid": 1.0})
    starts = [
        (f"start {k}", np.clip(np.array(p), 0.0, LIMITS.peak_Nm))
        for k, p in enumerate(([1.0, 2.0, 3.0, 2.0, 1.0], [4.0, 4.0, 4.0, 4.0, 4.0]))
    ]
    logs = {w: EvaluationLog(tmp_path / f"log{w}.jsonl", "inputs") for w in (1, 2)}
    found = {w: search(problem, starts, logs[w], iterations=3, workers=w) for w in (1, 2)}
    np.testing.assert_array_equal(found[1].p, found[2].p)
    assert found[1].starts == found[2].starts and found[1].evaluations == found[2].evaluations
    # both logs hold the same evaluations, the two processes' appended whole
    lines = {w: (tmp_path / f"log{w}.jsonl").read_text().splitlines() for w in (1, 2)}
    assert sorted(lines[1]) == sorted(lines[2])
    assert (
        logs[2].new == len(lines[2]) and logs[2].new + logs[2].replayed == found[2].evaluations + 1
    )


@pytest.fixture(scope="module")
def designed(raising_mot, tmp_path_factory):
    """A short design: the raise optimised, a slice of the sweep held out."""
    folder = tmp_path_factory.mktemp("design")
    holdout = _slice(folder, "arm_elevation_sweep_truth", 2.0, 3.0)
    out = folder / "out"
    argv = [
        "design", "profile", str(raising_mot), "--holdout", str(holdout), "--objective", "effort",
        "--knots", "5", "--iterations", "4", "--starts", "1", "--seed", "7", "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    return argv, out


def test_the_optimum_is_below_every_setting_on_its_trial(designed):
    _, out = designed
    design = json.loads((out / "design.json").read_text())
    row = design["per_trial"][Path(design["trials"][0]).name]
    assert not row["held_out"] and len(row["settings"]) == 8
    assert row["optimum"] < min(row["settings"].values())
    held = design["per_trial"][design["holdout"][0]]
    assert held["held_out"] and len(held["settings"]) == 8


def test_outside_the_covered_angles_the_profile_is_the_best_settings(designed):
    """The coefficients the optimised trial's angles barely reach stay at the fit of the
    setting that does best on that trial."""
    from exosim.exo.params import load_parameters
    from exosim.exo.profile import setting_gauss5
    from exosim.exo.profile_form import device_settings

    _, out = designed
    design = json.loads((out / "design.json").read_text())
    uncovered = design["uncovered"]
    row = design["per_trial"][Path(design["trials"][0]).name]
    assert uncovered["policy"] == "best-setting"
    assert uncovered["reference"] == row["best_setting"]
    form = SplineForm(design["knots"])
    held = [h["coefficient"] for h in uncovered["held"]]
    assert held and held == form.uncovered(design["covered_deg"])
    params = load_parameters()
    label = {f"B_c {s.bc_m * 1e3:g} / B_a {s.ba_m * 1e3:g} mm": s for s in device_settings(params)}
    fit = form.start(setting_gauss5(label[uncovered["reference"]], params), LIMITS)
    for h in uncovered["held"]:
        assert h["value_Nm"] == pytest.approx(fit[h["coefficient"]], abs=1e-12)
        assert design["parameters"][h["coefficient"]] == h["value_Nm"]


def test_with_uncovered_free_no_coefficient_is_held(designed, tmp_path):
    argv, _ = designed
    out = tmp_path / "free"
    free = [*argv[: argv.index("--out")], "--out", str(out), "--uncovered", "free"]
    free[free.index("--iterations") + 1] = "1"
    assert main(free) == 0
    design = json.loads((out / "design.json").read_text())
    assert design["uncovered"] == {"policy": "free", "reference": None, "held": []}


def test_each_trials_summary_is_the_optimums(designed):
    _, out = designed
    design = json.loads((out / "design.json").read_text())
    summaries = sorted(out.glob("summary_*.json"))
    assert len(summaries) == len(design["per_trial"]) == 2
    optima = sorted(row["optimum"] for row in design["per_trial"].values())
    data = [json.loads(path.read_text()) for path in summaries]
    assert all(
        d["setting"] == {"support_mode": "ideal", "support_profile": "profile.csv"} for d in data
    )
    effort = sorted(d["objectives"]["effort"] for d in data)
    np.testing.assert_allclose(effort, optima, rtol=1e-9)


def test_the_covered_angles_are_the_optimised_trials(designed, raising_mot):
    _, out = designed
    design = json.loads((out / "design.json").read_text())
    motion = read_mot(raising_mot)
    raw = np.degrees([motion.coordinate(c) for c in ("shoulder_elv_r", "shoulder_elv_l")])
    low, high = design["covered_deg"]
    # the trial's own angles, low-passed by the kinematics (6 Hz): within a degree
    assert abs(low - max(raw.min(), 20.0)) < 1.0 and abs(high - min(raw.max(), 200.0)) < 1.0


def test_the_optimum_holds_the_limits_on_a_dense_grid(designed):
    _, out = designed
    design = json.loads((out / "design.json").read_text())
    form = SplineForm(design["knots"])
    p = np.array(design["parameters"])
    dense = np.linspace(20.0, 200.0, 20001)
    torque = form.torque_Nm(p, dense)
    limits = design["limits"]
    assert torque.min() >= -1e-6 and torque.max() <= limits["peak_Nm"] + 1e-6
    assert np.abs(np.gradient(torque, dense)).max() <= limits["max_slope_Nm_per_deg"] + 1e-6
    table = np.loadtxt(out / "profile.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1], form.torque_Nm(p, table[:, 0]), atol=1e-6)


def test_exosim_trial_with_the_gauss5_file_reproduces_the_fit(designed, raising_mot, tmp_path):
    _, out = designed
    design = json.loads((out / "design.json").read_text())
    fit = read_gauss5(out / "gauss5.json")
    assert fit.a_Nm.size == 5
    trial_out = tmp_path / "trial"
    argv = ["trial", str(raising_mot), "--support-mode", "ideal", "--quiet"]
    argv += ["--support-profile", str(out / "gauss5.json"), "--out", str(trial_out)]
    assert main(argv) == 0
    summary = json.loads((trial_out / "summary.json").read_text())
    row = design["per_trial"][raising_mot.stem]
    assert summary["objectives"]["effort"] == pytest.approx(row["gauss5_fit"], rel=1e-4)
    # the fit's error moves the objective within its first-order bound, and by little
    # against what the design gained
    assert abs(row["gauss5_fit"] - row["optimum"]) <= row["gauss5_fit_bound"]
    gained = min(row["settings"].values()) - row["optimum"]
    assert abs(row["gauss5_fit"] - row["optimum"]) < 0.1 * gained


def test_a_rerun_replays_every_evaluation(designed, capsys):
    argv, out = designed
    before = json.loads((out / "design.json").read_text())
    assert main(argv) == 0
    after = json.loads((out / "design.json").read_text())
    assert after["evaluations"]["computed"] == 0
    assert after["evaluations"]["replayed"] == before["evaluations"]["search"]
    assert after["parameters"] == before["parameters"]


def test_a_dask_design_equals_the_local_one_and_replays_its_log(designed, tmp_path):
    """Each start one task on a cluster given by address, the points and optimum the
    local run's bit for bit (the log's lines the same); a rerun on a LocalCluster of
    the command's own computes nothing."""
    import logging

    from distributed import LocalCluster

    argv, out = designed
    dask_out = tmp_path / "dask"
    dask_argv = [*argv[: argv.index("--out")], "--out", str(dask_out), "--executor", "dask"]
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        assert main([*dask_argv, "--scheduler", cluster.scheduler_address]) == 0
        ran = cluster.scheduler.task_prefixes["start_task"].state_counts["memory"]
    local, remote = (json.loads((d / "design.json").read_text()) for d in (out, dask_out))
    assert ran == len(local["starts"]) == 9  # the eight settings' starts and a seeded one
    for key in ("parameters", "reached_from", "objective_optimised", "starts", "per_trial"):
        assert remote[key] == local[key], key
    assert remote["evaluations"]["search"] == local["evaluations"]["search"]
    assert remote["evaluations"]["worker_preparation_s"] > 0  # the workers built their own
    lines = {d: (d / "evaluations.jsonl").read_text().splitlines() for d in (out, dask_out)}
    assert sorted(lines[dask_out]) == sorted(lines[out])
    keys = [json.loads(line)["key"] for line in lines[dask_out]]
    assert len(keys) == len(set(keys))  # one writer: no evaluation written twice
    assert main([*dask_argv, "--workers", "2"]) == 0
    again = json.loads((dask_out / "design.json").read_text())
    assert again["evaluations"]["computed"] == 0
    assert again["evaluations"]["replayed"] == local["evaluations"]["search"]
    assert again["parameters"] == local["parameters"]
    assert (dask_out / "evaluations.jsonl").read_text().splitlines() == lines[dask_out]


def test_a_worker_killed_is_one_sentence(raising_mot, monkeypatch):
    from distributed import KilledWorker

    from exosim.app.batch import dask_executor
    from exosim.app.design.profile_job import ProfileDesignJob
    from exosim.app.design.profile_tasks import ProblemSource, dask_runner

    def killed(client, function, calls):
        raise KilledWorker("start_task-0", "tcp://127.0.0.1:1", allowed_failures=3)

    monkeypatch.setattr(dask_executor, "map_completed", killed)
    source = ProblemSource.of(ProfileDesignJob(trials=(raising_mot,)), LIMITS, "inputs")
    runner = dask_runner(None, source)
    with pytest.raises(SolverError, match=r"^A Dask worker died .* rerun to go on from them\.$"):
        list(runner([("start", np.ones(5))], 1.0, 3, {}))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--form", "pchip"], "Unknown --form 'pchip'; choose spline or gauss5."),
        (["--peak-Nm", "0"], "--peak-Nm must be positive"),
        (["--max-slope-Nm-per-deg", "-1"], "--max-slope-Nm-per-deg must be positive"),
        (["--knots", "2"], "--knots must be at least 4"),
        (["--uncovered", "keep"], "Unknown --uncovered 'keep'; choose best-setting or free."),
        (
            ["--form", "gauss5", "--uncovered", "best-setting"],
            "--uncovered best-setting needs the spline form",
        ),
        (["--starts", "-1"], "--starts must be at least 0"),
        (["--objective", "comfort"], "Unknown objective 'comfort'"),
        (["--scheduler", "tcp://127.0.0.1:9"], "A scheduler address needs the dask executor"),
        (
            ["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"],
            "--workers sizes a cluster started for the run",
        ),
        (
            ["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"],
            "Cannot reach the Dask scheduler at 'tcp://127.0.0.1:9' within 1 s",
        ),
    ],
)
def test_bad_input_is_one_sentence(options, message, raising_mot, tmp_path, capsys, monkeypatch):
    from exosim.app.batch import dask_executor

    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "never"
    assert main(["design", "profile", str(raising_mot), "--out", str(out), *options]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()


def test_a_missing_trial_is_refused(tmp_path, capsys):
    assert (
        main(["design", "profile", str(tmp_path / "none.mot"), "--out", str(tmp_path / "o")]) == 1
    )
    assert "Traceback" not in capsys.readouterr().err
