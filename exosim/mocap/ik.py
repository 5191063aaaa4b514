"""Marker-based inverse kinematics of a trial: joint angles from marker trajectories.

Frame after frame, a weighted least-squares fit of the model's marker sites to the
measured markers (`exosim.mocap.ik_frame`: Levenberg–Marquardt in the independent
coordinates, so the scapulohumeral couplings hold exactly, as with OpenSim's
CoordinateCouplerConstraint; joint limits kept). Each frame starts where the previous
frames lead (a cubic through the last four, continued) and a small proximal term
pulls it towards the previous frame, so that coordinates the markers do not see stay
put. The first frame starts from a rigid fit of the trunk and pelvis markers and
tries the arms down, forward and overhead, keeping the best; so does a frame whose
error jumps.

A trunk (pelvis and thorax) with fewer than three markers has no orientation of its
own in the data: the arms' angles and the trunk's tilt would trade against each other
from frame to frame. It is then held upright, its tilt and list not fitted, so that
the arms' angles are relative to an upright trunk; its position is fitted. Its turn
about the vertical is fitted in the frames that see two or more markers on the trunk
and shoulder girdles, and carried from the frame before in the others (a first
frame starts from `trunk_heading`: those markers, or all if it sees fewer than two,
laid on the model's in the horizontal plane). A trial in which fewer than half the
frames see two such markers is refused.

On the bundled trial a frame takes one iteration: about 40 numpy and MuJoCo calls,
whose call overhead bounds the speed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.mocap.ik_chunks import TrialFits, fit_frames_apart, fit_in_chunks
from exosim.mocap.ik_frame import EXTRAPOLATION, FrameFit, FrameSolver, IKSettings
from exosim.mocap.marker_kinematics import ancestor_dofs
from exosim.model.coupling import CoupledCoordinates
from exosim.model.human import LUMBAR_JOINTS, PELVIS_JOINT, HumanModel, marker_set_gaps
from exosim.model.markerset import MarkerSet
from exosim.model.segments import MARKERS_TO_FIX, body_segments, segment_kind

__all__ = ["IKResult", "IKSettings", "MarkerIK", "solve_ik"]

ARM_STARTS_RAD = (0.3, 1.6, 2.6)  # shoulder elevation of the first-frame starts
TRUNK_SEGMENTS = ("pelvis", "thorax")  # segment names of exosim.model.segments
HEADING_SEGMENTS = ("pelvis", "thorax", "shoulder")  # segment kinds that show the heading
TRUNK_MARKERS_TO_ORIENT = 3  # points that fix a rigid body's orientation
HELD_TRUNK = "pelvis tilt and list"  # how held_coordinates names the upright trunk's hold
MIN_HEADING_FRAMES = 0.5
"""The share of frames that must show the upright trunk's heading (chosen: in the other
frames it is carried from the frame before, so it must rest on most of them)."""
VISIBILITY_FRAMES = 10_000  # frames whose visibility is found at once (a bounded copy)


@dataclass(frozen=True)
class IKResult:
    """Inverse kinematics of a trial.

    Attributes:
        independent_qpos: (n_frames, n) the generalized positions' entries no coupling
            sets (`CoupledCoordinates.independent_qpos`); `qpos` and `qpos_at` expand
            them.
        coupling: the couplings that set the other entries.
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

    independent_qpos: np.ndarray
    coupling: CoupledCoordinates
    marker_labels: tuple[str, ...]
    marker_error_m: np.ndarray
    rms_m: np.ndarray
    max_m: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    flagged: np.ndarray
    held_coordinates: tuple[str, ...]

    @property
    def qpos(self) -> np.ndarray:
        """(n_frames, nq) generalized positions, couplings satisfied (made at each call)."""
        return self.coupling.expand(self.independent_qpos)

    def qpos_at(self, frames: slice | np.ndarray) -> np.ndarray:
        """(len(frames), nq) the generalized positions of `frames` (a slice or indices)."""
        return self.coupling.expand(self.independent_qpos[frames])


