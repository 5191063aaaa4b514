"""The wrap guards against MuJoCo itself: where it places the sites, and where its path jumps."""

import mujoco
import numpy as np
import pytest

from exosim.model.muscle_paths import MusclePath, PathSite, PathWrap, load_muscle_paths
from exosim.model.path_fit import _locate, _vector_of, _wraps, _write, fitting_model
from exosim.model.reference import GridEvaluator, coupled_qpos
from exosim.model.wrap_guards import WrapGuards

POSES_DEG = np.array(
    [[30.0, 60.0, -30.0, 0.0], [90.0, 120.0, 0.0, 90.0], [120.0, 150.0, -60.0, 0.0]]
)


def _guards(path: MusclePath, poses_deg: np.ndarray):
    model = fitting_model([path])
    tendon = model.tendon(f"{path.muscle}_tendon").id
    wraps = _wraps(model, tendon)
    return model, wraps, WrapGuards(model, wraps, poses_deg)


@pytest.mark.parametrize("muscle", ["PECM1", "PECM3", "TMAJ", "DELT2"])
def test_clearance_is_each_sites_distance_from_its_object_where_mujoco_puts_them(muscle):
    """Moving sites (PECM1, PECM3, DELT2), spheres and cylinders, with every parameter
    moved after the guards were built (as the fit moves them): the distances equal
    those from MuJoCo's own site and geom positions at each pose."""
    path = load_muscle_paths()[muscle]
    model, wraps, guards = _guards(path, POSES_DEG)
    where = _locate(model, path)
    x = _vector_of(model, where)
    _write(model, where, x + np.random.default_rng(3).normal(0.0, 0.005, x.size))
    sided = wraps[:, 3] >= 0
    sites = np.concatenate([wraps[:, 1], wraps[:, 2], wraps[sided, 3]])  # before, after, side
    objects = np.concatenate([wraps[:, 0], wraps[:, 0], wraps[sided, 0]])
    data = mujoco.MjData(model)
    expected = []
    for qpos in coupled_qpos(model, POSES_DEG):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        row = []
        for site, geom in zip(sites, objects, strict=True):
            offset = data.site_xpos[site] - data.geom_xpos[geom]
            if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER:
                axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
                offset -= (offset @ axis) * axis
            row.append(np.linalg.norm(offset) - model.geom_size[geom, 0])
        expected.append(row)
    np.testing.assert_allclose(guards.distances_m(model)[0], expected, rtol=0, atol=1e-12)


def test_the_crossing_guard_covers_where_mujocos_path_jumps():
    """A humeral cylinder along the shaft with a side site, swept through axial rotation
    in 0.5° steps: MuJoCo's length jumps once (a length change its moment arm does not
    explain), where the insertion's direction turns opposite the side site's; the guard
    is positive on both sides of that step, and on few other poses."""
    path = MusclePath(
        "DELT2",
        (
            PathSite("scapula_r", (0.0, 0.0, 0.03)),
            PathWrap(
                kind="cylinder",
                body="humerus_r",
                pos_m=(0.0, -0.02, 0.0),
                quat=(np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0),  # its axis along the shaft
                radius_m=0.015,
                half_length_m=0.05,
                side_m=(0.045, -0.02, 0.0),
            ),
            PathSite("humerus_r", (0.0, -0.1, 0.025)),
        ),
    )
    step_deg = 0.5
    rotation = np.arange(-90.0, 120.0 + 1e-9, step_deg)
    poses = np.column_stack(
        [np.full_like(rotation, 30.0), np.full_like(rotation, 60.0), rotation, 0.0 * rotation]
    )
    model, _, guards = _guards(path, poses)
    tendon = model.tendon("DELT2_tendon").id
    paths = GridEvaluator(model, poses, ()).evaluate(np.array([tendon]))
    length, arm = paths.length_m[:, 0], paths.moment_arm_m[:, 0, 2]
    unexplained = np.abs(np.diff(length) + 0.5 * (arm[1:] + arm[:-1]) * np.deg2rad(step_deg))
    jumps = np.flatnonzero(unexplained > 0.5e-3)
    crossing = guards.distances_m(model)[1][:, 0]
    assert jumps.size == 1 and unexplained[jumps[0]] > 0.01  # a jump of centimetres
    assert crossing[jumps[0]] > 0 and crossing[jumps[0] + 1] > 0
    assert np.mean(crossing > 0) < 0.15
    assert guards.distances_m(model)[0].min() > 5e-3  # not a site inside its object


def test_a_path_without_wraps_has_nothing_to_guard():
    path = MusclePath(
        "DELT2",
        (PathSite("scapula_r", (0.0, 0.0, 0.03)), PathSite("humerus_r", (0.0, -0.1, 0.02))),
    )
    model, wraps, guards = _guards(path, POSES_DEG)
    clearance, crossing = guards.distances_m(model)
    assert wraps.shape == (0, 4)
    assert clearance.shape == crossing.shape == (len(POSES_DEG), 0)
