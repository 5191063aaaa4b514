"""Motion-capture trials: the `Trial` record, `read_trial` for C3D/TRC/MCAP, `write_c3d`.

Inside a `Trial` everything is SI: marker positions in metres, NaN where a marker was
not seen. Subject prefixes of Vicon labels ("Derrick:C7") are removed on reading; a
file with several subjects needs the subject named.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import secrets
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Literal

import ezc3d
import numpy as np

from exosim.errors import TrialError
from exosim.mocap import c3d_reader

__all__ = [
    "SUPPORTED_EXTENSIONS",
    "UNIT_TO_M",
    "Trial",
    "atomic_path",
    "read_trial",
    "select_subject",
    "unit_to_m",
    "write_c3d",
]

SUPPORTED_EXTENSIONS = (".c3d", ".trc", ".mcap")
"""File types `read_trial` reads."""

UNIT_TO_M = {"mm": 1e-3, "m": 1.0}
"""Length units accepted in marker files, as metres per unit."""


@dataclasses.dataclass(frozen=True)
class Trial:
    """One motion-capture recording.

    Attributes:
        name: the file's stem.
        marker_labels: (n_markers,) labels, subject prefix removed, unique.
        markers_m: (n_frames, n_markers, 3) positions [m], float64; NaN where occluded.
        rate_hz: marker frame rate [Hz].
        analog_labels: (n_channels,) analog channel labels.
        analogs: (n_analog_frames, n_channels) analog samples, in the file's units.
        analog_rate_hz: analog sample rate [Hz]; 0 when there are no channels.
        subject: the subject whose markers these are, or None if the labels had none.
        notes: sentences about what reading changed (non-finite positions taken as
            missing, the vertical axis turned), for the user.
    """

    name: str
    marker_labels: tuple[str, ...]
    markers_m: np.ndarray
    rate_hz: float
    analog_labels: tuple[str, ...] = ()
    analogs: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))
    analog_rate_hz: float = 0.0
    subject: str | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "notes", tuple(self.notes))
        markers = np.ascontiguousarray(self.markers_m, dtype=np.float64)
        analogs = np.ascontiguousarray(self.analogs, dtype=np.float64)
        object.__setattr__(self, "marker_labels", tuple(self.marker_labels))
        object.__setattr__(self, "analog_labels", tuple(self.analog_labels))
        object.__setattr__(self, "markers_m", markers)
        object.__setattr__(self, "analogs", analogs)
        if markers.ndim != 3 or markers.shape[2] != 3:
            raise TrialError(
                f"trial {self.name!r}: markers_m must be (n_frames, n_markers, 3), "
                f"got shape {markers.shape}."
            )
        if markers.shape[0] == 0:
            raise TrialError(f"trial {self.name!r} has no frames.")
        if markers.shape[1] != len(self.marker_labels):
            raise TrialError(
                f"trial {self.name!r}: {len(self.marker_labels)} marker labels for "
                f"{markers.shape[1]} markers."
            )
        _check_unique(self.name, "marker", self.marker_labels)
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise TrialError(f"trial {self.name!r}: rate_hz must be > 0, got {self.rate_hz}.")
        if analogs.ndim != 2 or analogs.shape[1] != len(self.analog_labels):
            raise TrialError(
                f"trial {self.name!r}: analogs must be (n_analog_frames, "
                f"{len(self.analog_labels)}) for its analog labels, got shape {analogs.shape}."
            )
        _check_unique(self.name, "analog", self.analog_labels)
        if self.analog_labels and not (
            np.isfinite(self.analog_rate_hz) and self.analog_rate_hz > 0.0
        ):
            raise TrialError(
                f"trial {self.name!r}: analog_rate_hz must be > 0 with analog channels, "
                f"got {self.analog_rate_hz}."
            )

    @property
    def n_frames(self) -> int:
        """Number of marker frames."""
        return int(self.markers_m.shape[0])

    @property
    def times_s(self) -> np.ndarray:
        """(n_frames,) time of each frame from the first [s]."""
        return np.arange(self.n_frames) / self.rate_hz

    def marker(self, label: str) -> np.ndarray:
        """(n_frames, 3) trajectory of one marker [m].

        Raises:
            TrialError: the trial has no marker of that label.
        """
        try:
            index = self.marker_labels.index(label)
        except ValueError:
            raise TrialError(
                f"trial {self.name!r} has no marker {label!r}; its markers are: "
                f"{', '.join(self.marker_labels)}."
            ) from None
        return self.markers_m[:, index, :]


def _check_unique(name: str, kind: str, labels: Sequence[str]) -> None:
    seen: set[str] = set()
    duplicates = sorted({label for label in labels if label in seen or seen.add(label)})
    if duplicates:
        raise TrialError(
            f"trial {name!r} has duplicate {kind} labels: {', '.join(duplicates)}; "
            "rename them so that each label is used once."
        )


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
    # Imported here: both modules build on Trial from this module.
    if extension == ".trc":
        from exosim.mocap.opensim_files import read_trc

        return _non_finite_as_missing(read_trc(file, subject=subject), file)
    from exosim.mocap.mcap_trial import read_trial_mcap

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
    markers_m = contents.points * unit_to_m(contents.point_units, source=f"{file} (POINT:UNITS)")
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


def unit_to_m(units: str, *, source: str) -> float:
    """Metres per unit for "mm" or "m" (case and spaces ignored).

    Raises:
        TrialError: other or missing units.
    """
    key = units.strip().lower()
    if key not in UNIT_TO_M:
        raise TrialError(
            f"{source}: marker units {units!r} are not supported; use mm or m."
            if key
            else f"{source}: the file does not say its marker units; mm or m are supported."
        )
    return UNIT_TO_M[key]


def select_subject(
    trial: Trial,
    subject: str | None,
    *,
    prefixes: Sequence[str] = (),
    names: Sequence[str] = (),
    source: str = "",
) -> Trial:
    """Keep one subject's markers and remove the subject prefix from their labels.

    A label's prefix is the longest of `prefixes` it starts with, else the text up to
    and including its first ":". `names[i]` names the subject of `prefixes[i]` (Vicon's
    SUBJECTS:NAMES and SUBJECTS:LABEL_PREFIXES); without it a subject is named by its
    prefix less the ":". With one subject in the file it is chosen; labels without a
    prefix (Vicon's unlabelled "*12") are then dropped. Without prefixes all markers
    are kept.

    Args:
        trial: labels as in the file.
        subject: the subject to keep (name or prefix), or None to choose automatically.
        prefixes: known label prefixes, e.g. ("Derrick:",).
        names: subject names matching `prefixes`.
        source: file name for messages.

    Raises:
        TrialError: several subjects and none chosen, an unknown subject, or labels
            that are no longer unique once the prefix is removed.
    """
    source = source or f"trial {trial.name!r}"
    subject_of_prefix: dict[str, str] = {}
    for i, prefix in enumerate(prefixes):
        if i < len(names) and names[i].strip():
            subject_of_prefix[prefix] = names[i].strip()
        elif prefix:
            subject_of_prefix[prefix] = prefix.rstrip(":")
    groups: dict[str, list[int]] = {}
    bare: list[str] = []
    prefix_of_subject: dict[str, str] = {}
    for index, label in enumerate(trial.marker_labels):
        prefix = _prefix(label, subject_of_prefix)
        bare.append(label[len(prefix) :])
        if prefix or prefix in subject_of_prefix:
            name = subject_of_prefix.get(prefix, prefix.rstrip(":"))
            groups.setdefault(name, []).append(index)
            prefix_of_subject[name] = prefix
    subjects = list(groups)
    if not subjects:
        if subject is not None:
            raise TrialError(
                f"{source} has no subject prefixes on its marker labels; leave out "
                f"--subject (got {subject!r})."
            )
        return trial
    if subject is None:
        if len(subjects) > 1:
            raise TrialError(
                f"{source} holds markers of several subjects ({', '.join(subjects)}); "
                "pass --subject NAME (subject=NAME in Python) to choose one."
            )
        chosen = subjects[0]
    else:
        by_prefix = {prefix.rstrip(":"): name for name, prefix in prefix_of_subject.items()}
        chosen = subject if subject in groups else by_prefix.get(subject.rstrip(":"), "")
        if chosen not in groups:
            raise TrialError(
                f"{source} has no subject {subject!r}; its subjects are: {', '.join(subjects)}."
            )
    keep = groups[chosen]
    return dataclasses.replace(
        trial,
        marker_labels=tuple(bare[i] for i in keep),
        markers_m=trial.markers_m[:, keep, :],
        subject=chosen,
    )


def _prefix(label: str, subject_of_prefix: Mapping[str, str]) -> str:
    known = [prefix for prefix in subject_of_prefix if prefix and label.startswith(prefix)]
    if known:
        return max(known, key=len)
    if ":" in label:
        return label[: label.index(":") + 1]
    return ""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """A temporary path next to `path` that replaces it when the block succeeds.

    The temporary file ends in `suffix` (`path`'s extension by default; some writers
    insist on theirs), is
    flushed to disk before the rename, and is removed if the block raises, so a
    failed write leaves neither a partial file nor the temporary one.

    Raises:
        TrialError: the target folder does not exist.
    """
    target = Path(path)
    if not target.parent.is_dir():
        raise TrialError(f"cannot write {target}: the folder {target.parent} does not exist.")
    ending = target.suffix if suffix is None else suffix
    temporary = target.with_name(f".{target.stem}.{secrets.token_hex(6)}.tmp{ending}")
    os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield temporary
        with open(temporary, "rb+") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_c3d(
    path: str | os.PathLike[str], trial: Trial, *, units: Literal["m", "mm"] = "m"
) -> None:
    """Write a trial as an Intel float C3D file (through ezc3d), atomically.

    Occluded markers (NaN) are written as invalid points. With a subject, labels get
    the prefix "<subject>:" and the SUBJECTS group is written, as Vicon Nexus does.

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
    with atomic_path(path, suffix=".c3d") as temporary:
        c3d.write(str(temporary))
