"""The arm's inertia against MoBL-ARMS: the segment table and OpenSim's gravity torques."""

import csv
import dataclasses

import mujoco
import numpy as np
import pytest

from exosim.model import load_human
from exosim.model.human import _is_descendant
from exosim.model.mobl_inertia import (
    MOBL_GRAVITY_M_S2,
    gravity_torques_Nm,
    load_mobl_segments,
    mobl_size_options,
    thorax_gravity_m_s2,
    with_mobl_inertia,
)
from exosim.model.muscle_paths import MOVING_BODY_MASS_KG, PATH_ELEMENT_MARK
from exosim.model.myoarm import load_base_spec, quiet_mujoco
from exosim.model.report import hand_com_from_wrist_mm, mobl_mass_rows
from tests.model.mobl_reference import REFERENCE_DIR, needs_reference

COORDINATES = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion", "pro_sup")
RELATIVE_TOLERANCE = 0.03
# Below 0.33 N·m the 3 % bound is tighter than this floor. 0.01 N·m is 0.1 % of the
# table's largest torque (12.2 N·m), and the arm's weight (3.9 kg) at a 0.26 mm lever:
# myo-sim writes MoBL-ARMS's joint locations to 0.1 mm (the scapula's 135.5 mm against
# 135.535 mm), so agreement on near-zero torques can go no further.
ABSOLUTE_FLOOR_NM = 0.01


@pytest.fixture(scope="module")
def mobl_human():
    return load_human(mobl_size_options())


@pytest.fixture(scope="module")
def mobl_model(mobl_human):
    return with_mobl_inertia(mobl_human.model)


def _read_csv(name: str) -> list[dict]:
    with open(REFERENCE_DIR / name, newline="") as f:
        return list(csv.DictReader(f))


def _pose(human, row: dict) -> np.ndarray:
    model = human.model
    qpos = model.qpos0.copy()
    for c in COORDINATES[:4]:
        qpos[model.jnt_qposadr[model.joint(f"{c}_r").id]] = np.deg2rad(float(row[f"{c}_deg"]))
    return human.coupling.apply(qpos)


def _columns(human) -> list[int]:
    model = human.model
    dofs = [model.jnt_dofadr[model.joint(f"{c}_r").id] for c in COORDINATES]
    return [int(np.flatnonzero(human.coupling.independent_dofs == d)[0]) for d in dofs]


def test_model_at_mobl_size_is_unscaled(mobl_human):
    model = mobl_human.model
    factors = [model.numeric(i).data[0] for i in range(model.nnumeric)]
    assert factors and all(f == 1.0 for f in factors)
    with quiet_mujoco():
        shipped = load_base_spec().compile()
    for body in ("clavphant_r", "ulna_r", "radius_r", "lunate_r", "capitate_r"):
        np.testing.assert_array_equal(model.body(body).pos, shipped.body(body).pos)


def test_myoarm_keeps_opensim_body_frames():
    """MyoArm's centres of mass are MoBL-ARMS's numbers in each body frame."""
    with quiet_mujoco():
        shipped = load_base_spec().compile()
    for segment in load_mobl_segments():
        if segment.mass_kg > 0.1 and segment.name != "hand":
            np.testing.assert_allclose(shipped.body(segment.body).ipos, segment.com_m, atol=1e-5)


def test_mobl_inertia_on_both_arms(mobl_model):
    right = {s.body: s for s in load_mobl_segments()}
    humerus = right["humerus_r"]
    assert mobl_model.body("humerus_l").mass[0] == humerus.mass_kg
    np.testing.assert_allclose(mobl_model.body("humerus_l").ipos, humerus.com_m * [1, 1, -1])
    hand = [mobl_model.body(b).mass[0] for b in ("scaphoid_l", "distph3_r", "firstmc_r")]
    assert hand == [0.0, 0.0, 0.0]
    arm_r = sum(mobl_model.body(s.body).mass[0] for s in right.values())
    clavicle = mobl_model.body("clavicle_r").id
    moving_sites = [  # the fitted paths' moving-site bodies on the arm, about 1 mg each
        mobl_model.body_mass[b]
        for b in range(mobl_model.nbody)
        if PATH_ELEMENT_MARK in mobl_model.body(b).name and _is_descendant(mobl_model, b, clavicle)
    ]
    assert moving_sites and max(moving_sites) < 2 * MOVING_BODY_MASS_KG
    expected = arm_r + sum(moving_sites)  # nothing else on the arm has mass
    assert mobl_model.body_subtreemass[clavicle] == pytest.approx(expected, rel=1e-12)


