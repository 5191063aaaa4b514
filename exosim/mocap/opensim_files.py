"""OpenSim's text files: TRC marker trajectories and MOT/STO coordinate tables.

TRC (tab-separated): a "PathFileType" line; a line of keys (DataRate, CameraRate,
NumFrames, NumMarkers, Units, OrigDataRate, OrigDataStartFrame, OrigNumFrames) and
a line of their values; "Frame#", "Time" and the marker labels, each label heading
three columns; "X1 Y1 Z1 X2 ..."; then one row per frame. An empty field is a
missing coordinate (NaN).

MOT/STO: a name line, key=value lines (version, nRows, nColumns, inDegrees), the
line "endheader", a column-name line starting with "time", then one row per time.
Rotational coordinates are in degrees when inDegrees=yes; translations are always
in metres. OpenSim 4's states tables name a coordinate's value by its path,
``/jointset/<joint>/<coordinate>/value``, beside its ``/speed`` and the muscles'
states: the values are read under the coordinate's name, the rest is left out (the
speeds follow from the values).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Collection, Iterator, Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.mocap.trial import UNIT_TO_M, Trial, select_subject, unit_to_m

__all__ = [
    "TRANSLATION_SUFFIXES",
    "JointAngles",
    "is_rotational",
    "read_mot",
    "read_trc",
    "write_mot",
    "write_trc",
]

TRANSLATION_SUFFIXES = ("_tx", "_ty", "_tz")
_STATE_VALUE = re.compile(r"/jointset/[^/]+/([^/]+)/value")  # a states table's coordinate
_ROWS_PER_BLOCK = 4096  # rows of a .mot parsed into one array before the next
"""OpenSim's names for translational coordinates end so (pelvis_tx, ...)."""

TRC_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)

Rotational = Callable[[str], bool] | Collection[str]
"""Which coordinates are angles: a predicate on the name, or the set of their names."""


def is_rotational(name: str) -> bool:
    """True unless the name ends in _tx, _ty or _tz (OpenSim's translations)."""
    return not name.endswith(TRANSLATION_SUFFIXES)


@dataclasses.dataclass(frozen=True)
class JointAngles:
    """Generalised coordinates over time, in SI units.

    Attributes:
        names: (n_coords,) coordinate names, unique.
        times_s: (n_times,) strictly increasing times [s].
        values: (n_times, n_coords) values: [rad] for rotations, [m] for translations.
    """

    names: tuple[str, ...]
    times_s: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=np.float64)
        values = np.asarray(self.values, dtype=np.float64)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "values", values)
        if times.ndim != 1 or values.shape != (times.size, len(self.names)):
            raise TrialError(
                f"joint angles: values must be (n_times, n_coords) = ({times.size}, "
                f"{len(self.names)}) with times_s (n_times,), got {values.shape} and "
                f"{times.shape}."
            )
        if len(set(self.names)) != len(self.names):
            repeated = sorted({n for n in self.names if self.names.count(n) > 1})
            raise TrialError(f"joint angles: duplicate coordinate names: {', '.join(repeated)}.")
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0.0):
            raise TrialError("joint angles: times_s must be finite and strictly increasing.")

    def coordinate(self, name: str) -> np.ndarray:
        """(n_times,) values of one coordinate [rad] or [m].

        Raises:
            TrialError: no coordinate of that name.
        """
        if name not in self.names:
            raise TrialError(
                f"no coordinate {name!r}; the coordinates are: {', '.join(self.names)}."
            )
        return self.values[:, self.names.index(name)]


def _rotational_mask(names: Sequence[str], rotational: Rotational) -> np.ndarray:
    if callable(rotational):
        return np.array([bool(rotational(name)) for name in names], dtype=bool)
    chosen = set(rotational)
    return np.array([name in chosen for name in names], dtype=bool)


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise TrialError(f"{where}: {text!r} is not a number.") from None


