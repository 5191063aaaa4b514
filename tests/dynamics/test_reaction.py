"""The glenohumeral reaction: MuJoCo's cfrc_int against hand computations."""

import mujoco
import numpy as np
import pytest

from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.inverse import BodyWrench, dynamics_model
from exosim.dynamics.reaction import (
    GLENOID_HALF_ANGLES_RAD,
    PathGeometry,
    path_pull_directions,
    reaction_in_glenoid,
    stability_facets,
    subtree_mask,
)

ONE_MUSCLE = """
<mujoco>
  <worldbody>
    <body name="scapula">
      <site name="origin" pos="0.1 0 0.05"/>
      <body name="humerus">
        <joint name="shoulder" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="2"/>
        <site name="insertion" pos="0.15 0 0"/>
      </body>
    </body>
  </worldbody>
  <tendon><spatial name="muscle"><site site="origin"/><site site="insertion"/></spatial></tendon>
  <actuator><motor name="muscle" tendon="muscle"/></actuator>
</mujoco>
"""


def test_cfrc_int_is_bone_on_bone_for_a_spatial_tendon():
    model = mujoco.MjModel.from_xml_string(ONE_MUSCLE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # The tension that holds the horizontal arm: its moment balances gravity's.
    data.ctrl[0] = data.qfrc_bias[0] / data.ten_J[0]
    mujoco.mj_forward(model, data)
    assert abs(data.qacc[0]) < 1e-9
    mujoco.mj_rnePostConstraint(model, data)
    tension = -data.ctrl[0]
    origin, insertion = data.site_xpos[0], data.site_xpos[1]
    pull = tension * (origin - insertion) / np.linalg.norm(origin - insertion)
    weight = np.array([0.0, 0.0, -9.81 * 2.0])
    by_hand = -(pull + weight)  # the joint carries what the muscle and gravity leave
    np.testing.assert_allclose(data.cfrc_int[model.body("humerus").id][3:], by_hand, atol=1e-9)
    assert np.linalg.norm(by_hand) > 10.0  # the muscle presses the head into the joint


def test_the_reaction_is_affine_in_the_muscle_forces_on_the_real_model(human):
    model = dynamics_model(human)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    qpos = human.default_qpos()
    for joint, value in {"shoulder_elv_r": 1.2, "elv_angle_r": 1.0, "elbow_flexion_r": 1.0}.items():
        qpos[model.jnt_qposadr[model.joint(joint).id]] = value
    data.qpos[:] = human.coupling.apply(qpos)
    data.qvel[:] = rng.normal(0.0, 0.5, model.nv)
    data.act[:] = rng.uniform(0.0, 0.5, model.na)
    mujoco.mj_forward(model, data)
    data.qacc[:] = rng.normal(0.0, 2.0, model.nv)
    mujoco.mj_rnePostConstraint(model, data)
    root = model.body("scapphant_r").id
    with_muscles = data.cfrc_int[root][3:].copy()
    tension = -data.actuator_force.copy()
    pull = path_pull_directions(PathGeometry(model), data, subtree_mask(model, root))
    data.actuator_force[:] = 0.0
    mujoco.mj_rnePostConstraint(model, data)
    without = data.cfrc_int[root][3:].copy()
    assert np.linalg.norm(tension @ pull) > 100.0
    np.testing.assert_allclose(without - tension @ pull, with_muscles, atol=1e-6)


def test_stability_polygon_lies_inside_the_rim_ellipse():
    facets = stability_facets()
    tan_is, tan_ap = np.tan(GLENOID_HALF_ANGLES_RAD)
    assert np.degrees(GLENOID_HALF_ANGLES_RAD) == pytest.approx([33.0, 25.8], abs=0.05)
    # A force along the rim ellipse's boundary (unit compression) violates or touches a
    # facet; one at 98 % of the rim's inscribed polygon radius does not.
    for phi in np.linspace(0, 2 * np.pi, 73):
        on_rim = np.array([np.cos(phi) * tan_is, np.sin(phi) * tan_ap, 1.0])
        assert (facets @ on_rim).max() >= -1e-12
        assert (facets @ np.array([0.0, 0.0, 1.0])).max() < 0
        inside = np.array(
            [0.98 * np.cos(np.pi / 16) * on_rim[0], 0.98 * np.cos(np.pi / 16) * on_rim[1], 1.0]
        )
        assert (facets @ inside).max() < 0


def test_a_device_wrench_on_the_humerus_enters_the_reaction(human):
    model = dynamics_model(human)
    qpos = human.default_qpos()
    qpos[model.jnt_qposadr[model.joint("shoulder_elv_r").id]] = 1.4
    qpos = human.coupling.apply(qpos)
    state = (qpos, np.zeros(model.nv), np.zeros(model.nv))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    elbow = data.xpos[model.body("ulna_r").id].copy()
    push = np.array([0.0, 0.0, 30.0])
    lift = BodyWrench("humerus_r", push[None], np.zeros((1, 3)), elbow[None])
    needed = np.zeros(human.coupling.independent_dofs.size)
    plain = FrameBuilder(human, model).arm_frames(state, needed, 0)[0]
    lifted = FrameBuilder(human, model, (lift,)).arm_frames(state, needed, 0)[0]
    # The glenoid carries the arm's weight less what the cuff lifts: the reaction
    # changes by minus the applied force, whatever the (identical) muscles do.
    to_glenoid = lifted.gh_base_N - plain.gh_base_N
    np.testing.assert_allclose(to_glenoid, reaction_in_glenoid(model, data, "r", -push), atol=1e-6)
    np.testing.assert_array_equal(lifted.gh_per_activation_N, plain.gh_per_activation_N)


SHOULDER_MUSCLES = (  # the muscles of MoBL-ARMS that cross the glenohumeral joint
    "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 "
    "CORB TRIlong BIClong BICshort"
).split()


def test_the_paths_that_may_pull_on_the_humeri_are_the_shoulder_muscles(human):
    # The batched pulls leave out the muscles whose paths never leave a humerus subtree:
    # those must be every muscle but the ones crossing the glenohumeral joints.
    model = dynamics_model(human)
    insides = [arm.inside for arm in FrameBuilder(human, model).arms]
    crossing = {model.actuator(int(i)).name for i in PathGeometry(model).crossing(insides)}
    assert crossing == {f"{m}{suffix}" for m in SHOULDER_MUSCLES for suffix in ("", "_l")}
