"""`exosim trial`: Free against Exo, its files, and its refusals."""

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from exosim.app.cli import main
from exosim.app.trial_job import TrialJob, _frames_csv, prepare_trial
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, summary, support_torque
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from tests.mocap.test_dependent_coordinates import mobl_motion_deg, write_opensim_mot

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"


def _screwing_truth_mot(folder: Path, name: str, start_s: float, end_s: float) -> Path:
    """The bundled screwing trial's true angles over [start_s, end_s), as a .mot."""
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    frames = (truth.times_s >= start_s) & (truth.times_s < end_s)
    path = folder / f"{name}.mot"
    write_mot(
        path,
        JointAngles(names=truth.names, times_s=truth.times_s[frames], values=truth.values[frames]),
    )
    return path


@pytest.fixture(scope="module")
def held_arms_mot(tmp_path_factory):
    """Two seconds of the bundled screwing trial's true angles, arms raised."""
    return _screwing_truth_mot(tmp_path_factory.mktemp("mot"), "held_arms", 8.0, 10.0)


def test_zero_support_gives_identical_conditions(human, held_arms_mot, tmp_path):
    flat = tmp_path / "zero.json"
    flat.write_text(json.dumps([{"terms": [{"a_Nm": 0.0, "b_deg": 90.0, "c_deg": 10.0}] * 5}]))
    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    settings = TrialSettings(support_mode=SupportMode.IDEAL, support_profile=flat)
    result = compare(human, kinematics, "held", settings)
    np.testing.assert_array_equal(result.exo.activations, result.free.activations)
    np.testing.assert_array_equal(result.exo.gh_N, result.free.gh_N)


def test_the_ideal_support_lowers_the_deltoid_by_its_torque(human, held_arms_mot):
    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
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
        "report.html",
        "shoulder_angle.png",
        "summary.json",
    ]
    data = json.loads((out / "summary.json").read_text())
    for key in ("anterior_deltoid", "gh_infero_superior", "gh_antero_posterior"):
        assert set(data[key]) == {
            "free_mean",
            "exo_mean",
            "reduction_pct_mean",
            "reduction_pct_sd",
            "reduction_pct_of_means",
            "frames",
            "below_floor",
        }
    assert {"anterior_deltoid_l", "gh_l_distraction", "flagged_frames"} <= set(data)
    assert data["window_s"][0] >= 8.5 and data["window_s"][1] <= 9.5
    assert data["selection"]["rule"] == "window"
    assert data["selection"]["frames_r"] == data["anterior_deltoid"]["frames"] == data["frames"]
    assert "summarised: every frame of the window (--window-s), right 101, left 101" in printed
    assert "inverse_kinematics" not in data  # joint angles given: no inverse kinematics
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


def test_wrist_hand_columns_do_not_stop_a_mobl_trial(human, tmp_path, capsys):
    """A MoBL-ARMS .mot with every dependent coordinate: read, checked, warned when off."""
    columns = mobl_motion_deg(n_frames=40)
    good = tmp_path / "good.mot"
    write_opensim_mot(good, columns)
    prepared = prepare_trial(TrialJob(trial_path=good))
    assert prepared.warnings == () and prepared.sides == ("r",)
    columns["wrist_hand_r3"][20] += 2.0
    off = tmp_path / "off.mot"
    write_opensim_mot(off, columns)
    out = tmp_path / "out"
    assert main(["trial", str(off), "--out", str(out)]) == 0
    sentence = (
        "wrist_hand_r3 in the file is up to 2.0° (at 0.20 s) from the value its coupling to "
        "flexion_r gives; the model follows the coupling, so check that the motion was made "
        "with MoBL-ARMS's couplings."
    )
    assert f"warning: {sentence}" in capsys.readouterr().out.splitlines()
    assert json.loads((out / "summary.json").read_text())["warnings"] == [sentence]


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
    args = ["trial", str(held_arms_mot), "--support-profile", str(bad), "--out", str(out)]
    assert main([*args, "--support-mode", "ideal"]) == 1
    assert "Cannot read the support profile" in capsys.readouterr().err
    assert main(args) == 1  # the worn device's profile mode makes its own T(θ)
    assert "use --support-mode ideal with it" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("mode", [SupportMode.PROFILE, SupportMode.MECHANISM])
