import mujoco
import numpy as np
import pytest

from exosim.errors import ModelError
from exosim.model import HumanOptions, Subject, build_human, cache
from exosim.model.glenoid import glenoid_components
from exosim.model.markerset import load_marker_set
from exosim.model.muscle_paths import is_path_joint
from exosim.model.myoarm import load_base_spec
from exosim.model.report import deltoid_moment_arms_mm, moment_arms_m, set_arm_pose
from exosim.model.segments import load_anthropometry


def test_pelvis_is_free_and_trunk_bends(human):
    model = human.model
    assert model.jnt_type[model.joint("pelvis").id] == mujoco.mjtJoint.mjJNT_FREE
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    head_z = data.xpos[model.body("head").id][2]
    data.qpos[model.jnt_qposadr[model.joint("lumbar_extension").id]] = -0.5
    mujoco.mj_kinematics(model, data)
    assert data.xpos[model.body("head").id][2] < head_z - 0.05  # flexing the trunk lowers the head


def test_model_stands_facing_x_with_right_arm_on_minus_y(human):
    model = human.model
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    sacrum, head = data.xpos[model.body("sacrum").id], data.xpos[model.body("head").id]
    assert head[2] - sacrum[2] > 0.5
    assert (
        data.xpos[model.body("humerus_r").id][1]
        < -0.1
        < 0.1
        < data.xpos[model.body("humerus_l").id][1]
    )
    clav = data.site_xpos[model.site("marker_CLAV").id]
    c7 = data.site_xpos[model.site("marker_C7").id]
    assert clav[0] > c7[0]  # the sternum is in front of the spine


def test_fingers_locked_and_names_consistent(human):
    model = human.model
    joints = {model.joint(j).name for j in range(model.njnt)}
    assert not any("mcp" in j or "cmc" in j or "ip_flexion" in j for j in joints)
    assert {"pro_sup_r", "deviation_r", "flexion_r", "pro_sup_l", "flexion_l"} <= joints
    assert human.muscles == tuple(model.actuator(a).name for a in range(model.nu))
    assert "DELT1" in human.muscles and "DELT1_l" in human.muscles
    assert "RI2" not in human.muscles and "OP" not in human.muscles  # intrinsic hand muscles
    assert "FDS2" in human.muscles  # crosses the wrist, so it stays
    for a in range(model.nu):  # every actuator drives the tendon of its own name
        assert model.tendon(model.actuator_trnid[a, 0]).name.startswith(
            model.actuator(a).name.split("_l")[0]
        )


def test_coupling_jacobian_matches_finite_differences(human):
    rng = np.random.default_rng(3)
    coupling = human.coupling
    model = human.model
    qpos = coupling.apply(model.qpos0)
    elv = model.jnt_qposadr[model.joint("shoulder_elv_r").id]
    qpos[elv] = 1.1
    qpos = coupling.apply(qpos)
    jac = coupling.jacobian(qpos)
    v_ind = rng.normal(size=coupling.independent_dofs.size)
    v_ind[:6] = 0.0  # keep the free joint still, so qpos stays a plain vector here
    qvel = jac @ v_ind
    h = 1e-6
    moved = qpos.copy()
    hinge = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    for j in hinge:
        moved[model.jnt_qposadr[j]] += h * qvel[model.jnt_dofadr[j]]
    expanded = coupling.apply(moved)
    for j in hinge:
        rate = (expanded[model.jnt_qposadr[j]] - qpos[model.jnt_qposadr[j]]) / h
        assert rate == pytest.approx(qvel[model.jnt_dofadr[j]], abs=1e-6)
    girdle = [j for j in coupling.dependent_joints if not is_path_joint(j)]
    assert len(girdle) == 22


def test_dof_slopes_and_columns_are_the_coupling_jacobians_only_nonzeros(human):
    coupling = human.coupling
    qpos = coupling.apply(human.model.qpos0)
    qpos[human.model.jnt_qposadr[human.model.joint("shoulder_elv_l").id]] = 2.0
    jac = coupling.jacobian(qpos)
    rows = np.arange(coupling.nv)
    slopes, columns = coupling.dof_slopes(qpos), coupling.dof_columns
    np.testing.assert_array_equal(jac[rows, columns], slopes)
    jac[rows, columns] = 0.0
    assert not jac.any()


def test_moment_arms_match_length_finite_differences(human):
    data = mujoco.MjData(human.model)
    h = 1e-5
    set_arm_pose(human, data, "r", elevation_rad=0.7, plane_rad=0.5)
    analytic = moment_arms_m(human, data, "shoulder_elv_r")
    set_arm_pose(human, data, "r", elevation_rad=0.7 + h, plane_rad=0.5)
    up = data.actuator_length.copy()
    set_arm_pose(human, data, "r", elevation_rad=0.7 - h, plane_rad=0.5)
    down = data.actuator_length.copy()
    np.testing.assert_allclose(analytic, -(up - down) / (2 * h), atol=2e-6)


def test_delt2_abducts_with_arm_at_side(human):
    """myo-sim 0.2.3's DELT2 ran through the humeral head: −4.1 mm in abduction at 0°.

    The middle deltoid is the prime abductor from the arm at the side upwards.
    """
    table = deltoid_moment_arms_mm(human)
    abduction = table["abduction"]["DELT2"]
    assert min(abduction[:4]) > 15.0  # 0°–90°
    assert table["plane 60"]["DELT2"][0] > 3 * 3.8  # was 3.8 mm at 0°, plane 60


