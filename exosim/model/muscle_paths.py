"""Muscle paths fitted to MoBL-ARMS: the path table and how it replaces MyoArm's paths.

MyoArm (myo-sim) converts MoBL-ARMS's paths to MuJoCo with fixed via sites and
spheres and cylinders in place of OpenSim's moving path points, ellipsoids and tori,
and its lengths and moment arms drift from MoBL-ARMS's by up to centimetres
(`exosim.model.reference` measures them). ``models/human/muscle_paths.toml`` holds
paths fitted to the reference (`exosim.model.path_fit`): per muscle, the ordered
via sites and wrap objects, in the right arm's body frames [m]. Each muscle gets
wrap geoms of its own, so that one muscle's fit does not move another's path.

myo-sim mirrors its left arm in the body frames' z axis; the left arm takes the
same paths mirrored: positions (x, y, −z), orientations (w, −x, −y, z).
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model.myoarm import side_name

DEFAULT_PATHS_PATH = Path(__file__).resolve().parents[2] / "models" / "human" / "muscle_paths.toml"
WRAP_KINDS = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}
# The thorax frame both arms hang from (its sagittal plane is z = 0, so left-arm points
# on it mirror like those on the arm bodies).
SHARED_BODIES = frozenset({"chest_r"})
WRAP_GROUP = 3  # MyoArm's group for wrap geoms
WRAP_RGBA = (0.19, 0.83, 0.78, 0.2)  # MyoArm's wrap colour


@dataclass(frozen=True)
class PathSite:
    """A via site: `pos_m` (3,) in the frame of `body` (a right-arm body name)."""

    body: str
    pos_m: tuple[float, float, float]


@dataclass(frozen=True)
class PathWrap:
    """A wrap object between two sites.

    Attributes:
        kind: "sphere" or "cylinder" (axis along the geom's z).
        body: the right-arm body carrying it.
        pos_m: (3,) its centre in the body frame.
        quat: (4,) its orientation in the body frame (w, x, y, z).
        radius_m: its radius.
        half_length_m: a cylinder's half length (drawing only; MuJoCo wraps an infinite one).
        side_m: (3,) the side site in the body frame, or None: MuJoCo then takes the
            shorter way round.
    """

    kind: str
    body: str
    pos_m: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    radius_m: float
    half_length_m: float
    side_m: tuple[float, float, float] | None


PathElement = PathSite | PathWrap


@dataclass(frozen=True)
class MusclePath:
    """One muscle's path, origin first."""

    muscle: str
    elements: tuple[PathElement, ...]


def _vector(value: object, n: int, what: str) -> tuple[float, ...]:
    values = tuple(float(v) for v in value)
    if len(values) != n or not all(np.isfinite(values)):
        raise ValueError(f"{what} must be {n} finite numbers")
    return values


def _element(entry: dict) -> PathElement:
    if "site" in entry:
        return PathSite(entry["body"], _vector(entry["site"], 3, "site"))
    kind = entry["wrap"]
    if kind not in WRAP_KINDS:
        raise ValueError(f"wrap must be one of {sorted(WRAP_KINDS)}, not {kind!r}")
    side = entry.get("side")
    return PathWrap(
        kind=kind,
        body=entry["body"],
        pos_m=_vector(entry["pos"], 3, "pos"),
        quat=_vector(entry.get("quat", (1, 0, 0, 0)), 4, "quat"),
        radius_m=float(entry["radius"]),
        half_length_m=float(entry.get("half_length", 0.0)),
        side_m=None if side is None else _vector(side, 3, "side"),
    )


def load_muscle_paths(path: Path = DEFAULT_PATHS_PATH) -> dict[str, MusclePath]:
    """Muscle name -> its fitted path, from ``muscle_paths.toml``; ModelError if malformed."""
    try:
        data = tomllib.loads(Path(path).read_text())
        paths = {}
        for muscle, entry in data["muscles"].items():
            elements = tuple(_element(e) for e in entry["path"])
            if not isinstance(elements[0], PathSite) or not isinstance(elements[-1], PathSite):
                raise ValueError(f"{muscle}'s path must start and end at a site")
            paths[muscle] = MusclePath(muscle, elements)
        return paths
    except (OSError, tomllib.TOMLDecodeError, KeyError, ValueError, TypeError, IndexError) as exc:
        raise ModelError(f"Cannot read the muscle path table {path}: {exc}.") from exc


def _numbers(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.9g}" for v in values) + "]"