def test_the_worn_device_supports_through_the_cuffs(human, held_arms_mot, mode):
    angles = read_mot(held_arms_mot)
    short = JointAngles(angles.names, angles.times_s[:40], angles.values[:40])
    kinematics = kinematics_from_angles(human, short)
    ideal = compare(human, kinematics, "held", TrialSettings(support_mode=SupportMode.IDEAL))
    worn = compare(human, kinematics, "held", TrialSettings(support_mode=mode), free=ideal.free)
    assert not worn.device_flagged.any()
    table = _frames_csv(human, worn, worn.exo).splitlines()
    header = table[0].split(",")
    assert header[-2:] == ["device_flagged", "device_flag_reason"]
    assert {line.split(",")[-2] for line in table[1:]} == {"0"}
    assert {line.split(",")[-1] for line in table[1:]} == {""}
    # The cuff's pull, projected on the shoulder elevation, is the device's T(θ) up to
    # the device's misalignment with the shoulder (exosim.model.compose: 2.5–16 % of
    # T's maximum, 4.5 N·m, in pure flexion).
    np.testing.assert_allclose(worn.exo.exo_torque_Nm, ideal.exo.exo_torque_Nm, atol=0.16 * 4.52)
    data = summary(worn)
    assert data["anterior_deltoid"]["reduction_pct_mean"] > 5.0
    assert data["flagged_frames"]["device"] == 0


def test_a_failed_frame_is_nan_left_out_of_the_means_and_counted_a_relaxed_one_kept_in(
    human, held_arms_mot
):
    import dataclasses

    from exosim.app.trial_job import _frames_csv
    from exosim.dynamics.recruitment import SolveStatus

    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    result = compare(human, kinematics, "held", TrialSettings(support_mode=SupportMode.IDEAL))
    frame = 17
    status = result.exo.status.copy()
    status[frame, 0] = SolveStatus.FAILED
    # A RELAXED frame keeps its (finite) activations: counted, written, in the means.
    relaxed_frame = frame + 1
    status[relaxed_frame, 1] = SolveStatus.RELAXED
    relaxation = np.zeros_like(result.exo.relaxation_N)
    relaxation[relaxed_frame, 1] = 3.5
    activations, gh, reserves = (
        result.exo.activations.copy(),
        result.exo.gh_N.copy(),
        result.exo.reserves_Nm.copy(),
    )
    activations[frame], gh[frame, 0], reserves[frame, 0] = np.nan, np.nan, np.nan
    exo = dataclasses.replace(
        result.exo,
        status=status,
        activations=activations,
        gh_N=gh,
        reserves_Nm=reserves,
        relaxation_N=relaxation,
    )
    failed = dataclasses.replace(result, exo=exo)
    data = summary(failed)
    others = result.window & (np.arange(result.window.size) != frame)
    deltoid = result.free.muscles.index("DELT1")
    assert result.window[frame]
    assert data["failed_frames"] == {"free": 0, "exo": 1}
    assert result.window[relaxed_frame]
    assert data["relaxed_frames"] == {"free": 0, "exo": 1}
    assert data["relaxation_max_N"] == {"free": 0.0, "exo": 3.5}
    row = data["anterior_deltoid"]
    assert row["exo_mean"] == pytest.approx(np.mean(activations[others, deltoid]), rel=1e-12)
    assert row["free_mean"] == pytest.approx(
        np.mean(result.free.activations[others, deltoid]), rel=1e-12
    )
    assert np.isfinite(row["reduction_pct_sd"]) and np.isfinite(data["reserve_max_Nm"]["exo"])
    table = _frames_csv(human, failed, exo).splitlines()
    header, line = table[0].split(","), table[1 + frame].split(",")
    assert line[header.index("DELT1")] == "nan" and line[header.index("status_r")] == "failed"
    line = table[1 + relaxed_frame].split(",")
    assert line[header.index("status_l")] == "relaxed"
    assert line[header.index("relaxation_l_N")] == "3.5"
    assert line[header.index("relaxation_r_N")] == "0"
    assert _frames_csv(human, failed, exo) == _table_a_value_at_a_time(human, failed, exo)


