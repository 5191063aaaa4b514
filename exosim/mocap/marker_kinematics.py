"""Marker positions and their Jacobian on a bones-only copy of the human model.

Inverse kinematics needs, per iteration, the marker sites' world positions and their
derivatives with respect to the independent coordinates. On the full model,
`mj_kinematics` also places 1,700 muscle-path sites and 400 geoms it does not need
(about 60 µs of 75 µs); `skeleton_model` copies only the bodies (frames, masses and
inertias), the joints and the marker sites, in the same order, so qpos, dof and body
indices are the full model's and the marker positions, ``cdof`` and ``subtree_com`` are
bit for bit the full model's.

The Jacobian of a point p on a body is ``lin + ang × (p − c_root)`` summed over the
body's ancestor dofs (``cdof = (ang, lin)`` after `mj_comPos`), as `mj_jacSite`
computes it. The marker sets put several markers on each body, so the six-row motion
Jacobian of each marker-carrying body is formed once, already in the independent
coordinates: each dof follows one independent coordinate at a rate (the coupling's
slope, `CoupledCoordinates.dof_slopes`), so the bodies' motion Jacobians are one
product of a constant 0/1 matrix (body and coordinate × ancestor dof) with the
slope-scaled ``cdof``. Each marker's 3-row Jacobian is then the product of its lever
arm ``[[p − c]×ᵀ, I]`` with its body's.
"""

from __future__ import annotations

import mujoco
import numpy as np

from exosim.model.human import HumanModel

__all__ = ["MarkerKinematics", "ancestor_dofs", "skeleton_model"]

# ang × offset as a (3, 3) matrix of the offset acting on ang, flattened into the
# (3, 6) lever arm's first three columns: entries, offset component, sign.
_CROSS_ENTRIES = np.array([1, 2, 6, 8, 12, 13])
_CROSS_COMPONENTS = np.array([2, 1, 2, 0, 1, 0])
_CROSS_SIGNS = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


def skeleton_model(model: mujoco.MjModel, sites: np.ndarray) -> mujoco.MjModel:
    """A copy of `model` with its bodies and joints, and only the sites `sites`.

    Bodies, joints and sites keep their names, bodies and joints their ids (and so
    qpos and dof addresses). No geoms, tendons, actuators or equalities.
    """
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    bodies = [spec.worldbody]
    for body in range(1, model.nbody):
        added = bodies[model.body_parentid[body]].add_body(
            name=model.body(body).name,
            pos=model.body_pos[body],
            quat=model.body_quat[body],
            mass=model.body_mass[body],
            inertia=model.body_inertia[body],
            ipos=model.body_ipos[body],
            iquat=model.body_iquat[body],
            explicitinertial=True,
        )
        bodies.append(added)
        first = model.body_jntadr[body]
        for joint in range(first, first + model.body_jntnum[body]):
            kind = mujoco.mjtJoint(model.jnt_type[joint])
            sliding = kind in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
            added.add_joint(
                name=model.joint(joint).name,
                type=kind,
                axis=model.jnt_axis[joint],
                pos=model.jnt_pos[joint],
                ref=model.qpos0[model.jnt_qposadr[joint]] if sliding else 0.0,
            )
    for site in sites:
        bodies[model.site_bodyid[site]].add_site(
            name=model.site(site).name, pos=model.site_pos[site], quat=model.site_quat[site]
        )
    return spec.compile()


def ancestor_dofs(model: mujoco.MjModel, body: int) -> np.ndarray:
    """(nv,) True for the dofs that move `body`."""
    mask = np.zeros(model.nv, bool)
    while body > 0:
        adr, num = model.body_dofadr[body], model.body_dofnum[body]
        mask[adr : adr + num] = True
        body = model.body_parentid[body]
    return mask


class MarkerKinematics:
    """Positions and Jacobians of a human model's marker sites, on its skeleton.

    Args:
        human: the model; its marker sites' positions are read again by `sync_sites`.
        sites: (k,) the marker site ids in `human.model`.
    """

    def __init__(self, human: HumanModel, sites: np.ndarray) -> None:
        source = human.model
        self.source = source
        self.sites = np.asarray(sites, int)
        self.model = skeleton_model(source, self.sites)
        self.data = mujoco.MjData(self.model)
        self._copies = np.array([self.model.site(source.site(s).name).id for s in self.sites])
        bodies = source.site_bodyid[self.sites]
        self._roots = source.body_rootid[bodies]
        carriers, self._carrier_of = np.unique(bodies, return_inverse=True)
        self._n_independent = human.coupling.independent_dofs.size
        columns = human.coupling.dof_columns
        gather = np.zeros((carriers.size, self._n_independent, source.nv))
        for row, body in enumerate(carriers):
            dofs = np.flatnonzero(ancestor_dofs(source, body))
            gather[row, columns[dofs], dofs] = 1.0
        self._gather = gather.reshape(-1, source.nv)  # (carriers · n_independent, nv)
        self._lever = np.zeros((self.sites.size, 3, 6))
        self._lever[:, :, 3:] = np.eye(3)

    def sync_sites(self) -> None:
        """Take the marker sites' positions from the full model again (after registration)."""
        self.model.site_pos[self._copies] = self.source.site_pos[self.sites]

    def positions(self, qpos: np.ndarray) -> np.ndarray:
        """(k, 3) world positions of the markers at `qpos` [m]; leaves the skeleton's
        kinematics at `qpos` for `jacobian_here`."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._copies]

    def jacobian_here(self, dof_slopes: np.ndarray) -> np.ndarray:
        """(k, 3, n_independent) d(marker position)/d(independent coordinates) at the
        pose of the last `positions` call, given `CoupledCoordinates.dof_slopes` (nv,)
        at that pose."""
        data = self.data
        mujoco.mj_comPos(self.model, data)
        offset = data.site_xpos[self._copies] - data.subtree_com[self._roots]  # (k, 3)
        lever = self._lever.reshape(-1, 18)
        lever[:, _CROSS_ENTRIES] = offset[:, _CROSS_COMPONENTS] * _CROSS_SIGNS
        motion = self._gather @ (data.cdof * dof_slopes[:, None])
        motion = motion.reshape(-1, self._n_independent, 6)  # (carriers, n, 6)
        return self._lever @ motion.transpose(0, 2, 1)[self._carrier_of]
