"""The back frame as a chain of rigid links on torsional-spring hinges, fitted to the beam.

MuJoCo has no flexible beam, so the device's MJCF represents each back frame by N
rigid links joined by N hinges, hinge i a torsional spring of stiffness k_i and
zero-load angle θ0_i (the θ0 carry the frame's initial curvature). This module
holds that chain's statics and fits its k and θ0 to the co-rotational beam
(exosim.exo.beam) under the loads the device actually puts on the frame.

Statics. Hinge i sits at p_i; its angle φ_i turns link i relative to link i−1
(φ_0 relative to the base's +x axis). A dead force F and a moment M act at a load
point rigidly attached to the tip frame. Equilibrium, geometrically exact:

    k_i (φ_i − θ0_i) = M + (p_load − p_i) × F                 (N equations),

that is ∂Π/∂φ = 0 for the potential energy Π = ½Σk(φ − θ0)² − F·p_load − M·α_tip.
It is solved by Newton descent of Π with the analytic tangent stiffness (Π's
Hessian, symmetric because a dead load is conservative), which finds stable
equilibria:

    K_ij = k_i δ_ij + (p_load − p_max(i,j)) · F.

Layout (hinge_layout_m). Each hinge lumps the compliance of one stretch of frame.
On the overhanging Skelex frame the first element is simply supported and its end
node stays put, so its end rotation is exactly M·l/(3EI): a hinge at that node
with k = 3EI/l reproduces it. The cantilevered rest of the flexible length is cut
into N−1 equal segments with a hinge at each segment's midpoint and k = EI/l. A
hinge at the midpoint gets the segment's end rotation exactly, (P l²/2 + M l)/EI,
and its transverse deflection to second order: a uniform cantilever of N midpoint
links under a tip force deflects F L³/(3EI)·(1 − 1/(4N²)), against
(1 + 3/(2N) + 1/(2N²)) with the hinges at the segment starts. The paper's AnyBody
model used one revolute joint 275 mm along the frame (SINGLE_REVOLUTE_ARC_M).

Frame: the beam's (exosim.exo.beam): clamped end at the origin, the first
element's undeformed axis along +x, angles counter-clockwise, and the load point
given in the tip frame (along, across the tip tangent).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from exosim.errors import ModelError, SettingError, SolverError
from exosim.exo.beam import CoRotationalBeam, Support
from exosim.exo.newton import NewtonStatus
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import DEFAULT_ANGLES_DEG
from exosim.exo.skelex import DeviceSetting, SkelexChain

__all__ = [
    "DEFAULT_PRIOR_WEIGHT",
    "FIT_ANGLES_DEG",
    "SINGLE_REVOLUTE_ARC_M",
    "ChainEquilibrium",
    "DeflectionErrorRow",
    "DeflectionErrorTable",
    "DeviceLoads",
    "EnergyBalance",
    "FitReport",
    "HingeChain",
    "chain_along_beam",
    "deflection_error_table",
    "device_loads",
    "energy_balance",
    "fit_hinge_chain",
    "hinge_layout_m",
]

SINGLE_REVOLUTE_ARC_M = 0.275
"""The paper's AnyBody joint: one revolute 27.5 cm from the start of the frame (2.4)."""

FIT_ANGLES_DEG = np.arange(20.0, 201.0, 5.0)
"""Shoulder angles the fit uses [deg]; the error table checks the 1° grid between them."""

DEFAULT_PRIOR_WEIGHT = 1e-2
"""Weight of the fit's pull towards the physical guess. A 10 % stiffness change, or a
rest-angle change of a tenth of the hinge's largest deflection under the device's
loads, then costs about as much as a tip error of 0.1 % of the beam length in one
of the 148 fitted cases. Measured on the calibrated device, N = 10: largest fitted tip error 0.032 %
of beam length with it, 0.023 % without, where without it the springs wander along
directions the data do not see (one hinge 10 times stiffer, rest angles off by
0.028 rad)."""

_TOLERANCE_RAD = 1e-12
_MAX_TURN_RAD = 0.5
_SADDLE_NUDGE_RAD = 1e-2


