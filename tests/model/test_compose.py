"""The device worn by the human model: attachment, equilibrium per frame, wrenches."""

import math

import mujoco
import numpy as np
import pytest

from exosim.errors import ModelError, SettingError
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting
from exosim.model import compose as compose_module
from exosim.model.compose import BELT, ComposeOptions, build_composed, export_composed, flexion_pose
from exosim.model.device import DeviceOptions, SupportMode
from exosim.model.equilibrium_steps import solve_frames_in_step
from exosim.model.frame_equilibrium import FrameStatus, solve_frames
from exosim.model.human import HumanOptions, build_human_spec
from exosim.model.myoarm import quiet_mujoco
from exosim.model.worn_statics import WornStatics

SETTING = DeviceSetting.from_mm(35, 160)
FLEXION_DEG = np.arange(180.0, 19.99, -10.0)
COMPARED = (FLEXION_DEG >= 30.0) & (FLEXION_DEG <= 180.0)


@pytest.fixture(scope="module")
def human_spec():
    """The human's spec, built once (about 5 s); each model composes a copy."""
    spec, _ = build_human_spec(HumanOptions())
    return spec


def _composed(human_spec, mode: SupportMode, **options):
    device = DeviceOptions(support_mode=mode)
    return build_composed(
        SETTING, ComposeOptions(device=device, **options), human_spec=human_spec.copy()
    )


@pytest.fixture(scope="module")
def mechanism(human_spec):
    composed = _composed(human_spec, SupportMode.MECHANISM)
    poses = [flexion_pose(composed.model, a)[: composed.human_nq] for a in FLEXION_DEG]
    return composed, solve_frames(composed, np.array(poses))


@pytest.fixture(scope="module")
def profile(human_spec):
    composed = _composed(human_spec, SupportMode.PROFILE)
    poses = [flexion_pose(composed.model, a)[: composed.human_nq] for a in FLEXION_DEG]
    return composed, solve_frames(composed, np.array(poses))


@pytest.fixture(scope="module")
def off_plane(mechanism):
    """Scapular-plane elevation, elevation in a plane 30° from abduction, and two
    asymmetric poses; mechanism mode."""
    composed, _ = mechanism
    model, nq = composed.model, composed.human_nq
    right_up = flexion_pose(
        model, 30.0, sides=("l",), qpos=flexion_pose(model, 120.0, sides=("r",))
    )
    mixed = flexion_pose(model, 60.0, plane_deg=80.0, sides=("l",))
    mixed = flexion_pose(model, 150.0, plane_deg=40.0, sides=("r",), qpos=mixed)
    poses = [
        flexion_pose(model, 90.0, plane_deg=60.0),
        flexion_pose(model, 60.0, plane_deg=30.0),
        right_up,
        mixed,
    ]
    return solve_frames(composed, np.array([p[:nq] for p in poses]))


def test_every_exported_name_exists():
    for name in compose_module.__all__:
        assert getattr(compose_module, name) is not None


# -- the composed model ------------------------------------------------------------------


def test_human_coordinates_keep_their_addresses(mechanism, human):
    composed, _ = mechanism
    model, alone = composed.model, human.model
    assert composed.human_nq == alone.nq and composed.human_nv == alone.nv
    for j in range(alone.njnt):
        k = model.joint(alone.joint(j).name).id
        assert model.jnt_qposadr[k] == alone.jnt_qposadr[j]
        assert model.jnt_dofadr[k] == alone.jnt_dofadr[j]
    # belt 6, then per side 10 frame hinges, shoulder, swing, slide, ball (3)
    assert composed.device_dofs.size == 6 + 2 * (10 + 3 + 3)
    assert model.body(BELT).parentid == model.body("sacrum").id
    assert model.nu == alone.nu  # no actuators added: the muscles stay the actuators