def _table_a_value_at_a_time(human, result, condition) -> str:
    """The per-frame table as `csv.writer` writes it from each value formatted on its
    own (the formats of the table's documentation), the device's columns left out."""
    from exosim.app.trial_job import _frame_columns, _joints

    model = human.model
    joints = [model.jnt_qposadr[model.joint(j).id] for j in _joints(human)]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(_frame_columns(human, result, condition))
    for k in range(condition.times_s.size):
        row = [f"{condition.times_s[k]:.4f}"]
        row += [f"{v:.4f}" for v in np.degrees(result.kinematics.qpos[k, joints])]
        row += [f"{v:.4f}" for v in condition.shoulder_elevation_deg[k]]
        row += [f"{v:.6f}" for v in condition.activations[k]]
        for i in range(2):
            row += [f"{v:.3f}" for v in condition.gh_N[k, i]]
            row.append(f"{np.linalg.norm(condition.gh_N[k, i]):.3f}")
        row += [f"{v:.4f}" for v in condition.exo_torque_Nm[k]]
        row += [f"{v:.5f}" for v in condition.reserves_Nm[k].ravel()]
        row += [s.value for s in condition.status[k]]
        row += [f"{v:.2e}" for v in condition.residual_Nm[k]]
        row += [f"{v:.4g}" for v in condition.relaxation_N[k]]
        row.append(str(int(condition.flagged[k])))
        writer.writerow(row)
    return buffer.getvalue()


@pytest.mark.parametrize("text", ["", "plain", "a, b", 'say "no"', "two\nlines", "cr\r", " lead"])
def test_a_device_reason_is_quoted_as_csv_quotes_it(text):
    from exosim.app.trial_job import _csv_field

    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(["0", text])
    assert f"0,{_csv_field(text)}\n" == buffer.getvalue()


@pytest.fixture(scope="module")
def arms_rising_mot(tmp_path_factory):
    """2–6 s of the bundled screwing trial's true angles: arms hanging, rising, raised."""
    return _screwing_truth_mot(tmp_path_factory.mktemp("mot"), "arms_rising", 2.0, 6.0)


