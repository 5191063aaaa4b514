"""The standalone MJCF device against the analytic device it is built from."""

import json
import math

import mujoco
import numpy as np
import pytest

from exosim.app import device_check
from exosim.errors import ModelError, SettingError
from exosim.exo.newton import NewtonStatus
from exosim.exo.params import load_parameters
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.model import device as device_module
from exosim.model import standalone_device as standalone_module
from exosim.model import statics as statics_module
from exosim.model.device import DeviceOptions, SupportMode, frame_geometry
from exosim.model.standalone_device import build_device, solve_device, write_device_xml
from exosim.model.statics import (
    ConstraintRows,
    JointSprings,
    StaticsProblem,
    cable_row,
    solve_statics,
)

ANGLES_DEG = np.arange(200.0, 19.99, -5.0)
CORNERS_MM = [(20.0, 160.0), (20.0, 200.0), (50.0, 160.0), (50.0, 200.0)]


@pytest.fixture(scope="module")
def params():
    return load_parameters()


@pytest.fixture(scope="module")
def mechanism(params):
    """Standalone mechanism-mode devices and their 200° → 20° sweeps, at the corners."""
    out = {}
    for bc, ba in CORNERS_MM:
        device = build_device(DeviceSetting.from_mm(bc, ba), params=params)
        out[bc, ba] = device, solve_device(device, ANGLES_DEG)
    return out


@pytest.fixture(scope="module")
def profile_device(params):
    options = DeviceOptions(support_mode=SupportMode.PROFILE)
    device = build_device(DeviceSetting.from_mm(35, 160), options=options, params=params)
    return device, solve_device(device, ANGLES_DEG)


@pytest.mark.parametrize("module", [device_module, standalone_module, statics_module])
def test_every_exported_name_exists(module):
    for name in module.__all__:
        assert getattr(module, name) is not None


# -- the MJCF is the fitted chain --------------------------------------------------------


def test_hinges_carry_the_fitted_springs_and_rest_angles(mechanism):
    device, _ = mechanism[20.0, 160.0]
    model, chain = device.model, device.chain
    assert model.nv == chain.n_links + 1  # frame hinges and the shoulder hinge
    for i, name in enumerate(device.names.hinges):
        j = model.joint(name).id
        q = model.jnt_qposadr[j]
        assert model.jnt_stiffness[j] == pytest.approx(chain.stiffness_Nm_per_rad[i], rel=1e-12)
        assert model.qpos_spring[q] == pytest.approx(chain.rest_angles_rad[i], abs=1e-12)
        assert model.qpos0[q] == pytest.approx(chain.rest_angles_rad[i], abs=1e-12)
    assert model.jnt_stiffness[model.joint(device.names.shoulder).id] == 0.0


def test_unloaded_model_is_the_fitted_chain_at_rest(mechanism, params):
    # At qpos0 the MJCF frame is the fitted chain unloaded (exactly, in the device trunk
    # frame D), which is the analytic beam unloaded to within the fit: its rest angles
    # move the top by 0.12 mm (0.03 % of the beam).
    device, _ = mechanism[50.0, 160.0]
    model, data = device.model, mujoco.MjData(device.model)
    mujoco.mj_kinematics(model, data)
    base = model.body(device.names.frame_base).id
    R, origin = data.xmat[base].reshape(3, 3), data.xpos[base]

    def in_d(point):
        return (R.T @ (point - origin))[:2]

    offset = params.shoulder_centre_in_top_frame_m
    rest = device.chain.equilibrium((0.0, 0.0), load_offset_m=offset)
    beta = math.pi / 2 + params.base_tilt_rad
    to_d = np.array([[math.cos(beta), -math.sin(beta)], [math.sin(beta), math.cos(beta)]])
    top = in_d(data.site_xpos[model.site(device.names.top).id])
    centre = in_d(data.xpos[model.body(device.names.shoulder).id])
    assert top == pytest.approx(to_d @ rest.tip_m, abs=1e-14)
    assert centre == pytest.approx(to_d @ rest.load_point_m, abs=1e-14)
    geometry = frame_geometry(device.chain, params)
    assert centre == pytest.approx(geometry.shoulder_centre_m, abs=1e-14)
    status = NewtonStatus(True, 0, 0.0)
    beam = SkelexChain(params).beam.solution(np.zeros(params.n_elements), 0j, 0j, status)
    assert np.linalg.norm(top - to_d @ beam.tip_m) < 0.001 * params.beam_length_m