@dataclasses.dataclass(frozen=True, eq=False)
class HingeChain:
    """A planar chain of N rigid links on N torsional-spring hinges.

    The base is rigid from the origin (the beam's clamped end) to hinge 0; link i
    runs from hinge i to hinge i+1, the last link to the tip.

    Attributes:
        base_m: (2,) hinge 0 in the beam's base frame [m].
        link_lengths_m: (N,) hinge-to-hinge lengths, the last one hinge to tip [m].
        stiffness_Nm_per_rad: (N,) torsional stiffness of each hinge [N·m/rad].
        rest_angles_rad: (N,) hinge angles at zero load [rad]; hinge 0's is link 0's
            direction from the base's +x axis.
        tip_angle_offset_rad: the tip frame's angle from the last link [rad] (the
            beam's top tangent need not be parallel to the last link).

    Raises:
        ModelError: no links, mismatched shapes, a non-positive length or stiffness.
    """

    base_m: np.ndarray
    link_lengths_m: np.ndarray
    stiffness_Nm_per_rad: np.ndarray
    rest_angles_rad: np.ndarray
    tip_angle_offset_rad: float = 0.0

    def __post_init__(self) -> None:
        lengths = np.asarray(self.link_lengths_m, dtype=float)
        if lengths.ndim != 1 or lengths.size < 1:
            raise ModelError(
                f"a hinge chain needs at least one link, got link_lengths_m of shape "
                f"{lengths.shape}; give one length per link."
            )
        n = lengths.size
        fields = {
            "base_m": (2,),
            "link_lengths_m": (n,),
            "stiffness_Nm_per_rad": (n,),
            "rest_angles_rad": (n,),
        }
        for name, shape in fields.items():
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ModelError(f"{name} must have shape {shape}, got shape {value.shape}.")
            if not np.all(np.isfinite(value)):
                raise ModelError(f"{name} must be finite, got {value}.")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in ("link_lengths_m", "stiffness_Nm_per_rad"):
            value = getattr(self, name)
            if np.any(value <= 0.0):
                bad = int(np.flatnonzero(value <= 0.0)[0])
                raise ModelError(
                    f"{name}[{bad}] must be positive, got {value[bad]}; every link needs "
                    f"a positive length and every hinge a positive stiffness."
                )
        if not math.isfinite(self.tip_angle_offset_rad):
            raise ModelError(
                f"tip_angle_offset_rad must be finite, got {self.tip_angle_offset_rad}."
            )
        object.__setattr__(self, "tip_angle_offset_rad", float(self.tip_angle_offset_rad))

    @property
    def n_links(self) -> int:
        """Number of links (and hinges)."""
        return self.link_lengths_m.size

    @property
    def length_m(self) -> float:
        """Length along the chain from the origin to the tip [m]."""
        return float(np.hypot(*self.base_m) + self.link_lengths_m.sum())

    def with_springs(
        self, stiffness_Nm_per_rad: npt.ArrayLike, rest_angles_rad: npt.ArrayLike
    ) -> HingeChain:
        """The same geometry with other hinge springs (validated again)."""
        return dataclasses.replace(
            self, stiffness_Nm_per_rad=stiffness_Nm_per_rad, rest_angles_rad=rest_angles_rad
        )

    # -- kinematics ---------------------------------------------------------------------
    # Points and forces are complex x + iy inside, as in beam.py: a rotation is a
    # product with exp(iφ), a × b = Im(conj(a)·b) and a · b = Re(conj(a)·b).

    def _points(
        self, angles: np.ndarray, offset: complex
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Hinges and tip (..., N+1), tip angle (...,) and load point (...,), complex."""
        link_angles = np.cumsum(angles, axis=-1)
        steps = self.link_lengths_m * np.exp(1j * link_angles)
        base = complex(*self.base_m)
        points = np.concatenate(
            [np.full((*angles.shape[:-1], 1), base), base + np.cumsum(steps, axis=-1)], axis=-1
        )
        tip_angle = link_angles[..., -1] + self.tip_angle_offset_rad
        load = points[..., -1] + offset * np.exp(1j * tip_angle)
        return points, tip_angle, load

    def positions_m(self, angles_rad: npt.ArrayLike) -> np.ndarray:
        """Hinge points then the tip, (..., N+1, 2) [m], for hinge angles (..., N) [rad]."""
        points, _, _ = self._points(self._angles(angles_rad), 0j)
        return _as_xy(points)

    def elastic_energy_J(self, angles_rad: npt.ArrayLike) -> np.ndarray:
        """Energy stored in the hinge springs, ½Σk(φ − θ0)² [J], (...,) for angles (..., N)."""
        strain = self._angles(angles_rad) - self.rest_angles_rad
        return 0.5 * np.sum(self.stiffness_Nm_per_rad * strain**2, axis=-1)

    # -- statics ----------------------------------------------------------------------

    def residual_Nm(
        self,
        angles_rad: npt.ArrayLike,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: npt.ArrayLike = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
    ) -> np.ndarray:
        """Spring moment minus load moment at each hinge, (..., N) [N·m].

        Args:
            angles_rad: (..., N) hinge angles [rad].
            tip_force_N: (..., 2) dead force at the load point [N].
            tip_moment_Nm: (...,) moment at the load point, counter-clockwise [N·m].
            load_offset_m: (2,) load point in the tip frame (along, across) [m].
        """
        angles = self._angles(angles_rad)
        force, moment = _force(tip_force_N), np.asarray(tip_moment_Nm, dtype=float)
        return self._residual(angles, force, moment, _offset(load_offset_m))

    def _residual(self, angles, force, moment, offset) -> np.ndarray:
        points, _, load = self._points(angles, offset)
        arm = load[..., None] - points[..., :-1]
        torque = moment[..., None] + (np.conj(arm) * force[..., None]).imag
        return self.stiffness_Nm_per_rad * (angles - self.rest_angles_rad) - torque

    def tangent_stiffness_Nm_per_rad(
        self,
        angles_rad: npt.ArrayLike,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: npt.ArrayLike = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
    ) -> np.ndarray:
        """d residual_Nm / d angles, (..., N, N) [N·m/rad]; symmetric (dead load).

        The moment does not enter: a pure moment's lever is the same at every pose.
        """
        del tip_moment_Nm
        angles = self._angles(angles_rad)
        return self._tangent(angles, _force(tip_force_N), _offset(load_offset_m))

    def _tangent(self, angles, force, offset) -> np.ndarray:
        points, _, load = self._points(angles, offset)
        lever = (np.conj(load[..., None] - points[..., :-1]) * force[..., None]).real
        index = np.maximum.outer(np.arange(self.n_links), np.arange(self.n_links))
        return lever[..., index] + np.diag(self.stiffness_Nm_per_rad)

    def equilibrium(
        self,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: npt.ArrayLike = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
        initial_angles_rad: npt.ArrayLike | None = None,
    ) -> ChainEquilibrium:
        """Static equilibrium under a dead force and a moment, batched over load cases.

        The loads are those CoRotationalBeam.solve takes; leading axes of the force
        (..., 2) and moment (...,) are a batch, solved together.

        Args:
            tip_force_N: (..., 2) force at the load point, fixed in direction [N].
            tip_moment_Nm: (...,) moment at the load point, counter-clockwise [N·m].
            load_offset_m: (2,) load point in the tip frame (along, across) [m].
            initial_angles_rad: (..., N) starting guess; the rest angles by default.

        Returns:
            The equilibrium and its status; never raises for non-convergence.
        """
        force, moment = np.broadcast_arrays(
            _force(tip_force_N), np.asarray(tip_moment_Nm, dtype=float)
        )
        offset = _offset(load_offset_m)
        batch = force.shape
        if initial_angles_rad is None:
            x0 = np.broadcast_to(self.rest_angles_rad, (*batch, self.n_links))
        else:
            x0 = np.broadcast_to(
                np.asarray(initial_angles_rad, dtype=float), (*batch, self.n_links)
            )
        flat_f, flat_m = force.reshape(-1), moment.reshape(-1)
        x, residual, iterations = self._newton(x0.reshape(-1, self.n_links), flat_f, flat_m, offset)
        for _ in range(3):  # off a saddle (e.g. straight beyond buckling) along its mode
            values, modes = np.linalg.eigh(self._tangent(x, flat_f, offset))
            saddle = np.flatnonzero((values[:, 0] <= 0.0) & (residual < _TOLERANCE_RAD))
            if saddle.size == 0:
                break
            nudged = x[saddle] + _SADDLE_NUDGE_RAD * modes[saddle, :, 0]
            x[saddle], residual[saddle], steps = self._newton(
                nudged, flat_f[saddle], flat_m[saddle], offset
            )
            iterations += steps
        lowest = np.linalg.eigvalsh(self._tangent(x, flat_f, offset))[:, 0]
        x = x.reshape((*batch, self.n_links))
        status = NewtonStatus(
            converged=bool(np.all(residual < _TOLERANCE_RAD)),
            iterations=int(iterations),
            residual=float(np.max(residual)) if residual.size else 0.0,
        )
        points, tip_angle, load = self._points(x, offset)
        return ChainEquilibrium(
            angles_rad=x,
            points_m=_as_xy(points),
            tip_m=_as_xy(points[..., -1]),
            tip_angle_rad=tip_angle,
            load_point_m=_as_xy(load),
            tip_force_N=_as_xy(force),
            tip_moment_Nm=moment,
            load_offset_m=_as_xy(np.asarray(offset)),
            residual_rad=residual.reshape(batch),
            stable=(lowest > 0.0).reshape(batch),
            status=status,
        )

    def potential_energy_J(
        self,
        angles_rad: npt.ArrayLike,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: npt.ArrayLike = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
    ) -> np.ndarray:
        """Elastic energy minus the dead load's work from the origin, (...,) [J].

        Its gradient is residual_Nm and its Hessian tangent_stiffness_Nm_per_rad.
        """
        angles = self._angles(angles_rad)
        force, moment = _force(tip_force_N), np.asarray(tip_moment_Nm, dtype=float)
        return self._potential(angles, force, moment, _offset(load_offset_m))

    def _potential(self, angles, force, moment, offset) -> np.ndarray:
        _, tip_angle, load = self._points(angles, offset)
        strain = angles - self.rest_angles_rad
        elastic = 0.5 * np.sum(self.stiffness_Nm_per_rad * strain**2, axis=-1)
        return elastic - (np.conj(force) * load).real - moment * tip_angle

    def _newton(
        self,
        x0: np.ndarray,
        force: np.ndarray,
        moment: np.ndarray,
        offset: complex,
        max_iterations: int = 60,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """Newton descent of the potential energy on a batch (C, N).

        Where the tangent stiffness is not positive definite the step uses it shifted
        until it is, no hinge turns more than _MAX_TURN_RAD in one step, and every
        step must lower the energy (Armijo), so the iteration runs downhill to a
        stable equilibrium rather than to a saddle. Near the solution, where energy
        differences drown in rounding, an unshifted step is also taken if it lowers
        the residual.

        Returns:
            Angles (C, N), max-norm residuals per stiffness (C,) [rad], Newton steps.
        """
        k = self.stiffness_Nm_per_rad
        x = np.array(x0, dtype=float)
        r = self._residual(x, force, moment, offset)
        energy = self._potential(x, force, moment, offset)
        norm = _norm(r / k)
        steps = 0
        while steps < max_iterations:
            active = np.flatnonzero(~(norm < _TOLERANCE_RAD))
            if active.size == 0:
                break
            K = self._tangent(x[active], force[active], offset)
            lowest = np.linalg.eigvalsh(K)[:, 0]
            shift = np.where(lowest > 0.0, 0.0, 1e-3 * k.min() - 1.1 * lowest)
            K = K + shift[:, None, None] * np.eye(self.n_links)
            step = -np.linalg.solve(K, r[active][..., None])[..., 0]
            slope = np.sum(r[active] * step, axis=-1)  # < 0: a descent direction
            steps += 1
            # no hinge turns more than _MAX_TURN_RAD in one step: the linear
            # prediction of a large load would otherwise coil the chain into loops
            scale = np.minimum(1.0, _MAX_TURN_RAD / np.max(np.abs(step), axis=-1))
            for _ in range(40):  # halve each case's step until it is accepted
                trial = x[active] + scale[:, None] * step
                r_trial = self._residual(trial, force[active], moment[active], offset)
                e_trial = self._potential(trial, force[active], moment[active], offset)
                norm_trial = _norm(r_trial / k)
                accepted = (e_trial <= energy[active] + 1e-4 * scale * slope) | (
                    (shift == 0.0) & (norm_trial < norm[active])
                )
                if np.all(accepted):
                    break
                scale = np.where(accepted, scale, scale / 2)
            if not np.any(accepted):
                break
            moved = active[accepted]
            x[moved], r[moved] = trial[accepted], r_trial[accepted]
            energy[moved], norm[moved] = e_trial[accepted], norm_trial[accepted]
        return x, norm, steps

    def tip_pose(
        self,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: npt.ArrayLike = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
    ) -> tuple[np.ndarray, np.ndarray]:
        """Tip (..., 2) [m] and tip angle (...,) [rad] at equilibrium under the load.

        Raises:
            SolverError: no equilibrium found.
        """
        eq = self.equilibrium(tip_force_N, tip_moment_Nm, load_offset_m=load_offset_m)
        if not eq.status.converged:
            raise SolverError(
                f"the hinge chain found no equilibrium under this load (residual "
                f"{eq.status.residual:.1e} rad); reduce the load or start equilibrium() "
                f"from a nearby shape."
            )
        return eq.tip_m, eq.tip_angle_rad

    def tip_sensitivity(self, eq: ChainEquilibrium) -> np.ndarray:
        """(..., 3, 2N): d(tip x [m], tip y [m], tip angle [rad]) / d(log k, θ0 [rad]).

        By the implicit function theorem on the equilibrium: K dφ = −k(φ − θ0) d(log k)
        + k dθ0, with K the tangent stiffness.
        """
        k, n = self.stiffness_Nm_per_rad, self.n_links
        angles = eq.angles_rad
        offset = _offset(eq.load_offset_m)
        K = self._tangent(angles, _force(eq.tip_force_N), offset)
        strain = k * (angles - self.rest_angles_rad)
        rhs = np.concatenate(
            [-strain[..., None] * np.eye(n), np.broadcast_to(np.diag(k), K.shape)], axis=-1
        )
        d_angles = np.linalg.solve(K, rhs)  # (..., N, 2N)
        points, _, _ = self._points(angles, offset)
        d_tip = np.einsum("...j,...jp->...p", 1j * (points[..., -1:] - points[..., :-1]), d_angles)
        return np.stack([d_tip.real, d_tip.imag, d_angles.sum(axis=-2)], axis=-2)

    def _angles(self, angles_rad: npt.ArrayLike) -> np.ndarray:
        angles = np.asarray(angles_rad, dtype=float)
        if angles.shape[-1:] != (self.n_links,):
            raise ModelError(
                f"hinge angles need a last axis of {self.n_links} (one per hinge), got shape "
                f"{angles.shape}."
            )
        return angles


@dataclasses.dataclass(frozen=True, eq=False)
class ChainEquilibrium:
    """Equilibrium of a HingeChain under a load; leading axes (...) are the batch.

    Attributes:
        angles_rad: (..., N) hinge angles [rad].
        points_m: (..., N+1, 2) hinge points, then the tip [m].
        tip_m: (..., 2) tip [m].
        tip_angle_rad: (...,) tip frame angle [rad].
        load_point_m: (..., 2) where the load acts [m].
        tip_force_N: (..., 2) the force solved for [N].
        tip_moment_Nm: (...,) the moment solved for [N·m].
        load_offset_m: (2,) load point in the tip frame [m].
        residual_rad: (...,) max-norm of each case's residual, per hinge stiffness [rad].
        stable: (...,) the tangent stiffness is positive definite: a minimum of the
            potential energy, where a dynamic model would settle. The solver descends
            the energy and leaves a saddle (a straight chain pushed beyond buckling)
            along its unstable mode, so False means it found no minimum.
        status: over the batch: converged if every case did, the most Newton steps,
            the largest residual [rad].
    """

    angles_rad: np.ndarray
    points_m: np.ndarray
    tip_m: np.ndarray
    tip_angle_rad: np.ndarray
    load_point_m: np.ndarray
    tip_force_N: np.ndarray
    tip_moment_Nm: np.ndarray
    load_offset_m: np.ndarray
    residual_rad: np.ndarray
    stable: np.ndarray
    status: NewtonStatus


@dataclasses.dataclass(frozen=True)
class EnergyBalance:
    """Work of the load along a quasi-static path against the energy stored.

    Attributes:
        work_J: ∫F·dp_load + ∫M·dα_tip along the path, trapezoidal rule [J].
        energy_change_J: elastic energy at the path's end minus at its start [J].
    """

    work_J: float
    energy_change_J: float

    @property
    def relative_mismatch(self) -> float:
        """|work − ΔU| / |ΔU| (inf when nothing is stored)."""
        if self.energy_change_J == 0.0:
            return math.inf
        return abs(self.work_J - self.energy_change_J) / abs(self.energy_change_J)


def energy_balance(chain: HingeChain, path: ChainEquilibrium) -> EnergyBalance:
    """Work of the load against the change of stored energy along equilibria (K,).

    At equilibrium dU = Σ k(φ − θ0) dφ = F·dp_load + M dα_tip for any change of load,
    so the two agree along any quasi-static path up to the quadrature's O(h²) error;
    a mismatch beyond that means the solver's moments are not the load's.

    Args:
        chain: the chain the equilibria belong to.
        path: (K,) equilibria in path order (K ≥ 2), e.g. from chain.equilibrium with
            a (K, 2) force.

    Raises:
        ModelError: the path is not a 1-D sequence of at least two equilibria.
    """
    if path.tip_angle_rad.ndim != 1 or path.tip_angle_rad.size < 2:
        raise ModelError(
            f"an energy balance needs a path of at least two equilibria, shape (K,), got "
            f"shape {path.tip_angle_rad.shape}."
        )
    force_mid = (path.tip_force_N[1:] + path.tip_force_N[:-1]) / 2
    moment_mid = (path.tip_moment_Nm[1:] + path.tip_moment_Nm[:-1]) / 2
    work = np.sum(force_mid * np.diff(path.load_point_m, axis=0)) + np.sum(
        moment_mid * np.diff(path.tip_angle_rad)
    )
    energy = chain.elastic_energy_J(path.angles_rad)
    return EnergyBalance(work_J=float(work), energy_change_J=float(energy[-1] - energy[0]))


# -- layout along the beam -------------------------------------------------------------


def _flexible_span_m(beam: CoRotationalBeam) -> tuple[float, float, float | None]:
    """Start and end of the flexible length along the frame, and the simply supported
    span's end (None for a clamped beam) [m]."""
    start = beam.clamped_base_m
    end = start + float(beam.element_lengths_m.sum())
    pin = start + float(beam.element_lengths_m[0]) if beam.support is Support.OVERHANGING else None
    return start, end, pin


def hinge_layout_m(beam: CoRotationalBeam, n_links: int) -> np.ndarray:
    """Hinge positions (n_links,) along the unloaded frame from its clamped end [m].

    Overhanging beam: hinge 0 at the end of the simply supported span (the node that
    does not move), the other n_links − 1 at the midpoints of equal segments of the
    cantilevered rest. Clamped beam: at the midpoints of n_links equal segments of
    the flexible length.

    Raises:
        ModelError: n_links < 1.
    """
    if int(n_links) != n_links or n_links < 1:
        raise ModelError(f"n_links must be a positive integer, got {n_links}.")
    start, end, pin = _flexible_span_m(beam)
    first = start if pin is None else pin
    segments = int(n_links) - (pin is not None)
    mids = first + (np.arange(segments) + 0.5) * (end - first) / max(segments, 1)
    return mids if pin is None else np.concatenate([[pin], mids])


def _compliance_m_per_EI(beam: CoRotationalBeam, hinge_arc_m: np.ndarray) -> np.ndarray:
    """Length of frame (n,) each hinge lumps [m], the simply supported span counted 1/3.

    A hinge owns the stretch between the midpoints to its neighbours, clipped to the
    flexible length; a hinge at the span's end owns the whole span (its end rotation
    is M·l/(3EI)).
    """
    start, end, pin = _flexible_span_m(beam)
    bounds = np.concatenate([[start], (hinge_arc_m[1:] + hinge_arc_m[:-1]) / 2, [end]])
    if pin is not None:
        at_pin = np.flatnonzero(np.abs(hinge_arc_m - pin) < 1e-9)
        if at_pin.size and at_pin[0] + 1 < bounds.size - 1:
            bounds[at_pin[0] + 1] = pin

    def weighted(s: np.ndarray) -> np.ndarray:  # ∫ from start to s of the weight
        if pin is None:
            return s - start
        return np.minimum(s, pin) / 3 - start / 3 + np.maximum(s - pin, 0.0)

    return np.diff(weighted(np.clip(bounds, start, end)))


def chain_along_beam(beam: CoRotationalBeam, hinge_arc_m: npt.ArrayLike) -> HingeChain:
    """The physical first guess of a chain with hinges at the given places on the frame.

    Geometry: hinges on the unloaded beam's centreline at arc lengths hinge_arc_m,
    links its chords, so the unloaded chain's tip pose is the unloaded beam's; each
    rest angle is then the frame's initial curvature over the stretch between the
    neighbouring chords (κ0 times the link length for a uniform curvature).
    Stiffness: k = EI / (the frame length the hinge lumps), a simply supported
    span counting a third (see hinge_layout_m).

    Args:
        beam: the back frame.
        hinge_arc_m: (N,) increasing positions along the frame from its clamped end,
            within the flexible length [m].

    Raises:
        ModelError: positions not increasing or outside the flexible length.
    """
    arc = np.asarray(hinge_arc_m, dtype=float).reshape(-1)
    start, end, _ = _flexible_span_m(beam)
    if arc.size < 1 or np.any(np.diff(arc) <= 0) or arc[0] < start or arc[-1] > end:
        raise ModelError(
            f"hinge positions must increase within the frame's flexible length "
            f"{start:g}–{end:g} m, got {arc}."
        )
    unloaded = beam.solution(np.zeros(beam.n_elements), 0j, 0j, NewtonStatus(True, 0, 0.0))
    outline = unloaded.outline_m[:, 0] + 1j * unloaded.outline_m[:, 1]
    outline_arc = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(outline)))])
    hinges = np.interp(arc, outline_arc, outline.real) + 1j * np.interp(
        arc, outline_arc, outline.imag
    )
    links = np.diff(np.append(hinges, outline[-1]))
    directions = np.unwrap(np.angle(links))
    return HingeChain(
        base_m=_as_xy(hinges[0]),
        link_lengths_m=np.abs(links),
        stiffness_Nm_per_rad=beam.EI_Nm2 / _compliance_m_per_EI(beam, arc),
        rest_angles_rad=np.diff(directions, prepend=0.0),
        tip_angle_offset_rad=unloaded.tip_angle_rad - directions[-1],
    )


