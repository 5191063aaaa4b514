"""Inverse kinematics: Jacobians, known poses recovered, the bundled and a real trial."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.errors import TrialError
from exosim.mocap.calibration import fit_subject
from exosim.mocap.ik import IKSettings, MarkerIK
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import clean_markers, differentiate, kinematics_from_markers
from exosim.mocap.opensim_files import JointAngles, read_mot
from exosim.model import HumanOptions
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos, qpos_from_coordinates

MOCAP_DIR = Path(__file__).resolve().parents[2] / "mocap"
ARM_ANGLES_2DEG = ("shoulder_elv", "elv_angle", "elbow_flexion")
ARM_ANGLES_5DEG = ("shoulder_rot", "pro_sup")


def random_pose(human, rng):
    """Default standing pose with random arm angles inside the joint ranges, couplings applied."""
    model = human.model
    qpos = human.default_qpos()
    for side in ("r", "l"):
        for joint, (low, high) in {
            "shoulder_elv": (0.2, 2.4),
            "elv_angle": (0.2, 1.5),
            "shoulder_rot": (-0.5, 0.5),
            "elbow_flexion": (0.2, 1.8),
            "pro_sup": (-1.0, 1.0),
        }.items():
            qpos[model.jnt_qposadr[model.joint(f"{joint}_{side}").id]] = rng.uniform(low, high)
    qpos[model.jnt_qposadr[model.joint("lumbar_extension").id]] = rng.uniform(-0.2, 0.2)
    return human.coupling.apply(qpos)


def angle_rms_deg(result_angles, truth, name, select=slice(None)):
    error = result_angles.coordinate(name)[select] - truth.coordinate(name)[select]
    return float(np.degrees(np.sqrt(np.mean(error**2))))


def moved(human, qpos, step):
    """`qpos` moved by `step` in the independent coordinates, couplings applied."""
    out = qpos.copy()
    mujoco.mj_integratePos(human.model, out, human.coupling.jacobian(qpos) @ step, 1.0)
    return human.coupling.apply(out)


def test_jacobian_matches_finite_differences(human):
    solver = MarkerIK(human, human.marker_set.labels)
    rng = np.random.default_rng(11)
    for _ in range(3):
        qpos = random_pose(human, rng)
        analytic = solver.jacobian(qpos)
        step = 1e-6
        numeric = np.empty_like(analytic)
        for column in range(solver.independent.size):
            dv = np.zeros(solver.independent.size)
            dv[column] = step
            plus = solver.marker_positions(moved(human, qpos, dv))
            minus = solver.marker_positions(moved(human, qpos, -dv))
            numeric[:, :, column] = (plus - minus) / (2 * step)
        np.testing.assert_allclose(analytic, numeric, atol=1e-7)


def test_markers_of_known_poses_give_the_poses_back(human):
    model = human.model
    solver = MarkerIK(human, human.marker_set.labels)
    rng = np.random.default_rng(5)
    truth = np.array([random_pose(human, rng) for _ in range(4)])
    hinges = [model.jnt_qposadr[j] for j in range(1, model.njnt)]  # every joint but the free one
    for qpos in truth:  # each pose a trial of its own: the first-frame starts are tested
        result = solver.solve(solver.marker_positions(qpos)[None])
        assert result.converged.all() and not result.flagged.any()
        assert result.max_m[0] < 1e-5
        np.testing.assert_allclose(result.qpos[0, hinges], qpos[hinges], atol=np.radians(0.01))
        # The coupled coordinates follow their drivers exactly.
        np.testing.assert_array_equal(human.coupling.apply(result.qpos), result.qpos)


def test_a_pose_at_a_joint_limit_is_recovered_inside_the_range(human):
    model = human.model
    solver = MarkerIK(human, human.marker_set.labels)
    qpos = random_pose(human, np.random.default_rng(2))
    elbow = model.jnt_qposadr[model.joint("elbow_flexion_r").id]
    qpos[elbow] = model.jnt_range[model.joint("elbow_flexion_r").id][0]
    markers = solver.marker_positions(qpos)
    markers[labels_index(solver, "RWRA")] += [0.0, 0.0, -0.01]  # pulls towards hyperextension
    result = solver.solve(markers[None])
    assert result.qpos[0, elbow] == pytest.approx(qpos[elbow], abs=1e-9)


def labels_index(solver, label):
    return solver.labels.index(label)


def test_bundled_screwing_trial_recovers_the_true_angles(human):
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    kinematics = kinematics_from_markers(human, trial)
    angles = dataclasses.replace(
        kinematics.angles(human.model),
        values=coordinates_from_qpos(human.model, kinematics.ik.qpos),
    )
    assert np.nanmean(kinematics.ik.rms_m) < 0.003  # the trial's noise is 2 mm RMS
    for side in ("r", "l"):
        for name in ARM_ANGLES_2DEG:
            assert angle_rms_deg(angles, truth, f"{name}_{side}") < 2.0, name
        for name in ARM_ANGLES_5DEG:
            assert angle_rms_deg(angles, truth, f"{name}_{side}") < 5.0, name


def test_bundled_files_are_what_the_generator_makes(human):
    from exosim.mocap.synthetic import overhead_screwing

    generated = overhead_screwing(human)
    shipped = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    np.testing.assert_allclose(
        shipped.markers_m, generated.trial.markers_m.astype(np.float32), rtol=1e-6, atol=1e-7
    )
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    np.testing.assert_allclose(truth.values, generated.truth.values, atol=1e-9)


def test_tennis_serve_residuals_are_those_of_skin_markers(human, data_dir):
    trial = read_trial(data_dir / "tennis_serve_plugingait.c3d")
    fit = fit_subject(HumanOptions(), clean_markers(trial), scale=False)
    kinematics = kinematics_from_markers(fit.human, trial)
    assert np.nanmean(kinematics.ik.rms_m) < 0.020
    # The humerus's long axis against the vertical: the raw markers (shoulder to elbow
    # marker) reach 146° on the right.
    model, data = fit.human.model, mujoco.MjData(fit.human.model)
    elevation = []
    for qpos in kinematics.ik.qpos:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        axis = data.xpos[model.body("ulna_r").id] - data.xpos[model.body("humerus_r").id]
        elevation.append(np.degrees(np.arccos(-axis[2] / np.linalg.norm(axis))))
    assert 140.0 <= max(elevation) <= 160.0


def test_no_shared_label_is_refused(human):
    with pytest.raises(TrialError, match="share no label with the marker set"):
        MarkerIK(human, ("Foo", "Bar"))


def test_missing_markers_name_themselves_and_the_set(human):
    labels = tuple(label for label in human.marker_set.labels if label not in ("RWRA", "RWRB"))
    solver = MarkerIK(human, labels)
    markers = np.array([solver.marker_positions(human.default_qpos())])
    markers[:, [labels.index("RFRM"), labels.index("RFIN")]] = np.nan
    with pytest.raises(
        TrialError,
        match=r"Markers RFRM, RWRA, RWRB, RFIN of the marker set .*forearm_r with 0 of the 1",
    ):
        solver.solve(np.repeat(markers, 2, axis=0))


def test_frames_without_any_marker_are_refused_with_their_times(human):
    solver = MarkerIK(human, human.marker_set.labels)
    markers = np.repeat(solver.marker_positions(human.default_qpos())[None], 10, axis=0)
    markers[3:6] = np.nan
    with pytest.raises(TrialError, match=r"frames 3–5 \(0\.03–0\.05 s\)"):
        solver.solve(markers, np.arange(10) / 100.0)


def test_coordinates_the_markers_cannot_see_are_held(human):
    no_left_arm = tuple(
        label for label in human.marker_set.labels if label[0] != "L" or label[1:] in ("ASI", "PSI")
    )
    held = MarkerIK(human, no_left_arm).held_coordinates
    assert "elbow_flexion_l" in held and "shoulder_elv_l" in held
    assert "shoulder_elv_r" not in held and "lumbar_extension" not in held
    two_on_pelvis = tuple(label for label in no_left_arm if label not in ("LASI", "LPSI"))
    assert "lumbar_extension" in MarkerIK(human, two_on_pelvis).held_coordinates


def test_trunk_heading_is_the_angle_that_lays_the_points_on_each_other():
    """Points turned by a known angle and moved, some hidden: the angle comes back."""
    from exosim.mocap.ik import trunk_heading

    rng = np.random.default_rng(4)
    model_xy = rng.normal(scale=0.2, size=(5, 2))
    angle = 2.4
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    trial_xy = model_xy @ turn.T + rng.normal(size=(30, 1, 2))
    visible = rng.random((30, 5)) < 0.6
    visible[:3] = [True, False, False, False, False]  # one marker: no angle
    trial_xy[~visible] = np.nan
    assert trunk_heading(model_xy, trial_xy, visible) == pytest.approx(angle, abs=1e-12)
    assert trunk_heading(model_xy, trial_xy[:3], visible[:3]) == 0.0


RIGHT_ARM = ("RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN")


def _with_markers(folder: Path, keep: tuple[str, ...]):
    """The default human with Plug-in Gait's markers `keep` alone."""
    from exosim.model import load_human

    text = (MOCAP_DIR.parent / "models/human/markersets/plugingait_upper.toml").read_text()
    head, *tables = text.split("\n[markers.")
    kept = [t for t in tables if t.split("]")[0] in keep]
    path = folder / "subset.toml"
    path.write_text(head + "".join(f"\n[markers.{t}" for t in kept))
    return load_human(HumanOptions(marker_set=str(path)))


