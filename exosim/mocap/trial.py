"""The `Trial` record (markers in SI units) and the subject and unit handling its readers share.

Subject prefixes of Vicon labels ("Derrick:C7") are removed on reading; a file with several
subjects needs the subject named.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from exosim.errors import TrialError

__all__ = ["UNIT_TO_M", "Trial", "select_subject", "unit_to_m"]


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

    def without_markers(self) -> Trial:
        """The recording without its markers (no labels, (n_frames, 0, 3) positions): its
        name, rate, analog channels and notes, for what needs no marker (EMG)."""
        return dataclasses.replace(
            self, marker_labels=(), markers_m=np.empty((self.n_frames, 0, 3))
        )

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