# -- loads the device puts on the frame ------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class DeviceLoads:
    """The load on the frame's top and the beam's response across the device's range.

    All in the beam's base frame. The shoulder element is pinned to the frame at
    the shoulder centre, so the load is a force there and no moment.

    Attributes:
        settings: (S,) device settings.
        angles_deg: (A,) shoulder flexion angles [deg].
        force_N: (S, A, 2) force of the shoulder element on the frame (cable pull plus
            the arm's reaction) [N].
        load_offset_m: (2,) the shoulder centre in the beam-top frame [m].
        beam_tip_m: (S, A, 2) beam top [m].
        beam_tip_angle_rad: (S, A) beam top tangent [rad].
        reference_index: (S,) the least deformed angle per setting (beam top closest to
            its unloaded place), the reference of the paper's deflection (eq. 12).
        beam_length_m: the frame's length [m].
    """

    settings: tuple[DeviceSetting, ...]
    angles_deg: np.ndarray
    force_N: np.ndarray
    load_offset_m: np.ndarray
    beam_tip_m: np.ndarray
    beam_tip_angle_rad: np.ndarray
    reference_index: np.ndarray
    beam_length_m: float


def _corner_settings(params: SkelexParameters) -> tuple[DeviceSetting, ...]:
    return tuple(DeviceSetting(bc, ba) for bc in params.bc_range_m for ba in params.ba_range_m)