def read_trc(path: str | os.PathLike[str], *, subject: str | None = None) -> Trial:
    """Read an OpenSim TRC file into a trial in metres.

    Args:
        path: the `.trc` file.
        subject: whose markers to keep if the labels carry several subject prefixes.

    Raises:
        TrialError: a missing or malformed file (the message names the line), units
            other than mm or m, or an ambiguous subject.
    """
    file = Path(path)
    lines = _read_lines(file)
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise TrialError(f"{file} is not a TRC file: it does not start with a PathFileType line.")
    keys = lines[1].rstrip("\r\n").split("\t")
    values = lines[2].rstrip("\r\n").split("\t")
    header = dict(zip((k.strip() for k in keys), (v.strip() for v in values), strict=False))
    for key in ("DataRate", "NumMarkers", "Units"):
        if not header.get(key):
            raise TrialError(f"{file}, line 2-3: the header has no {key} value.")
    rate_hz = _number(header["DataRate"], f"{file}, line 3 (DataRate)")
    n_markers = int(_number(header["NumMarkers"], f"{file}, line 3 (NumMarkers)"))
    to_m = unit_to_m(header["Units"], source=f"{file}, line 3")
    label_fields = lines[3].rstrip("\r\n").split("\t")
    if [f.strip() for f in label_fields[:2]] != ["Frame#", "Time"]:
        raise TrialError(f"{file}, line 4: expected 'Frame#' and 'Time' before the labels.")
    labels = tuple(field.strip() for field in label_fields[2:] if field.strip())
    if len(labels) != n_markers:
        raise TrialError(
            f"{file}, line 4: {len(labels)} marker labels but NumMarkers is {n_markers}."
        )
    n_columns = 2 + 3 * n_markers
    rows: list[np.ndarray] = []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) > n_columns and any(f.strip() for f in fields[n_columns:]):
            raise TrialError(
                f"{file}, line {number}: {len(fields)} columns, more than the "
                f"{n_columns} of Frame#, Time and {n_markers} markers."
            )
        row = np.full(n_columns, np.nan)
        for column, text in enumerate(fields[:n_columns]):
            if text.strip():
                row[column] = _number(text.strip(), f"{file}, line {number}")
        rows.append(row)
    if not rows:
        raise TrialError(f"{file} holds no frames.")
    if header.get("NumFrames"):
        n_frames = int(_number(header["NumFrames"], f"{file}, line 3 (NumFrames)"))
        if n_frames != len(rows):
            raise TrialError(
                f"{file}: the header says {n_frames} frames but the file has {len(rows)} rows."
            )
    table = np.vstack(rows)
    markers_m = table[:, 2:].reshape(len(rows), n_markers, 3) * to_m
    trial = Trial(name=file.stem, marker_labels=labels, markers_m=markers_m, rate_hz=rate_hz)
    return select_subject(trial, subject, source=str(file))


def write_trc(
    path: str | os.PathLike[str], trial: Trial, *, units: Literal["mm", "m"] = "mm"
) -> None:
    """Write a trial as an OpenSim TRC file, atomically.

    Coordinates are written with 1 nm resolution (6 decimals in mm, 9 in m); NaN as
    empty fields. Labels are written without subject prefix.

    Raises:
        TrialError: units other than mm or m.
    """
    if units not in UNIT_TO_M:
        raise TrialError(f"cannot write TRC in units {units!r}; use mm or m.")
    file = Path(path)
    n_markers = len(trial.marker_labels)
    decimals = 6 if units == "mm" else 9
    rate = repr(float(trial.rate_hz))
    values = (
        rate,
        rate,
        str(trial.n_frames),
        str(n_markers),
        units,
        rate,
        "1",
        str(trial.n_frames),
    )
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{file.name}",
        "\t".join(TRC_KEYS),
        "\t".join(values),
        "\t".join(["Frame#", "Time"] + [f"{label}\t\t" for label in trial.marker_labels]),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n_markers + 1)),
        "",
    ]
    coordinates = trial.markers_m.reshape(trial.n_frames, 3 * n_markers) / UNIT_TO_M[units]
    for frame, (time_s, row) in enumerate(zip(trial.times_s, coordinates, strict=True)):
        fields = ("" if math.isnan(v) else f"{v:.{decimals}f}" for v in row.tolist())
        lines.append("\t".join([str(frame + 1), f"{time_s:.9f}", *fields]))
    _write_text(file, lines)


def read_mot(
    path: str | os.PathLike[str], *, rotational: Rotational = is_rotational
) -> JointAngles:
    """Read an OpenSim .mot or .sto coordinate table into SI units.

    Args:
        path: the file.
        rotational: which columns are angles, converted from degrees when the file
            says inDegrees=yes; translations by default end in _tx, _ty, _tz.

    Raises:
        TrialError: a missing endheader or inDegrees line, a wrong nRows or nColumns,
            ragged rows or text that is not a number (the message names the line).
    """
    file = Path(path)
    lines = _numbered_lines(file)  # read as parsed: the text is never held whole
    header: dict[str, str] = {}
    for number, line in lines:
        if line.strip().lower() == "endheader":
            end = number
            break
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip().lower()] = value.strip()
    else:
        raise TrialError(f"{file} has no 'endheader' line; it is not an OpenSim table.")
    in_degrees = header.get("indegrees", "").lower()
    if in_degrees not in ("yes", "no"):
        raise TrialError(
            f"{file}: the header must say inDegrees=yes or inDegrees=no, above line {end}."
        )
    names_line, names_text = next(((n, line) for n, line in lines if line.strip()), (0, ""))
    if not names_text:
        raise TrialError(f"{file} has no column names after endheader (line {end}).")
    columns = names_text.split()
    if not columns or columns[0].lower() != "time":
        raise TrialError(f"{file}, line {names_line}: the first column must be 'time'.")
    n_rows = header.get("nrows", "")
    table = _table_rows(file, lines, len(columns), int(n_rows) if n_rows.isdigit() else None)
    if "ncolumns" in header and int(_number(header["ncolumns"], f"{file} (nColumns)")) != len(
        columns
    ):
        raise TrialError(
            f"{file}: nColumns={header['ncolumns']} but line {names_line} has {len(columns)}."
        )
    if "nrows" in header and int(_number(header["nrows"], f"{file} (nRows)")) != len(table):
        raise TrialError(f"{file}: nRows={header['nrows']} but the table has {len(table)} rows.")
    names = tuple(columns[1:])
    values = table[:, 1:]
    if any(name.startswith("/") for name in names):
        names, values = _state_values(file, names, values)
    if in_degrees == "yes":
        for column in np.flatnonzero(_rotational_mask(names, rotational)):
            np.radians(values[:, column], out=values[:, column])  # in place: no copy
    times = table[:, 0].copy()  # a view would keep the whole table alive
    return JointAngles(names=names, times_s=times, values=values)