def test_cable_is_a_one_sided_tendon_in_mechanism_mode_only(mechanism, profile_device, params):
    device, _ = mechanism[20.0, 160.0]
    model = device.model
    cable = model.tendon(device.names.cable).id
    assert bool(model.tendon_limited[cable])
    assert model.tendon_range[cable] == pytest.approx([0.0, params.cable_length_m])
    assert not bool(profile_device[0].model.tendon_limited[0])
    # the statics' straight-cable length and gradient are MuJoCo's tendon
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    data.qpos[:] = model.qpos0 + rng.uniform(-0.1, 0.1, model.nq)
    mujoco.mj_fwdPosition(model, data)
    point = model.site(device.names.cable_point).id
    anchor = model.site(device.names.cable_anchor).id
    length, gradient = cable_row(model, data, point, anchor, np.arange(model.nv))
    assert length == pytest.approx(data.ten_length[cable], abs=1e-14)
    dense = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(
        dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind
    )
    assert gradient == pytest.approx(dense[cable], abs=1e-12)


def test_mujoco_treats_the_cable_as_a_rope(params):
    # In the MJCF itself (forward simulation): the limited tendon's constraint appears
    # only when the cable is longer than L_c, and then pulls (shortens it); a shorter
    # cable has no constraint row, so it cannot push. B_c 50 mm: with the frame
    # unloaded the cable is slack at 195° and would be stretched at 90°.
    device = build_device(DeviceSetting.from_mm(50, 160), params=params)
    model, data = device.model, mujoco.MjData(device.model)
    shoulder = model.jnt_qposadr[model.joint(device.names.shoulder).id]
    cable = model.tendon(device.names.cable).id
    for angle_deg, stretched in ((90.0, True), (195.0, False)):
        data.qpos[:] = model.qpos0
        data.qpos[shoulder] = math.radians(angle_deg)
        mujoco.mj_forward(model, data)
        rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON
        assert (data.ten_length[cable] > params.cable_length_m) == stretched
        assert rows.sum() == int(stretched)
        if stretched:
            assert data.efc_force[rows][0] > 0.0
            dense = np.zeros((model.ntendon, model.nv))
            mujoco.mju_sparse2dense(
                dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind
            )
            assert data.qfrc_constraint @ dense[cable] < 0.0  # it shortens the cable


def test_written_mjcf_reloads_as_the_same_device(mechanism, tmp_path):
    device, _ = mechanism[20.0, 160.0]
    reloaded = write_device_xml(tmp_path / "skelex.xml", device)
    assert reloaded.nq == device.model.nq
    assert reloaded.jnt_stiffness == pytest.approx(device.model.jnt_stiffness, rel=1e-5)
    assert reloaded.qpos_spring == pytest.approx(device.model.qpos_spring, abs=1e-6)
    assert reloaded.tendon_range == pytest.approx(device.model.tendon_range, rel=1e-5)


def test_joint_springs_are_mujocos_spring_forces(mechanism):
    device, _ = mechanism[50.0, 200.0]
    model, data = device.model, mujoco.MjData(device.model)
    rng = np.random.default_rng(4)
    data.qpos[:] = model.qpos0 + rng.uniform(-0.2, 0.2, model.nq)
    mujoco.mj_fwdPosition(model, data)
    mujoco.mj_passive(model, data)
    springs = JointSprings(model, np.arange(model.nv))
    assert springs(data.qpos) == pytest.approx(data.qfrc_spring, abs=1e-12)


# -- the static solver on a case with a closed form ---------------------------------------

ROPE_XML = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <site name="anchor" pos="0 -0.3 0"/>
    <body name="rod">
      <joint name="hinge" type="hinge" axis="0 0 1" stiffness="40"/>
      <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.01" mass="0.1"/>
      <site name="tip" pos="0.2 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""