def device_loads(
    params: SkelexParameters | None = None,
    *,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = DEFAULT_ANGLES_DEG,
) -> DeviceLoads:
    """Sweep the analytic device (SkelexChain) and collect the frame's load and shape.

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        settings: (S,) settings; the corners of the B_c × B_a range by default.
        angles_deg: (A,) shoulder angles [deg].

    Raises:
        SettingError: a setting or angle outside the device's range.
        SolverError: the device's chain does not close at some angle.
    """
    params = params if params is not None else load_parameters()
    settings = tuple(settings) if settings is not None else _corner_settings(params)
    angles = np.asarray(angles_deg, dtype=float).reshape(-1)
    if angles.size == 0:
        raise SettingError("the angle sweep is empty; give at least one shoulder angle.")
    device = SkelexChain(params)
    beam, n = device.beam, device.beam.n_elements
    offset = complex(*params.shoulder_centre_in_top_frame_m)
    force = np.empty((len(settings), angles.size, 2))
    tip = np.empty_like(force)
    tip_angle = np.empty(force.shape[:2])
    distance = np.empty(force.shape[:2])
    unloaded = beam.solution(np.zeros(n), 0j, offset, NewtonStatus(True, 0, 0.0)).tip_m
    for s, setting in enumerate(settings):
        for a, state in enumerate(device.sweep(setting, np.radians(angles))):
            f = complex(state.unknowns[n], state.unknowns[n + 1])
            solution = beam.solution(state.unknowns[:n], f, offset, state.status)
            force[s, a] = f.real, f.imag
            tip[s, a], tip_angle[s, a] = solution.tip_m, solution.tip_angle_rad
            distance[s, a] = np.linalg.norm(solution.tip_m - unloaded)
    return DeviceLoads(
        settings=settings,
        angles_deg=angles,
        force_N=force,
        load_offset_m=np.array(params.shoulder_centre_in_top_frame_m, dtype=float),
        beam_tip_m=tip,
        beam_tip_angle_rad=tip_angle,
        reference_index=np.argmin(distance, axis=1),
        beam_length_m=params.beam_length_m,
    )


