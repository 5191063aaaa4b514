"""Motion-capture trials: `read_trial` for C3D/TRC/MCAP, `write_c3d`.

Inside a `Trial` (`exosim.mocap.trial`) everything is SI: marker positions in metres, NaN
where a marker was not seen.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Literal

import numpy as np

from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.mocap import c3d_reader
from exosim.mocap.opensim_files import read_trc
from exosim.mocap.trial import UNIT_TO_M, Trial, select_subject, unit_to_m

__all__ = ["SUPPORTED_EXTENSIONS", "read_trial", "write_c3d"]

SUPPORTED_EXTENSIONS = (".c3d", ".trc", ".mcap")
"""File types `read_trial` reads."""
HEADER_FRAMES_MAX = 65535
"""The most frames a C3D header counts (16 bits); longer trials count theirs in TRIAL's
ACTUAL_START_FIELD and ACTUAL_END_FIELD (two 16-bit words each, low word first)."""


def read_trial(path: str | os.PathLike[str], *, subject: str | None = None) -> Trial:
    """Read a C3D, TRC or MCAP trial into SI units.

    Args:
        path: a `.c3d`, `.trc` or `.mcap` file (MCAP as written by `write_trial_mcap`).
        subject: whose markers to keep when the labels carry several subject prefixes.

    Raises:
        TrialError: the file is missing, of another type, unreadable or inconsistent,
            or the subject is ambiguous or unknown.
    """
    file = Path(path)
    extension = file.suffix.lower()
    if extension not in SUPPORTED_EXTENSIONS:
        raise TrialError(
            f"cannot read {file}: unknown extension {file.suffix!r}; supported are "
            f"{', '.join(SUPPORTED_EXTENSIONS)}."
        )
    if file.is_dir():
        raise TrialError(f"{file} is a folder, not a trial file; give a file inside it.")
    if not file.is_file():
        raise TrialError(f"trial file {file} does not exist.")
    if extension == ".c3d":
        return _non_finite_as_missing(_read_c3d_trial(file, subject), file)
    if extension == ".trc":
        return _non_finite_as_missing(read_trc(file, subject=subject), file)
    from exosim.mocap.mcap_trial import read_trial_mcap  # the mcap package, for .mcap only

    trial, _ = read_trial_mcap(file)
    if subject is not None and subject != trial.subject:
        found = trial.subject if trial.subject is not None else "none"
        raise TrialError(f"{file} has no subject {subject!r}; its subject is {found}.")
    return _non_finite_as_missing(trial, file)


def _non_finite_as_missing(trial: Trial, file: Path) -> Trial:
    """Positions with an infinite coordinate become missing (NaN), with a note counting them."""
    infinite = np.isinf(trial.markers_m).any(axis=2)
    count = int(infinite.sum())
    if not count:
        return trial
    markers = trial.markers_m.copy()
    markers[infinite] = np.nan
    note = (
        f"{count} marker position(s) in {file.name} have an infinite coordinate; they are "
        "treated as missing."
    )
    return dataclasses.replace(trial, markers_m=markers, notes=(*trial.notes, note))


def _read_c3d_trial(file: Path, subject: str | None) -> Trial:
    contents = c3d_reader.read_c3d(file)
    if contents.points.shape[0] == 0:
        raise TrialError(f"{file} holds no frames; export the trial again with its frames.")
    markers_m = contents.points  # scaled in place: a long trial's markers are not copied
    markers_m *= unit_to_m(contents.point_units, source=f"{file} (POINT:UNITS)")
    markers_m[np.all(markers_m == 0.0, axis=2)] = np.nan  # Vicon writes gaps as zeros
    parameters = contents.parameters
    prefixes: tuple[str, ...] = ()
    names: tuple[str, ...] = ()
    if "SUBJECTS:LABEL_PREFIXES" in parameters:
        prefixes = _strings(parameters["SUBJECTS:LABEL_PREFIXES"])
        names = _strings(parameters.get("SUBJECTS:NAMES", ()))
        used = parameters.get("SUBJECTS:USED")
        if used is not None and not isinstance(used, tuple):
            count = int(np.ravel(used)[0])
            prefixes, names = prefixes[:count], names[:count]
    trial = Trial(
        name=file.stem,
        marker_labels=contents.point_labels,
        markers_m=markers_m,
        rate_hz=contents.point_rate_hz,
        analog_labels=contents.analog_labels,
        analogs=contents.analogs,
        analog_rate_hz=contents.analog_rate_hz,
    )
    return select_subject(trial, subject, prefixes=prefixes, names=names, source=str(file))


def _strings(value: np.ndarray | tuple[str, ...]) -> tuple[str, ...]:
    return tuple(value) if isinstance(value, tuple) else ()


def write_c3d(
    path: str | os.PathLike[str], trial: Trial, *, units: Literal["m", "mm"] = "m"
) -> None:
    """Write a trial as an Intel float C3D file (through ezc3d), atomically.

    Occluded markers (NaN) are written as invalid points. With a subject, labels get
    the prefix "<subject>:" and the SUBJECTS group is written, as Vicon Nexus does; a
    trial of more than `HEADER_FRAMES_MAX` frames gets TRIAL:ACTUAL_START_FIELD and
    ACTUAL_END_FIELD, as Vicon Nexus writes them, so that its frames are all read back.

    Args:
        path: the `.c3d` file to create or replace.
        trial: the trial.
        units: POINT:UNITS of the file.

    Raises:
        TrialError: other units, or an analog rate that is not a whole multiple of the
            marker rate (C3D stores analog samples per marker frame).
    """
    if units not in UNIT_TO_M:
        raise TrialError(f"cannot write C3D in units {units!r}; use mm or m.")
    samples_per_frame = 0
    if trial.analog_labels:
        ratio = trial.analog_rate_hz / trial.rate_hz
        samples_per_frame = round(ratio)
        if samples_per_frame < 1 or abs(ratio - samples_per_frame) > 1e-9 * ratio:
            raise TrialError(
                f"cannot write trial {trial.name!r} as C3D: its analog rate "
                f"{trial.analog_rate_hz} Hz is not a whole multiple of its marker rate "
                f"{trial.rate_hz} Hz."
            )
        if trial.analogs.shape[0] != samples_per_frame * trial.n_frames:
            raise TrialError(
                f"cannot write trial {trial.name!r} as C3D: {trial.analogs.shape[0]} analog "
                f"samples for {trial.n_frames} frames at {samples_per_frame} per frame."
            )
    import ezc3d  # for writing only: every C3D file is read by `c3d_reader`

    prefix = f"{trial.subject}:" if trial.subject else ""
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [trial.rate_hz]
    point["LABELS"]["value"] = [prefix + label for label in trial.marker_labels]
    point["UNITS"]["value"] = [units]
    points = np.ones((4, len(trial.marker_labels), trial.n_frames))
    points[:3] = np.transpose(trial.markers_m, (2, 1, 0)) / UNIT_TO_M[units]
    c3d["data"]["points"] = points
    analog = c3d["parameters"]["ANALOG"]
    analog["LABELS"]["value"] = list(trial.analog_labels)
    analog["RATE"]["value"] = [samples_per_frame * trial.rate_hz]
    c3d["data"]["analogs"] = trial.analogs.T[np.newaxis, :, :]
    if trial.subject:
        c3d.add_parameter("SUBJECTS", "USED", 1)
        c3d.add_parameter("SUBJECTS", "NAMES", [trial.subject])
        c3d.add_parameter("SUBJECTS", "LABEL_PREFIXES", [prefix])
    if trial.n_frames > HEADER_FRAMES_MAX:
        c3d.add_parameter("TRIAL", "ACTUAL_START_FIELD", _field_words(1))
        c3d.add_parameter("TRIAL", "ACTUAL_END_FIELD", _field_words(trial.n_frames))
    with atomic_path(path, suffix=".c3d") as temporary:
        c3d.write(str(temporary))


def _field_words(frame: int) -> list[int]:
    """A frame number as TRIAL:ACTUAL_*_FIELD's two words, low first, each a signed
    16-bit value."""
    return [word - 65536 if word > 32767 else word for word in (frame % 65536, frame // 65536)]