def test_gravity_torques_are_the_potential_gradient(mobl_human, mobl_model):
    """+dV/dq by central differences, girdle following, with the thorax reclined 10°."""
    model, human = mobl_model, mobl_human
    tilt = np.deg2rad(10.0)
    qpos = model.qpos0.copy()
    for c, value in zip(COORDINATES, (0.7, 1.1, -0.4, 0.9, 0.3), strict=True):
        qpos[model.jnt_qposadr[model.joint(f"{c}_r").id]] = value
    qpos = human.coupling.apply(qpos)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    gravity = thorax_gravity_m_s2(model, data, thorax_tilt_rad=tilt)

    def potential_J(q: np.ndarray) -> float:
        data.qpos[:] = human.coupling.apply(q)
        mujoco.mj_kinematics(model, data)
        return float(-(model.body_mass[:, None] * data.xipos * gravity).sum())

    tau = gravity_torques_Nm(human, qpos, thorax_tilt_rad=tilt, model=model)[0]
    h = 1e-6
    for c, column in zip(COORDINATES, _columns(human), strict=True):
        adr = model.jnt_qposadr[model.joint(f"{c}_r").id]
        up, down = qpos.copy(), qpos.copy()
        up[adr] += h
        down[adr] -= h
        assert tau[column] == pytest.approx(
            (potential_J(up) - potential_J(down)) / (2 * h), abs=1e-6
        ), c


@needs_reference
def test_segment_table_is_the_reference(mobl_human):
    rows = {r["body"]: r for r in _read_csv("segments.csv")}
    segments = load_mobl_segments()
    assert {s.name for s in segments} == set(rows) - {"thorax"}
    for s in segments:
        row = rows[s.name]
        assert s.mass_kg == float(row["mass_kg"])
        np.testing.assert_array_equal(s.com_m, [float(row[f"com_{a}_m"]) for a in "xyz"])
        inertia = [float(row[f"I{k}_kgm2"]) for k in ("xx", "yy", "zz", "xy", "xz", "yz")]
        np.testing.assert_array_equal(
            s.inertia_kgm2[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]], inertia
        )
    assert MOBL_GRAVITY_M_S2 == 9.80665


@needs_reference
def test_gravity_torques_match_opensim(mobl_human, mobl_model):
    """Every row of OpenSim's static_torques.csv, thorax at r_z 10° and 0°, within 3 %."""
    rows = _read_csv("static_torques.csv")
    columns = _columns(mobl_human)
    failures = []
    for row in rows:
        tau = gravity_torques_Nm(
            mobl_human,
            _pose(mobl_human, row),
            thorax_tilt_rad=np.deg2rad(float(row["thorax_r_z_deg"])),
            model=mobl_model,
        )[0, columns]
        expected = np.array([float(row[f"tau_{c}_Nm"]) for c in COORDINATES])
        allowed = np.maximum(RELATIVE_TOLERANCE * np.abs(expected), ABSOLUTE_FLOOR_NM)
        if np.any(np.abs(tau - expected) > allowed):
            failures.append((row, tau.round(4).tolist()))
    assert len(rows) == 72
    assert not failures


def test_report_sets_mobl_masses_beside_the_model(mobl_human, mobl_model):
    """On a model carrying MoBL-ARMS's inertia, both columns agree, hand included."""
    weighed = dataclasses.replace(mobl_human, model=mobl_model)
    rows = mobl_mass_rows(weighed)
    assert [r.segment for r in rows] == ["clavicle", "scapula", "humerus", "ulna", "radius", "hand"]
    assert all(r.model_kg == r.mobl_arms_kg for r in rows)
    assert rows[-1].mobl_arms_kg == pytest.approx(0.5819 + 0.0001, abs=5e-4)
    com = hand_com_from_wrist_mm(weighed)
    assert com["model"] == com["mobl_arms"] == pytest.approx(57.6, abs=0.1)


def test_report_of_the_default_subject_uses_de_leva(human):
    rows = {r.segment: r for r in mobl_mass_rows(human)}
    assert rows["humerus"].model_kg == pytest.approx(0.0271 * 75.0, abs=1e-3)  # de Leva male
    assert rows["hand"].model_kg == pytest.approx(0.0061 * 75.0, abs=1e-3)
    assert rows["humerus"].mobl_arms_kg == 1.998
