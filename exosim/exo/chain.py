"""The back frame as a chain of rigid links on torsional-spring hinges: its statics.

MuJoCo has no flexible beam, so the device's MJCF represents each back frame by N
rigid links joined by N hinges, hinge i a torsional spring of stiffness k_i and
zero-load angle θ0_i (the θ0 carry the frame's initial curvature). This module
holds that chain's kinematics, equilibrium and energy; exosim.exo.chain_fit places
the hinges along the co-rotational beam (exosim.exo.beam) and fits k and θ0 to it.

Statics. Hinge i sits at p_i; its angle φ_i turns link i relative to link i−1
(φ_0 relative to the base's +x axis). A dead force F and a moment M act at a load
point rigidly attached to the tip frame. Equilibrium, geometrically exact:

    k_i (φ_i − θ0_i) = M + (p_load − p_i) × F                 (N equations),

that is ∂Π/∂φ = 0 for the potential energy Π = ½Σk(φ − θ0)² − F·p_load − M·α_tip.
It is solved by Newton descent of Π with the analytic tangent stiffness (Π's
Hessian, symmetric because a dead load is conservative), which finds stable
equilibria:

    K_ij = k_i δ_ij + (p_load − p_max(i,j)) · F.

Frame: the beam's (exosim.exo.beam): clamped end at the origin, the first
element's undeformed axis along +x, angles counter-clockwise, and the load point
given in the tip frame (along, across the tip tangent).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError, SolverError
from exosim.exo.newton import NewtonStatus

__all__ = ["ChainEquilibrium", "EnergyBalance", "HingeChain", "energy_balance"]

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
