"""Fitting the model to a subject's markers: segment lengths and marker placement.

What OpenSim's Scale tool does with a static trial, in two steps:

1. **Segment scales** (`segment_scales_from_markers`): for each segment the marker
   set lists pairs for (``[scaling]``), the median distance between the two
   markers over the trial, against the same distance on the model, gives the
   segment's length factor. The model is then rebuilt with these factors
   (`Subject.segment_scales`): bones, joints, muscle paths and inertias follow.
2. **Marker registration** (`register_markers`): where each marker sits on its
   segment depends on the lab's placement and on the soft tissue under it. The
   model's marker positions move, in their bodies' frames, to the mean of the
   measured markers expressed in those frames over inverse-kinematics frames,
   and the inverse kinematics is solved again, a few times. At each inverse
   kinematics optimum the residuals have no component along the joint motions,
   so the update moves markers without shifting the joint angles.

Registration works on a static trial or, lacking one, on the movement trial
itself. Scaling needs a static trial with the arms hanging: pairs that span a
joint (acromion to elbow) shorten as the arm rises, so medians over a movement
are biased (on the bundled screwing trial, by 10 % for the upper arm).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.mocap.ik import IKSettings, MarkerIK, rigid_fit, rotation_about_origin
from exosim.mocap.ik_chunks import WARM_UP_FRAMES
from exosim.mocap.trial import Trial
from exosim.model import HumanModel, HumanOptions, load_human
from exosim.model.scaling import SCALE_RANGE, applied_segment_factors
from exosim.model.segments import body_segments

__all__ = [
    "Registration",
    "SubjectFit",
    "fit_subject",
    "register_markers",
    "registration_frames",
    "segment_scales_from_markers",
]

REGISTRATION_ITERATIONS = 4
REGISTRATION_FRAMES = 400  # frames the registration passes use, spread over the trial
APART_FROM = 4
"""How many times longer than the spread frames' warm-ups a trial is before their starts
are solved apart (`_starts_apart`; chosen: a cold start costs several warm frames)."""
IN_SEQUENCE_SPACING = 6
"""Spread frames at most this many frames apart (60 ms at 100 Hz) are solved first as a
sequence of their own, each from the fits before it, instead of from the whole trial's
fits (`_first_pass`; chosen: on the bundled trials, whose 400 spread frames are five or
six apart, every marker moves as after the whole trial's first pass to within 0.004 mm,
with a fifth of the frames solved)."""
MAX_MARKER_MOVE_M = 0.1  # chosen: a broad trunk moves its markers 70 mm, a mislabel far more


@dataclass(frozen=True)
class Registration:
    """Marker registration of a human model to a trial.

    Attributes:
        human: the model with its marker sites moved.
        moved_mm: marker label -> how far the marker moved [mm].
        rms_before_mm: mean RMS marker error of inverse kinematics before [mm].
        rms_after_mm: the same after registration [mm].
    """

    human: HumanModel
    moved_mm: dict[str, float]
    rms_before_mm: float
    rms_after_mm: float


@dataclass(frozen=True)
class SubjectFit:
    """The human model fitted to a subject's markers.

    Attributes:
        human: the scaled model, its markers registered.
        segment_scales: segment -> length factor found from the markers (empty if not scaled).
        registration: what the marker registration did, or None if it was not run.
    """

    human: HumanModel
    segment_scales: dict[str, float]
    registration: Registration | None


def fit_subject(
    options: HumanOptions,
    trial: Trial,
    *,
    scale: bool = True,
    register: bool = True,
    settings: IKSettings | None = None,
    progress: Callable[[int], None] | None = None,
) -> SubjectFit:
    """Scale the model's segments from `trial`'s marker pairs, then register its markers.

    Args:
        options: the model to start from (subject height and mass, marker set).
        trial: a static trial (needed to scale), or the movement trial itself, gap-filled
            and filtered.
        scale: find segment lengths from the marker set's ``[scaling]`` pairs.
        register: move the model's markers to where the trial puts them.
        settings: inverse-kinematics settings for the registration.
        progress: called with the frames the registration's inverse kinematics solved
            since its last call (`registration_frames` in all).
    """
    human = load_human(options)
    scales: dict[str, float] = {}
    if scale and human.marker_set.scaling_pairs:
        scales = segment_scales_from_markers(human, trial)
        if scales:
            subject = dataclasses.replace(
                options.subject, segment_scales=tuple(sorted(scales.items()))
            )
            human = load_human(dataclasses.replace(options, subject=subject))
    registration = (
        register_markers(human, trial, settings=settings, progress=progress) if register else None
    )
    return SubjectFit(
        human=registration.human if registration else human,
        segment_scales=scales,
        registration=registration,
    )


def segment_scales_from_markers(human: HumanModel, trial: Trial) -> dict[str, float]:
    """Segment name -> length factor (of the unscaled model) from the trial's marker pairs.

    Pairs with a marker missing from the trial are skipped; a segment with no usable
    pair keeps the model's factor and is left out of the result.

    Raises:
        TrialError: a factor outside the plausible range (a mislabelled marker).
    """
    model = human.model
    solver = MarkerIK(human, human.marker_set.labels)
    on_model = dict(zip(solver.labels, solver.marker_positions(human.default_qpos()), strict=True))
    applied = applied_segment_factors(model)
    factors = {}
    for segment, pairs in human.marker_set.scaling_pairs:
        ratios = []
        for a, b in pairs:
            if a not in trial.marker_labels or b not in trial.marker_labels:
                continue
            distance = np.linalg.norm(trial.marker(a) - trial.marker(b), axis=1)
            if np.count_nonzero(np.isfinite(distance)) == 0:
                continue
            ratios.append(np.nanmedian(distance) / np.linalg.norm(on_model[a] - on_model[b]))
        if not ratios:
            continue
        factor = applied[segment] * float(np.mean(ratios))
        low, high = SCALE_RANGE
        if not low <= factor <= high:
            raise TrialError(
                f"The markers of {segment} ({', '.join('–'.join(p) for p in pairs)}) give it a "
                f"length factor of {factor:.2f}, outside {low}–{high}; check their labels."
            )
        factors[segment] = factor
    return factors


def register_markers(
    human: HumanModel,
    trial: Trial,
    *,
    settings: IKSettings | None = None,
    iterations: int = REGISTRATION_ITERATIONS,
    max_frames: int = REGISTRATION_FRAMES,
    progress: Callable[[int], None] | None = None,
) -> Registration:
    """Move the model's marker sites to where the trial puts them on their segments.

    Args:
        human: the (scaled) model.
        trial: a static trial, or the movement trial itself (gap-filled and filtered).
        settings: inverse-kinematics settings.
        iterations: registration passes after the first inverse kinematics.
        max_frames: the passes use at most this many frames, evenly spread.
        progress: called with the frames solved since its last call.

    Returns:
        The registered model (a copy; `human` is unchanged) and what moved.

    Raises:
        TrialError: a marker would move more than 100 mm (most likely a mislabel).
    """
    model = copy.copy(human.model)
    registered = dataclasses.replace(human, model=model)
    solver = MarkerIK(registered, trial.marker_labels, settings=settings)
    frames = _registration_frames(trial.n_frames, max_frames)
    markers = trial.markers_m[frames]
    targets = markers[:, solver.columns]
    original = model.site_pos[solver.sites].copy()
    first = _first_pass(trial.n_frames, frames)
    if first == "sequence":
        before = solver.solve(markers, trial.times_s[frames], progress=progress)
    else:
        if first == "apart":
            fits = solver.solve_apart(trial.markers_m, frames, trial.times_s, progress=progress)
            qpos = fits.qpos
        else:
            qpos = solver.solve(trial.markers_m, trial.times_s, progress=progress).qpos_at(frames)
        before = solver.solve(markers, qpos_start=qpos, progress=progress)
    result = before
    data = mujoco.MjData(model)
    segments = body_segments(model)
    segment_of = [segments[model.body(b).name] for b in solver.bodies]
    for _ in range(iterations):
        local = np.zeros((solver.sites.size, 3))
        count = np.zeros(solver.sites.size)
        poses = result.qpos
        for frame in range(frames.size):
            data.qpos[:] = poses[frame]
            mujoco.mj_kinematics(model, data)
            visible = np.all(np.isfinite(targets[frame]), axis=1)
            bodies = solver.bodies[visible]
            rotation = data.xmat[bodies].reshape(-1, 3, 3)
            offset = targets[frame, visible] - data.xpos[bodies]
            local[visible] += np.einsum("kji,kj->ki", rotation, offset)
            count[visible] += 1
        seen = count > 0
        proposed = model.site_pos[solver.sites].copy()
        proposed[seen] = local[seen] / count[seen, None]
        model.site_pos[solver.sites] = _without_trunk_turn(original, proposed, segment_of)
        result = solver.solve(markers, qpos_start=poses, progress=progress)
    moved = np.linalg.norm(model.site_pos[solver.sites] - original, axis=1)
    if moved.max() > MAX_MARKER_MOVE_M:
        worst = solver.labels[int(np.argmax(moved))]
        held = (
            " (the trunk, with fewer than three markers, is held upright: a trunk leaning far "
            "in the trial, or a file whose vertical is not z, see --up-axis, moves them)"
            if solver.trunk_held
            else ""
        )
        raise TrialError(
            f"Registration would move marker {worst} by {moved.max() * 1000:.0f} mm on its "
            f"segment; check its label in the trial, or register on a static trial{held}."
        )
    return Registration(
        human=registered,
        moved_mm={label: float(m * 1000.0) for label, m in zip(solver.labels, moved, strict=True)},
        rms_before_mm=float(np.nanmean(before.rms_m)) * 1000.0,
        rms_after_mm=float(np.nanmean(result.rms_m)) * 1000.0,
    )


def registration_frames(n_frames: int) -> int:
    """Frames the inverse kinematics of `register_markers` solves on an `n_frames` trial
    (warm-ups not counted): the spread frames once per pass and once before, that first
    time from the fits of the whole trial or of the spread frames apart when
    `_first_pass` says so."""
    frames = _registration_frames(n_frames, REGISTRATION_FRAMES)
    first = {"sequence": 0, "apart": frames.size, "whole": n_frames}
    return first[_first_pass(n_frames, frames)] + (REGISTRATION_ITERATIONS + 1) * frames.size


def _first_pass(n_frames: int, frames: np.ndarray) -> str:
    """How the spread `frames` of an `n_frames` trial are first fitted: ``sequence``, as
    a sequence of their own, when no two are more than `IN_SEQUENCE_SPACING` frames
    apart; else ``apart``, each after a warm-up of its own (`_starts_apart`), or
    ``whole``, from the fits of the whole trial."""
    if int(np.diff(frames).max(initial=0)) <= IN_SEQUENCE_SPACING:
        return "sequence"
    return "apart" if _starts_apart(n_frames, frames.size) else "whole"


def _starts_apart(n_frames: int, spread: int) -> bool:
    """Whether the passes' starts are the spread frames' fits each after a warm-up of its
    own (`MarkerIK.solve_apart`) rather than those of the whole trial's sequence: when
    the trial is `APART_FROM` times longer than the frames they solve."""
    return n_frames > APART_FROM * spread * (WARM_UP_FRAMES + 1)


def _registration_frames(n_frames: int, max_frames: int) -> np.ndarray:
    """The frames the registration passes use: at most `max_frames`, evenly spread."""
    return np.unique(np.linspace(0, n_frames - 1, max_frames).astype(int))


def _without_trunk_turn(
    original: np.ndarray, proposed: np.ndarray, segment_of: list[str]
) -> np.ndarray:
    """`proposed` marker positions (k, 3) [m] with the pelvis's and thorax's turns undone.

    Turning all of the pelvis's markers together, or all of the thorax's, is
    indistinguishable from turning that segment with the three-axis joint below it
    taking up the difference (the lumbar joint for the pelvis, the shoulder for the
    thorax): registration must not do it, or it would shift those joints' angles.
    Arm segments have no such freedom (the elbow and wrist cannot take up a turn of
    the upper arm or forearm), so their markers move freely. Positions are in each
    marker's body frame; the thorax's joint is at its origin, so its best rotation
    about the origin (Kabsch, no translation) is taken out; the pelvis has a free
    joint, so its best rigid motion is.
    """
    out = proposed.copy()
    for segment in set(segment_of):
        rows = [i for i, s in enumerate(segment_of) if s == segment]
        if len(rows) < 2 or segment not in ("pelvis", "thorax"):
            continue
        if segment == "pelvis":
            rotation, translation = rigid_fit(original[rows], proposed[rows])
            out[rows] = (proposed[rows] - translation) @ rotation
        else:
            out[rows] = proposed[rows] @ rotation_about_origin(original[rows], proposed[rows])
    return out