def muscle_paths_toml(paths: dict[str, MusclePath], header: str) -> str:
    """The TOML text of `paths`, after `header` (comment lines without the ``#``)."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for muscle, path in paths.items():
        lines += ["", f"[muscles.{muscle}]", "path = ["]
        for e in path.elements:
            if isinstance(e, PathSite):
                lines.append(f'  {{ site = {_numbers(e.pos_m)}, body = "{e.body}" }},')
                continue
            side = "" if e.side_m is None else f", side = {_numbers(e.side_m)}"
            lines.append(
                f'  {{ wrap = "{e.kind}", body = "{e.body}", pos = {_numbers(e.pos_m)}, '
                f"quat = {_numbers(e.quat)}, radius = {e.radius_m:.9g}, "
                f"half_length = {e.half_length_m:.9g}{side} }},"
            )
        lines.append("]")
    return "\n".join(lines) + "\n"


def mirrored(pos: tuple[float, ...], side: str) -> list[float]:
    """A right-arm position (3,) in `side`'s body frame."""
    return [pos[0], pos[1], pos[2] if side == "r" else -pos[2]]


def mirrored_quat(quat: tuple[float, ...], side: str) -> list[float]:
    """A right-arm orientation (w, x, y, z) in `side`'s body frame."""
    return list(quat) if side == "r" else [quat[0], -quat[1], -quat[2], quat[3]]


PATH_ELEMENT_MARK = "_path"  # in the name of every site and geom of a fitted path


def element_names(muscle: str, k: int, side: str) -> tuple[str, str, str]:
    """(site, wrap geom, side site) names of element `k` of `muscle`'s path on `side`."""
    return tuple(
        side_name(f"{muscle}{PATH_ELEMENT_MARK}{k}{kind}_r", side)
        for kind in ("", "_wrap", "_side")
    )


def replace_muscle_path(spec: mujoco.MjSpec, path: MusclePath, side: str) -> None:
    """Replace the tendon ``<muscle>_tendon`` of `side` in `spec` by `path`.

    The old tendon's via sites are removed; its visual settings are kept.
    """
    tendon_name = side_name(f"{path.muscle}_tendon", side)
    old = spec.tendon(tendon_name)
    if old is None:
        raise ModelError(f"The model has no tendon {tendon_name} to take the fitted path.")
    width, rgba = old.width, list(old.rgba)
    old_sites = [w.target.name for w in old.path if w.type == mujoco.mjtWrap.mjWRAP_SITE]
    spec.delete(old)
    for name in old_sites:
        spec.delete(spec.site(name))
    add_path_tendon(spec, path, side, width=width, rgba=rgba)


def add_path_tendon(
    spec: mujoco.MjSpec,
    path: MusclePath,
    side: str,
    *,
    width: float = 0.005,
    rgba: tuple[float, ...] = (0.8, 0.2, 0.2, 1.0),
) -> mujoco.MjsTendon:
    """Add tendon ``<muscle>_tendon`` on `side` along `path`, with its sites and wrap geoms."""
    tendon = spec.add_tendon(
        name=side_name(f"{path.muscle}_tendon", side), width=width, rgba=list(rgba)
    )
    for k, e in enumerate(path.elements):
        site_name, geom_name, side_site_name = element_names(path.muscle, k, side)
        body = spec.body(e.body if e.body in SHARED_BODIES else side_name(e.body, side))
        if body is None:
            raise ModelError(f"{path.muscle}'s path names an unknown body {e.body}.")
        if isinstance(e, PathSite):
            body.add_site(name=site_name, pos=mirrored(e.pos_m, side), group=3)
            tendon.wrap_site(site_name)
            continue
        body.add_geom(
            name=geom_name,
            type=WRAP_KINDS[e.kind],
            size=[e.radius_m, e.half_length_m, 0.0],
            pos=mirrored(e.pos_m, side),
            quat=mirrored_quat(e.quat, side),
            contype=0,
            conaffinity=0,
            group=WRAP_GROUP,
            rgba=list(WRAP_RGBA),
            mass=0.0,
        )
        if e.side_m is None:
            tendon.wrap_geom(geom_name, "")
            continue
        body.add_site(name=side_site_name, pos=mirrored(e.side_m, side), group=3)
        tendon.wrap_geom(geom_name, side_site_name)
    return tendon


def apply_muscle_paths(spec: mujoco.MjSpec, paths: dict[str, MusclePath]) -> None:
    """Give every muscle in `paths`, on both arms, its fitted path."""
    for side in ("r", "l"):
        for path in paths.values():
            replace_muscle_path(spec, path, side)