@pytest.fixture(scope="module")
def sternum_and_right_arm(tmp_path_factory):
    return _with_markers(tmp_path_factory.mktemp("markerset"), ("STRN", *RIGHT_ARM))


def test_a_trunk_with_one_marker_is_held_upright_and_the_arm_follows_the_truth(
    sternum_and_right_arm,
):
    """With the sternum its only trunk marker, the trunk's tilt would trade against the
    arm's angles; held upright (the truth's trunk is upright within 4°), the arm's angles
    follow the truth and move smoothly."""
    human = sternum_and_right_arm
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    solver = MarkerIK(human, trial.marker_labels)
    assert solver.trunk_held and "pelvis tilt and list" in solver.held_coordinates
    result = solver.solve(trial.markers_m, trial.times_s)
    values = coordinates_from_qpos(human.model, result.qpos)
    angles = JointAngles(coordinate_names(human.model), trial.times_s, values)
    for name, rms_deg in (("elv_angle_r", 3.0), ("shoulder_elv_r", 3.0), ("shoulder_rot_r", 4.0)):
        assert angle_rms_deg(angles, truth, name) < rms_deg, name
        assert np.degrees(np.abs(np.diff(angles.coordinate(name)))).max() < 2.0, name
    standing = coordinates_from_qpos(human.model, human.default_qpos())[0]
    names = coordinate_names(human.model)
    # upright, and the left arm, without markers, hanging as the model stands
    for name in ("pelvis_tilt", "pelvis_list", "shoulder_elv_l", "elbow_flexion_l"):
        held = angles.coordinate(name) - standing[names.index(name)]
        assert np.abs(held).max() < 1e-9, name