def test_statics_closure_is_mujocos_weld(mechanism):
    # Away from closure, the statics' cuff residual is MuJoCo's own weld residual:
    # the same position error (MuJoCo's sign is the opposite) and a rotation error twice
    # MuJoCo's (which takes the quaternion's vector part, half the angle).
    composed, trajectory = mechanism
    model = composed.model
    q = np.concatenate(
        [flexion_pose(model, 90.0)[: composed.human_nq], trajectory.frames[9].device_qpos]
    )
    step = np.zeros(model.nv)
    step[composed.device_dofs] = np.random.default_rng(0).normal(
        0.0, 1e-3, composed.device_dofs.size
    )
    mujoco.mj_integratePos(model, q, step, 1.0)
    problem = WornStatics(composed)
    problem.place(q[: composed.human_nq])
    mine = problem.evaluate(q[composed.human_nq :]).value
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    for k, side in enumerate("rl"):
        weld = model.equality(f"skelex_{side}_cuff").id
        rows = (data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (data.efc_id == weld)
        theirs = data.efc_pos[rows]
        assert np.linalg.norm(mine[6 * k : 6 * k + 3]) > 1e-4
        assert -theirs[:3] == pytest.approx(mine[6 * k : 6 * k + 3], abs=1e-15)
        ratio = np.linalg.norm(mine[6 * k + 3 : 6 * k + 6]) / np.linalg.norm(theirs[3:])
        assert ratio == pytest.approx(2.0, rel=1e-4)


# -- pure flexion -------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["mechanism", "profile"])
def test_pure_flexion_converges_symmetrically(mode, mechanism, profile):
    # Every frame 180° → 20° converges with rigid closures (measured ≤ 4 Newton steps,
    # 12-18 ms a frame); both sides alike and the belt does not turn about the vertical.
    composed, trajectory = {"mechanism": mechanism, "profile": profile}[mode]
    assert not trajectory.flagged.any()
    for frame in trajectory.frames:
        assert frame.status.residual < 1e-7 and frame.status.violation < 1e-9
        assert frame.status.iterations <= 10
        assert frame.in_device_range.all()
        theta, swing = frame.shoulder_angle_deg, frame.swing_deg
        assert theta[0] == pytest.approx(theta[1], abs=1e-6)
        assert swing[0] == pytest.approx(-swing[1], abs=1e-6)
        assert frame.belt_displacement[3] == pytest.approx(0.0, abs=1e-9)  # yaw
    cable = trajectory.column("cable_force_N")
    if composed.mode is SupportMode.MECHANISM:
        assert (cable > 10.0).all()
    else:
        assert (cable == 0.0).all()


def test_device_torque_is_the_profile(mechanism, profile):
    # About its own shoulder axis the device gives T(θ) at its own angle θ: exactly in
    # profile mode (the shoulder element's balance), within 3 % of the maximum in
    # mechanism mode (measured 1.2 %; the frame is loaded as on the analytic device but
    # for the arm link's length, B_a plus the telescopic extension).
    peak = np.abs(support_profile(SETTING).support_torque_Nm).max()
    for composed, trajectory in (mechanism, profile):
        theta = trajectory.column("shoulder_angle_deg")[:, 0]
        torque = trajectory.column("device_torque_Nm")[:, 0]
        if composed.mode is SupportMode.PROFILE:
            assert torque == pytest.approx(composed.gauss5.torque_Nm(theta), abs=1e-7)
        else:
            analytic = support_profile(SETTING, theta).support_torque_Nm
            assert np.abs(torque - analytic)[COMPARED].max() < 0.03 * peak


def test_support_at_the_human_shoulder_follows_the_profile(mechanism, profile):
    # The cuff force's moment about the human's shoulder elevation axis against T(θ):
    # with the frames placed once for the whole range, the device's shoulder centre
    # drifts from the glenohumeral centre as the frame bends and the scapula moves, and
    # the moment differs from T(θ) by the lever ratio. Stated tolerance over 30°–180°:
    # 8 % of the maximum in mechanism mode (measured 5.2 %, the flexible frame lets O_r
    # follow the glenohumeral centre), 15 % in profile mode (measured 12.1 %, the
    # unloaded frame does not follow it).
    peak = np.abs(support_profile(SETTING).support_torque_Nm).max()
    for (_, trajectory), tolerance in ((mechanism, 0.08), (profile, 0.15)):
        theta = trajectory.column("shoulder_angle_deg")[:, 0]
        moment = trajectory.column("elevation_moment_Nm")
        analytic = support_profile(SETTING, theta).support_torque_Nm
        assert np.abs(moment[:, 0] - analytic)[COMPARED].max() < tolerance * peak
        assert moment[:, 0] == pytest.approx(moment[:, 1], abs=1e-6)
        assert (moment[COMPARED] > 0.0).all()


def _in_sacrum(composed, pose, vector):
    data = mujoco.MjData(composed.model)
    data.qpos[: composed.human_nq] = pose
    mujoco.mj_kinematics(composed.model, data)
    return data.xmat[composed.model.body("sacrum").id].reshape(3, 3).T @ vector


@pytest.mark.parametrize("which", ["mechanism", "profile"])
def test_aligned_shoulder_gives_the_profile_at_the_human_shoulder(human_spec, request, which):
    # Move the frame bases until O_r sits on the glenohumeral centre at 90° (in the
    # sagittal plane, within 1 mm; one or two corrections of the base): the moment
    # about the shoulder elevation axis is then T(θ) within 1 % (measured 0.1–0.3 %),
    # so the difference in the test above is the misalignment alone.
    aligned, _ = request.getfixturevalue(which)
    pose = flexion_pose(aligned.model, 90.0)[: aligned.human_nq]
    for _ in range(3):
        frame = solve_frames(aligned, pose).frames[0]
        offset = _in_sacrum(aligned, pose, frame.glenoid_m[0] - frame.shoulder_centre_m[0])
        if np.linalg.norm(offset[:2]) < 0.001:
            break
        base = tuple(aligned.base_in_sacrum_m + offset[:2])
        aligned = _composed(human_spec, aligned.mode, base_in_sacrum_m=base)
    assert frame.flag is FrameStatus.CONVERGED
    assert np.linalg.norm(offset[:2]) < 0.001
    expected = float(aligned.gauss5.torque_Nm(frame.shoulder_angle_deg[0]))
    assert frame.elevation_moment_Nm[0] == pytest.approx(expected, rel=0.01)


def test_arm_work_equals_the_energy_stored(mechanism):
    # Mechanism mode, 180° → 20°: the arms' work on the cuffs equals the energy stored
    # in the frames' hinges and the belt's springs within 2 %. Measured 0.7 %
    # at 10° steps (trapezoidal rule), 0.18 % at 5°.
    _, trajectory = mechanism
    cuff = trajectory.column("cuff_point_m")
    force = -trajectory.cuff_wrench[:, :, :3]
    work = np.sum((force[1:] + force[:-1]) / 2 * np.diff(cuff, axis=0))
    stored = trajectory.column("elastic_energy_J")
    assert stored[-1] - stored[0] > 10.0
    assert abs(work - (stored[-1] - stored[0])) < 0.02 * (stored[-1] - stored[0])


# -- wrenches --------------------------------------------------------------------------------


def _all_frames(mechanism, profile, off_plane):
    return [*mechanism[1].frames, *profile[1].frames, *off_plane.frames]


def test_device_wrenches_on_the_human_balance(mechanism, profile, off_plane):
    # The device is weightless (gravcomp 1): what it puts on the arms it takes from the
    # sacrum. The belt wrench comes from the belt's springs, the cuff wrenches from the
    # welds' multipliers, so their sum is a real equilibrium check.
    for frame in _all_frames(mechanism, profile, off_plane):
        total = frame.belt_wrench.copy()
        for k in range(2):
            force = frame.cuff_wrench[k, :3]
            lever = frame.cuff_point_m[k] - frame.belt_point_m
            total += np.concatenate([force, frame.cuff_wrench[k, 3:] + np.cross(lever, force)])
        scale = 1.0 + np.abs(frame.belt_wrench).max()
        assert np.abs(total).max() < 1e-8 * scale


def test_cuff_pushes_across_the_arm_link_without_a_moment(mechanism, profile, off_plane):
    # The cuff turns on a ball at the end of a freely telescoping link: no moment, and
    # no force along the link.
    composed = mechanism[0]
    model, data = composed.model, mujoco.MjData(composed.model)
    frames = [*mechanism[1].frames[::4], *profile[1].frames[::4], *off_plane.frames]
    for frame in frames:
        assert np.abs(frame.cuff_wrench[:, 3:]).max() < 1e-9
    for frame in off_plane.frames:
        data.qpos[: composed.human_nq] = model.qpos0[: composed.human_nq]  # the pelvis
        data.qpos[composed.human_nq :] = frame.device_qpos
        mujoco.mj_kinematics(model, data)
        for k, side in enumerate("rl"):
            link = data.xmat[model.body(composed.names[side].arm_link).id].reshape(3, 3)
            along = -link[:, 1]
            force = frame.cuff_wrench[k, :3]
            assert abs(force @ along) < 1e-9 * (1.0 + np.linalg.norm(force))


def test_off_the_sagittal_plane_the_force_follows_the_device(off_plane, mechanism):
    # In the scapular plane and in abduction the cuff force comes from the device's
    # kinematics: it lies along the shoulder element's in-plane normal (the swing hinge
    # is free), and its magnitude times the link length times cos(swing) is the device
    # torque. Measured: scapular plane 90°, swing ±30°, 32 N; 30° plane at 60°, ±50°, 29 N.
    composed = mechanism[0]
    model, data = composed.model, mujoco.MjData(composed.model)
    for frame in off_plane.frames:
        assert frame.flag is FrameStatus.CONVERGED, frame.message
        data.qpos[: composed.human_nq] = model.qpos0[: composed.human_nq]
        data.qpos[composed.human_nq :] = frame.device_qpos
        mujoco.mj_kinematics(model, data)
        for k, side in enumerate("rl"):
            names = composed.names[side]
            base = data.xmat[model.body(names.frame_base).id].reshape(3, 3)
            theta = math.radians(frame.shoulder_angle_deg[k])
            normal = base @ np.array([math.cos(theta), math.sin(theta), 0.0])
            force = frame.cuff_wrench[k, :3]
            magnitude = np.linalg.norm(force)
            assert np.linalg.norm(np.cross(force, normal)) < 1e-9 * (1.0 + magnitude)
            reach = composed.setting.ba_m + frame.link_extension_m[k]
            swing = math.radians(frame.swing_deg[k])
            lever = reach * math.cos(swing) * (force @ normal)
            assert lever == pytest.approx(frame.device_torque_Nm[k], rel=1e-9, abs=1e-12)
    scapular, plane30 = off_plane.frames[:2]
    assert np.abs(scapular.swing_deg).min() > 20.0 and np.abs(plane30.swing_deg).min() > 40.0
    for frame in (scapular, plane30):
        assert (frame.elevation_moment_Nm > 1.0).all()  # still raises the arms
    # asymmetric poses: the nearly free belt yaw turns (measured 11.4° and 10.5°)
    for frame in off_plane.frames[2:]:
        assert 5.0 < abs(math.degrees(frame.belt_displacement[3])) < 20.0


def test_warm_start_reaches_the_same_equilibrium(mechanism):
    # A frame solved alone, from the analytic guess, equals the same frame solved
    # warm-started inside the sweep.
    composed, trajectory = mechanism
    pose = flexion_pose(composed.model, FLEXION_DEG[5])[: composed.human_nq]
    alone = solve_frames(composed, pose, warm_start=False).frames[0]
    inside = trajectory.frames[5]
    assert alone.device_qpos == pytest.approx(inside.device_qpos, abs=1e-8)
    assert alone.cuff_wrench == pytest.approx(inside.cuff_wrench, abs=1e-6)


# -- flags and bad input ------------------------------------------------------------------


def test_a_frame_the_cuff_cannot_reach_is_flagged_not_raised(mechanism):
    # Pure abduction to 90°: the arm is square to the device's plane, the arm link
    # would swing 90° and could not carry the support (the device's singular pose).
    # Measured: 60° abduction converges (swing 65°, 48 N at the cuff), 90° does not.
    composed, _ = mechanism
    pose = flexion_pose(composed.model, 90.0, plane_deg=0.0)[: composed.human_nq]
    frame = solve_frames(composed, pose).frames[0]
    assert frame.flag in (FrameStatus.NOT_CONVERGED, FrameStatus.CUFF_UNREACHABLE)
    assert frame.message.startswith(("no static equilibrium", "the r cuff cannot reach"))


@pytest.mark.parametrize("solver", [solve_frames, solve_frames_in_step])
def test_wrong_pose_shape_is_a_setting_error(mechanism, solver):
    composed, _ = mechanism
    n = composed.human_nq
    message = rf"^human poses must have shape \(n_frames, {n}\), got shape \(3, 40\);"
    with pytest.raises(SettingError, match=message):
        solver(composed, np.zeros((3, 40)))
    with pytest.raises(SettingError, match=r"^a human pose is not finite"):
        solver(composed, np.full((500, n), np.nan))


def test_human_without_glenoid_sites_is_a_model_error(human_spec):
    spec = human_spec.copy()
    spec.delete(spec.site("glenoid_r"))
    message = r"^the human model lacks the device's attachments \(site glenoid_r\); build it"
    with pytest.raises(ModelError, match=message):
        build_composed(SETTING, human_spec=spec)


def test_setting_outside_the_range_is_refused_before_building():
    with pytest.raises(SettingError, match=r"^B_c = 10 mm is outside the device's range"):
        build_composed(DeviceSetting.from_mm(10, 160))


def test_export_writes_one_mjcf_that_reloads(human_spec, tmp_path):
    out = tmp_path / "exo.xml"
    reloaded = export_composed(out, ComposeOptions(), SETTING, human_spec=human_spec.copy())
    assert out.exists() and (tmp_path / "exo_assets").is_dir()
    assert reloaded.joint("skelex_r_hinge3").id >= 0
    with quiet_mujoco():
        human_nv = human_spec.copy().compile().nv
    assert reloaded.nv == human_nv + 38
    gauss5 = reloaded.numeric("skelex_support_gauss5")
    assert gauss5.data.size == 15
    with pytest.raises(ModelError, match=r"does not end in \.xml"):
        export_composed(tmp_path / "exo.txt")


@pytest.mark.parametrize("mode", ["mechanism", "profile"])
def test_the_last_frame_s_stiffness_gives_newton_s_equilibria(mode, mechanism, profile):
    # Flexion in 1° steps, as a 100 Hz trial moves: the secant-updated stiffness carried
    # from frame to frame meets the same tolerances as finite differences at every step.
    composed = {"mechanism": mechanism, "profile": profile}[mode][0]
    angles = np.arange(150.0, 129.9, -1.0)
    poses = np.array([flexion_pose(composed.model, a)[: composed.human_nq] for a in angles])
    secant = solve_frames(composed, poses)
    newton = solve_frames(composed, poses, reuse_stiffness=False)
    assert not secant.flagged.any()
    np.testing.assert_allclose(secant.cuff_wrench, newton.cuff_wrench, atol=1e-6)
    np.testing.assert_allclose(secant.belt_wrench, newton.belt_wrench, atol=1e-6)
    np.testing.assert_allclose(
        secant.column("device_qpos"), newton.column("device_qpos"), atol=1e-8
    )
