"""Marker-based inverse kinematics: joint angles from marker trajectories.

Per frame, a weighted least-squares fit of the model's marker sites to the
measured markers, solved by Levenberg–Marquardt in the independent coordinates
(`exosim.model.coupling`): the scapulohumeral couplings hold exactly, as with
OpenSim's CoordinateCouplerConstraint. Limited joints stay inside their ranges
(an active set: a coordinate at its bound whose step points out is held there).
Each frame starts from the previous one; a small proximal term
``prior_weight · |v − v_previous|²`` picks, among equally good fits, the one
nearest the previous frame, so that coordinates the markers do not see stay put.
The first frame starts from a rigid fit of the trunk and pelvis markers and
tries the arms down, forward and overhead, keeping the best.

Jacobians come from MuJoCo's motion subspace (``cdof`` after `mj_comPos`): the
velocity of a point p of a body is ``lin + ang × (p − c_root)`` summed over the
body's ancestor dofs, as `mj_jacSite` computes it, here for all markers at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.model.human import LUMBAR_JOINTS, PELVIS_JOINT, HumanModel, marker_set_gaps
from exosim.model.markerset import MarkerSet
from exosim.model.segments import MARKERS_TO_FIX, body_segments

__all__ = ["IKResult", "IKSettings", "MarkerIK", "solve_ik"]

ARM_STARTS_RAD = (0.3, 1.6, 2.6)  # shoulder elevation of the first-frame starts
# Converged also when an accepted step lowers the cost by less than this fraction: the
# step then runs along a direction the markers do not see, which the proximal term holds.
COST_TOLERANCE = 1e-6
TRUNK_SEGMENTS = ("pelvis", "thorax")  # segment names of exosim.model.segments


@dataclass(frozen=True)
class IKSettings:
    """How inverse kinematics solves each frame.

    Attributes:
        max_iterations: Levenberg–Marquardt iterations per frame.
        step_tolerance: converged when no coordinate moves more than this [rad or m].
            Gauss–Newton converges linearly on noisy markers (about 10× per iteration
            for the forearm's rotation, whose markers sit 2–3 cm off its axis), so
            stopping at 1e-4 rad leaves the frame about 1e-5 rad (0.001°) from its optimum.
        prior_weight_m2: weight of the distance to the previous frame's coordinates
            [m²/rad²]; 1e-6 m²/rad² makes a 1 rad change cost as much as a 1 mm marker
            error, negligible where markers see a coordinate.
        flag_rms_mm: frames whose RMS marker error exceeds this are flagged [mm]; 20 mm
            is the upper end of what OpenSim's documentation calls acceptable for
            skin markers (RMS under 1–2 cm).
    """

    max_iterations: int = 40
    step_tolerance: float = 1e-4
    prior_weight_m2: float = 1e-6
    flag_rms_mm: float = 20.0

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise TrialError(f"max_iterations must be at least 1, not {self.max_iterations}.")
        for name in ("step_tolerance", "prior_weight_m2", "flag_rms_mm"):
            if not getattr(self, name) > 0:
                raise TrialError(f"{name} must be positive, not {getattr(self, name)}.")


@dataclass(frozen=True)
class IKResult:
    """Inverse kinematics of a trial.

    Attributes:
        qpos: (n_frames, nq) generalized positions, couplings satisfied.
        marker_labels: the markers used, in column order of `marker_error_m`.
        marker_error_m: (n_frames, n_markers) distance model–measured [m]; NaN where
            the marker was not visible.
        rms_m: (n_frames,) RMS over the visible markers [m].
        max_m: (n_frames,) largest marker error [m].
        iterations: (n_frames,) iterations used.
        converged: (n_frames,) the step tolerance was reached.
        flagged: (n_frames,) not converged, or RMS above the settings' threshold.
        held_coordinates: joints the markers cannot determine, held at their start.
    """

    qpos: np.ndarray
    marker_labels: tuple[str, ...]
    marker_error_m: np.ndarray
    rms_m: np.ndarray
    max_m: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    flagged: np.ndarray
    held_coordinates: tuple[str, ...]


class MarkerIK:
    """Inverse kinematics of one marker layout on one human model.

    Args:
        human: the (scaled) human model with its marker sites.
        labels: the trial's marker labels; those in the model's marker set are used.
        settings: solver settings.

    Raises:
        TrialError: the trial shares no label with the marker set, or the markers it
            lacks leave a segment unfixed.
    """

    def __init__(
        self, human: HumanModel, labels: tuple[str, ...], *, settings: IKSettings | None = None
    ) -> None:
        self.human = human
        self.settings = settings or IKSettings()
        model = human.model
        in_set = {m.label: m for m in human.marker_set.markers}
        self.columns = np.array([i for i, label in enumerate(labels) if label in in_set], int)
        if self.columns.size == 0:
            raise TrialError(
                f"The trial's markers ({', '.join(labels[:8])}{', ...' if len(labels) > 8 else ''})"
                f" share no label with the marker set {human.marker_set.name!r}; choose the "
                "marker set that matches the file (--markerset)."
            )
        self.labels = tuple(labels[i] for i in self.columns)
        self.weights = np.array([in_set[label].weight for label in self.labels])
        self.sites = np.array([model.site(f"marker_{label}").id for label in self.labels])
        self.bodies = model.site_bodyid[self.sites]
        self.roots = model.body_rootid[self.bodies]
        self.dof_mask = np.array([_ancestor_dofs(model, b) for b in self.bodies])  # (k, nv)
        coupling = human.coupling
        self.independent = coupling.independent_dofs
        segments = body_segments(model)
        self.on_trunk = np.array(  # (k,) markers on the pelvis or thorax
            [segments.get(model.body(b).name, "") in TRUNK_SEGMENTS for b in self.bodies]
        )
        self.held = self._held_columns(segments)
        self._limited = []  # (column, qpos address, low, high) of limited independent hinges
        for column, dof in enumerate(self.independent):
            joint = model.dof_jntid[dof]
            if model.jnt_limited[joint] and model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE:
                low, high = model.jnt_range[joint]
                self._limited.append((column, model.jnt_qposadr[joint], low, high))
        self.data = mujoco.MjData(model)
        self._qvel = np.zeros(model.nv)

    def _held_columns(self, segments: dict[str, str]) -> np.ndarray:
        """(n_independent,) coordinates the markers cannot determine, held where they start.

        A coordinate no marker depends on (an arm without markers) is held, and so is
        the lumbar joint when the pelvis carries fewer than three markers: the trunk
        then moves as one body on the pelvis's free joint.
        """
        model = self.human.model
        jacobian = self.human.coupling.jacobian(self.human.default_qpos())
        held = ~((self.dof_mask.astype(float) @ np.abs(jacobian)) > 0).any(axis=0)
        on_pelvis = sum(segments.get(model.body(b).name) == "pelvis" for b in self.bodies)
        if on_pelvis < MARKERS_TO_FIX["pelvis"]:
            for column, dof in enumerate(self.independent):
                if model.joint(model.dof_jntid[dof]).name in LUMBAR_JOINTS:
                    held[column] = True
        return held

    @property
    def held_coordinates(self) -> tuple[str, ...]:
        """Names of the joints whose coordinates are held (see `_held_columns`)."""
        model = self.human.model
        names = [model.joint(model.dof_jntid[d]).name for d in self.independent[self.held]]
        return tuple(dict.fromkeys(names))

    # -- one frame ---------------------------------------------------------------------

    def marker_positions(self, qpos: np.ndarray) -> np.ndarray:
        """(k, 3) world positions of the used marker sites at `qpos` [m]."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.human.model, self.data)
        return self.data.site_xpos[self.sites].copy()

    def jacobian(self, qpos: np.ndarray) -> np.ndarray:
        """(k, 3, n_independent) d(marker position)/d(independent coordinates) at `qpos`."""
        model, data = self.human.model, self.data
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        return self._jacobian_from_data() @ self.human.coupling.jacobian(qpos)

    def _jacobian_from_data(self) -> np.ndarray:
        data = self.data
        ang, lin = data.cdof[:, :3], data.cdof[:, 3:]
        offset = data.site_xpos[self.sites] - data.subtree_com[self.roots]  # (k, 3)
        ax, ay, az = ang.T  # (nv,) each
        ox, oy, oz = offset.T[:, :, None]  # (k, 1) each
        jac = np.stack(  # lin + ang × offset, (k, 3, nv)
            [
                lin[:, 0] + ay * oz - az * oy,
                lin[:, 1] + az * ox - ax * oz,
                lin[:, 2] + ax * oy - ay * ox,
            ],
            axis=1,
        )
        return jac * self.dof_mask[:, None, :]

    def solve_frame(
        self,
        target_m: np.ndarray,
        visible: np.ndarray,
        qpos_start: np.ndarray,
        qpos_reference: np.ndarray,
    ) -> tuple[np.ndarray, int, bool, float]:
        """Fit one frame.

        Args:
            target_m: (k, 3) measured positions of the used markers [m].
            visible: (k,) which markers are measured in this frame.
            qpos_start: (nq,) where the iterations start.
            qpos_reference: (nq,) the coordinates the proximal term pulls towards.

        Returns:
            (qpos, iterations, converged, cost [m²]).
        """
        model, data, coupling = self.human.model, self.data, self.human.coupling
        weight = np.sqrt(self.weights * visible)[:, None]
        target = np.where(visible[:, None], target_m, 0.0)
        mu = self.settings.prior_weight_m2
        qpos = self._clamp(coupling.apply(qpos_start))
        residual, cost = self._residual(qpos, target, weight, qpos_reference)
        damping, growth = 1e-6, 2.0
        n = self.independent.size
        for iteration in range(1, self.settings.max_iterations + 1):
            mujoco.mj_comPos(model, data)  # kinematics is current from _residual
            jac = (self._jacobian_from_data() @ coupling.jacobian(qpos)) * weight[:, :, None]
            jac = jac.reshape(-1, n)
            hessian = jac.T @ jac + mu * np.eye(n)
            gradient = jac.T @ residual[:-n] + np.sqrt(mu) * residual[-n:]
            step = self._bounded_step(hessian, gradient, damping, qpos)
            predicted = -(2.0 * gradient @ step + step @ hessian @ step)
            candidate = self._clamp(self._integrate(qpos, step))
            new_residual, new_cost = self._residual(candidate, target, weight, qpos_reference)
            if new_cost <= cost:
                moved = np.max(np.abs(step)) if step.size else 0.0
                stalled = cost - new_cost <= COST_TOLERANCE * cost
                gain = (cost - new_cost) / predicted if predicted > 0 else 1.0
                qpos, residual, cost = candidate, new_residual, new_cost
                # Nielsen's (1999) update: less damping the better the model predicted.
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                damping, growth = max(damping, 1e-12), 2.0
                if moved < self.settings.step_tolerance or stalled:
                    return qpos, iteration, True, cost
            else:
                damping *= growth
                growth *= 2.0
                self._residual(qpos, target, weight, qpos_reference)  # restore kinematics
                if damping > 1e8:
                    return qpos, iteration, True, cost  # no descent direction left
        return qpos, self.settings.max_iterations, False, cost

    def _residual(
        self, qpos: np.ndarray, target: np.ndarray, weight: np.ndarray, reference: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """Stacked weighted marker residuals and proximal residuals, and the cost."""
        markers = self.marker_positions(qpos)
        mujoco.mj_differentiatePos(self.human.model, self._qvel, 1.0, reference, qpos)
        prior = np.sqrt(self.settings.prior_weight_m2) * self._qvel[self.independent]
        residual = np.concatenate([((markers - target) * weight).ravel(), prior])
        return residual, float(residual @ residual)

    def _bounded_step(
        self, hessian: np.ndarray, gradient: np.ndarray, damping: float, qpos: np.ndarray
    ) -> np.ndarray:
        """Levenberg–Marquardt step; coordinates at a bound whose step points out are held."""
        free = ~self.held
        scaled = hessian + damping * np.diag(np.diag(hessian))
        for _ in range(3):
            step = np.zeros(gradient.size)
            step[free] = -np.linalg.solve(scaled[np.ix_(free, free)], gradient[free])
            blocked = [
                column
                for column, adr, low, high in self._limited
                if free[column]
                and (
                    (qpos[adr] <= low + 1e-12 and step[column] < 0)
                    or (qpos[adr] >= high - 1e-12 and step[column] > 0)
                )
            ]
            if not blocked:
                return step
            free[blocked] = False
        return step

    def _integrate(self, qpos: np.ndarray, step: np.ndarray) -> np.ndarray:
        qvel = self.human.coupling.jacobian(qpos) @ step
        out = qpos.copy()
        mujoco.mj_integratePos(self.human.model, out, qvel, 1.0)
        return self.human.coupling.apply(out)

    def _clamp(self, qpos: np.ndarray) -> np.ndarray:
        out = qpos.copy()
        for _, adr, low, high in self._limited:
            out[adr] = min(max(out[adr], low), high)
        return self.human.coupling.apply(out)

    # -- a trial -----------------------------------------------------------------------

    def first_frame_start(self, target_m: np.ndarray, visible: np.ndarray) -> list[np.ndarray]:
        """Starts for the first frame: trunk aligned rigidly, arms down, forward, overhead."""
        model = self.human.model
        base = self.human.default_qpos()
        on_trunk = self.on_trunk
        use = visible & on_trunk if np.count_nonzero(visible & on_trunk) >= 3 else visible
        if np.count_nonzero(use) >= 3:
            rotation, translation = rigid_fit(self.marker_positions(base)[use], target_m[use])
            free = model.jnt_qposadr[model.joint(PELVIS_JOINT).id]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.ravel())
            new_quat = np.empty(4)
            mujoco.mju_mulQuat(new_quat, quat, base[free + 3 : free + 7])
            base[free : free + 3] = rotation @ base[free : free + 3] + translation
            base[free + 3 : free + 7] = new_quat
        starts = []
        for elevation in ARM_STARTS_RAD:
            qpos = base.copy()
            for side in ("r", "l"):
                qpos[model.jnt_qposadr[model.joint(f"shoulder_elv_{side}").id]] = elevation
                qpos[model.jnt_qposadr[model.joint(f"elv_angle_{side}").id]] = 1.2
                qpos[model.jnt_qposadr[model.joint(f"elbow_flexion_{side}").id]] = 0.5
            starts.append(self.human.coupling.apply(qpos))
        return starts

    def solve(
        self,
        markers_m: np.ndarray,
        times_s: np.ndarray | None = None,
        *,
        qpos_start: np.ndarray | None = None,
    ) -> IKResult:
        """Inverse kinematics of every frame.

        Args:
            markers_m: (n_frames, n_labels, 3) the trial's markers, in the order of the
                labels this solver was made with [m]; NaN where occluded.
            times_s: (n_frames,) frame times, used only in error messages [s].
            qpos_start: (n_frames, nq) a start for every frame (a previous solution);
                without it each frame starts from the one before.

        Raises:
            TrialError: a marker of the set is missing from the whole trial and leaves a
                segment unfixed, or a range of frames has no visible marker.
        """
        targets = np.asarray(markers_m, dtype=float)[:, self.columns]
        visible = np.all(np.isfinite(targets), axis=2)
        self._check_markers_present(visible.any(axis=0))
        _check_visibility(visible, times_s, self.human.marker_set.name)
        n_frames = targets.shape[0]
        out_qpos = np.empty((n_frames, self.human.model.nq))
        iterations = np.empty(n_frames, int)
        converged = np.empty(n_frames, bool)
        previous_rms = np.inf
        for frame in range(n_frames):
            if qpos_start is not None:
                starts = [qpos_start[frame]]
            elif frame == 0:
                starts = self.first_frame_start(targets[0], visible[0])
            else:
                starts = [out_qpos[frame - 1]]
            best = self._best_of(targets[frame], visible[frame], starts)
            rms = np.sqrt(best[3] / max(np.count_nonzero(visible[frame]), 1))
            far_start = len(starts) > 1
            if frame > 0 and rms > max(2.0 * previous_rms, self.settings.flag_rms_mm / 1000.0):
                restarts = self.first_frame_start(targets[frame], visible[frame])
                best = min(best, self._best_of(targets[frame], visible[frame], restarts), key=_cost)
                rms = np.sqrt(best[3] / max(np.count_nonzero(visible[frame]), 1))
                far_start = True
            if far_start:
                best = self._polished(targets[frame], visible[frame], best)
            out_qpos[frame], iterations[frame], converged[frame], _ = best
            previous_rms = rms
        errors = np.full(visible.shape, np.nan)
        for frame in range(n_frames):
            distance = np.linalg.norm(
                self.marker_positions(out_qpos[frame]) - targets[frame], axis=1
            )
            errors[frame, visible[frame]] = distance[visible[frame]]
        rms = np.sqrt(np.nanmean(errors**2, axis=1))
        worst = np.nanmax(errors, axis=1)
        flagged = ~converged | (rms > self.settings.flag_rms_mm / 1000.0)
        return IKResult(
            qpos=out_qpos,
            marker_labels=self.labels,
            marker_error_m=errors,
            rms_m=rms,
            max_m=worst,
            iterations=iterations,
            converged=converged,
            flagged=flagged,
            held_coordinates=self.held_coordinates,
        )

    def _best_of(
        self, target_m: np.ndarray, visible: np.ndarray, starts: list[np.ndarray]
    ) -> tuple[np.ndarray, int, bool, float]:
        """The lowest-cost `solve_frame` result over `starts` (each its own reference)."""
        return min(
            (self.solve_frame(target_m, visible, start, start) for start in starts), key=_cost
        )

    def _polished(
        self,
        target_m: np.ndarray,
        visible: np.ndarray,
        solution: tuple[np.ndarray, int, bool, float],
    ) -> tuple[np.ndarray, int, bool, float]:
        """Solve again from `solution` with itself as the reference.

        A fit from a distant start is pulled towards that start by the proximal term;
        one more pass from the solution removes that pull (it shrinks by the ratio of
        the proximal weight to the markers' stiffness, about 1e-3 for a forearm).
        """
        polished = self.solve_frame(target_m, visible, solution[0], solution[0])
        return (polished[0], solution[1] + polished[1], polished[2], polished[3])

    def _check_markers_present(self, seen: np.ndarray) -> None:
        """Refuse a trial whose missing markers leave a segment unfixed, naming them."""
        marker_set = self.human.marker_set
        present = {label for label, ok in zip(self.labels, seen, strict=True) if ok}
        missing = [m.label for m in marker_set.markers if m.label not in present]
        if not missing:
            return
        reduced = MarkerSet(
            name=marker_set.name,
            markers=tuple(m for m in marker_set.markers if m.label in present),
        )
        segments = body_segments(self.human.model)
        covered = {segments[m.body] for m in marker_set.markers if m.weight > 0}
        gaps = marker_set_gaps(reduced, self.human.model, covered=covered)
        if gaps:
            segment, available, needed = gaps[0]
            raise TrialError(
                f"Markers {', '.join(missing)} of the marker set {marker_set.name!r} are missing "
                f"from the whole trial, leaving {segment} with {available} of the {needed} "
                "markers it needs; label them in the file or use a marker set without them."
            )


def solve_ik(
    human: HumanModel,
    labels: tuple[str, ...],
    markers_m: np.ndarray,
    *,
    times_s: np.ndarray | None = None,
    settings: IKSettings | None = None,
) -> IKResult:
    """Inverse kinematics of a trial's markers (n_frames, n_labels, 3) [m] on `human`."""
    return MarkerIK(human, labels, settings=settings).solve(markers_m, times_s)


def _cost(solution: tuple[np.ndarray, int, bool, float]) -> float:
    return solution[3]


def _ancestor_dofs(model: mujoco.MjModel, body: int) -> np.ndarray:
    """(nv,) True for the dofs that move `body`."""
    mask = np.zeros(model.nv, bool)
    while body > 0:
        adr, num = model.body_dofadr[body], model.body_dofnum[body]
        mask[adr : adr + num] = True
        body = model.body_parentid[body]
    return mask


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising |R·source + t − target| (Kabsch).

    source, target: (k, 3) corresponding points.
    """
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    rotation = rotation_about_origin(source - source_mean, target - target_mean)
    return rotation, target_mean - rotation @ source_mean


def rotation_about_origin(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation R (3, 3) minimising |R·source − target| over (k, 3) points (Kabsch)."""
    u, _, vt = np.linalg.svd(target.T @ source)
    sign = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, sign]) @ vt


def _check_visibility(visible: np.ndarray, times_s: np.ndarray | None, set_name: str) -> None:
    """Refuse frames with no visible marker of the set, naming the first such range."""
    empty = ~visible.any(axis=1)
    if not empty.any():
        return
    first = int(np.argmax(empty))
    last = first
    while last + 1 < empty.size and empty[last + 1]:
        last += 1
    where = f"frames {first}–{last}"
    if times_s is not None:
        where += f" ({times_s[first]:.2f}–{times_s[last]:.2f} s)"
    raise TrialError(
        f"No marker of the set {set_name!r} is visible in {where}; trim the trial or fill "
        "the gap before inverse kinematics."
    )