def test_a_registration_refused_with_the_trunk_held_says_it_is_held(
    sternum_and_right_arm, monkeypatch
):
    from exosim.mocap import calibration

    monkeypatch.setattr(calibration, "MAX_MARKER_MOVE_M", 1e-4)  # any move refused
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    with pytest.raises(TrialError, match=r"^Registration would move marker .* held upright"):
        calibration.register_markers(sternum_and_right_arm, trial, iterations=1, max_frames=20)


def test_a_heading_seen_in_too_few_frames_is_refused(sternum_and_right_arm, tmp_path):
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    markers = trial.markers_m.copy()
    markers[: int(0.6 * len(markers)), trial.marker_labels.index("STRN")] = np.nan
    solver = MarkerIK(sternum_and_right_arm, trial.marker_labels)
    with pytest.raises(TrialError, match=r"only 40% of the frames see two of them; fill"):
        solver.solve(markers, trial.times_s)
    arm_alone = MarkerIK(_with_markers(tmp_path, RIGHT_ARM), trial.marker_labels)
    with pytest.raises(TrialError, match=r"markers \(RSHO\) show, but two are needed; use"):
        arm_alone.solve(trial.markers_m, trial.times_s)


def test_coordinates_round_trip(human):
    rng = np.random.default_rng(8)
    qpos = np.array([random_pose(human, rng) for _ in range(5)])
    free = human.model.jnt_qposadr[human.model.joint("pelvis").id]
    qpos[:, free : free + 3] += rng.normal(0.0, 0.2, (5, 3))
    turn = rng.normal(0.0, 0.3, (5, 4))
    turn[:, 0] += 1.0
    turn /= np.linalg.norm(turn, axis=1, keepdims=True)
    for i in range(5):
        mujoco.mju_mulQuat(
            qpos[i, free + 3 : free + 7], turn[i], qpos[i, free + 3 : free + 7].copy()
        )
    names = coordinate_names(human.model)
    back = qpos_from_coordinates(
        human.model,
        human.coupling,
        names,
        coordinates_from_qpos(human.model, qpos),
        default_qpos=human.default_qpos(),
    )
    same_sign = np.sign(back[:, free + 3])[:, None] * np.sign(qpos[:, free + 3])[:, None]
    back[:, free + 3 : free + 7] *= same_sign
    np.testing.assert_allclose(back, qpos, atol=1e-12)