# -- the fit ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class FitReport:
    """How a fitted chain reproduces the beam on the cases it was fitted to.

    Attributes:
        guess: the physical first guess (chain_along_beam) the fit started from.
        hinge_arc_m: (N,) hinge positions along the unloaded frame [m].
        n_cases: load cases fitted (settings × angles).
        rotation_weight_m: a tip rotation error of 1 rad counts as this tip
            displacement [m].
        tip_error_max_pct: largest tip position error, % of beam length.
        tip_angle_error_max_deg: largest tip angle error [deg].
        guess_tip_error_max_pct: the same for the first guess, % of beam length.
        guess_tip_angle_error_max_deg: the same for the first guess [deg].
        converged: the least-squares solver met a tolerance (not only its budget).
        evaluations: residual evaluations of the least-squares solver.
        message: the solver's message.
        seconds: wall time of the fit, the device sweeps included [s].
    """

    guess: HingeChain
    hinge_arc_m: np.ndarray
    n_cases: int
    rotation_weight_m: float
    tip_error_max_pct: float
    tip_angle_error_max_deg: float
    guess_tip_error_max_pct: float
    guess_tip_angle_error_max_deg: float
    converged: bool
    evaluations: int
    message: str
    seconds: float


def _pose_errors(
    chain: HingeChain, loads: DeviceLoads
) -> tuple[np.ndarray, np.ndarray, ChainEquilibrium]:
    """Tip position error (S, A) [m] and tip angle error (S, A) [rad] against the beam."""
    eq = chain.equilibrium(loads.force_N, load_offset_m=loads.load_offset_m)
    if not eq.status.converged:
        raise SolverError(
            f"the hinge chain found no equilibrium under a device load (residual "
            f"{eq.status.residual:.1e} rad); check its stiffness."
        )
    position = np.linalg.norm(eq.tip_m - loads.beam_tip_m, axis=-1)
    return position, eq.tip_angle_rad - loads.beam_tip_angle_rad, eq


