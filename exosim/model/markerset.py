"""Marker sets: which model body each motion-capture marker sits on, and where.

A marker-set file (TOML, ``models/human/markersets/*.toml``) has a
``[marker_set]`` table (``name``, ``description``) and one ``[markers.LABEL]``
table per marker with ``body`` and ``pos_m`` (position in that body's frame
[m]), or ``site`` (a site of the model whose body and position the marker
takes), and an optional inverse-kinematics ``weight`` (default 1). An optional
``[scaling]`` table lists, per segment, marker pairs whose distance measures the
segment's length: ``upper_arm_r = [["RSHO", "RELB"]]``.
"""

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco

from exosim.errors import ModelError
from exosim.model.segments import MARKERS_TO_FIX, segment_kind, segment_roots

MARKERSETS_DIR = Path(__file__).resolve().parents[2] / "models" / "human" / "markersets"
MARKER_SITE_PREFIX = "marker_"
_MARKER_KEYS = {"body", "pos_m", "site", "weight"}
_TOP_LEVEL_KEYS = {"marker_set", "markers", "scaling"}


@dataclass(frozen=True)
class Marker:
    """One marker: `label`, its `body`, position `pos_m` (3,) in the body [m], IK `weight`."""

    label: str
    body: str
    pos_m: tuple[float, float, float]
    weight: float


@dataclass(frozen=True)
class MarkerSet:
    """A named set of markers, in file order.

    Attributes:
        name: the set's name.
        markers: the markers.
        scaling_pairs: segment -> marker pairs whose distance gives the segment's
            length factor from a trial (`exosim.mocap.calibration`).
    """

    name: str
    markers: tuple[Marker, ...]
    scaling_pairs: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = ()

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(marker.label for marker in self.markers)