def test_by_default_the_summary_takes_the_task_phase_and_says_what_it_left_out(
    human, arms_rising_mot
):
    kinematics = kinematics_from_angles(human, read_mot(arms_rising_mot))
    task = compare(human, kinematics, "rising", TrialSettings(support_mode=SupportMode.IDEAL))
    elevation = task.free.shoulder_elevation_deg  # (n, 2) [deg]
    data = summary(task)
    selection = data["selection"]
    assert selection["rule"] == "task_phase"
    for i, side in enumerate(("r", "l")):
        inside = (elevation[:, i] >= 20.0) & (elevation[:, i] <= 200.0)
        assert 50 < inside.sum() < 350  # hanging at about 10°, then raised to 110–120°
        assert selection[f"frames_{side}"] == inside.sum()
        assert selection[f"below_range_{side}"] == (elevation[:, i] < 20.0).sum()
        assert selection[f"above_range_{side}"] == 0
    inside = (elevation[:, 0] >= 20.0) & (elevation[:, 0] <= 200.0)
    deltoid = task.free.muscles.index("DELT1")
    free, exo = task.free.activations[inside, deltoid], task.exo.activations[inside, deltoid]
    row = data["anterior_deltoid"]
    assert row["frames"] == inside.sum()
    assert row["reduction_pct_mean"] == pytest.approx(np.mean(100 * (free - exo) / free))
    assert row["reduction_pct_of_means"] == pytest.approx(100 * (1 - exo.mean() / free.mean()))
    # Hanging below the stop, the ideal device pushes the arm down with T(20°) < 0, so
    # Exo needs more of DELT1 than Free: the whole trial's reduction is the lower one.
    assert (task.exo.exo_torque_Nm[~inside, 0] < 0).all()
    below = ~inside
    assert (task.exo.activations[below, deltoid] >= task.free.activations[below, deltoid]).all()
    whole = compare(
        human,
        kinematics,
        "rising",
        TrialSettings(support_mode=SupportMode.IDEAL, window_s=(0.0, 10.0)),
        free=task.free,
    )
    every = summary(whole)
    assert every["selection"]["rule"] == "window"
    assert every["anterior_deltoid"]["frames"] == kinematics.times_s.size
    assert every["anterior_deltoid"]["reduction_pct_mean"] < row["reduction_pct_mean"] - 5.0


def test_the_device_equilibrium_flag_and_its_reason_are_in_the_frames_table(
    human, held_arms_mot, tmp_path, capsys
):
    # Pure abduction at 90° is the worn device's singular pose (README, The device on
    # the body): its equilibrium is flagged there.
    truth = read_mot(held_arms_mot)
    values = truth.values[:3].copy()
    values[:, truth.names.index("elv_angle_r")] = 0.0
    values[:, truth.names.index("shoulder_elv_r")] = 90.0
    path = tmp_path / "abduction.mot"
    write_mot(path, JointAngles(names=truth.names, times_s=truth.times_s[:3], values=values))
    out = tmp_path / "out"
    assert main(["trial", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "summary.json").read_text())
    flagged = data["flagged_frames"]
    assert flagged["device"] == 3
    assert flagged["device_not_converged"] + flagged["device_cuff_unreachable"] == 3
    assert f"device equilibrium 3 (not converged {flagged['device_not_converged']}" in printed
    with (out / "frames_exo.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [row["device_flagged"] for row in rows] == ["1", "1", "1"]
    assert all(row["device_flag_reason"] for row in rows)
    with (out / "frames_free.csv").open() as file:
        assert "device_flagged" not in file.readline()


def test_the_printed_emg_comparison_says_when_the_lag_is_the_search_limit(human, held_arms_mot):
    import dataclasses

    from exosim.app.trial_job import TrialOutcome
    from exosim.app.trial_summary import summary_lines
    from exosim.mocap.emg import EmgComparison

    kinematics = kinematics_from_angles(human, read_mot(held_arms_mot))
    result = compare(human, kinematics, "held", TrialSettings(support_mode=SupportMode.IDEAL))
    edge = EmgComparison(0.61, -0.2, 0.21, zero_lag_correlation=0.07, lag_at_search_edge=True)
    inside = EmgComparison(0.83, 0.05, 0.12, zero_lag_correlation=0.80, lag_at_search_edge=False)
    row = {
        "channel": "EMG1",
        "muscle": "DELT1",
        "free": dataclasses.asdict(edge),
        "exo": dataclasses.asdict(inside),
    }
    lines = summary_lines(TrialOutcome(human=human, comparison=result, emg=(row,)))
    assert (
        "EMG EMG1 vs DELT1 (free): r = 0.61 at lag -200 ms (the edge of the ±200 ms search: "
        "the best lag may lie beyond it), r = 0.07 at zero lag, RMS difference 0.210"
    ) in lines
    assert (
        "EMG EMG1 vs DELT1 (exo): r = 0.83 at lag 50 ms, r = 0.80 at zero lag, RMS difference 0.120"
    ) in lines