class MarkerIK(FrameSolver):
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
        self.dof_mask = np.array([ancestor_dofs(model, b) for b in self.bodies])  # (k, nv)
        coupling = human.coupling
        self.independent = coupling.independent_dofs
        segments = body_segments(model)
        self.on_trunk = np.array(  # (k,) markers on the pelvis or thorax
            [segments.get(model.body(b).name, "") in TRUNK_SEGMENTS for b in self.bodies]
        )
        self.shows_heading = np.array(  # (k,) markers on the trunk or a shoulder girdle
            [
                segment_kind(segments.get(model.body(b).name, "")) in HEADING_SEGMENTS
                for b in self.bodies
            ]
        )
        self.trunk_held = np.count_nonzero(self.on_trunk) < TRUNK_MARKERS_TO_ORIENT
        rotation = model.jnt_dofadr[model.joint(PELVIS_JOINT).id] + np.arange(3, 6)
        self._trunk_columns = [  # the pelvis's rotations about its x, y (up) and z
            int(np.flatnonzero(self.independent == dof)[0]) for dof in rotation
        ]
        self.held = self._held_columns(segments)
        self._measured_arms = tuple(
            side for side in ("r", "l") if f"shoulder_elv_{side}" not in self.held_coordinates
        )
        super().__init__(human, self.sites, self.weights, self.held, self.settings)

    def _held_columns(self, segments: dict[str, str]) -> np.ndarray:
        """(n_independent,) coordinates the markers cannot determine, held where they start.

        A coordinate no marker depends on (an arm without markers) is held, and so is
        the lumbar joint when the pelvis carries fewer than three markers: the trunk
        then moves as one body on the pelvis's free joint. That body's rotation is held
        upright when it carries fewer than three markers (`trunk_held`).
        """
        model = self.human.model
        jacobian = self.human.coupling.jacobian(self.human.default_qpos())
        held = ~((self.dof_mask.astype(float) @ np.abs(jacobian)) > 0).any(axis=0)
        on_pelvis = sum(segments.get(model.body(b).name) == "pelvis" for b in self.bodies)
        if on_pelvis < MARKERS_TO_FIX["pelvis"]:
            for column, dof in enumerate(self.independent):
                if model.joint(model.dof_jntid[dof]).name in LUMBAR_JOINTS:
                    held[column] = True
        if self.trunk_held:  # its tilt and list (its heading, about its y: `_hold_heading`)
            held[[self._trunk_columns[0], self._trunk_columns[2]]] = True
        return held

    @property
    def held_coordinates(self) -> tuple[str, ...]:
        """Names of the joints whose coordinates are held (see `_held_columns`)."""
        model = self.human.model
        names = [model.joint(model.dof_jntid[d]).name for d in self.independent[self.held]]
        return tuple(HELD_TRUNK if n == PELVIS_JOINT else n for n in dict.fromkeys(names))

    # -- a trial -----------------------------------------------------------------------

    def first_frame_start(
        self, target_m: np.ndarray, visible: np.ndarray, previous: np.ndarray | None = None
    ) -> list[np.ndarray]:
        """Starts for the first frame: trunk aligned rigidly (held upright: turned about
        the vertical as `trunk_heading` finds, or as in the `previous` frame's qpos when
        its heading is held, and placed), the arms with markers down, forward, overhead."""
        model = self.human.model
        base = self.human.default_qpos()
        on_trunk = self.on_trunk
        use = visible & on_trunk if np.count_nonzero(visible & on_trunk) >= 3 else visible
        rotation = None
        free = model.jnt_qposadr[model.joint(PELVIS_JOINT).id]
        if self.trunk_held:
            heading = visible & self.shows_heading
            use = heading if np.count_nonzero(heading) >= 2 else visible
            at_default = self.marker_positions(base)[use]
            if previous is not None and np.count_nonzero(heading) < 2:
                rotation = _turn_between(base[free + 3 : free + 7], previous[free + 3 : free + 7])
            else:
                turn = trunk_heading(at_default[:, :2], target_m[None, use, :2], use[None, use])
                rotation = turned_about_vertical(turn)
            translation = (target_m[use] - at_default @ rotation.T).mean(axis=0)
        elif np.count_nonzero(use) >= 3:
            rotation, translation = rigid_fit(self.marker_positions(base)[use], target_m[use])
        if rotation is not None:
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.ravel())
            new_quat = np.empty(4)
            mujoco.mju_mulQuat(new_quat, quat, base[free + 3 : free + 7])
            base[free : free + 3] = rotation @ base[free : free + 3] + translation
            base[free + 3 : free + 7] = new_quat
        starts = []
        for elevation in ARM_STARTS_RAD:
            qpos = base.copy()
            for side in self._measured_arms:  # an arm without markers stays as it stands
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
        progress: Callable[[int], None] | None = None,
    ) -> IKResult:
        """Inverse kinematics of every frame.

        Args:
            markers_m: (n_frames, n_labels, 3) the trial's markers, in the order of the
                labels this solver was made with [m]; NaN where occluded.
            times_s: (n_frames,) frame times, used only in error messages [s].
            qpos_start: (n_frames, nq) a start for every frame (a previous solution);
                without it each frame starts from the ones before.
            progress: called with the number of frames solved since its last call.

        Raises:
            TrialError: a marker of the set is missing from the whole trial and leaves a
                segment unfixed, or a range of frames has no visible marker.
        """
        markers_m = np.asarray(markers_m, dtype=float)
        visible = self._checked_visibility(markers_m, times_s)
        fits = fit_in_chunks(
            self,
            markers_m,
            visible,
            workers=self.settings.workers,
            qpos_start=qpos_start,
            progress=progress,
        )
        return self._result(fits)

    def solve_apart(
        self,
        markers_m: np.ndarray,
        frames: np.ndarray,
        times_s: np.ndarray | None = None,
        *,
        progress: Callable[[int], None] | None = None,
    ) -> IKResult:
        """Inverse kinematics of the trial's `frames` alone (increasing indices), each
        after a warm-up of its own (`exosim.mocap.ik_chunks.fit_frames_apart`): for frames
        spread over a long trial, the fits `solve` gives them, to within the step
        tolerance, without the frames between. Arguments and errors as `solve`'s;
        `progress` counts the frames fitted."""
        markers_m = np.asarray(markers_m, dtype=float)
        visible = self._checked_visibility(markers_m, times_s)
        fits = fit_frames_apart(
            self, markers_m, visible, frames, workers=self.settings.workers, progress=progress
        )
        return self._result(fits)

    def _hold_heading(self, seen: np.ndarray) -> None:
        """Hold the upright trunk's heading in a frame that sees (`seen`, (k,)) fewer than
        two markers on the trunk and shoulder girdles; fit it in the others."""
        if not self.trunk_held:
            return
        held = self.held.copy()
        held[self._trunk_columns[1]] = np.count_nonzero(seen & self.shows_heading) < 2
        self.hold(held)

    def _checked_visibility(self, markers_m: np.ndarray, times_s: np.ndarray | None) -> np.ndarray:
        """(n_frames, k) which markers each frame sees, the trial checked (`solve`'s
        errors) and the model's sites synced."""
        visible = _visible(markers_m, self.columns)
        self._check_markers_present(visible.any(axis=0))
        _check_visibility(visible, times_s, self.human.marker_set.name)
        self._check_heading_seen(visible)
        self.kinematics.sync_sites()
        return visible

    def _check_heading_seen(self, visible: np.ndarray) -> None:
        """Refuse a trial whose upright trunk's heading rests on too few frames: under
        `MIN_HEADING_FRAMES` of them see two markers on the trunk and shoulder girdles."""
        if not self.trunk_held:
            return
        seen = float(np.mean(visible[:, self.shows_heading].sum(axis=1) >= 2))
        if seen >= MIN_HEADING_FRAMES:
            return
        labels = ", ".join(np.array(self.labels)[self.shows_heading]) or "none"
        shown = (
            f"only {seen:.0%} of the frames see two of them; fill their gaps, or"
            if np.count_nonzero(self.shows_heading) >= 2
            else "two are needed;"
        )
        raise TrialError(
            f"The marker set {self.human.marker_set.name!r} puts fewer than three markers on "
            f"the trunk, so the trunk is held upright and turned as its and the shoulder "
            f"girdles' markers ({labels}) show, but {shown} use a marker set with three "
            "markers on the trunk."
        )

    def fit_frames(
        self,
        frames: Iterable[tuple[np.ndarray, np.ndarray]],
        *,
        qpos_start: np.ndarray | None = None,
    ) -> Iterator[FrameFit]:
        """Fit frame after frame (the markers' columns already chosen, checked, synced),
        each fit yielded as it is made.

        Args:
            frames: each frame's (k, 3) targets [m] and (k,) visibility, in order.
            qpos_start: (n_frames, nq) a start for every frame.

        Without `qpos_start`, the first frame tries `first_frame_start`'s poses, and
        each later frame starts where the frames before it lead (`_extrapolated`), or
        from the last when that one fitted poorly, and is pulled towards the last; a
        frame whose error jumps tries the first frame's poses as well.
        """
        recent: list[np.ndarray] = []  # the last frames' solutions, oldest first
        since_restart = 0  # frames fitted since the last one from distant starts
        previous_rms = np.inf
        for frame, (target, seen) in enumerate(frames):
            self._hold_heading(seen)
            if qpos_start is not None:
                best = self.solve_frame(target, seen, qpos_start[frame], qpos_start[frame])
                far_start = False
            elif frame == 0:
                best, far_start = (
                    self._best_of(target, seen, self.first_frame_start(target, seen)),
                    True,
                )
            else:
                # A poor fit (RMS over the flag threshold) may jump between nearby
                # minima; its frames are no trend to continue, so start from the last.
                smooth = previous_rms <= self.settings.flag_rms_mm / 1000.0
                depth = min(since_restart, len(EXTRAPOLATION)) if smooth else 1
                last = recent[-depth:]
                best = self.solve_frame(target, seen, self._extrapolated(last), last[-1])
                far_start = False
            rms = np.sqrt(best.cost / max(np.count_nonzero(seen), 1))
            if frame > 0 and rms > max(2.0 * previous_rms, self.settings.flag_rms_mm / 1000.0):
                restarts = self.first_frame_start(target, seen, recent[-1])
                best = min(best, self._best_of(target, seen, restarts), key=_cost)
                rms = np.sqrt(best.cost / max(np.count_nonzero(seen), 1))
                far_start = True
            if far_start:
                best = self._polished(target, seen, best)
            recent = [*recent[1 - len(EXTRAPOLATION) :], best.qpos]
            since_restart = 1 if far_start else since_restart + 1
            previous_rms = rms
            yield best

    def _result(self, fits: TrialFits) -> IKResult:
        """The trial's result from its frames' fits."""
        flagged = ~fits.converged | (fits.rms_m > self.settings.flag_rms_mm / 1000.0)
        return IKResult(
            independent_qpos=fits.independent_qpos,
            coupling=self.human.coupling,
            marker_labels=self.labels,
            marker_error_m=fits.marker_error_m,
            rms_m=fits.rms_m,
            max_m=fits.max_m,
            iterations=fits.iterations,
            converged=fits.converged,
            flagged=flagged,
            held_coordinates=self.held_coordinates,
        )

    def _best_of(
        self, target_m: np.ndarray, visible: np.ndarray, starts: list[np.ndarray]
    ) -> FrameFit:
        """The lowest-cost `solve_frame` result over `starts` (each its own reference)."""
        return min(
            (self.solve_frame(target_m, visible, start, start) for start in starts), key=_cost
        )

    def _polished(
        self,
        target_m: np.ndarray,
        visible: np.ndarray,
        solution: FrameFit,
    ) -> FrameFit:
        """Solve again from `solution` with itself as the reference.

        A fit from a distant start is pulled towards that start by the proximal term;
        one more pass from the solution removes that pull (it shrinks by the ratio of
        the proximal weight to the markers' stiffness, about 1e-3 for a forearm).
        """
        polished = self.solve_frame(target_m, visible, solution.qpos, solution.qpos)
        return polished._replace(iterations=solution.iterations + polished.iterations)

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