class RopeProblem(StaticsProblem):
    """A sprung rod held by a rope of length L from its tip to an anchor below."""

    def __init__(self, rope_length_m: float):
        self.model = mujoco.MjModel.from_xml_string(ROPE_XML)
        self.data = mujoco.MjData(self.model)
        self.dofs = np.array([0])
        self.one_sided = np.array([True])
        self.rope_length_m = rope_length_m

    def evaluate(self, qpos):
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        tip, anchor = self.model.site("tip").id, self.model.site("anchor").id
        length, gradient = cable_row(self.model, self.data, tip, anchor, self.dofs)
        force = JointSprings(self.model, self.dofs)(qpos)
        return ConstraintRows(
            force, np.array([length - self.rope_length_m]), gradient[None], -gradient[None]
        )


def test_taut_rope_matches_the_closed_form():
    # Tip on the circle of radius L about the anchor: 2·r·h·sin φ = L² − r² − h² (r the
    # rod); the tension balances the spring, k φ = T·(tip × û)_z, û towards the anchor.
    r, h, k, L = 0.2, 0.3, 40.0, 0.3
    problem = RopeProblem(L)
    solution = solve_statics(problem, np.zeros(1), np.zeros(1), np.array([True]))
    phi = math.asin((L**2 - r**2 - h**2) / (2 * r * h))
    assert solution.status.converged
    assert solution.qpos[0] == pytest.approx(phi, abs=1e-12)
    tip = r * np.array([math.cos(phi), math.sin(phi)])
    u = (np.array([0.0, -h]) - tip) / L
    tension = k * phi / (tip[0] * u[1] - tip[1] * u[0])
    assert tension > 0.0
    assert solution.multipliers[0] == pytest.approx(tension, rel=1e-9)


@pytest.mark.parametrize("stiffness", [0.5, 40.0, 400.0])
def test_a_given_stiffness_reaches_the_closed_form_too(stiffness):
    # A neighbouring solve's stiffness (here a wrong one, the spring's is 40 N·m/rad)
    # is secant-updated or recomputed: the same equilibrium to the same tolerance.
    problem = RopeProblem(0.3)
    newton = solve_statics(problem, np.zeros(1), np.zeros(1), np.array([True]))
    given = solve_statics(
        problem, np.zeros(1), np.zeros(1), np.array([True]), stiffness=np.array([[stiffness]])
    )
    assert given.status.converged
    assert given.qpos[0] == pytest.approx(newton.qpos[0], abs=1e-12)
    assert given.multipliers[0] == pytest.approx(newton.multipliers[0], rel=1e-9)


def test_slack_rope_does_not_push():
    # A rope longer than the tip-to-anchor distance at rest carries nothing: the solver
    # starts with it taut, finds it would push, and releases it.
    problem = RopeProblem(0.4)
    solution = solve_statics(problem, np.zeros(1), np.zeros(1), np.array([True]))
    assert solution.status.converged
    assert not solution.active[0]
    assert solution.multipliers[0] == 0.0
    assert solution.qpos[0] == pytest.approx(0.0, abs=1e-9)


# -- the mechanism against the analytic profile ------------------------------------------


@pytest.mark.parametrize(("bc", "ba"), CORNERS_MM)
def test_mechanism_support_matches_the_analytic_profile(mechanism, params, bc, ba):
    # Target: within 5 % of the maximum over 30°–180°. Measured at 1° steps:
    # 0.065 % (B_c 20) and 0.12 % (B_c 50), the hinge chain's fit to the beam.
    _, sweep = mechanism[bc, ba]
    assert sweep.converged.all()
    profile = support_profile(DeviceSetting.from_mm(bc, ba), ANGLES_DEG, params=params)
    difference = device_check.profile_difference_pct(sweep, profile)
    assert difference < 5.0
    assert difference < 0.3  # regression margin on the measured
    slack = [state.cable_slack for state in sweep.states]
    assert slack == [state.cable_slack for state in profile.states]


