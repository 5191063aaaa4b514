"""The bones-only copy of the human model: the full model's marker kinematics exactly."""

import copy
import dataclasses

import mujoco
import numpy as np

from exosim.mocap.marker_kinematics import MarkerKinematics


def marker_sites(model):
    return np.array([s for s in range(model.nsite) if model.site(s).name.startswith("marker_")])


def random_poses(human, rng, n):
    qpos = np.tile(human.default_qpos(), (n, 1))
    qpos[:, :3] += rng.normal(0.0, 0.3, (n, 3))
    qpos[:, 7:] += rng.normal(0.0, 0.4, (n, human.model.nq - 7))
    return human.coupling.apply(qpos)


def test_the_skeleton_places_markers_and_motion_axes_as_the_full_model_bit_for_bit(human):
    sites = marker_sites(human.model)[::-1]  # any order
    kinematics = MarkerKinematics(human, sites)
    full = mujoco.MjData(human.model)
    for qpos in random_poses(human, np.random.default_rng(4), 5):
        full.qpos[:] = qpos
        mujoco.mj_kinematics(human.model, full)
        mujoco.mj_comPos(human.model, full)
        np.testing.assert_array_equal(kinematics.positions(qpos), full.site_xpos[sites])
        mujoco.mj_comPos(kinematics.model, kinematics.data)
        np.testing.assert_array_equal(kinematics.data.cdof, full.cdof)
        np.testing.assert_array_equal(kinematics.data.subtree_com, full.subtree_com)


def test_the_jacobian_is_mj_jac_site_through_the_coupling(human):
    sites = marker_sites(human.model)
    kinematics = MarkerKinematics(human, sites)
    full = mujoco.MjData(human.model)
    jacp = np.empty((3, human.model.nv))
    for qpos in random_poses(human, np.random.default_rng(9), 3):
        kinematics.positions(qpos)
        ours = kinematics.jacobian_here(human.coupling.dof_slopes(qpos))
        full.qpos[:] = qpos
        mujoco.mj_kinematics(human.model, full)
        mujoco.mj_comPos(human.model, full)
        coupling = human.coupling.jacobian(qpos)
        for row, site in enumerate(sites):
            mujoco.mj_jacSite(human.model, full, jacp, None, site)
            np.testing.assert_allclose(ours[row], jacp @ coupling, atol=1e-12)


def test_moved_marker_sites_are_taken_up_by_sync_sites(human):
    model = copy.copy(human.model)
    moved = dataclasses.replace(human, model=model)
    sites = marker_sites(model)
    kinematics = MarkerKinematics(moved, sites)
    model.site_pos[sites] += 0.01
    kinematics.sync_sites()
    full = mujoco.MjData(model)
    full.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, full)
    np.testing.assert_array_equal(kinematics.positions(human.default_qpos()), full.site_xpos[sites])