def fit_hinge_chain(
    params: SkelexParameters | None = None,
    *,
    n_links: int = 10,
    hinge_arc_m: npt.ArrayLike | None = None,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = FIT_ANGLES_DEG,
    rotation_weight_m: float | None = None,
    prior_weight: float = DEFAULT_PRIOR_WEIGHT,
) -> tuple[HingeChain, FitReport]:
    """Fit hinge stiffnesses and rest angles so the chain's tip follows the beam's.

    The device is swept (device_loads); at each setting and angle the chain carries
    the force the beam's top receives, at the same point, and the least-squares fit
    (scipy least_squares, analytic Jacobian by HingeChain.tip_sensitivity) minimises
    per case the tip position error over the beam length and the tip angle error
    times rotation_weight_m over the beam length. The default weight is the distance
    from the tip to the shoulder centre: an angle error δ moves the shoulder centre,
    where the arm and cable attach, by that distance times δ, so both terms measure
    displacement of the points the device works through. Fitted: log k (k stays
    positive) and θ0, from chain_along_beam's physical guess.

    The tip poses along a one-parameter family of loads pin only a few combinations
    of the 2N springs (the data's Jacobian has a condition number of order 1e10 at
    N = 10), so a weak prior holds the rest at the physical guess. Its residuals
    are prior_weight·Δ(log k_i) and prior_weight·Δθ0_i/δ_i, δ_i the hinge's largest
    deflection |φ − θ0| under the device's loads in the guess: each is the relative
    change it makes to the hinge's rotation at full load (DEFAULT_PRIOR_WEIGHT says
    what it costs).

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        n_links: number of links and hinges.
        hinge_arc_m: (n_links,) hinge positions along the frame [m]; hinge_layout_m
            by default. (SINGLE_REVOLUTE_ARC_M,) with n_links=1 is the paper's joint.
        settings: settings fitted; the corners of the B_c × B_a range by default.
        angles_deg: shoulder angles fitted [deg].
        rotation_weight_m: see above; |shoulder centre offset| by default.
        prior_weight: weight of the prior; 0 fits the tip poses alone.

    Returns:
        The fitted chain and how well it fits.

    Raises:
        ModelError: n_links < 1, hinge_arc_m not n_links increasing positions on the
            flexible length, or a negative weight.
        SolverError: the chain found no equilibrium under a device load.
    """
    started = time.perf_counter()
    for name, value in (("rotation_weight_m", rotation_weight_m), ("prior_weight", prior_weight)):
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise ModelError(f"{name} must be a finite weight >= 0, got {value}.")
    params = params if params is not None else load_parameters()
    beam = SkelexChain(params).beam
    if hinge_arc_m is None:
        arc = hinge_layout_m(beam, n_links)
    else:
        arc = np.asarray(hinge_arc_m, dtype=float).reshape(-1)
        if arc.size != n_links:
            raise ModelError(
                f"hinge_arc_m gives {arc.size} hinge positions for n_links = {n_links}; "
                f"give one position per link."
            )
    guess = chain_along_beam(beam, arc)
    loads = device_loads(params, settings=settings, angles_deg=angles_deg)
    offset = loads.load_offset_m
    weight_m = float(np.hypot(*offset)) if rotation_weight_m is None else float(rotation_weight_m)
    scale = np.array([1.0, 1.0, weight_m]) / params.beam_length_m
    target = np.concatenate([loads.beam_tip_m, loads.beam_tip_angle_rad[..., None]], axis=-1)
    k0, n = guess.stiffness_Nm_per_rad, guess.n_links
    _, _, guess_eq = _pose_errors(guess, loads)
    deflection = np.abs(guess_eq.angles_rad - guess.rest_angles_rad).reshape(-1, n).max(axis=0)
    prior = prior_weight * np.concatenate([np.ones(n), 1 / np.maximum(deflection, 1e-9)])
    cache: dict[str, object] = {}

    def chain_at(p: np.ndarray) -> HingeChain:
        return guess.with_springs(k0 * np.exp(p[:n]), guess.rest_angles_rad + p[n:])

    def solve(p: np.ndarray) -> tuple[HingeChain, ChainEquilibrium]:
        if cache.get("p") is None or not np.array_equal(cache["p"], p):
            chain = chain_at(p)
            warm = cache.get("angles")
            eq = chain.equilibrium(loads.force_N, load_offset_m=offset, initial_angles_rad=warm)
            if not eq.status.converged:
                eq = chain.equilibrium(loads.force_N, load_offset_m=offset)
            if not eq.status.converged:
                raise SolverError(
                    f"the hinge chain found no equilibrium under a device load during the "
                    f"fit (residual {eq.status.residual:.1e} rad); fit fewer or stiffer links."
                )
            cache.update(p=p.copy(), chain=chain, eq=eq, angles=eq.angles_rad)
        return cache["chain"], cache["eq"]

    def residual(p: np.ndarray) -> np.ndarray:
        _, eq = solve(p)
        pose = np.concatenate([eq.tip_m, eq.tip_angle_rad[..., None]], axis=-1)
        return np.concatenate([((pose - target) * scale).reshape(-1), prior * p])

    def jacobian(p: np.ndarray) -> np.ndarray:
        chain, eq = solve(p)
        d = chain.tip_sensitivity(eq) * scale[:, None]  # (S, A, 3, 2N)
        return np.vstack([d.reshape(-1, 2 * n), np.diag(prior)])

    fit = least_squares(residual, np.zeros(2 * n), jac=jacobian, method="trf", x_scale="jac")
    chain = chain_at(fit.x)
    position, angle, _ = _pose_errors(chain, loads)
    guess_position, guess_angle, _ = _pose_errors(guess, loads)
    report = FitReport(
        guess=guess,
        hinge_arc_m=arc,
        n_cases=int(position.size),
        rotation_weight_m=weight_m,
        tip_error_max_pct=float(100 * position.max() / params.beam_length_m),
        tip_angle_error_max_deg=float(np.degrees(np.abs(angle).max())),
        guess_tip_error_max_pct=float(100 * guess_position.max() / params.beam_length_m),
        guess_tip_angle_error_max_deg=float(np.degrees(np.abs(guess_angle).max())),
        converged=bool(fit.status > 0),
        evaluations=int(fit.nfev),
        message=str(fit.message),
        seconds=time.perf_counter() - started,
    )
    return chain, report


