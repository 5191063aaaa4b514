"""Inverse dynamics: the generalized forces a motion needs, on the independent coordinates.

`mj_inverse` on a copy of the human model made for it (`dynamics_model`):
- the scapulohumeral couplings are switched off as constraints; the motion already
  satisfies them (inverse kinematics solved in independent coordinates), and the
  forces project onto the independent coordinates with the coupling Jacobian,
  ``τ_independent = Gᵀ τ`` (virtual work: the coupling does no work along G), as
  OpenSim's inverse dynamics does with CoordinateCouplerConstraints;
- myo-sim's joint damping (up to 1.05 N·m·s/rad) and armature (0.01 kg·m²) are set to
  zero: they steady its forward simulations and are not body properties (OpenSim's
  inverse dynamics has neither);
- gravity is MuJoCo's, −9.81 m/s² along z.

Loads the device puts on the body (wrenches on bodies, world frame) enter as
``τ_needed = τ_inverse − Jᵀ w``: what the muscles must supply is what the motion
needs less what the device gives.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model import HumanModel
from exosim.model.myoarm import PHANTOM_MARK, PHANTOM_RADIUS_M

__all__ = [
    "BodyWrench",
    "device_generalized_forces",
    "dynamics_model",
    "inverse_dynamics",
    "wrench_generalized_force",
]


@dataclass(frozen=True)
class BodyWrench:
    """A wrench on one body over a trial, world frame, acting at a point of the body.

    Attributes:
        body: the body's name.
        force_N: (n_frames, 3) force.
        torque_Nm: (n_frames, 3) torque about `point_m`.
        point_m: (n_frames, 3) where the force acts.
    """

    body: str
    force_N: np.ndarray
    torque_Nm: np.ndarray
    point_m: np.ndarray


# MoBL-ARMS's phantom bodies (the girdle's and humerus' intermediate frames) carry
# 1e-4 kg and 1 kg·m² about each axis (its model file; MyoArm keeps them, scaled), a
# numerical device for forward simulation: in inverse dynamics they would add
# 1 N·m per rad/s² of shoulder acceleration, about 70 times the humerus' largest
# principal inertia.
# They get the inertia of their own mass at PHANTOM_RADIUS_M (1 cm) instead.


_MODELS_KEPT = 2  # chosen: a copy holds the model's meshes (about 76 MB)
_models: dict[int, tuple[HumanModel, mujoco.MjModel]] = {}  # id(human) → it, its copy


def dynamics_model(human: HumanModel) -> mujoco.MjModel:
    """A copy of the human model for inverse dynamics (couplings off, no damping, phantom
    bodies without their numerical inertia), made once per human model and process
    (copying costs 50–100 ms) and shared: read it, do not change it. A process forked
    after the first call inherits it."""
    kept = _models.pop(id(human), None)
    if kept is None or kept[0] is not human:
        kept = (human, _inverse_copy(human.model))
    _models[id(human)] = kept  # the last used last
    while len(_models) > _MODELS_KEPT:
        del _models[next(iter(_models))]
    return kept[1]


def _inverse_copy(source: mujoco.MjModel) -> mujoco.MjModel:
    model = copy.copy(source)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EQUALITY
    model.dof_damping[:] = 0.0
    model.dof_armature[:] = 0.0
    for body in range(model.nbody):
        if PHANTOM_MARK in model.body(body).name:
            model.body_inertia[body] = model.body_mass[body] * PHANTOM_RADIUS_M**2
    return model


def wrench_generalized_force(
    model: mujoco.MjModel, data: mujoco.MjData, wrench: BodyWrench, frame: int
) -> np.ndarray:
    """(nv,) generalized force of one frame of `wrench`, at data's (current) pose."""
    out = np.zeros(model.nv)
    body = model.body(wrench.body).id
    mujoco.mj_applyFT(
        model,
        data,
        wrench.force_N[frame],
        wrench.torque_Nm[frame],
        wrench.point_m[frame],
        body,
        out,
    )
    return out


def inverse_dynamics(
    human: HumanModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    *,
    wrenches: tuple[BodyWrench, ...] = (),
    model: mujoco.MjModel | None = None,
) -> np.ndarray:
    """(n_frames, n_independent) generalized forces the body must supply [N·m, N].

    Args:
        human: the human model.
        qpos, qvel, qacc: (n_frames, nq), (n_frames, nv), (n_frames, nv) the motion.
        wrenches: loads from outside (the device) on bodies of the model.
        model: a `dynamics_model(human)` to reuse.

    Raises:
        ModelError: a wrench names a body the model does not have.
    """
    model = model or dynamics_model(human)
    data = mujoco.MjData(model)
    coupling = human.coupling
    out = np.empty((qpos.shape[0], coupling.independent_dofs.size))
    for frame in range(qpos.shape[0]):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[frame], qvel[frame], qacc[frame]
        mujoco.mj_inverse(model, data)
        out[frame] = coupling.jacobian(qpos[frame]).T @ data.qfrc_inverse
    if wrenches:
        out -= device_generalized_forces(human, qpos, wrenches, model=model)
    return out


def device_generalized_forces(
    human: HumanModel,
    qpos: np.ndarray,
    wrenches: tuple[BodyWrench, ...],
    *,
    model: mujoco.MjModel | None = None,
) -> np.ndarray:
    """(n_frames, n_independent) generalized forces of `wrenches` at poses (n_frames, nq).

    Raises:
        ModelError: a wrench names a body the model does not have.
    """
    model = model or dynamics_model(human)
    for wrench in wrenches:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, wrench.body) < 0:
            raise ModelError(f"The device loads body {wrench.body!r}, which the model lacks.")
    data = mujoco.MjData(model)
    out = np.empty((qpos.shape[0], human.coupling.independent_dofs.size))
    for frame in range(qpos.shape[0]):
        data.qpos[:] = qpos[frame]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        total = sum(wrench_generalized_force(model, data, w, frame) for w in wrenches)
        out[frame] = human.coupling.jacobian(qpos[frame]).T @ total
    return out
