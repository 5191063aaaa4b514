"""A trial's joint motion: q, q̇, q̈ from markers (through inverse kinematics) or a .mot.

Markers: short gaps filled by spline, a zero-lag low-pass, then inverse
kinematics (`exosim.mocap.ik`); markers still missing after the fill take no part
in that frame's fit. Joint angles (a .mot's, or the inverse kinematics'): the named
coordinates are low-pass filtered (the same zero-lag Butterworth), then differentiated
by central differences (`mj_differentiatePos`, so that the pelvis's rotation is
differentiated on the rotation group); the first and last frames use one-sided
differences. Both motions are made a run of frames at a time (`AngleMotion`,
`MarkerMotion`), so a long trial never holds its whole q̇ and q̈.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.mocap.ik import IKResult, IKSettings, MarkerIK
from exosim.mocap.markers import (
    DEFAULT_MAX_GAP_S,
    fill_gaps,
    lowpass_in_place,
    lowpass_settling_frames,
)
from exosim.mocap.opensim_files import JointAngles
from exosim.mocap.trial import Trial
from exosim.model import HumanModel
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos, qpos_from_coordinates

__all__ = [
    "AngleMotion",
    "MarkerMotion",
    "MotionProcessing",
    "TrialKinematics",
    "angle_motion",
    "clean_markers",
    "differentiate",
    "kinematics_from_angles",
    "kinematics_from_markers",
    "marker_motion",
]

DIFFERENCE_MARGIN = 2
"""Frames of the trial taken on each side of a `MarkerMotion` run: its differences
reach one (q̇ and q̈ of a frame are of the frames next to it), and with two even a
one-frame run has the 3 frames differentiating needs."""
COORDINATE_FRAMES = 10_000
"""Frames whose coordinates are found from the inverse kinematics at once (a bounded
(frames, nq) copy)."""


@dataclass(frozen=True)
class MotionProcessing:
    """How markers and joint angles are cleaned before use.

    Attributes:
        max_gap_s: longest marker gap filled by spline [s]; longer gaps stay out.
        marker_cutoff_hz: low-pass cut-off for markers [Hz] (zero-lag, 4th order).
        angle_cutoff_hz: low-pass cut-off for joint angles before differentiation [Hz].
        ik: inverse-kinematics settings.
    """

    max_gap_s: float = DEFAULT_MAX_GAP_S
    marker_cutoff_hz: float = 6.0
    angle_cutoff_hz: float = 6.0
    ik: IKSettings = field(default_factory=IKSettings)

    def __post_init__(self) -> None:
        if not self.max_gap_s >= 0.0:
            raise TrialError(f"max_gap_s must be zero or positive, not {self.max_gap_s}.")
        for name in ("marker_cutoff_hz", "angle_cutoff_hz"):
            if not getattr(self, name) > 0.0:
                raise TrialError(f"{name} must be positive, not {getattr(self, name)}.")


@dataclass(frozen=True)
class TrialKinematics:
    """Joint motion of a trial on the human model.

    Attributes:
        times_s: (n_frames,) [s].
        qpos: (n_frames, nq) positions, couplings satisfied.
        qvel: (n_frames, nv) velocities (MuJoCo's convention) [rad/s, m/s].
        qacc: (n_frames, nv) accelerations [rad/s², m/s²].
        ik: the inverse kinematics result, or None when angles were given.
    """

    times_s: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ik: IKResult | None

    @classmethod
    def times_only(cls, times_s: np.ndarray, ik: IKResult | None) -> TrialKinematics:
        """A motion's times and inverse kinematics without its coordinates (zero
        columns): what the summary of a trial compared in runs keeps."""
        empty = np.empty((times_s.size, 0))
        return cls(times_s=times_s, qpos=empty, qvel=empty, qacc=empty, ik=ik)

    def frames(self, start: int, stop: int) -> TrialKinematics:
        """Frames [start, stop) of the motion, without the inverse kinematics' result."""
        rows = slice(start, stop)
        return TrialKinematics(
            self.times_s[rows], self.qpos[rows], self.qvel[rows], self.qacc[rows], ik=None
        )

    def angles(self, model: mujoco.MjModel) -> JointAngles:
        """The positions as named coordinates [m, rad] (as a .mot file holds them)."""
        return JointAngles(
            names=coordinate_names(model),
            times_s=self.times_s,
            values=coordinates_from_qpos(model, self.qpos),
        )