# -- the paper's deflection error (eq. 12) ---------------------------------------------


@dataclasses.dataclass(frozen=True)
class DeflectionErrorRow:
    """One setting and angle of the deflection comparison, % of beam length.

    The *_error_pct follow the paper's eq. 12: (model deflection − beam deflection)
    / beam length · 100, a deflection being the top's distance from its place at the
    setting's least deformed angle. The *_tip_error_pct are the distance between
    the model's and the beam's top / beam length · 100, which eq. 12 does not see
    (it compares distances, not directions).
    """

    bc_mm: float
    ba_mm: float
    angle_deg: float
    chain_error_pct: float
    single_revolute_error_pct: float
    chain_tip_error_pct: float
    single_revolute_tip_error_pct: float


@dataclasses.dataclass(frozen=True)
class DeflectionErrorTable:
    """The chain and the paper's single revolute joint against the beam.

    Attributes:
        rows: one per setting and angle, settings outer.
        n_links: links of the chain.
        reference_angle_deg: ((bc_mm, ba_mm), angle) the least deformed angle per
            setting, the deflections' reference.
    """

    rows: tuple[DeflectionErrorRow, ...]
    n_links: int
    reference_angle_deg: tuple[tuple[tuple[float, float], float], ...]

    def _max_by_bc(self, field: str) -> dict[float, float]:
        out: dict[float, float] = {}
        for row in self.rows:
            out[row.bc_mm] = max(out.get(row.bc_mm, 0.0), abs(getattr(row, field)))
        return out

    @property
    def chain_error_pct_max(self) -> dict[float, float]:
        """Largest |eq. 12 error| of the chain per B_c [mm], % of beam length."""
        return self._max_by_bc("chain_error_pct")

    @property
    def single_revolute_error_pct_max(self) -> dict[float, float]:
        """Largest |eq. 12 error| of the single revolute per B_c [mm], % of beam length."""
        return self._max_by_bc("single_revolute_error_pct")

    @property
    def chain_tip_error_pct_max(self) -> dict[float, float]:
        """Largest tip position error of the chain per B_c [mm], % of beam length."""
        return self._max_by_bc("chain_tip_error_pct")

    @property
    def single_revolute_tip_error_pct_max(self) -> dict[float, float]:
        """Largest tip position error of the single revolute per B_c [mm], % of beam length."""
        return self._max_by_bc("single_revolute_tip_error_pct")


