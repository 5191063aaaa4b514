"""The MJCF device on the inclined shoulder axis against the analytic inclined chain."""

import json
import math

import mujoco
import numpy as np
import pytest

from exosim.app import cli, device_check
from exosim.comparison.pipeline import TrialSettings
from exosim.exo.params import DEFAULT_CALIBRATED_PATH, load_parameters
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting, shoulder_axis_trunk
from exosim.model.compose import ComposeOptions, build_composed, flexion_pose, side_parameters
from exosim.model.device import DeviceOptions, SupportMode
from exosim.model.frame_equilibrium import solve_frames
from exosim.model.standalone_device import build_device, solve_device
from exosim.model.statics import fixed_tendon_row

ANGLES_DEG = np.arange(200.0, 19.99, -5.0)
INCLINATION_DEG = 20.0


@pytest.fixture(scope="module")
def planar():
    return load_parameters()


def _inclined(params, direction_deg: float = 0.0, inclination_deg: float = INCLINATION_DEG):
    return params.with_values(
        shoulder_axis_inclination_rad=math.radians(inclination_deg),
        shoulder_axis_direction_rad=math.radians(direction_deg),
    )


@pytest.fixture(scope="module", params=[(50.0, 160.0, 0.0), (20.0, 200.0, 90.0)])
def inclined(request, planar):
    """(params, device, sweep, analytic profile) at a corner setting and axis direction."""
    bc, ba, direction = request.param
    params = _inclined(planar, direction)
    device = build_device(DeviceSetting.from_mm(bc, ba), params=params)
    profile = support_profile(device.setting, ANGLES_DEG, params=params)
    return params, device, solve_device(device, ANGLES_DEG), profile


# -- the planar device is unchanged ------------------------------------------------------------


def test_planar_device_has_no_axis_carrier(planar):
    device = build_device(DeviceSetting.from_mm(35, 160), params=planar)
    assert device.names.axis is None and device.names.axis_turn is None
    assert device.model.nv == device.chain.n_links + 1
    assert device.model.neq == 0 and device.model.ntendon == 1  # the cable alone


def test_a_nearly_planar_axis_gives_the_planar_support(planar):
    # The inclined construction (carrier, turned element, equality) at β = 1e-6 rad
    # against the planar MJCF at β = 0: two different models of the same device.
    setting = DeviceSetting.from_mm(50, 160)
    flat = solve_device(build_device(setting, params=planar), ANGLES_DEG)
    nearly = build_device(setting, params=_inclined(planar, 30.0, math.degrees(1e-6)))
    assert nearly.names.axis is not None and nearly.model.neq == 1
    tilted = solve_device(nearly, ANGLES_DEG)
    assert tilted.converged.all()
    assert tilted.support_torque_Nm == pytest.approx(flat.support_torque_Nm, abs=1e-5)


# -- the inclined MJCF against the analytic inclined chain ---------------------------------------


def test_axis_turn_is_mujocos_fixed_tendon(inclined):
    _, device, sweep, _ = inclined
    model = device.model
    data = mujoco.MjData(model)
    data.qpos[:] = sweep.states[20].qpos
    mujoco.mj_fwdPosition(model, data)
    tendon = model.tendon(device.names.axis_turn).id
    value, gradient = fixed_tendon_row(model, data.qpos, tendon, np.arange(model.nv))
    assert value == pytest.approx(data.ten_length[tendon] - model.tendon_length0[tendon], abs=1e-14)
    dense = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(
        dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind
    )
    assert gradient == pytest.approx(dense[tendon], abs=1e-14)


