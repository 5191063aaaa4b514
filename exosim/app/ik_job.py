"""The inverse-kinematics job: a trial's markers to joint angles, with residuals.

Reads the trial, picks the marker set (given, or the bundled one sharing most labels
with the file), builds the model for the subject, fills and filters the markers,
registers the model's markers (on a static trial if given, which also scales the
segments, or on the trial itself), solves inverse kinematics and writes, in the
output folder:

- ``<trial>_ik.mot``: joint angles in degrees (pelvis translations in metres),
  the model's coordinate names, OpenSim's format;
- ``<trial>_ik_residuals.csv``: ``time_s``, ``rms_mm``, ``max_mm``, ``flagged``.

Everything is computed before anything is written, so a bad trial leaves no file.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.mocap.calibration import SubjectFit, fit_subject, registration_frames
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import MarkerMotion, MotionProcessing, clean_markers, marker_motion
from exosim.mocap.opensim_files import JointAngles, write_mot
from exosim.mocap.trial import Trial
from exosim.mocap.vertical import UpAxis, check_not_on_side, orient_trial, side_check_frames
from exosim.model import HumanOptions, Subject, load_human, release_human
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos
from exosim.model.markerset import MARKERSETS_DIR, marker_set_path

__all__ = ["IKJob", "IKJobResult", "choose_marker_set", "run_ik_job", "write_ik_outputs"]

RESIDUAL_COLUMNS = ("time_s", "rms_mm", "max_mm", "flagged")
MIN_SHARED_LABELS = 3


@dataclass(frozen=True)
class IKJob:
    """What to run: the trial, the marker set and subject, and how to process.

    Attributes:
        trial_path: C3D, TRC or MCAP file.
        marker_set: bundled name or .toml path; None picks it from the file's labels.
        subject_name: the subject to take from a file with several.
        subject: body size of the person recorded.
        static_path: a static trial to scale the segments and register markers on.
        register: register the markers (on the static trial, else on the trial).
        processing: gap filling, filtering and solver settings.
        up_axis: the files' vertical axis (`exosim.mocap.vertical`); auto finds it.
    """

    trial_path: Path
    marker_set: str | None = None
    subject_name: str | None = None
    subject: Subject = dataclasses.field(default_factory=Subject)
    static_path: Path | None = None
    register: bool = True
    processing: MotionProcessing = dataclasses.field(default_factory=MotionProcessing)
    up_axis: UpAxis = UpAxis.AUTO


@dataclass(frozen=True)
class IKJobResult:
    """The job's outputs before they are written (`trial` turned z-up; without its
    markers unless they were asked to be kept)."""

    trial: Trial
    marker_set: str
    fit: SubjectFit
    motion: MarkerMotion


def choose_marker_set(labels: tuple[str, ...]) -> str:
    """The bundled marker set sharing most labels with `labels`.

    Raises:
        TrialError: no bundled set shares at least three labels.
    """
    best, best_shared = None, 0
    for path in sorted(MARKERSETS_DIR.glob("*.toml")):
        shared = len(set(tomllib.loads(path.read_text())["markers"]) & set(labels))
        if shared > best_shared:
            best, best_shared = path.stem, shared
    if best is None or best_shared < MIN_SHARED_LABELS:
        names = ", ".join(sorted(p.stem for p in MARKERSETS_DIR.glob("*.toml")))
        raise TrialError(
            f"No bundled marker set ({names}) shares {MIN_SHARED_LABELS} or more labels with the "
            "file; write a marker-set file for your lab (see the README) and pass --markerset."
        )
    return best


def run_ik_job(
    job: IKJob,
    *,
    progress: Callable[[int, int], None] | None = None,
    keep_markers: bool = True,
) -> IKJobResult:
    """Run inverse kinematics for `job` (nothing is written).

    The markers are filled and filtered once, for the registration and the inverse
    kinematics; without `keep_markers` in the recording's own array, which the result
    then goes without, so that a long trial holds one copy of its markers while it is
    solved and none after. A registration's models, standing and registered, are let
    go from this process's cache (`release_human`): the fit keeps its own.

    `progress` is called with the frames solved since its last call and the frames the
    job solves in all (the registration's and the trial's).
    """
    trial = read_trial(job.trial_path, subject=job.subject_name)
    marker_set = job.marker_set or choose_marker_set(trial.marker_labels)
    marker_set_path(marker_set)  # a clear error for an unknown name, before the build
    options = HumanOptions(subject=job.subject, marker_set=str(marker_set))
    standing = load_human(options)
    trial = orient_trial(trial, standing, job.up_axis)
    cleaned = clean_markers(trial, job.processing, in_place=not keep_markers)
    if not keep_markers:  # its markers are now the cleaned ones
        trial = trial.without_markers()
    if job.static_path is not None:
        static = orient_trial(
            read_trial(job.static_path, subject=job.subject_name), standing, job.up_axis
        )
        static = clean_markers(static)
        counted = _counter(progress, static.n_frames, trial.n_frames, job.register)
        fit = fit_subject(options, static, scale=True, register=job.register, progress=counted)
    else:
        counted = _counter(progress, trial.n_frames, trial.n_frames, job.register)
        fit = fit_subject(
            options,
            cleaned,
            scale=False,
            register=job.register,
            settings=job.processing.ik,
            progress=counted,
        )
    del standing  # from here on only the fit's model is used
    if fit.registration is not None:  # the fit's model is the registration's own copy
        release_human(options)
        release_human(fit.human.options)
    motion = marker_motion(
        fit.human, cleaned, processing=job.processing, progress=counted, cleaned=True
    )
    del cleaned  # the markers are fitted: let them go before the poses are looked at
    frames = side_check_frames(trial.n_frames)
    check_not_on_side(fit.human, motion.ik.qpos_at(frames), trial.name)
    return IKJobResult(trial=trial, marker_set=str(marker_set), fit=fit, motion=motion)


def _counter(
    progress: Callable[[int, int], None] | None,
    registered_frames: int,
    trial_frames: int,
    register: bool,
) -> Callable[[int], None] | None:
    """`progress` with the job's frames in all: the registration's on a trial of
    `registered_frames` (if it registers), then the trial's."""
    if progress is None:
        return None
    total = trial_frames + (registration_frames(registered_frames) if register else 0)
    return lambda frames: progress(frames, total)


def write_ik_outputs(result: IKJobResult, out_dir: Path) -> list[Path]:
    """Write ``<trial>_ik.mot`` and ``<trial>_ik_residuals.csv`` into `out_dir`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    name = result.trial.name
    motion = result.motion
    ik = motion.ik
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(RESIDUAL_COLUMNS)
    for time_s, rms, worst, flagged in zip(
        motion.times_s, ik.rms_m, ik.max_m, ik.flagged, strict=True
    ):
        writer.writerow([f"{time_s:.4f}", f"{rms * 1e3:.3f}", f"{worst * 1e3:.3f}", int(flagged)])
    mot = out_dir / f"{name}_ik.mot"
    residuals = out_dir / f"{name}_ik_residuals.csv"
    model = result.fit.human.model
    angles = JointAngles(  # the inverse kinematics' own angles, not the smoothed ones
        names=coordinate_names(model),
        times_s=motion.times_s,
        values=coordinates_from_qpos(model, ik.qpos),
    )
    write_mot(mot, angles, in_degrees=True)
    with atomic_path(residuals) as temporary:
        temporary.write_text(buffer.getvalue())
    return [mot, residuals]