def test_deltoid_heads_act_as_anatomy_says(human):
    flexion = deltoid_moment_arms_mm(human)["flexion"]
    assert min(flexion["DELT1"][:3]) > 20.0  # anterior head flexes
    assert max(flexion["DELT3"][:3]) < -10.0  # posterior head extends


def test_segment_masses_follow_de_leva(human):
    model = human.model
    table = load_anthropometry("male").mass_fraction
    arm = sum(model.body(b).mass[0] for b in ("humerus_r", "ulna_r", "radius_r"))
    expected = (table["upper_arm"] + table["forearm"]) * 75.0
    hand = model.body_subtreemass[model.body("lunate_r").id]
    assert arm + hand == pytest.approx(expected + table["hand"] * 75.0, rel=1e-3)
    legless = (
        table["head_neck"]
        + table["trunk"]
        + 2 * (table["upper_arm"] + table["forearm"] + table["hand"])
    )
    assert model.body_subtreemass[0] == pytest.approx(legless * 75.0, rel=1e-6)


def test_taller_subject_has_longer_arms_and_muscles(human, tmp_path, monkeypatch):
    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    tall = build_human(HumanOptions(subject=Subject(height_m=1.95, mass_kg=90.0)))
    ratio = np.linalg.norm(tall.model.body("ulna_r").pos) / np.linalg.norm(
        human.model.body("ulna_r").pos
    )
    assert ratio == pytest.approx(1.95 / 1.75, rel=1e-9)
    d = tall.muscles.index("DELT1")
    assert tall.model.actuator_lengthrange[d][1] > human.model.actuator_lengthrange[d][1] * 1.05


def test_glenoid_frame_points_into_the_head(human):
    model = human.model
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    for side, lateral in (("r", -1.0), ("l", 1.0)):  # the right side is world -y
        site = model.site(f"glenoid_{side}").id
        rot = data.site_xmat[site].reshape(3, 3)
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
        distraction = rot[:, 2]
        assert lateral * distraction[1] > 0.5  # from the glenoid, laterally into the head
        assert rot[:, 1][2] > 0.8  # infero-superior points up
        centre = data.xpos[model.body(f"humerus_{side}").id]
        np.testing.assert_allclose(data.site_xpos[site], centre, atol=1e-9)
        world = np.array([0.0, 0.0, -100.0])  # a downward pull on the humerus
        components = glenoid_components(rot.T @ world, side)
        assert components[0] < -90.0  # mostly inferior


def test_glenoid_components_report_anterior_positive_on_both_sides():
    np.testing.assert_allclose(glenoid_components([1.0, 2.0, 3.0], "r"), [2.0, 1.0, 3.0])
    np.testing.assert_allclose(glenoid_components([1.0, 2.0, 3.0], "l"), [2.0, -1.0, 3.0])


def test_unknown_marker_body_is_named(tmp_path):
    path = tmp_path / "lab.toml"
    path.write_text('[markers.RSHO]\nbody = "humerus_x"\npos_m = [0, 0, 0]\n')
    with pytest.raises(ModelError, match="marker RSHO is on body 'humerus_x'"):
        load_marker_set(path, load_base_spec())


def test_too_few_markers_on_a_segment_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    path = tmp_path / "lab.toml"
    path.write_text(
        '[markers.RASI]\nbody = "sacrum"\npos_m = [0.015, 0.0, 0.125]\n'
        '[markers.LASI]\nbody = "sacrum"\npos_m = [0.015, 0.0, -0.125]\n'
    )
    with pytest.raises(ModelError, match="segment pelvis has 2 marker"):
        build_human(HumanOptions(marker_set=str(path)))


def test_wheelchair_landmarks_resolve():
    markers = load_marker_set("wheelchair_landmarks", load_base_spec())
    assert {
        "AcromionR",
        "LateralEpicondyleR",
        "MedialEpicondyleR",
        "OlecraneR",
        "RadialStyloidR",
        "UlnarStyloidR",
        "Sternum",
    } == set(markers.labels)


@pytest.mark.parametrize(
    ("height_m", "mass_kg", "message"),
    [(0.5, 75.0, "height 0.5 m"), (1.75, 400.0, "mass 400.0 kg")],
)
def test_impossible_subject_is_refused(height_m, mass_kg, message):
    with pytest.raises(ModelError, match=message):
        Subject(height_m=height_m, mass_kg=mass_kg)


def test_unreadable_cache_file_is_rebuilt_not_raised(tmp_path):
    broken = tmp_path / "human-0.mjb"
    broken.write_bytes(b"half-written")
    assert cache._read_cached(broken) is None
    assert cache._read_cached(tmp_path / "absent.mjb") is None


def test_a_released_model_is_read_again_from_the_disk_cache():
    options = HumanOptions(marker_set="plugingait_upper")
    first = cache.load_human(options)
    assert cache.load_human(options) is first  # kept in memory
    cache.release_human(options)
    again = cache.load_human(options)
    assert again is not first
    np.testing.assert_array_equal(again.model.site_pos, first.model.site_pos)
    cache.release_human(HumanOptions(subject=Subject(height_m=1.5)))  # not loaded: no error
