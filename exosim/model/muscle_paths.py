"""Muscle paths fitted to MoBL-ARMS: the path table and how it replaces MyoArm's paths.

MyoArm (myo-sim) converts MoBL-ARMS's paths to MuJoCo with fixed via sites and
spheres and cylinders in place of OpenSim's moving path points, ellipsoids and tori,
and its lengths and moment arms drift from MoBL-ARMS's by up to centimetres
(`exosim.model.reference` measures them). ``models/human/muscle_paths.toml`` holds
paths fitted to the reference (`exosim.model.path_fit`): per muscle, the ordered
via sites and wrap objects, in the right arm's body frames [m]. Each muscle gets
wrap geoms of its own, so that one muscle's fit does not move another's path.

A moving site (OpenSim's MovingPathPoint) rides on a massless body of its own, a
child of its carrier, that slides along up to three axes; each slide is a joint
coupled to the site's coordinate by a polynomial (MuJoCo's joint equality, as the
shoulder rhythm is), so the site follows p(q) = c0 + c1 q + … + c4 q⁴ exactly and
the tendon's −dL/dq includes its motion.

myo-sim mirrors its left arm in the body frames' z axis; the left arm takes the
same paths mirrored: positions (x, y, −z), orientations (w, −x, −y, z).
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model.myoarm import PHANTOM_MARK, PHANTOM_RADIUS_M, side_name

DEFAULT_PATHS_PATH = Path(__file__).resolve().parents[2] / "models" / "human" / "muscle_paths.toml"
WRAP_KINDS = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}
# The thorax frame both arms hang from (its sagittal plane is z = 0, so left-arm points
# on it mirror like those on the arm bodies).
SHARED_BODIES = frozenset({"chest_r"})
WRAP_GROUP = 3  # MyoArm's group for wrap geoms
WRAP_RGBA = (0.19, 0.83, 0.78, 0.2)  # MyoArm's wrap colour
MOVING_SITE_TERMS = 5  # c0..c4: MuJoCo's joint equality is a quartic
# A moving site's body: MuJoCo needs mass on a body with joints (chosen: negligible).
MOVING_BODY_MASS_KG = 1e-6
MOVING_SITE_TOLERANCE_M = 1e-9  # slide amplitudes below this are left out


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


@dataclass(frozen=True)
class MovingSite:
    """A via site that moves in the frame of `body` with `coordinate` (a right-arm joint
    name without its side, e.g. ``shoulder_elv``): position p(q) = Σ_k c_k q^k.

    Attributes:
        coefficients_m: (5, 3) c_0..c_4 [m, m/rad, …, m/rad⁴].
    """

    body: str
    coordinate: str
    coefficients_m: tuple[tuple[float, float, float], ...]

    @property
    def pos_m(self) -> tuple[float, float, float]:
        """The position at q = 0 [m] (the moving body's origin)."""
        return self.coefficients_m[0]

    def position_m(self, q_rad: float) -> np.ndarray:
        """(3,) the position at coordinate value `q_rad` [m]."""
        return np.polynomial.polynomial.polyval(q_rad, np.array(self.coefficients_m))


PathElement = PathSite | MovingSite | PathWrap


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
    if "moving_site" in entry:
        rows = entry["moving_site"]
        if len(rows) != MOVING_SITE_TERMS:
            raise ValueError(f"moving_site must have {MOVING_SITE_TERMS} rows c0..c4")
        return MovingSite(
            entry["body"],
            str(entry["coordinate"]),
            tuple(_vector(r, 3, "moving_site row") for r in rows),
        )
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
            if isinstance(elements[0], PathWrap) or isinstance(elements[-1], PathWrap):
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
            if isinstance(e, MovingSite):
                rows = ", ".join(_numbers(r) for r in e.coefficients_m)
                lines.append(
                    f'  {{ moving_site = [{rows}], coordinate = "{e.coordinate}", '
                    f'body = "{e.body}" }},'
                )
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


def moving_body_name(muscle: str, k: int, side: str) -> str:
    """The body carrying moving site `k` of `muscle`'s path on `side` (a phantom body:
    `exosim.dynamics.inverse` treats its numerical inertia as such)."""
    return side_name(f"{muscle}{PATH_ELEMENT_MARK}{k}_{PHANTOM_MARK}_r", side)


def is_path_joint(name: str) -> bool:
    """Whether joint `name` moves a path's moving site (not a coordinate of the body)."""
    return PATH_ELEMENT_MARK in name


def _add_moving_site(
    spec: mujoco.MjSpec,
    carrier: mujoco.MjsBody,
    site: MovingSite,
    names: tuple[str, str],
    side: str,
) -> None:
    """Add moving site `site` on `carrier`: its body, slide joints and their couplings."""
    body_name, site_name = names
    coefs = np.array([mirrored(c, side) for c in site.coefficients_m])
    body = carrier.add_body(name=body_name, pos=coefs[0])
    body.explicitinertial = True
    body.mass = MOVING_BODY_MASS_KG
    body.inertia = [MOVING_BODY_MASS_KG * PHANTOM_RADIUS_M**2] * 3
    body.add_site(name=site_name, pos=[0.0, 0.0, 0.0], group=3)
    # p(q) - c0 = M [q, q², q³, q⁴]ᵀ = Σ_i u_i s_i (v_i · [q, …, q⁴]): one slide per singular value
    axes, values, rows = np.linalg.svd(coefs[1:].T, full_matrices=False)
    driver = side_name(f"{site.coordinate}_r", side)
    for i in np.flatnonzero(values > MOVING_SITE_TOLERANCE_M):
        joint = f"{body_name}_slide{i}"
        body.add_joint(
            name=joint,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=axes[:, i],
            limited=mujoco.mjtLimited.mjLIMITED_FALSE,
            damping=0.0,
            armature=0.0,
        )
        spec.add_equality(
            name=f"{joint}_con",
            type=mujoco.mjtEq.mjEQ_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            name1=joint,
            name2=driver,
            data=[0.0, *(values[i] * rows[i]), *[0.0] * 7],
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
        if isinstance(e, MovingSite):
            names = (moving_body_name(path.muscle, k, side), site_name)
            _add_moving_site(spec, body, e, names, side)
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