def _cost(solution: FrameFit) -> float:
    return solution.cost


def trunk_heading(model_xy: np.ndarray, trial_xy: np.ndarray, visible: np.ndarray) -> float:
    """The turn about the vertical [rad] that best lays markers' horizontal positions in
    the model (k, 2) [m] on the trial's (n_frames, k, 2) [m]: in each frame that sees
    (`visible`, (n_frames, k)) two or more of them, the least-squares angle about their
    centroids (2-D Kabsch: the argument of Σ conj(model)·trial, points as complex
    numbers); the frames' angles averaged as unit vectors. 0 if no frame sees two."""
    model = model_xy[:, 0] + 1j * model_xy[:, 1]
    total = 0j
    for start in range(0, visible.shape[0], VISIBILITY_FRAMES):
        rows = slice(start, start + VISIBILITY_FRAMES)
        seen = visible[rows] & (visible[rows].sum(axis=1, keepdims=True) >= 2)
        trial = trial_xy[rows, :, 0] + 1j * trial_xy[rows, :, 1]
        turns = (np.conj(_centred(model, seen)) * _centred(trial, seen)).sum(axis=1)
        size = np.abs(turns)
        total += (turns[size > 0] / size[size > 0]).sum()
    return float(np.angle(total)) if total else 0.0