def test_derivatives_of_a_sine_match_the_closed_form(human):
    model = human.model
    rate_hz, f_hz = 200.0, 1.0
    t = np.arange(400) / rate_hz
    elbow = model.jnt_qposadr[model.joint("elbow_flexion_r").id]
    dof = model.jnt_dofadr[model.joint("elbow_flexion_r").id]
    qpos = np.tile(human.default_qpos(), (t.size, 1))
    qpos[:, elbow] = 1.0 + 0.5 * np.sin(2 * np.pi * f_hz * t)
    qvel, qacc = differentiate(model, qpos, rate_hz)
    w = 2 * np.pi * f_hz
    inner = slice(2, -2)
    # Central differences: relative error (w dt)^2 / 6 for the velocity, /12 for acceleration.
    np.testing.assert_allclose(qvel[inner, dof], 0.5 * w * np.cos(w * t[inner]), atol=1e-3)
    np.testing.assert_allclose(qacc[inner, dof], -0.5 * w**2 * np.sin(w * t[inner]), atol=5e-3)


def test_long_gaps_stay_out_of_the_fit_and_short_ones_are_filled(human):
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    rfin = trial.marker_labels.index("RFIN")
    times = trial.times_s
    long_gap = (times >= 14.0) & (times < 14.3)
    short_gap = (times >= 7.3) & (times < 7.39)
    assert np.isnan(trial.markers_m[long_gap | short_gap, rfin]).all()
    cleaned = clean_markers(trial)
    assert np.isnan(cleaned.markers_m[long_gap, rfin]).all()  # 0.3 s: never invented
    assert np.isfinite(cleaned.markers_m[short_gap, rfin]).all()
    kinematics = kinematics_from_markers(human, trial)
    column = kinematics.ik.marker_labels.index("RFIN")
    assert np.isnan(kinematics.ik.marker_error_m[long_gap, column]).all()
    assert np.isfinite(kinematics.ik.marker_error_m[short_gap, column]).all()


