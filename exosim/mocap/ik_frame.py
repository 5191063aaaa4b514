"""One frame of marker-based inverse kinematics: Levenberg–Marquardt in the
independent coordinates.

A frame's fit minimises the weighted squared distance of the model's marker sites to
the measured markers plus a proximal term ``prior_weight · |v − v_reference|²``, over
the independent coordinates (`exosim.model.coupling`), so the scapulohumeral couplings
hold exactly. Limited joints stay inside their ranges (an active set: a coordinate at
its bound whose step points out is held there). The marker positions and Jacobians
come from a bones-only copy of the model (`exosim.mocap.marker_kinematics`), for all
markers at once; the normal equations are solved by Cholesky (LAPACK's dposv).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.mocap.marker_kinematics import MarkerKinematics
from exosim.model.human import HumanModel

__all__ = ["EXTRAPOLATION", "FrameFit", "FrameSolver", "IKSettings"]

# Weights of the last steps (newest first) in the predicted next step, by the number
# of frames the prediction draws on: hold, a straight line, a parabola, a cubic.
EXTRAPOLATION = {1: (), 2: (1.0,), 3: (2.0, -1.0), 4: (3.0, -3.0, 1.0)}


@dataclass(frozen=True)
class IKSettings:
    """How inverse kinematics solves each frame.

    Attributes:
        max_iterations: Levenberg–Marquardt iterations per frame.
        step_tolerance: converged when no coordinate moves more than this [rad or m].
            Gauss–Newton converges linearly on noisy markers (about 10× per iteration
            for the forearm's rotation, whose markers sit 2–3 cm off its axis), so
            stopping at 1e-4 rad leaves the frame about 1e-5 rad (0.001°) from its optimum.
        cost_tolerance: converged also when an accepted step lowers the cost by less
            than this fraction: the step then runs along a direction the markers do not
            see, which the proximal term holds.
        prior_weight_m2: weight of the distance to the previous frame's coordinates
            [m²/rad²]; 1e-6 m²/rad² makes a 1 rad change cost as much as a 1 mm marker
            error, negligible where markers see a coordinate.
        flag_rms_mm: frames whose RMS marker error exceeds this are flagged [mm]; 20 mm
            is the upper end of what OpenSim's documentation calls acceptable for
            skin markers (RMS under 1–2 cm).
        workers: processes a trial's frames are solved on, in chunks
            (`exosim.mocap.ik_chunks`); the fits do not depend on it beyond the step
            tolerance.
    """

    max_iterations: int = 40
    step_tolerance: float = 1e-4
    cost_tolerance: float = 1e-6
    prior_weight_m2: float = 1e-6
    flag_rms_mm: float = 20.0
    workers: int = 1

    def __post_init__(self) -> None:
        for name in ("max_iterations", "workers"):
            if getattr(self, name) < 1:
                raise TrialError(f"{name} must be at least 1, not {getattr(self, name)}.")
        for name in ("step_tolerance", "cost_tolerance", "prior_weight_m2", "flag_rms_mm"):
            if not getattr(self, name) > 0:
                raise TrialError(f"{name} must be positive, not {getattr(self, name)}.")


class FrameFit(NamedTuple):
    """One frame's fit.

    Attributes:
        qpos: (nq,) the solution, couplings satisfied.
        iterations: iterations used.
        converged: a stopping rule was met before the iteration limit.
        cost: the weighted squared marker error plus the proximal term [m²].
        markers_m: (k, 3) the model's marker positions at `qpos` [m].
    """

    qpos: np.ndarray
    iterations: int
    converged: bool
    cost: float
    markers_m: np.ndarray


class FrameSolver:
    """The per-frame fit of a set of marker sites on a human model.

    Args:
        human: the (scaled) human model with its marker sites.
        sites: (k,) the marker site ids in `human.model`.
        weights: (k,) the markers' weights.
        held: (n_independent,) coordinates kept where each frame starts.
        settings: solver settings.
    """

    def __init__(
        self,
        human: HumanModel,
        sites: np.ndarray,
        weights: np.ndarray,
        held: np.ndarray,
        settings: IKSettings,
    ) -> None:
        self.human = human
        self.weights = weights
        self.settings = settings
        model = human.model
        coupling = human.coupling
        self.independent = coupling.independent_dofs
        limited = [  # (column, joint) of the limited independent hinges
            (column, model.dof_jntid[dof])
            for column, dof in enumerate(self.independent)
            if model.jnt_limited[model.dof_jntid[dof]]
            and model.jnt_type[model.dof_jntid[dof]] == mujoco.mjtJoint.mjJNT_HINGE
        ]
        joints = np.array([joint for _, joint in limited], int)
        self._limit_column = np.array([column for column, _ in limited], int)
        self._limit_qpos = model.jnt_qposadr[joints]
        self._limit_low, self._limit_high = model.jnt_range[joints].T.copy()
        self.hold(held)
        self._dof_columns = coupling.dof_columns
        self._diagonal = np.diag_indices(self.independent.size)
        self.kinematics = MarkerKinematics(human, sites)
        self._qvel = np.zeros(model.nv)

    def hold(self, held: np.ndarray) -> None:
        """Keep the coordinates `held` (n_independent,) where each frame starts."""
        self._free_columns = np.flatnonzero(~held)

    def marker_positions(self, qpos: np.ndarray) -> np.ndarray:
        """(k, 3) world positions of the used marker sites at `qpos` [m]."""
        self.kinematics.sync_sites()
        return self.kinematics.positions(qpos)

    def jacobian(self, qpos: np.ndarray) -> np.ndarray:
        """(k, 3, n_independent) d(marker position)/d(independent coordinates) at `qpos`."""
        self.kinematics.sync_sites()
        self.kinematics.positions(qpos)
        return self.kinematics.jacobian_here(self.human.coupling.dof_slopes(qpos))

    def solve_frame(
        self,
        target_m: np.ndarray,
        visible: np.ndarray,
        qpos_start: np.ndarray,
        qpos_reference: np.ndarray,
    ) -> FrameFit:
        """Fit one frame (the marker sites as `sync_sites` last read them).

        Args:
            target_m: (k, 3) measured positions of the used markers [m].
            visible: (k,) which markers are measured in this frame.
            qpos_start: (nq,) where the iterations start.
            qpos_reference: (nq,) the coordinates the proximal term pulls towards.
        """
        coupling, kinematics = self.human.coupling, self.kinematics
        weight = np.sqrt(self.weights * visible)[:, None]
        target = np.where(visible[:, None], target_m, 0.0)
        mu = self.settings.prior_weight_m2
        qpos = self._clamp(qpos_start)
        residual, prior, cost, markers = self._residual(qpos, target, weight, qpos_reference)
        damping, growth = 1e-6, 2.0
        linearised = False  # the Jacobian, gradient and normal matrix are those at qpos
        for iteration in range(1, self.settings.max_iterations + 1):
            if not linearised:
                slopes = coupling.dof_slopes(qpos)
                jac = kinematics.jacobian_here(slopes) * weight[:, :, None]
                jac = jac.reshape(-1, self.independent.size)
                hessian = jac.T @ jac
                hessian[self._diagonal] += mu
                gradient = jac.T @ residual + np.sqrt(mu) * prior
                at_bound = self._at_bound(qpos)
                linearised = True
            step = self._bounded_step(hessian, gradient, damping, at_bound)
            predicted = -(2.0 * gradient @ step + step @ hessian @ step)
            candidate = self._clamp(self._step_from(qpos, slopes * step[self._dof_columns]))
            new_residual, new_prior, new_cost, new_markers = self._residual(
                candidate, target, weight, qpos_reference
            )
            if new_cost <= cost:
                moved = np.max(np.abs(step)) if step.size else 0.0
                stalled = cost - new_cost <= self.settings.cost_tolerance * cost
                gain = (cost - new_cost) / predicted if predicted > 0 else 1.0
                qpos, residual, prior, cost = candidate, new_residual, new_prior, new_cost
                markers = new_markers
                linearised = False
                # Nielsen's (1999) update: less damping the better the model predicted.
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                damping, growth = max(damping, 1e-12), 2.0
                if moved < self.settings.step_tolerance or stalled:
                    return FrameFit(qpos, iteration, True, cost, markers)
            else:
                damping *= growth
                growth *= 2.0
                if damping > 1e8:  # no descent direction left
                    return FrameFit(qpos, iteration, True, cost, markers)
        return FrameFit(qpos, self.settings.max_iterations, False, cost, markers)

    def _residual(
        self, qpos: np.ndarray, target: np.ndarray, weight: np.ndarray, reference: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Weighted marker residuals (3k,) [m], proximal residuals (n_independent,), the
        cost [m²] and the marker positions (k, 3) [m] at `qpos`; leaves the kinematics
        at `qpos`."""
        markers = self.kinematics.positions(qpos)
        mujoco.mj_differentiatePos(self.kinematics.model, self._qvel, 1.0, reference, qpos)
        prior = np.sqrt(self.settings.prior_weight_m2) * self._qvel[self.independent]
        residual = ((markers - target) * weight).ravel()
        return residual, prior, float(residual @ residual + prior @ prior), markers

    def _at_bound(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(at the lower bound, at the upper bound) of the limited coordinates, or None
        when none is at a bound."""
        values = qpos[self._limit_qpos]
        low = values <= self._limit_low + 1e-12
        high = values >= self._limit_high - 1e-12
        return (low, high) if (low.any() or high.any()) else None

    def _bounded_step(
        self,
        hessian: np.ndarray,
        gradient: np.ndarray,
        damping: float,
        at_bound: tuple[np.ndarray, np.ndarray] | None,
    ) -> np.ndarray:
        """Levenberg–Marquardt step; coordinates at a bound whose step points out are held."""
        free = self._free_columns
        scaled = hessian.copy()
        scaled[self._diagonal] *= 1.0 + damping
        for _ in range(3):
            step = np.zeros(gradient.size)
            step[free] = -_solve_positive(scaled[free[:, None], free], gradient[free])
            if at_bound is None:
                return step
            low, high = at_bound
            outward = step[self._limit_column]
            blocked = self._limit_column[(low & (outward < 0)) | (high & (outward > 0))]
            if blocked.size == 0:
                return step
            free = np.setdiff1d(free, blocked)
        return step

    def _step_from(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """`qpos` moved by `qvel` (nv,) over unit time (couplings not re-applied)."""
        out = qpos.copy()
        mujoco.mj_integratePos(self.kinematics.model, out, qvel, 1.0)
        return out

    def _clamp(self, qpos: np.ndarray) -> np.ndarray:
        """`qpos` with the limited coordinates inside their ranges, couplings applied."""
        out = qpos.copy()
        out[self._limit_qpos] = np.minimum(
            np.maximum(out[self._limit_qpos], self._limit_low), self._limit_high
        )
        return self.human.coupling.apply(out)

    def _extrapolated(self, recent: list[np.ndarray]) -> np.ndarray:
        """The next frame's pose predicted from the last one to four (nq,), oldest first.

        The polynomial through them (up to a cubic) continued one frame: the next step
        is ``3 v₁ − 3 v₂ + v₃`` from the last three steps v (on the configuration
        space). The markers are low-pass filtered, so the motion is smooth: on the
        bundled trial a cubic lands within 1e-4 rad of the fit in 99 % of the frames (a
        straight line in 53 % within 1e-3 rad), and one iteration then converges.
        """
        model = self.kinematics.model
        step = np.zeros(model.nv)
        weights = EXTRAPOLATION[len(recent)]
        for back, weight in enumerate(weights, start=1):
            mujoco.mj_differentiatePos(model, self._qvel, 1.0, recent[-back - 1], recent[-back])
            step += weight * self._qvel
        return self._step_from(recent[-1], step)


def _solve_positive(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """`matrix`⁻¹ `rhs` for a symmetric positive definite `matrix` (MuJoCo's Cholesky,
    `mju_cholFactor` and `mju_cholSolve`: a third of `np.linalg.solve`'s call overhead,
    and no SciPy to import); LU if a pivot is not positive."""
    factor = np.array(matrix, dtype=np.float64, order="C")
    if mujoco.mju_cholFactor(factor, mujoco.mjMINVAL) < factor.shape[0]:
        return np.linalg.solve(matrix, rhs)
    solution = np.empty(rhs.size)
    mujoco.mju_cholSolve(solution, factor, np.ascontiguousarray(rhs, dtype=np.float64))
    return solution