def write_mot(
    path: str | os.PathLike[str],
    angles: JointAngles,
    *,
    in_degrees: bool = True,
    rotational: Rotational = is_rotational,
    title: str | None = None,
    description: Sequence[str] = (),
) -> None:
    """Write coordinates as an OpenSim .mot (or .sto) file, atomically.

    Values are written with 10 decimals; rotational ones in degrees if `in_degrees`;
    NaN as ``nan``, as OpenSim writes it.

    Args:
        path: the file; its stem becomes the name line unless `title` is given.
        angles: the coordinates in SI units (any table of named columns over time).
        in_degrees: write rotations in degrees (inDegrees=yes), else radians.
        rotational: which coordinates are angles (see `read_mot`).
        title: the name line (OpenSim's analyses write their own, e.g. "Static
            Optimization").
        description: lines between inDegrees and endheader, as OpenSim's analyses
            write them (none may hold "=" or be "endheader").
    """
    file = Path(path)
    values = angles.values
    if in_degrees:
        values = np.where(_rotational_mask(angles.names, rotational), np.degrees(values), values)
    lines = [
        file.stem if title is None else title,
        "version=1",
        f"nRows={angles.times_s.size}",
        f"nColumns={len(angles.names) + 1}",
        f"inDegrees={'yes' if in_degrees else 'no'}",
        *description,
        "endheader",
        "\t".join(("time", *angles.names)),
    ]
    for time_s, row in zip(angles.times_s.tolist(), values.tolist(), strict=True):
        lines.append("\t".join(f"{v:.10f}" for v in (time_s, *row)))
    _write_text(file, lines)


def _state_values(
    file: Path, names: tuple[str, ...], values: np.ndarray
) -> tuple[tuple[str, ...], np.ndarray]:
    """A states table's coordinate values, named as their coordinates."""
    kept = [(i, m.group(1)) for i, name in enumerate(names) if (m := _STATE_VALUE.fullmatch(name))]
    if not kept:
        raise TrialError(
            f"{file} names its columns by path but holds no coordinate values "
            "(/jointset/<joint>/<coordinate>/value); give a table of joint angles."
        )
    return tuple(name for _, name in kept), values[:, [i for i, _ in kept]]


def _numbered_lines(file: Path) -> Iterator[tuple[int, str]]:
    """(line number from 1, text without its end) of each line of `file`, as read.

    Raises:
        TrialError: `file` is a folder, missing or unreadable.
    """
    if file.is_dir():
        raise TrialError(f"{file} is a folder, not a file; give a file inside it.")
    if not file.is_file():
        raise TrialError(f"{file} does not exist.")
    try:
        with file.open(encoding="utf-8", errors="replace", newline=None) as stream:
            for number, line in enumerate(stream, start=1):
                yield number, line.rstrip("\n")
    except OSError as error:
        raise TrialError(f"cannot read {file}: {error.strerror}.") from error


def _table_rows(
    file: Path, lines: Iterator[tuple[int, str]], n_columns: int, n_rows: int | None
) -> np.ndarray:
    """(rows, n_columns) of the remaining non-blank lines, parsed as they are read into
    one array of the `n_rows` the header gives (blocks of rows joined when it gives none
    or another count), so that no Python list holds a value per number."""
    blocks: list[np.ndarray] = []
    block = np.empty((n_rows or _ROWS_PER_BLOCK, n_columns))
    filled = 0
    for number, line in lines:
        fields = line.split()
        if not fields:
            continue
        if len(fields) != n_columns:
            raise TrialError(
                f"{file}, line {number}: {len(fields)} values for {n_columns} columns."
            )
        if filled == block.shape[0]:
            blocks.append(block)
            block, filled = np.empty((_ROWS_PER_BLOCK, n_columns)), 0
        block[filled] = [_number(field, f"{file}, line {number}") for field in fields]
        filled += 1
    if not blocks and filled == block.shape[0]:
        return block
    return np.concatenate([*blocks, block[:filled]])


def _read_lines(file: Path) -> list[str]:
    if file.is_dir():
        raise TrialError(f"{file} is a folder, not a file; give a file inside it.")
    if not file.is_file():
        raise TrialError(f"{file} does not exist.")
    try:
        return file.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as error:
        raise TrialError(f"cannot read {file}: {error.strerror}.") from error


def _write_text(file: Path, lines: Sequence[str]) -> None:
    with atomic_path(file) as temporary:
        temporary.write_text("\n".join(lines) + "\n", encoding="utf-8")