def differentiate(
    model: mujoco.MjModel, qpos: np.ndarray, rate_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """(qvel, qacc), each (n_frames, nv), of a position trajectory (n_frames, nq).

    Central differences inside, one-sided at the ends; needs at least 3 frames.
    """
    n = qpos.shape[0]
    if n < 3:
        raise TrialError(f"A trial needs at least 3 frames to differentiate, not {n}.")
    dt = 1.0 / rate_hz
    step = np.empty((n - 1, model.nv))  # qpos[i+1] ⊖ qpos[i] / dt
    for i in range(n - 1):
        mujoco.mj_differentiatePos(model, step[i], dt, qpos[i], qpos[i + 1])
    qvel = np.empty((n, model.nv))
    qvel[1:-1] = 0.5 * (step[:-1] + step[1:])
    qvel[0], qvel[-1] = step[0], step[-1]
    qacc = np.empty_like(qvel)
    qacc[1:-1] = (step[1:] - step[:-1]) / dt
    qacc[0], qacc[-1] = qacc[1], qacc[-2]
    return qvel, qacc


def _smoothed(human: HumanModel, qpos: np.ndarray, rate_hz: float, cutoff_hz: float) -> np.ndarray:
    """`qpos` with every named coordinate low-pass filtered, couplings re-applied."""
    model = human.model
    coordinates = coordinates_from_qpos(model, qpos)
    _filter_coordinates(coordinates, rate_hz, cutoff_hz)
    return qpos_from_coordinates(
        model, human.coupling, coordinate_names(model), coordinates, default_qpos=qpos[0]
    )


def _filter_coordinates(coordinates: np.ndarray, rate_hz: float, cutoff_hz: float) -> None:
    """(n_frames, n) `coordinate_names`' values low-pass filtered in place, the pelvis
    angles unwrapped first."""
    rotations = slice(3, 6)
    coordinates[:, rotations] = np.unwrap(coordinates[:, rotations], axis=0)
    lowpass_in_place(coordinates, rate_hz=rate_hz, cutoff_hz=cutoff_hz)


def clean_markers(
    trial: Trial, processing: MotionProcessing | None = None, *, in_place: bool = False
) -> Trial:
    """`trial` with short gaps filled and markers low-pass filtered, in one copy of its
    markers or, with `in_place`, in `trial`'s own (for a trial not needed as it was)."""
    processing = processing or MotionProcessing()
    filled, _ = fill_gaps(
        trial.markers_m,
        rate_hz=trial.rate_hz,
        max_gap_s=processing.max_gap_s,
        in_place=in_place,
    )
    lowpass_in_place(filled, rate_hz=trial.rate_hz, cutoff_hz=processing.marker_cutoff_hz)
    return dataclasses.replace(trial, markers_m=filled)


def _check_finite(angles: JointAngles) -> None:
    """Refuse a coordinate that is not a number in some rows, naming it and the times."""
    for column, name in enumerate(angles.names):
        bad = ~np.isfinite(angles.values[:, column])
        if bad.any():
            times = angles.times_s[bad]
            raise TrialError(
                f"The joint angles' column {name} is not a number in {int(bad.sum())} rows "
                f"(t = {times[0]:g}–{times[-1]:g} s); fill or remove those rows, or drop the "
                "column."
            )


@dataclass(frozen=True)
class AngleMotion:
    """A joint-angle trial's motion, made into q, q̇, q̈ a run of frames at a time.

    A run is filtered and differentiated with `margin` frames of the trial on each
    side (fewer at the trial's ends), enough for the low-pass's start-up transient
    to decay (`lowpass_settling_frames`): a run's frames equal those of the whole
    trial's kinematics to 1e-13 relative, and a long trial never needs its whole
    q, q̇, q̈ at once.

    Attributes:
        angles: the trial's named coordinates, checked (`angle_motion`).
        rate_hz: its frame rate [Hz].
        margin: frames of context on each side of a run.
    """

    human: HumanModel
    angles: JointAngles
    processing: MotionProcessing
    rate_hz: float
    margin: int

    @property
    def times_s(self) -> np.ndarray:
        """(n_frames,) [s]."""
        return self.angles.times_s

    def frames(self, start: int, stop: int) -> TrialKinematics:
        """The kinematics of frames [start, stop)."""
        low = max(start - self.margin, 0)
        high = min(stop + self.margin, self.times_s.size)
        qpos = qpos_from_coordinates(
            self.human.model,
            self.human.coupling,
            self.angles.names,
            self.angles.values[low:high],
            default_qpos=self.human.default_qpos(),
        )
        qpos = _smoothed(self.human, qpos, self.rate_hz, self.processing.angle_cutoff_hz)
        rows = slice(start - low, stop - low)
        return _differentiated(self.human.model, qpos, self.rate_hz, rows, self.times_s[start:stop])

    @property
    def ik(self) -> None:
        """No inverse kinematics made this motion."""
        return None


@dataclass(frozen=True)
class MarkerMotion:
    """A marker trial's motion: its inverse kinematics' coordinates filtered once, for
    the whole trial, and made into q, q̇, q̈ a run of frames at a time (a run's frames
    equal the whole trial's kinematics bit for bit: after the filter all is frame by
    frame but the differences, which the `DIFFERENCE_MARGIN` frames on each side cover).

    Attributes:
        human: the model the inverse kinematics fitted.
        ik: the inverse kinematics of the whole trial.
        times_s: (n_frames,) the trial's frame times [s].
        rate_hz: its frame rate [Hz].
        names: the coordinates no coupling sets (of `coordinate_names`).
        filtered: (n_frames, len(names)) their low-pass filtered values [m, rad].
        default_qpos: (nq,) what no coordinate sets (the first frame's pose).
    """

    human: HumanModel
    ik: IKResult
    times_s: np.ndarray
    rate_hz: float
    names: tuple[str, ...]
    filtered: np.ndarray
    default_qpos: np.ndarray

    def frames(self, start: int, stop: int) -> TrialKinematics:
        """The kinematics of frames [start, stop) (without the inverse kinematics)."""
        low = max(start - DIFFERENCE_MARGIN, 0)
        high = min(stop + DIFFERENCE_MARGIN, self.times_s.size)
        model = self.human.model
        qpos = qpos_from_coordinates(
            model,
            self.human.coupling,
            self.names,
            self.filtered[low:high],
            default_qpos=self.default_qpos,
        )
        rows = slice(start - low, stop - low)
        return _differentiated(model, qpos, self.rate_hz, rows, self.times_s[start:stop])


def _differentiated(
    model: mujoco.MjModel, qpos: np.ndarray, rate_hz: float, rows: slice, times_s: np.ndarray
) -> TrialKinematics:
    """The kinematics of a run at `times_s` from the poses `qpos` of the run with frames
    on either side: all differentiated, then the run's `rows` kept."""
    qvel, qacc = differentiate(model, qpos, rate_hz)
    return TrialKinematics(
        times_s=times_s, qpos=qpos[rows], qvel=qvel[rows], qacc=qacc[rows], ik=None
    )


def angle_motion(
    human: HumanModel, angles: JointAngles, *, processing: MotionProcessing | None = None
) -> AngleMotion:
    """The motion of named coordinates (a .mot file), skipping inverse kinematics.

    Raises:
        TrialError: fewer than 3 frames, times not evenly spaced, a value not a
            number, or a name that is not a coordinate.
    """
    processing = processing or MotionProcessing()
    times = angles.times_s
    if times.size < 3:
        raise TrialError(f"The joint angles have {times.size} frames; at least 3 are needed.")
    spacing = np.diff(times)
    if np.ptp(spacing) > 1e-6 * spacing.mean():
        raise TrialError(
            "The joint angles are not evenly spaced in time; resample them to a constant rate."
        )
    rate_hz = 1.0 / spacing.mean()
    _check_finite(angles)
    qpos_from_coordinates(  # a name that is no coordinate is refused here, before any run
        human.model,
        human.coupling,
        angles.names,
        angles.values[:1],
        default_qpos=human.default_qpos(),
    )
    margin = lowpass_settling_frames(rate_hz=rate_hz, cutoff_hz=processing.angle_cutoff_hz)
    return AngleMotion(human, angles, processing, rate_hz, margin)


def kinematics_from_angles(
    human: HumanModel, angles: JointAngles, *, processing: MotionProcessing | None = None
) -> TrialKinematics:
    """The whole motion of named coordinates (see `angle_motion`).

    Raises:
        TrialError: as `angle_motion`.
    """
    motion = angle_motion(human, angles, processing=processing)
    return motion.frames(0, motion.times_s.size)


def marker_motion(
    human: HumanModel,
    trial: Trial,
    *,
    processing: MotionProcessing | None = None,
    progress: Callable[[int], None] | None = None,
    cleaned: bool = False,
) -> MarkerMotion:
    """Joint motion from a trial's markers: fill, filter, inverse kinematics; q, q̇, q̈ made
    run by run (`progress` called with the frames solved since its last call).

    Args:
        cleaned: the trial's markers are already `clean_markers`' (with `processing`).

    Raises:
        TrialError: the trial and marker set share no label, a segment is left without
            markers, frames have no visible marker, or the trial has under 3 frames.
    """
    processing = processing or MotionProcessing()
    if trial.n_frames < 3:
        raise TrialError(f"A trial needs at least 3 frames to differentiate, not {trial.n_frames}.")
    solver = MarkerIK(human, trial.marker_labels, settings=processing.ik)
    markers = trial if cleaned else clean_markers(trial, processing)
    ik = solver.solve(markers.markers_m, trial.times_s, progress=progress)
    model = human.model
    names = coordinate_names(model)
    coordinates = np.empty((trial.n_frames, len(names)))
    for start in range(0, trial.n_frames, COORDINATE_FRAMES):
        rows = slice(start, start + COORDINATE_FRAMES)
        coordinates[rows] = coordinates_from_qpos(model, ik.qpos_at(rows))
    _filter_coordinates(coordinates, trial.rate_hz, processing.angle_cutoff_hz)
    dependent = set(human.coupling.dependent_joints)  # set from their drivers in each run
    kept = [i for i, name in enumerate(names) if name not in dependent]
    return MarkerMotion(
        human,
        ik,
        trial.times_s,
        trial.rate_hz,
        names=tuple(names[i] for i in kept),
        filtered=coordinates[:, kept],
        default_qpos=ik.qpos_at(slice(0, 1))[0],
    )


def kinematics_from_markers(
    human: HumanModel,
    trial: Trial,
    *,
    processing: MotionProcessing | None = None,
    progress: Callable[[int], None] | None = None,
) -> TrialKinematics:
    """The whole joint motion from a trial's markers (see `marker_motion`).

    Raises:
        TrialError: as `marker_motion`.
    """
    motion = marker_motion(human, trial, processing=processing, progress=progress)
    whole = motion.frames(0, motion.times_s.size)
    return dataclasses.replace(whole, ik=motion.ik)