def test_cable_goes_slack_where_the_analytic_cable_does(mechanism, params):
    # B_c 50 mm: the analytic cable is slack from 189° up; the MJCF frame is then
    # unloaded (hinges at their rest angles) and gives no support.
    device, sweep = mechanism[50.0, 160.0]
    profile = support_profile(device.setting, ANGLES_DEG, params=params)
    slack = np.array([state.cable_slack for state in sweep.states])
    assert np.array_equal(slack, np.array([s.cable_slack for s in profile.states]))
    assert slack[:3].all() and not slack[3:].any()  # 200°, 195°, 190°
    for state in sweep.states[:3]:
        assert state.support_torque_Nm == pytest.approx(0.0, abs=1e-9)
        assert state.hinge_angles_rad == pytest.approx(device.chain.rest_angles_rad, abs=1e-9)


def test_profile_mode_applies_the_gauss5_torque(profile_device):
    device, sweep = profile_device
    assert sweep.converged.all()
    expected = device.gauss5.torque_Nm(sweep.angles_deg)
    assert sweep.support_torque_Nm == pytest.approx(expected, abs=1e-9)
    assert not any(state.cable_slack for state in sweep.states)  # the cable is not used


def test_arm_work_equals_the_energy_stored_in_the_chain(mechanism):
    # Mechanism mode, 200° → 20°: the arm's work on the cuff equals the frame's elastic
    # energy (inextensible cable, free shoulder hinge) within 2 %. The
    # mismatch is the trapezoidal rule's: it quarters when the step halves. Measured
    # 0.19 % at 5°, 0.0072 % at 1°.
    device, sweep = mechanism[50.0, 160.0]
    finer = solve_device(device, np.arange(200.0, 19.99, -2.5))
    coarse, fine = device_check.energy_error_pct(sweep), device_check.energy_error_pct(finer)
    assert coarse < 2.0
    assert coarse / fine == pytest.approx(4.0, rel=0.1)
    _, stored = sweep.energy_balance()
    assert stored > 10.0  # J: the frame really is loaded


# -- bad input ------------------------------------------------------------------------------


def test_setting_outside_the_range_is_a_setting_error(params):
    message = r"^B_c = 60 mm is outside the device's range 20–50 mm; choose a value inside it\.$"
    with pytest.raises(SettingError, match=message):
        build_device(DeviceSetting.from_mm(60, 160), params=params)


def test_angle_outside_the_range_is_a_setting_error(mechanism):
    device, _ = mechanism[20.0, 160.0]
    with pytest.raises(SettingError, match=r"^shoulder angle 10° is outside the device's"):
        solve_device(device, [30.0, 10.0])


def test_bad_options_are_model_errors():
    with pytest.raises(ModelError, match=r"^n_links must be a positive integer, got 0\.$"):
        DeviceOptions(n_links=0)
    message = r"^support_mode must be 'profile' or 'mechanism', got 'cable'\.$"
    with pytest.raises(ModelError, match=message):
        DeviceOptions(support_mode="cable")
    assert DeviceOptions(support_mode="profile").support_mode is SupportMode.PROFILE


# -- exosim device check --------------------------------------------------------------------


def test_device_check_json_has_one_object_per_setting():
    lines = device_check.main_lines([20.0], [160.0], as_json=True)
    rows = json.loads("\n".join(lines))
    assert len(rows) == 1
    assert set(rows[0]) == {
        "bc_mm",
        "chain_error_pct_max",
        "single_revolute_error_pct_max",
        "mechanism_vs_profile_pct_max",
        "energy_error_pct",
    }
    row = rows[0]
    assert row["bc_mm"] == 20.0
    assert row["chain_error_pct_max"] < 1.0 < row["single_revolute_error_pct_max"]
    assert row["mechanism_vs_profile_pct_max"] < 5.0
    assert row["energy_error_pct"] < 2.0


def test_device_check_refuses_a_setting_before_solving():
    with pytest.raises(SettingError, match=r"^B_a = 250 mm is outside the device's range"):
        device_check.main_lines([20.0], [250.0])
