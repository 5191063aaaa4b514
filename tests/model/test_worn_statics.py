"""The worn device's statics problem against MuJoCo's own quantities and finite differences."""

import math

import mujoco
import numpy as np
import pytest

from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting
from exosim.model import worn_statics
from exosim.model.compose import ComposeOptions, flexion_pose
from exosim.model.composed_cache import load_composed
from exosim.model.device import DeviceOptions, SupportMode, shoulder_angle_rad
from exosim.model.frame_equilibrium import solve_frames
from exosim.model.worn_statics import WornStatics, rotation_vector, rotation_vectors

SETTING = DeviceSetting.from_mm(35, 160)


@pytest.fixture(scope="module", params=["profile", "mechanism", "inclined"])
def worn(request, human):
    """A composed model, the human's pose (couplings applied), the device's
    configuration near its equilibrium at 100° flexion but off it (every closure
    violated), and the problem, its human placed at the pose."""
    mode = SupportMode.PROFILE if request.param == "profile" else SupportMode.MECHANISM
    params = load_parameters()
    if request.param == "inclined":
        params = params.with_values(shoulder_axis_inclination_rad=math.radians(15.0))
    options = ComposeOptions(device=DeviceOptions(support_mode=mode), human=human.options)
    composed = load_composed(SETTING, options, params=params)
    pose = flexion_pose(composed.model, 100.0)[: composed.human_nq]
    frame = solve_frames(composed, pose).frames[0]
    assert frame.converged
    pose = composed.coupling.apply(pose[None])[0]
    q = frame.device_qpos.copy()
    model = composed.device_model
    step = np.random.default_rng(1).normal(0.0, 1e-3, model.nv)
    mujoco.mj_integratePos(model, q, step, 1.0)
    problem = WornStatics(composed)
    problem.place(pose)
    return composed, pose, q, problem


def _worn_qpos(composed, pose, q):
    """The composed model's configuration: the human's pose, then the device's."""
    return np.concatenate([pose, q])


def _moved(model, q, dofs, j, h):
    step = np.zeros(model.nv)
    step[dofs[j]] = h
    out = q.copy()
    mujoco.mj_integratePos(model, out, step, 1.0)
    return out


def test_every_exported_name_exists():
    for name in worn_statics.__all__:
        assert getattr(worn_statics, name) is not None


def _numeric_gradient(problem, q, h=1e-6):
    model, dofs = problem.model, problem.dofs
    numeric = np.empty((problem.one_sided.size, dofs.size))
    for j in range(dofs.size):
        ahead = problem.evaluate(_moved(model, q, dofs, j, h)).value
        behind = problem.evaluate(_moved(model, q, dofs, j, -h)).value
        numeric[:, j] = (ahead - behind) / (2 * h)
    return numeric


def test_the_closures_gradient_is_their_finite_difference(worn):
    # Off the closure: the translations, the cables and the carriers' turns exactly; the
    # cuffs' rotation rows are the angular velocity's Jacobian, the rotation vector's
    # only where the rotation error vanishes, so within its size here.
    _, _, q, problem = worn
    rows = problem.evaluate(q)
    numeric = _numeric_gradient(problem, q)
    rotation = np.zeros(problem.one_sided.size, dtype=bool)
    rotation[[3, 4, 5, 9, 10, 11]] = True
    np.testing.assert_allclose(rows.gradient[~rotation], numeric[~rotation], atol=1e-7)
    error = float(np.abs(rows.value[rotation]).max())
    assert 1e-4 < error < 1e-2
    assert np.abs(rows.gradient[rotation] - numeric[rotation]).max() < error


def test_at_the_closure_the_rotation_rows_are_exact(worn):
    composed, pose, _, problem = worn
    closed = solve_frames(composed, pose).frames[0].device_qpos
    rows = problem.evaluate(closed)
    assert np.abs(rows.value).max() < 1e-10
    np.testing.assert_allclose(rows.gradient, _numeric_gradient(problem, closed), atol=1e-7)