def marker_set_path(name_or_path: str | Path) -> Path:
    """A bundled set by name (``plugingait_upper``) or a file by path."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ModelError(
                f"The marker set file {path} does not exist; give a .toml file or a bundled "
                "set's name."
            )
        return path
    bundled = MARKERSETS_DIR / f"{name_or_path}.toml"
    if not bundled.exists():
        names = ", ".join(sorted(p.stem for p in MARKERSETS_DIR.glob("*.toml")))
        raise ModelError(
            f"There is no bundled marker set {name_or_path!r}; choose one of {names}, or give a "
            ".toml path."
        )
    return bundled


def load_marker_set(name_or_path: str | Path, spec: mujoco.MjSpec) -> MarkerSet:
    """Read a marker-set file and resolve it against the model `spec`.

    Raises ModelError, naming the marker, for an unknown body or site, a missing or
    malformed position, a negative weight or an unknown key.
    """
    path = marker_set_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ModelError(f"Cannot read the marker set {path}: {exc}.") from None
    where = f"Marker set {path.name}"
    entries = data.get("markers")
    if not isinstance(entries, dict) or not entries:
        raise ModelError(f"{where} has no [markers.LABEL] tables; see the README for the format.")
    header = data.get("marker_set", {})
    if not isinstance(header, dict):
        raise ModelError(f"{where}: [marker_set] must be a table with name and description.")
    markers = []
    for label, entry in entries.items():
        if not isinstance(entry, dict):
            raise ModelError(
                f"{where}: marker {label} must be a table ([markers.{label}]) with body and "
                "pos_m, or site."
            )
        unknown = set(entry) - _MARKER_KEYS
        if unknown:
            raise ModelError(
                f"{where}: marker {label} has unknown keys {sorted(unknown)}; allowed are "
                f"{sorted(_MARKER_KEYS)}."
            )
        if "site" in entry:
            if not isinstance(entry["site"], str):
                raise ModelError(f'{where}: marker {label} needs site = "NAME", a string.')
            site = spec.site(entry["site"])
            if site is None:
                raise ModelError(
                    f"{where}: marker {label} names site {entry['site']!r}, which the model does "
                    "not have."
                )
            body, pos = site.parent.name, tuple(float(x) for x in site.pos)
        else:
            body = entry.get("body")
            if not isinstance(body, str) or spec.body(body) is None:
                raise ModelError(
                    f"{where}: marker {label} is on body {body!r}, which the model does not "
                    "have; use a body name from `exosim model report`."
                )
            pos = entry.get("pos_m")
            if not (
                isinstance(pos, list)
                and len(pos) == 3
                and all(_is_number(x) and math.isfinite(x) for x in pos)
            ):
                raise ModelError(
                    f"{where}: marker {label} needs pos_m = [x, y, z], three numbers in metres, "
                    f"not {pos!r}."
                )
            pos = tuple(float(x) for x in pos)
        weight = entry.get("weight", 1.0)
        if not _is_number(weight):
            raise ModelError(f"{where}: marker {label} has weight {weight!r}; give a number ≥ 0.")
        weight = float(weight)
        if not weight >= 0.0:
            raise ModelError(f"{where}: marker {label} has weight {weight}; weights must be ≥ 0.")
        markers.append(Marker(label, body, pos, weight))
    return MarkerSet(
        name=str(header.get("name", path.stem)),
        markers=tuple(markers),
        scaling_pairs=_scaling_pairs(data, where, set(entries)),
    )


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _scaling_pairs(
    data: dict, where: str, labels: set[str]
) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """The optional ``[scaling]`` table: ``segment = [["A", "B"], ...]``."""
    unknown = set(data) - _TOP_LEVEL_KEYS
    if unknown:
        raise ModelError(
            f"{where} has unknown tables {sorted(unknown)}; allowed are {sorted(_TOP_LEVEL_KEYS)}."
        )
    out = []
    scaling = data.get("scaling", {})
    if not isinstance(scaling, dict):
        raise ModelError(f"{where}: [scaling] must be a table of segment = [[A, B], ...].")
    for segment, pairs in scaling.items():
        if segment not in segment_roots():
            raise ModelError(
                f"{where}: [scaling] names segment {segment!r}; segments are "
                f"{', '.join(segment_roots())}."
            )
        checked = []
        for pair in pairs if isinstance(pairs, list) else [pairs]:
            if not isinstance(pair, list) or len(pair) != 2 or not set(map(str, pair)) <= labels:
                raise ModelError(
                    f"{where}: [scaling] {segment} pair {pair} must name two markers of the set."
                )
            checked.append((str(pair[0]), str(pair[1])))
        out.append((segment, tuple(checked)))
    return tuple(out)


def underfixed_segments(
    marker_set: MarkerSet,
    segments: dict[str, str],
    distal: dict[str, set[str]],
    *,
    covered: set[str] | None = None,
) -> list[tuple[str, int, int]]:
    """(segment, markers available, markers needed) of each segment its markers cannot fix.

    A segment with markers on it needs, on itself and the segments distal to it,
    as many markers as its joint requires (`MARKERS_TO_FIX`). A segment with no
    marker on it is left to the inverse kinematics' regularisation.

    Args:
        marker_set: the markers.
        segments: body name -> segment name.
        distal: segment -> the segments distal to it (itself included).
        covered: the segments to check (default: those carrying a marker of the set).
    """
    on_segment: dict[str, int] = {}
    for marker in marker_set.markers:
        if marker.weight > 0:
            on_segment[segments[marker.body]] = on_segment.get(segments[marker.body], 0) + 1
    out = []
    for segment in sorted(on_segment if covered is None else covered):
        available = sum(on_segment.get(s, 0) for s in distal[segment])
        needed = MARKERS_TO_FIX[segment_kind(segment)]
        if available < needed:
            out.append((segment, available, needed))
    return out


def check_markers_fix_segments(
    marker_set: MarkerSet, segments: dict[str, str], distal: dict[str, set[str]]
) -> None:
    """Raise ModelError if a segment carrying markers cannot be fixed by them."""
    for segment, available, needed in underfixed_segments(marker_set, segments, distal):
        raise ModelError(
            f"Marker set {marker_set.name!r}: segment {segment} has {available} marker(s) on "
            "it and "
            f"beyond, too few to fix it (needs {needed}); add markers or set their weight to 0."
        )


def add_marker_sites(spec: mujoco.MjSpec, marker_set: MarkerSet) -> None:
    """Add one site ``marker_LABEL`` per marker to `spec`."""
    for marker in marker_set.markers:
        spec.body(marker.body).add_site(
            name=MARKER_SITE_PREFIX + marker.label,
            pos=list(marker.pos_m),
            size=[0.008],
            group=4,
            rgba=[0.1, 0.8, 0.1, 1.0],
        )


def marker_set_in_model(model: mujoco.MjModel, name_or_path: str | Path) -> MarkerSet:
    """The marker set as a compiled model carries it: bodies and (scaled) positions
    from the ``marker_LABEL`` sites, names and weights from the file."""
    path = marker_set_path(name_or_path)
    data = tomllib.loads(path.read_text())
    markers = []
    for label, entry in data["markers"].items():
        site = model.site(MARKER_SITE_PREFIX + label)
        body = model.body(model.site_bodyid[site.id]).name
        markers.append(
            Marker(label, body, tuple(float(x) for x in site.pos), float(entry.get("weight", 1.0)))
        )
    return MarkerSet(
        name=data.get("marker_set", {}).get("name", path.stem),
        markers=tuple(markers),
        scaling_pairs=_scaling_pairs(data, f"Marker set {path.name}", set(data["markers"])),
    )