def test_a_mot_file_drives_the_model_to_the_recorded_markers(human):
    from exosim.mocap.kinematics import kinematics_from_angles

    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    trial = read_trial(MOCAP_DIR / "overhead_screwing.c3d")
    kinematics = kinematics_from_angles(human, truth)
    solver = MarkerIK(human, trial.marker_labels)
    model_markers = np.array([solver.marker_positions(q) for q in kinematics.qpos])
    error = np.linalg.norm(model_markers - trial.markers_m[:, solver.columns], axis=2)
    # The markers are the model's plus 2 mm RMS noise; the 6 Hz filter of the angles
    # takes off little of a motion this slow.
    assert np.sqrt(np.nanmean(error**2)) < 0.0025


def test_segment_scales_from_a_static_trial_are_recovered(human):
    from exosim.mocap.calibration import segment_scales_from_markers
    from exosim.mocap.trial import Trial
    from exosim.model import HumanOptions, Subject, load_human
    from exosim.model.scaling import applied_segment_factors

    uniform = applied_segment_factors(human.model)["upper_arm_r"]
    subject = Subject(segment_scales=(("upper_arm_r", 1.1 * uniform), ("forearm_l", 0.9 * uniform)))
    longer = load_human(HumanOptions(subject=subject))
    solver = MarkerIK(longer, longer.marker_set.labels)
    standing = solver.marker_positions(longer.default_qpos())  # a static trial, arms hanging
    static = Trial(
        name="static",
        marker_labels=solver.labels,
        markers_m=np.repeat(standing[None], 5, axis=0),
        rate_hz=100.0,
    )
    scales = segment_scales_from_markers(human, static)
    assert scales["upper_arm_r"] == pytest.approx(1.1 * uniform, rel=0.01)
    assert scales["forearm_l"] == pytest.approx(0.9 * uniform, rel=0.01)
    assert scales["upper_arm_l"] == pytest.approx(uniform, rel=0.01)


def test_each_frame_lies_within_the_step_tolerance_of_its_optimum(human):
    # The warm start, the stopping rules and the one-iteration frames they allow leave
    # every coordinate within the step tolerance of the optimum the same cost has when
    # the iterations run to 1e-10 rad (the stall rule off).
    trial = clean_markers(read_trial(MOCAP_DIR / "overhead_screwing.c3d"))
    markers = trial.markers_m[:400]  # the arms hang early on: the widest differences
    settings = IKSettings()
    fast = MarkerIK(human, trial.marker_labels, settings=settings).solve(markers)
    tight = IKSettings(step_tolerance=1e-10, cost_tolerance=1e-15, max_iterations=100)
    optimum = MarkerIK(human, trial.marker_labels, settings=tight).solve(markers)
    assert optimum.converged.all() and optimum.iterations.mean() > 3 * fast.iterations.mean()
    model = human.model
    difference = coordinates_from_qpos(model, fast.qpos) - coordinates_from_qpos(
        model, optimum.qpos
    )
    assert np.abs(difference).max() < settings.step_tolerance
    assert np.sqrt(np.mean(difference**2)) < 0.1 * settings.step_tolerance


def test_the_start_of_a_frame_continues_a_cubic_exactly(human):
    model = human.model
    solver = MarkerIK(human, human.marker_set.labels)
    hinges = [model.jnt_qposadr[j] for j in range(1, model.njnt)]
    rng = np.random.default_rng(1)
    coefficients = rng.normal(0.0, 0.05, (4, len(hinges)))
    trajectory = np.tile(human.default_qpos(), (5, 1))
    for frame in range(5):  # every coordinate a cubic in the frame number (t = 0 … 4)
        trajectory[frame, hinges] += np.polyval(coefficients, float(frame))
        trajectory[frame, :3] += np.polyval(coefficients[:, :3], float(frame))
    predicted = solver._extrapolated(list(trajectory[:4]))
    np.testing.assert_allclose(predicted, trajectory[4], atol=1e-12)
    line = solver._extrapolated(list(trajectory[2:4]))  # two frames: a straight line
    np.testing.assert_allclose(line, 2 * trajectory[3] - trajectory[2], atol=1e-12)