def test_a_multiplier_acts_along_its_closure_and_a_tension_against_it(worn):
    composed, _, q, problem = worn
    rows = problem.evaluate(q)
    sign = np.where(problem.one_sided, -1.0, 1.0)  # the cables' tensions pull
    np.testing.assert_array_equal(rows.force_jacobian, sign[:, None] * rows.gradient)
    assert problem.one_sided.sum() == (2 if composed.mode is SupportMode.MECHANISM else 0)


def test_the_closures_are_mujocos_tendons(worn):
    # Cable rows: MuJoCo's tendon length less L_c; the inclined axis's carrier rows:
    # MuJoCo's fixed tendon length less its rest length.
    composed, pose, q, problem = worn
    model = composed.model
    rows = problem.evaluate(q)
    data = mujoco.MjData(model)
    data.qpos[:] = _worn_qpos(composed, pose, q)
    mujoco.mj_fwdPosition(model, data)
    rest = mujoco.MjData(model)
    mujoco.mj_fwdPosition(model, rest)
    m = problem.one_sided.size
    for k, side in enumerate("rl"):
        names = composed.names[side]
        if problem.mechanism:
            cable = model.tendon(names.cable).id
            length = data.ten_length[cable] - composed.params.cable_length_m
            assert rows.value[12 + k] == pytest.approx(length, abs=1e-14)
        if problem.inclined:
            turn = model.tendon(names.axis_turn).id
            change = data.ten_length[turn] - rest.ten_length[turn]
            assert rows.value[m - 2 + k] == pytest.approx(change, abs=1e-14)
    assert m == 12 + 2 * problem.mechanism + 2 * problem.inclined


def test_the_force_is_mujocos_springs_and_the_profile_torque(worn):
    composed, pose, q, problem = worn
    model, dofs = composed.model, composed.device_dofs
    data = mujoco.MjData(model)
    data.qpos[:] = _worn_qpos(composed, pose, q)
    mujoco.mj_forward(model, data)
    expected = data.qfrc_spring[dofs].copy()
    if not problem.mechanism:
        for side in problem.sides:
            base, shoulder = (
                model.body(b).id for b in (side.names.frame_base, side.names.shoulder)
            )
            theta = shoulder_angle_rad(data, base, shoulder, side.axis_frame)
            expected[side.shoulder_dof] += float(composed.gauss5.torque_Nm(math.degrees(theta)))
    np.testing.assert_allclose(problem.evaluate(q).force, expected, rtol=1e-12, atol=1e-12)


def test_the_device_alone_moves_as_the_worn_device(worn):
    # Every body and site of the device alone, its stand-ins placed at the human's pose,
    # is where the composed model puts it.
    composed, pose, q, problem = worn
    problem.evaluate(q)
    model = composed.model
    data = mujoco.MjData(model)
    data.qpos[:] = _worn_qpos(composed, pose, q)
    mujoco.mj_kinematics(model, data)
    alone, placed = problem.model, problem.data
    assert alone.nbody > 20 and alone.nsite >= 8
    for body in range(1, alone.nbody):
        worn_body = model.body(alone.body(body).name).id
        np.testing.assert_allclose(placed.xpos[body], data.xpos[worn_body], atol=1e-12)
        np.testing.assert_allclose(placed.xmat[body], data.xmat[worn_body], atol=1e-12)
    for site in range(alone.nsite):
        worn_site = model.site(alone.site(site).name).id
        np.testing.assert_allclose(placed.site_xpos[site], data.site_xpos[worn_site], atol=1e-12)
    glenoid = data.site_xpos[[model.site(f"glenoid_{side}").id for side in "rl"]]
    np.testing.assert_allclose(problem.glenoid_m, glenoid, atol=1e-12)


def test_asking_again_after_another_point_evaluates_again(worn):
    _, pose, q, problem = worn
    first = problem.evaluate(q)
    assert problem.evaluate(q.copy()) is first  # the same point: kept
    other = _moved(problem.model, q, problem.dofs, 0, 1e-3)
    assert not np.array_equal(problem.evaluate(other).value, first.value)
    again = problem.evaluate(q)
    assert again is not first
    np.testing.assert_array_equal(again.value, first.value)
    np.testing.assert_array_equal(problem.data.qpos, q)
    problem.place(pose)  # the human placed anew: the stand-ins may have moved
    assert problem.evaluate(q) is not again


