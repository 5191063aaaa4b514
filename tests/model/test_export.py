"""`exosim model export`: the written MJCF reloads as the same model exosim computes with."""

import json

import mujoco
import numpy as np
import pytest

from exosim.app.cli import main
from exosim.errors import ModelError
from exosim.model.export import assets_dir_for, export_human


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "human.xml"
    export_human(out)
    return out


def test_exported_model_reloads_with_the_same_inertials_and_kinematics(exported, human):
    model = human.model
    reloaded = mujoco.MjModel.from_xml_path(str(exported))
    assert (reloaded.nq, reloaded.nv, reloaded.nu, reloaded.neq, reloaded.nsite) == (
        model.nq,
        model.nv,
        model.nu,
        model.neq,
        model.nsite,
    )
    # Inertial data are written at full precision: identical, not merely close.
    np.testing.assert_array_equal(reloaded.body_mass, model.body_mass)
    np.testing.assert_array_equal(reloaded.body_inertia, model.body_inertia)
    qpos = human.default_qpos()
    rng = np.random.default_rng(3)
    qpos[7:] += rng.uniform(-0.3, 0.3, model.nq - 7)
    qpos = human.coupling.apply(qpos)
    data, data_reloaded = mujoco.MjData(model), mujoco.MjData(reloaded)
    data.qpos[:] = data_reloaded.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    mujoco.mj_forward(reloaded, data_reloaded)
    # Positions go through the XML writer's six significant digits: micrometres.
    np.testing.assert_allclose(data_reloaded.site_xpos, data.site_xpos, atol=5e-6)
    np.testing.assert_allclose(data_reloaded.actuator_length, data.actuator_length, atol=5e-6)
    np.testing.assert_allclose(reloaded.actuator_gainprm, model.actuator_gainprm, rtol=1e-5)


def test_export_writes_its_assets_beside_the_file_and_nothing_else(exported):
    assets = assets_dir_for(exported)
    assert (assets / "meshes" / "humerus.stl").is_file() or any(assets.rglob("*.stl"))
    assert sorted(p.name for p in exported.parent.iterdir()) == ["human.xml", "human_assets"]
    assert f'meshdir="{assets.name}"' in exported.read_text()


def test_export_refuses_a_missing_folder(tmp_path):
    with pytest.raises(ModelError, match="does not exist; create it first"):
        export_human(tmp_path / "absent" / "human.xml")


def test_cli_export_refuses_a_name_without_xml(tmp_path, capsys):
    assert main(["model", "export", str(tmp_path / "human.mjb")]) == 1
    assert "does not end in .xml" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_report_json_moment_arms_match_finite_differences(human, capsys):
    assert main(["model", "report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    arms = report["deltoid_moment_arms_mm"]
    model, data = human.model, mujoco.MjData(human.model)
    elevation = model.jnt_qposadr[model.joint("shoulder_elv_r").id]
    plane = model.jnt_qposadr[model.joint("elv_angle_r").id]

    def delt_length_m(muscle, elevation_rad):
        qpos = model.qpos0.copy()
        qpos[[elevation, plane]] = elevation_rad, 0.0  # plane 0: abduction
        data.qpos[:] = human.coupling.apply(qpos)
        mujoco.mj_fwdPosition(model, data)
        return data.actuator_length[model.actuator(muscle).id]

    step = 1e-5
    for muscle in ("DELT1", "DELT2", "DELT3"):
        for angle_deg, arm_mm in zip(arms["elevation_deg"], arms["abduction"][muscle], strict=True):
            q = np.deg2rad(angle_deg) + (step if angle_deg == 0 else 0.0)
            fd_mm = -1e3 * (delt_length_m(muscle, q + step) - delt_length_m(muscle, q - step))
            assert arm_mm == pytest.approx(fd_mm / (2 * step), abs=0.06), (muscle, angle_deg)
    assert report["sizes"]["muscles"] == model.nu
