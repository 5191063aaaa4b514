"""Inverse dynamics against hand computations from masses and centres of mass."""

import mujoco
import numpy as np
import pytest

from exosim.dynamics.inverse import BodyWrench, dynamics_model, inverse_dynamics


def arm_pose(human, elevation_deg, plane_deg=90.0):
    model = human.model
    qpos = human.default_qpos()
    qpos[model.jnt_qposadr[model.joint("shoulder_elv_r").id]] = np.radians(elevation_deg)
    qpos[model.jnt_qposadr[model.joint("elv_angle_r").id]] = np.radians(plane_deg)
    return human.coupling.apply(qpos)


def potential_energy_J(model, data, qpos):
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    return -float(model.body_mass @ (data.xipos @ model.opt.gravity))


@pytest.mark.parametrize("elevation_deg", [10.0, 45.0, 90.0, 135.0])
def test_static_elevation_torque_is_the_slope_of_the_arm_weight(human, elevation_deg):
    # A static pose needs τ = dV/dq along the coupled path (the scapula and clavicle
    # follow the elevation), V = Σ m g z of every body: a hand computation from the
    # segment masses and centres of mass, independent of MuJoCo's recursive algorithm.
    model = dynamics_model(human)
    data = mujoco.MjData(model)
    qpos = arm_pose(human, elevation_deg)
    zero = np.zeros((1, model.nv))
    tau = inverse_dynamics(human, qpos[None], zero, zero, model=model)[0]
    column = list(human.coupling.independent_dofs).index(
        model.jnt_dofadr[model.joint("shoulder_elv_r").id]
    )
    step = 1e-5
    adr = model.jnt_qposadr[model.joint("shoulder_elv_r").id]
    plus, minus = qpos.copy(), qpos.copy()
    plus[adr] += step
    minus[adr] -= step
    slope = (
        potential_energy_J(model, data, human.coupling.apply(plus))
        - potential_energy_J(model, data, human.coupling.apply(minus))
    ) / (2 * step)
    assert tau[column] == pytest.approx(slope, abs=1e-6)


def test_a_wrench_on_the_arm_takes_its_share_off(human):
    model = dynamics_model(human)
    qpos = arm_pose(human, 90.0)[None]
    zero = np.zeros((1, model.nv))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    mujoco.mj_kinematics(model, data)
    elbow = data.xpos[model.body("ulna_r").id].copy()
    lift = BodyWrench(
        body="humerus_r",
        force_N=np.array([[0.0, 0.0, 20.0]]),
        torque_Nm=np.zeros((1, 3)),
        point_m=elbow[None],
    )
    free = inverse_dynamics(human, qpos, zero, zero, model=model)[0]
    helped = inverse_dynamics(human, qpos, zero, zero, wrenches=(lift,), model=model)[0]
    column = list(human.coupling.independent_dofs).index(
        model.jnt_dofadr[model.joint("shoulder_elv_r").id]
    )
    # Virtual work: the force's share is F · dp/dq of the point it acts on, the
    # point fixed in the humerus, moved along the coupled elevation.
    local = data.xmat[model.body("humerus_r").id].reshape(3, 3).T @ (
        elbow - data.xpos[model.body("humerus_r").id]
    )
    adr = model.jnt_qposadr[model.joint("shoulder_elv_r").id]

    def elbow_at(delta):
        q = qpos[0].copy()
        q[adr] += delta
        data.qpos[:] = human.coupling.apply(q)
        mujoco.mj_kinematics(model, data)
        body = model.body("humerus_r").id
        return data.xpos[body] + data.xmat[body].reshape(3, 3) @ local

    step = 1e-6
    dp_dq = (elbow_at(step) - elbow_at(-step)) / (2 * step)
    assert free[column] - helped[column] == pytest.approx(20.0 * dp_dq[2], rel=1e-6)