@pytest.mark.parametrize("angle_deg", [0.0, 1e-7, 30.0, 179.0, 180.0])
def test_rotation_vector_round_trips(angle_deg):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    vector = math.radians(angle_deg) * axis
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, axis, math.radians(angle_deg))
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    np.testing.assert_allclose(rotation_vector(R.reshape(3, 3)), vector, atol=1e-12)


def test_both_angles_at_once_are_each_side_s(worn):
    _, _, q, problem = worn
    problem.evaluate(q)
    each = [side.angle_rad(problem.data) for side in problem.sides]
    np.testing.assert_allclose(problem.angles_rad(problem.data), each, rtol=0.0, atol=1e-14)


def test_many_configurations_at_once_give_evaluate_s_rows(worn):
    # Four configurations about the one near equilibrium, each in an MjData of its own
    # (evaluate_around): the stacked rows are evaluate's one at a time, and the problem's
    # own data and last evaluation stay where they were.
    composed, _, q, problem = worn
    model = composed.device_model
    rng = np.random.default_rng(2)
    qs = [q.copy() for _ in range(4)]
    for moved in qs[1:]:
        mujoco.mj_integratePos(model, moved, rng.normal(0.0, 0.05, model.nv), 1.0)
    at_q = problem.evaluate(q)
    xpos = problem.data.xpos.copy()
    many = problem.evaluate_around(np.array(qs))
    np.testing.assert_array_equal(problem.data.xpos, xpos)
    assert problem.evaluate(q) is at_q
    for i, moved in enumerate(qs):
        rows = problem.evaluate(moved)
        for name in ("force", "value", "gradient", "force_jacobian"):
            np.testing.assert_allclose(
                getattr(many, name)[i], getattr(rows, name), rtol=1e-12, atol=1e-12
            )
        np.testing.assert_allclose(many.angles_rad[i], problem.angles_rad(problem.data))
        np.testing.assert_allclose(many.hinge_axis[i], problem.hinge_axes(problem.data))
        cuffs = problem.data.site_xpos[problem.cuff_sites]
        np.testing.assert_allclose(many.cuff_point_m[i], cuffs, atol=1e-15)


def test_configurations_at_once_follow_the_human_s_placement(worn):
    # Placed at another pose, the configurations evaluated at once see the new stand-ins.
    composed, pose, q, _ = worn
    problem = WornStatics(composed)
    problem.place(pose)
    problem.evaluate_around(np.array([q, q]))
    other = composed.coupling.apply(flexion_pose(composed.model, 60.0)[None, : composed.human_nq])
    problem.place(other[0])
    many = problem.evaluate_around(np.array([q, q, q]))
    rows = problem.evaluate(q)
    for i in range(3):
        np.testing.assert_allclose(many.value[i], rows.value, rtol=1e-12, atol=1e-12)


def test_rotation_vectors_are_rotation_vector_s_at_every_angle():
    # Small and large rotations, those past 120° (trace ≤ 0) among them.
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.geomspace(1e-14, 1.0, 100), rng.uniform(1.0, math.pi, 100)])
    matrices = np.empty((200, 3, 3))
    for R, axis, angle in zip(matrices, axes, angles, strict=True):
        quat, flat = np.zeros(4), np.zeros(9)
        mujoco.mju_axisAngle2Quat(quat, axis, angle)
        mujoco.mju_quat2Mat(flat, quat)
        R[:] = flat.reshape(3, 3)
    expected = np.array([rotation_vector(R) for R in matrices])
    np.testing.assert_allclose(rotation_vectors(matrices), expected, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(
        rotation_vectors(matrices[:4].reshape(2, 2, 3, 3)).reshape(4, 3), expected[:4], atol=1e-12
    )