def test_the_axis_keeps_its_direction_in_the_trunk(inclined):
    params, device, sweep, _ = inclined
    model, data = device.model, mujoco.MjData(device.model)
    base, shoulder = model.body(device.names.frame_base).id, model.body(device.names.shoulder).id
    n_axis = shoulder_axis_trunk(
        params.shoulder_axis_inclination_rad, params.shoulder_axis_direction_rad
    )
    for state in sweep.states:
        data.qpos[:] = state.qpos
        mujoco.mj_kinematics(model, data)
        R = data.xmat[base].reshape(3, 3).T @ data.xmat[shoulder].reshape(3, 3)
        assert R[:, 2] == pytest.approx(n_axis, abs=1e-9)


def test_inclined_mechanism_matches_the_analytic_inclined_chain(inclined):
    # The planar checks' target: within 5 % of the maximum over 30°–180° (measured
    # 0.12 % at B_c 50 / B_a 160 mm, ψ = 0; the hinge chain's fit to the beam).
    _, _, sweep, profile = inclined
    assert sweep.converged.all()
    difference = device_check.profile_difference_pct(sweep, profile)
    assert difference < 5.0
    assert difference < 0.3  # regression margin on the measured
    assert [s.cable_slack for s in sweep.states] == [s.cable_slack for s in profile.states]


def test_out_of_plane_loads_match_the_analytic_chain(inclined):
    # The force across the frame's plane and the moment about z the axis holds, from
    # the MJCF's sites and the equality's multiplier, against ChainState's reported
    # loads: within 2 % of their largest value (measured 0.16 % and 0.25 % at B_c 50 /
    # B_a 160 mm, ψ = 0, where they reach 10.5 N and 0.46 N·m).
    _, _, sweep, profile = inclined
    force = sweep.column("out_of_plane_force_N")
    moment = sweep.column("axis_moment_Nm")
    expected_force = np.array([s.out_of_plane_force_N for s in profile.states])
    expected_moment = np.array([s.hinge_moment_Nm[2] for s in profile.states])
    assert np.abs(expected_force).max() > 1.0  # N: the axis really is inclined
    assert np.abs(force - expected_force).max() < 0.02 * np.abs(expected_force).max()
    assert np.abs(moment - expected_moment).max() < 0.02 * np.abs(expected_moment).max()


def test_inclined_arm_work_equals_the_energy_stored(inclined):
    # Virtual work in space: the arm's work on the cuff (out of the frame's plane too)
    # equals the frame's energy; the trapezoidal rule's error quarters with the step.
    _, device, sweep, _ = inclined
    finer = solve_device(device, np.arange(200.0, 19.99, -2.5))
    coarse, fine = device_check.energy_error_pct(sweep), device_check.energy_error_pct(finer)
    assert coarse < 2.0
    assert coarse / fine == pytest.approx(4.0, rel=0.1)
    assert np.abs(sweep.column("cuff_m")[:, 2]).max() > 0.01  # m: the cuff leaves the plane


# -- worn ----------------------------------------------------------------------------------------


def test_left_side_leans_the_mirror_way(planar):
    params = _inclined(planar, 30.0)
    left = side_parameters(params, "l")
    assert side_parameters(params, "r") is params
    assert left.shoulder_axis_direction_rad == pytest.approx(math.radians(210.0))
    profile = support_profile(DeviceSetting.from_mm(35, 160), ANGLES_DEG, params=params)
    mirror = support_profile(DeviceSetting.from_mm(35, 160), ANGLES_DEG, params=left)
    assert mirror.support_torque_Nm == pytest.approx(profile.support_torque_Nm, abs=1e-9)


