"""`exosim trial --opensim`: OpenSim's files, read back with the project's own readers."""

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.app.cli import main
from exosim.app.trial_job import _with_model_names
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare
from exosim.dynamics.analysis import ARM_JOINTS
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import SolveStatus
from exosim.mocap.dependent_coordinates import check_dependent_coordinates
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from exosim.model.coordinates import coordinates_from_qpos, qpos_from_coordinates
from exosim.model.myoarm import side_name
from exosim.review.opensim_results import (
    MOBL_COORDINATES,
    mobl_name,
    opensim_file_names,
    reaction_in_scapula_N,
    write_opensim_results,
)

TRUTH = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing_truth.mot"
FRAMES = slice(800, 830)  # arms raised


@pytest.fixture(scope="module")
def comparison(human):
    truth = read_mot(TRUTH)
    angles = JointAngles(truth.names, truth.times_s[FRAMES], truth.values[FRAMES])
    kinematics = kinematics_from_angles(human, angles)
    return compare(human, kinematics, "held", TrialSettings(support_mode=SupportMode.IDEAL))


@pytest.fixture(scope="module")
def written(human, comparison, tmp_path_factory):
    out = tmp_path_factory.mktemp("opensim")
    names = write_opensim_results(human, comparison, out)
    assert names == list(opensim_file_names("held"))
    return out


def _header(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    return lines[: lines.index("endheader") + 1]


@pytest.mark.parametrize(
    ("suffix", "title"),
    [
        ("StaticOptimization_activation.sto", "Static Optimization"),
        ("StaticOptimization_force.sto", "ModelForces"),
        ("JointReaction_ReactionLoads.sto", "Joint Reaction Loads"),
    ],
)
def test_headers_are_opensim_s(written, comparison, suffix, title):
    for condition in ("free", "exo"):
        path = written / f"held_{condition}_{suffix}"
        header = _header(path)
        columns = path.read_text().splitlines()[len(header)].split("\t")
        assert header[:5] == [
            title,
            "version=1",
            f"nRows={comparison.kinematics.times_s.size}",
            f"nColumns={len(columns)}",
            "inDegrees=no",
        ]
        assert columns[0] == "time"
        assert not any("=" in line for line in header[5:])  # description lines only


def test_activations_and_reserves_read_back_under_mobl_arms_names(written, comparison):
    table = read_mot(written / "held_exo_StaticOptimization_activation.sto")
    assert table.names[:3] == ("DELT1", "DELT2", "DELT3")
    assert "FDSL" in table.names and "FDS5" not in table.names and "DELT1_l" in table.names
    reserves = [f"reserve_{c.removesuffix('_r')}" for c in ARM_JOINTS]
    assert list(table.names[-14:]) == reserves + [f"{r}_l" for r in reserves]
    np.testing.assert_allclose(table.times_s, comparison.kinematics.times_s, atol=1e-10)
    np.testing.assert_allclose(table.values[:, :100], comparison.exo.activations, atol=1e-10)
    np.testing.assert_allclose(
        table.values[:, 100:], comparison.exo.reserves_Nm.reshape(-1, 14), atol=1e-10
    )


def test_the_muscle_forces_balance_the_joint_torques_with_the_reserves(human, written, comparison):
    """MuJoCo's moment arms times the written forces, plus the reserves, give the
    inverse dynamics on each arm's seven coordinates (Free: nothing else acts)."""
    forces = read_mot(written / "held_free_StaticOptimization_force.sto")
    tension_N = forces.values[:, :100]
    reserves_Nm = forces.values[:, 100:].reshape(-1, 2, 7)
    kinematics = comparison.kinematics
    model = dynamics_model(human)
    data = mujoco.MjData(model)
    needed = inverse_dynamics(human, kinematics.qpos, kinematics.qvel, kinematics.qacc)
    independent = list(human.coupling.independent_dofs)
    moment = np.zeros((model.nu, model.nv))
    for frame in range(0, kinematics.times_s.size, 7):
        data.qpos[:] = kinematics.qpos[frame]
        mujoco.mj_fwdPosition(model, data)
        mujoco.mju_sparse2dense(
            moment,
            data.actuator_moment,
            data.moment_rownnz,
            data.moment_rowadr,
            data.moment_colind,
        )
        jacobian = human.coupling.jacobian(kinematics.qpos[frame])
        muscles = jacobian.T @ (moment.T @ -tension_N[frame])  # a pull is negative
        for i, side in enumerate(("r", "l")):
            dofs = [model.jnt_dofadr[model.joint(side_name(j, side)).id] for j in ARM_JOINTS]
            rows = [independent.index(d) for d in dofs]
            np.testing.assert_allclose(
                muscles[rows] + reserves_Nm[frame, i], needed[frame, rows], atol=1e-4
            )


def test_the_reaction_in_the_scapula_frame_keeps_the_glenoid_components(human, written, comparison):
    table = read_mot(written / "held_free_JointReaction_ReactionLoads.sto")
    assert table.names == (
        "shoulder2_on_humerus_in_scapula_fx",
        "shoulder2_on_humerus_in_scapula_fy",
        "shoulder2_on_humerus_in_scapula_fz",
        "shoulder2_l_on_humerus_l_in_scapula_l_fx",
        "shoulder2_l_on_humerus_l_in_scapula_l_fy",
        "shoulder2_l_on_humerus_l_in_scapula_l_fz",
    )
    in_scapula = table.values.reshape(-1, 2, 3)
    np.testing.assert_allclose(
        np.linalg.norm(in_scapula, axis=2), comparison.free.gh_magnitude_N, rtol=1e-9
    )
    model = human.model
    for i, side in enumerate(("r", "l")):
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, model.site(f"glenoid_{side}").quat)
        in_site = in_scapula[:, i] @ rotation.reshape(3, 3)
        sign = 1.0 if side == "r" else -1.0
        np.testing.assert_allclose(in_site[:, 1], comparison.free.gh_N[:, i, 0], atol=1e-7)
        np.testing.assert_allclose(sign * in_site[:, 0], comparison.free.gh_N[:, i, 1], atol=1e-7)
        np.testing.assert_allclose(in_site[:, 2], comparison.free.gh_N[:, i, 2], atol=1e-7)
    # pressed into the glenoid along the scapula's +z, as OpenSim's JointReaction has it on
    # MoBL-ARMS (validation/opensim/gh_force.csv: +350 N in the overhead case, Free)
    assert (in_scapula[:, 0, 2] > 0).all()