def deflection_error_table(
    params: SkelexParameters | None = None,
    *,
    chain: HingeChain | None = None,
    single_revolute: HingeChain | None = None,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = DEFAULT_ANGLES_DEG,
) -> DeflectionErrorTable:
    """The paper's eq. 12 deflection error of the chain and of one revolute, side by side.

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        chain: the hinge chain; fit_hinge_chain(params) by default.
        single_revolute: the one-joint frame; fit_hinge_chain(params, n_links=1,
            hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,)) by default.
        settings: settings compared; every B_c level at both B_a ends by default (the
            middle levels are not in the default fit).
        angles_deg: (A,) shoulder angles [deg]; each setting's deflections are measured
            from its least deformed angle among these.
    """
    params = params if params is not None else load_parameters()
    if chain is None:
        chain, _ = fit_hinge_chain(params)
    if single_revolute is None:
        single_revolute, _ = fit_hinge_chain(
            params, n_links=1, hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,)
        )
    if settings is None:
        settings = [DeviceSetting(bc, ba) for bc in params.bc_levels_m for ba in params.ba_range_m]
    loads = device_loads(params, settings=settings, angles_deg=angles_deg)
    length = loads.beam_length_m
    picks = np.arange(len(loads.settings))
    reference = loads.reference_index

    def deflection(tip: np.ndarray) -> np.ndarray:  # (S, A) distance from the reference
        return np.linalg.norm(tip - tip[picks, reference][:, None], axis=-1)

    beam_deflection = deflection(loads.beam_tip_m)
    errors = {}
    for name, model in (("chain", chain), ("single_revolute", single_revolute)):
        position, _, eq = _pose_errors(model, loads)
        errors[name] = 100 * (deflection(eq.tip_m) - beam_deflection) / length
        errors[name + "_tip"] = 100 * position / length
    rows = tuple(
        DeflectionErrorRow(
            bc_mm=round(setting.bc_m * 1000, 9),
            ba_mm=round(setting.ba_m * 1000, 9),
            angle_deg=float(angle),
            chain_error_pct=float(errors["chain"][s, a]),
            single_revolute_error_pct=float(errors["single_revolute"][s, a]),
            chain_tip_error_pct=float(errors["chain_tip"][s, a]),
            single_revolute_tip_error_pct=float(errors["single_revolute_tip"][s, a]),
        )
        for s, setting in enumerate(loads.settings)
        for a, angle in enumerate(loads.angles_deg)
    )
    references = tuple(
        (
            (round(setting.bc_m * 1000, 9), round(setting.ba_m * 1000, 9)),
            float(loads.angles_deg[reference[s]]),
        )
        for s, setting in enumerate(loads.settings)
    )
    return DeflectionErrorTable(rows=rows, n_links=chain.n_links, reference_angle_deg=references)


# -- helpers ---------------------------------------------------------------------------


def _force(force_N: npt.ArrayLike) -> np.ndarray:
    """(..., 2) forces as complex (...,)."""
    f = np.asarray(force_N, dtype=float)
    if f.shape[-1:] != (2,):
        raise ModelError(f"a force needs a last axis of 2 (fx, fy), got shape {f.shape}.")
    if not np.all(np.isfinite(f)):
        raise ModelError("a tip force is not finite; give finite (fx, fy) in N.")
    return f[..., 0] + 1j * f[..., 1]


def _offset(offset_m: npt.ArrayLike) -> complex:
    ox, oy = np.asarray(offset_m, dtype=float).reshape(2)
    return complex(ox, oy)


def _norm(r: np.ndarray) -> np.ndarray:
    """Max-norm over the last axis; inf where not finite."""
    norm = np.max(np.abs(r), axis=-1)
    return np.where(np.isfinite(norm), norm, np.inf)


def _as_xy(z: np.ndarray | complex) -> np.ndarray:
    """Complex points (...,) as real (..., 2)."""
    z = np.asarray(z)
    return np.stack([z.real, z.imag], axis=-1)
