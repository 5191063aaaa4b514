"""Coupled coordinates: the scapulohumeral rhythm as a map from independent joints.

MyoArm ties the clavicle and scapula joints to the humeral elevation (and one
helper joint to the plane of elevation) with MuJoCo joint equalities
``q_dependent = c0 + c1 q + c2 q² + c3 q³ + c4 q⁴`` of a driver joint q, as
MoBL-ARMS does with OpenSim's CoordinateCouplerConstraint. Inverse kinematics
and inverse dynamics work on the independent coordinates only and expand them
with this map; generalized forces project back with its Jacobian transpose.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.errors import ModelError


@dataclass(frozen=True)
class CoupledCoordinates:
    """The joint couplings of a compiled model.

    Attributes:
        dependent_joints: names of the coupled (dependent) joints.
        driver_joints: for each dependent joint, the joint it follows.
        coefficients: (n_dependent, 5) polynomial coefficients c0..c4 [rad, -, 1/rad, ...].
        independent_dofs: (n_independent,) indices into qvel of every degree of
            freedom that is not dependent (free-joint dofs included).
        nv: number of degrees of freedom of the model.
        independent_qpos: indices into qpos of every entry that no coupling sets (the
            free joint's seven included).
    """

    dependent_joints: tuple[str, ...]
    driver_joints: tuple[str, ...]
    coefficients: np.ndarray
    independent_dofs: np.ndarray
    nv: int
    _dependent_qpos: np.ndarray
    _driver_qpos: np.ndarray
    _dependent_dof: np.ndarray
    _driver_column: np.ndarray
    independent_qpos: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "CoupledCoordinates":
        """Read every active joint-to-joint polynomial equality of `model`."""
        dependent, driver, coefs = [], [], []
        for eq in range(model.neq):
            if model.eq_type[eq] != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[eq]:
                continue
            if model.eq_obj2id[eq] < 0:
                continue  # a joint locked to a constant is not a coupling
            dependent.append(int(model.eq_obj1id[eq]))
            driver.append(int(model.eq_obj2id[eq]))
            coefs.append(np.array(model.eq_data[eq][:5], dtype=float))
        for jnt in dependent + driver:
            if model.jnt_type[jnt] not in (
                int(mujoco.mjtJoint.mjJNT_HINGE),
                int(mujoco.mjtJoint.mjJNT_SLIDE),
            ):
                raise ModelError(
                    f"Coupled joint {model.joint(jnt).name!r} is not a hinge or slide."
                )
        chained = sorted(set(dependent) & set(driver))
        if chained:
            names = ", ".join(model.joint(j).name for j in chained)
            raise ModelError(f"Joints {names} are both coupled and drive a coupling; unsupported.")
        dependent_dof = np.array([model.jnt_dofadr[j] for j in dependent], dtype=int)
        independent = np.setdiff1d(np.arange(model.nv), dependent_dof)
        driver_dof = np.array([model.jnt_dofadr[j] for j in driver], dtype=int)
        dependent_qpos = np.array([model.jnt_qposadr[j] for j in dependent], dtype=int)
        return cls(
            dependent_joints=tuple(model.joint(j).name for j in dependent),
            driver_joints=tuple(model.joint(j).name for j in driver),
            coefficients=np.array(coefs).reshape(-1, 5),
            independent_dofs=independent,
            nv=model.nv,
            _dependent_qpos=dependent_qpos,
            _driver_qpos=np.array([model.jnt_qposadr[j] for j in driver], dtype=int),
            _dependent_dof=dependent_dof,
            _driver_column=np.searchsorted(independent, driver_dof),
            independent_qpos=np.setdiff1d(np.arange(model.nq), dependent_qpos),
        )

    def apply(self, qpos: np.ndarray) -> np.ndarray:
        """`qpos` (..., nq) with every dependent joint set from its driver [rad]."""
        out = np.array(qpos, dtype=float, copy=True)
        self._set_dependent(out)
        return out

    def _set_dependent(self, qpos: np.ndarray) -> None:
        """Every dependent joint of `qpos` (..., nq) set from its driver, in place."""
        x = qpos[..., self._driver_qpos]
        c = self.coefficients
        qpos[..., self._dependent_qpos] = c[:, 0] + x * (
            c[:, 1] + x * (c[:, 2] + x * (c[:, 3] + x * c[:, 4]))
        )

    def expand(self, independent: np.ndarray) -> np.ndarray:
        """(..., nq) the positions whose `independent_qpos` entries are `independent`
        (..., n), every dependent joint set from its driver: for positions that satisfy
        the couplings, ``expand(qpos[..., independent_qpos])`` is `qpos` bit for bit."""
        independent = np.asarray(independent, dtype=float)
        qpos = np.empty((*independent.shape[:-1], self._nq))
        qpos[..., self.independent_qpos] = independent
        self._set_dependent(qpos)
        return qpos

    @property
    def _nq(self) -> int:
        return self.independent_qpos.size + self._dependent_qpos.size

    @property
    def dof_columns(self) -> np.ndarray:
        """(nv,) the independent coordinate (column of `jacobian`) each dof follows."""
        columns = np.empty(self.nv, dtype=int)
        columns[self.independent_dofs] = np.arange(self.independent_dofs.size)
        columns[self._dependent_dof] = self._driver_column
        return columns

    def dof_slopes(self, qpos: np.ndarray) -> np.ndarray:
        """(..., nv) each dof's rate per unit rate of the coordinate it follows, at `qpos`
        (..., nq): 1 for an independent dof, its polynomial's derivative for a dependent
        one; ``jacobian(qpos)[..., d, dof_columns[d]]``, the only nonzero of row d."""
        x = np.asarray(qpos, dtype=float)[..., self._driver_qpos]
        c = self.coefficients
        slopes = np.ones((*x.shape[:-1], self.nv))
        slopes[..., self._dependent_dof] = c[:, 1] + x * (
            2 * c[:, 2] + x * (3 * c[:, 3] + x * 4 * c[:, 4])
        )
        return slopes

    def jacobian(self, qpos: np.ndarray) -> np.ndarray:
        """G (..., nv, n_independent) with qvel = G @ qvel[independent_dofs], at `qpos`
        (..., nq).

        Independent dofs map to themselves; a dependent dof gets the derivative of
        its polynomial in the driver's column. Generalized forces project onto the
        independent coordinates as Gᵀ τ.
        """
        x = np.asarray(qpos, dtype=float)[..., self._driver_qpos]
        c = self.coefficients
        slope = c[:, 1] + x * (2 * c[:, 2] + x * (3 * c[:, 3] + x * 4 * c[:, 4]))
        jac = np.zeros((*x.shape[:-1], self.nv, self.independent_dofs.size))
        jac[..., self.independent_dofs, np.arange(self.independent_dofs.size)] = 1.0
        jac[..., self._dependent_dof, self._driver_column] = slope
        return jac