def turned_about_vertical(angle: float) -> np.ndarray:
    """(3, 3) the rotation by `angle` [rad] about world z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _turn_between(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation taking orientation `start` to `end` (quaternions, w x y z)."""
    rotations = []
    for quat in (start, end):
        matrix = np.empty(9)
        mujoco.mju_quat2Mat(matrix, quat)
        rotations.append(matrix.reshape(3, 3))
    return rotations[1] @ rotations[0].T


def _centred(points: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Complex points (k,) or (n, k) less the centroid of those `seen` (n, k) in each
    frame; 0 where not seen."""
    points = np.where(seen, np.broadcast_to(points, seen.shape), 0)
    count = np.maximum(seen.sum(axis=1, keepdims=True), 1)
    return np.where(seen, points - points.sum(axis=1, keepdims=True) / count, 0)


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


def _visible(markers_m: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """(n_frames, k) whether each of the `columns`' markers has a position in a frame,
    found `VISIBILITY_FRAMES` frames at a time."""
    visible = np.empty((markers_m.shape[0], columns.size), bool)
    for start in range(0, markers_m.shape[0], VISIBILITY_FRAMES):
        rows = slice(start, start + VISIBILITY_FRAMES)
        visible[rows] = np.isfinite(markers_m[rows, columns]).all(axis=2)
    return visible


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