def test_worn_inclined_device_gives_the_analytic_support(planar):
    # Pure flexion 180° → 20° on the human, mechanism mode: about its own axis n the
    # device gives the analytic inclined T(θ) within 5 % of the maximum (measured
    # 2.3 %; planar 1.2 %), both sides alike, and the arms' work equals the stored
    # energy within 2 %.
    params = _inclined(planar)
    setting = DeviceSetting.from_mm(35, 160)
    options = ComposeOptions(device=DeviceOptions(support_mode=SupportMode.MECHANISM))
    composed = build_composed(setting, options, params=params)
    flexion = np.arange(180.0, 19.99, -10.0)
    poses = [flexion_pose(composed.model, a)[: composed.human_nq] for a in flexion]
    trajectory = solve_frames(composed, np.array(poses))
    assert not trajectory.flagged.any()
    theta = trajectory.column("shoulder_angle_deg")
    torque = trajectory.column("device_torque_Nm")
    compared = flexion >= 30.0
    analytic = support_profile(setting, theta[:, 0], params=params).support_torque_Nm
    peak = np.abs(support_profile(setting, params=params).support_torque_Nm).max()
    assert np.abs(torque[:, 0] - analytic)[compared].max() < 0.05 * peak
    assert torque[:, 0] == pytest.approx(torque[:, 1], abs=1e-3 * peak)
    cuff = trajectory.column("cuff_point_m")
    force = -trajectory.cuff_wrench[:, :, :3]
    work = np.sum((force[1:] + force[:-1]) / 2 * np.diff(cuff, axis=0))
    stored = trajectory.column("elastic_energy_J")
    assert abs(work - (stored[-1] - stored[0])) < 0.02 * (stored[-1] - stored[0])


# -- the command ---------------------------------------------------------------------------------


def _calibration_file(tmp_path, inclination_deg: float):
    text = DEFAULT_CALIBRATED_PATH.read_text(encoding="utf-8")
    text = text.replace(
        "[calibrated]", f"[calibrated]\nshoulder_axis_inclination_deg = {inclination_deg}"
    )
    path = tmp_path / "inclined.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_device_check_reads_the_calibration_file(capsys, tmp_path, planar):
    path = _calibration_file(tmp_path, INCLINATION_DEG)
    args = ["device", "check", "--bc-mm", "50", "--ba-mm", "160", "--json"]
    assert cli.main([*args, "--calibration", str(path)]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["mechanism_vs_profile_pct_max"] < 0.3
    assert row["energy_error_pct"] < 2.0
    assert row["out_of_plane_force_N_max"] > 1.0
    assert row["out_of_plane_vs_analytic_pct"] < 2.0
    # the inclined profile differs from the planar one by ten times that (3.4 % of the
    # maximum), so a check that ignored the file would fail above
    setting = DeviceSetting.from_mm(50, 160)
    flat = support_profile(setting, ANGLES_DEG, params=planar).support_torque_Nm
    tilted = support_profile(setting, ANGLES_DEG, params=_inclined(planar)).support_torque_Nm
    assert np.abs(flat - tilted).max() > 0.01 * np.abs(flat).max()


@pytest.mark.parametrize(
    "command",
    [
        ["device", "check"],
        ["profile", "--out", "{tmp}/out"],
        ["trial", "{tmp}/trial.mot", "--out", "{tmp}/out"],
    ],
)
def test_a_bad_calibration_file_is_one_sentence(capsys, tmp_path, command):
    bad = tmp_path / "bad.toml"
    bad.write_text("[calibrated]\nEI_Nm2 = 1.0\n", encoding="utf-8")
    (tmp_path / "trial.mot").write_text("not read", encoding="utf-8")
    args = [a.replace("{tmp}", str(tmp_path)) for a in command]
    for path, message in (
        (tmp_path / "none.toml", "does not exist."),
        (bad, "missing ['base_tilt_deg'"),
    ):
        assert cli.main([*args, "--calibration", str(path)]) == 1
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err.startswith("exosim: error: ") and captured.err.count("\n") == 1
        assert message in captured.err
    assert not (tmp_path / "out").exists()


def test_trial_settings_read_the_calibration_file(tmp_path):
    path = _calibration_file(tmp_path, INCLINATION_DEG)
    params = TrialSettings(calibration=path).device_parameters()
    assert params.shoulder_axis_inclination_rad == pytest.approx(math.radians(INCLINATION_DEG))
    assert TrialSettings().device_parameters() == load_parameters()