def test_the_coordinates_read_back_as_the_motion_analysed(human, written, comparison):
    angles = read_mot(written / "held_coordinates.mot")
    for name in MOBL_COORDINATES:
        assert name in angles.names
    assert "elv_angle_l" in angles.names and "elv_angle_r" not in angles.names
    model_angles, mismatches = check_dependent_coordinates(human, _with_model_names(angles, human))
    assert mismatches == ()  # the wrist couplings written as MoBL-ARMS's
    qpos = qpos_from_coordinates(
        human.model,
        human.coupling,
        model_angles.names,
        model_angles.values,
        default_qpos=human.default_qpos(),
    )
    np.testing.assert_allclose(
        coordinates_from_qpos(human.model, qpos),
        coordinates_from_qpos(human.model, comparison.kinematics.qpos),
        atol=1e-9,
    )


def test_a_failed_frame_is_written_nan_as_opensim_writes_it(human, comparison, tmp_path):
    free = comparison.free
    status = free.status.copy()
    status[3, 0] = SolveStatus.FAILED
    activations, reserves, gh = free.activations.copy(), free.reserves_Nm.copy(), free.gh_N.copy()
    activations[3, :50], reserves[3, 0], gh[3, 0] = np.nan, np.nan, np.nan
    failed = dataclasses.replace(
        free, status=status, activations=activations, reserves_Nm=reserves, gh_N=gh
    )
    write_opensim_results(human, dataclasses.replace(comparison, free=failed), tmp_path)
    force = tmp_path / "held_free_StaticOptimization_force.sto"
    row = force.read_text().splitlines()[len(_header(force)) + 1 + 3].split("\t")
    assert row[1] == "nan" and row[51] != "nan"
    table = read_mot(force)
    assert np.isnan(table.values[3, :50]).all() and np.isfinite(table.values[3, 50:100]).all()
    assert np.isnan(table.values[3, 100:107]).all()
    reaction = read_mot(tmp_path / "held_free_JointReaction_ReactionLoads.sto")
    assert np.isnan(reaction.values[3, :3]).all() and np.isfinite(reaction.values[3, 3:]).all()
    assert np.isfinite(reaction_in_scapula_N(human, comparison.free)).all()


def test_mobl_arms_names():
    assert [mobl_name(n) for n in ("FDS5", "FDP2", "EDC3", "EDM", "FDS5_l")] == [
        "FDSL",
        "FDPI",
        "EDCM",
        "EDM",
        "FDS5_l",
    ]
    assert [mobl_name(n) for n in ("shoulder_elv_r", "shoulder_elv_l", "pelvis_tilt")] == [
        "shoulder_elv",
        "shoulder_elv_l",
        "pelvis_tilt",
    ]


def test_cli_writes_them_with_opensim_only(tmp_path):
    truth = read_mot(TRUTH)
    mot = tmp_path / "short.mot"
    write_mot(mot, JointAngles(truth.names, truth.times_s[FRAMES], truth.values[FRAMES]))
    args = ["trial", str(mot), "--support-mode", "ideal", "--quiet", "--out"]
    assert main([*args, str(tmp_path / "out"), "--opensim"]) == 0
    for name in opensim_file_names("short"):
        assert (tmp_path / "out" / name).is_file(), name
    assert main([*args, str(tmp_path / "plain")]) == 0
    assert not list((tmp_path / "plain").glob("*.sto"))
