"""MoBL-ARMS's muscle paths, read from its OpenSim model file, as MuJoCo path starts.

OpenSim paths have what MuJoCo tendons do not: points that move with a coordinate
(MovingPathPoint), points active over a coordinate range (ConditionalPathPoint),
ellipsoid and torus wrap objects, and several wrap objects acting on one segment.
This module maps them to MuJoCo's site–wrap–site paths as a start for the fit
(`exosim.model.path_fit`), which then moves the geometry to MoBL-ARMS's lengths and
moment arms:

- a moving point following shoulder elevation becomes a moving site
  (`exosim.model.muscle_paths.MovingSite`) on its own body, its location functions
  replaced by the quartic that fits them in least squares over the coordinate's range
  (MoBL-ARMS's straight-line points exactly, PECM3's splined one within 0.03 mm and
  DELT2's kinked one within 0.55 mm; more than `MOVING_FIT_CHECK_M` is refused); a
  point following a coordinate the grid holds fixed stays at mid-range: pronation 0°;
- a conditional point becomes a fixed site;
- an ellipsoid becomes a cylinder along its longest axis when that axis is at least
  twice the others (radius the mean of the other two) — and, as a second choice, the
  sphere of that radius —, else a sphere of the mean radius;
- a torus becomes a via site at its centre (MoBL-ARMS uses it as a ring the path
  threads);
- each segment between two sites takes at most one wrap object, one of those whose
  range covers the segment, that sits on the body of one of the segment's two ends,
  and whose surface the straight segment cuts in some poses of the grid; the fit tries
  the combinations (`wrap_variants`). An object on a third body moves against both
  ends, and MuJoCo's cylinders are infinite where OpenSim's have a length: a humeral
  cylinder then catches an acromion-to-clavicle segment overhead, and the path jumps;
- the wrap quadrant (``+x``, ``-y``, …) becomes a side site three radii out along that
  axis of the object; for ``all``, the side site goes three radii out on the side where
  the straight segment passes, on average over the check grid (MuJoCo would otherwise
  take the shorter way round, which can switch sides from one pose to the next).
"""

import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from exosim.errors import ModelError
from exosim.model.muscle_curves import simm_spline_values
from exosim.model.muscle_paths import MOVING_SITE_TERMS, MovingSite, MusclePath, PathSite, PathWrap
from exosim.model.myoarm import side_name

OSIM_FILE = "MoBL_ARMS_model_for_mujoco.osim"
BODY_NAMES = {"thorax": "chest_r"}  # OpenSim body -> MyoArm right-arm body
MID_RANGE_RAD = {"pro_sup": 0.0, "elbow_flexion": 0.0}
# Coordinates whose moving points become moving sites, with the range of the fit [rad]
# (MyoArm's joint range).
MOVING_RANGE_RAD = {"shoulder_elv": (0.0, np.pi)}
MOVING_FIT_SAMPLES = 181
MOVING_FIT_CHECK_M = 1e-3  # largest deviation of a moving site from OpenSim's functions
ELONGATED = 2.0
SIDE_DISTANCE_RADII = 3.0


def myoarm_body(osim_body: str) -> str:
    return BODY_NAMES.get(osim_body, f"{osim_body}_r")


def _numbers(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in (text or "").split()])


def _function_value(function: ET.Element, x: float) -> float:
    """An OpenSim function of a path point at `x`: Constant, PiecewiseLinearFunction, or
    SimmSpline (OpenSim's spline from four knots, the parabola through three, the line
    through two)."""
    if function.tag == "Constant":
        return float(function.findtext("value"))
    xs, ys = _numbers(function.findtext("x")), _numbers(function.findtext("y"))
    if function.tag == "SimmSpline":
        return float(simm_spline_values(xs, ys, x))
    return float(np.interp(x, xs, ys))


@dataclass(frozen=True)
class OsimWrap:
    """An OpenSim wrap object in its body's frame."""

    name: str
    kind: str  # WrapSphere, WrapCylinder, WrapEllipsoid, WrapTorus
    body: str  # MyoArm body name
    pos_m: np.ndarray
    rotation: Rotation
    dims_m: np.ndarray
    length_m: float
    quadrant: str


def _wrap_objects(root: ET.Element) -> dict[str, OsimWrap]:
    out = {}
    for body in root.iter("Body"):
        for wrap_set in body.iter("WrapObjectSet"):
            objects = wrap_set.find("objects")
            for w in [] if objects is None else objects:
                dims = w.findtext("radius") or w.findtext("dimensions") or "0"
                out[w.get("name")] = OsimWrap(
                    name=w.get("name"),
                    kind=w.tag,
                    body=myoarm_body(body.get("name")),
                    pos_m=_numbers(w.findtext("translation")),
                    rotation=Rotation.from_euler("XYZ", _numbers(w.findtext("xyz_body_rotation"))),
                    dims_m=_numbers(dims),
                    length_m=float(w.findtext("length") or 0.0),
                    quadrant=(w.findtext("quadrant") or "all").strip(),
                )
    return out


def _moving_coordinate(point: ET.Element) -> str:
    """The coordinate a MovingPathPoint follows ("" for a fixed point)."""
    if point.tag != "MovingPathPoint":
        return ""
    names = {(point.findtext(f"{a}_coordinate") or "").strip() for a in "xyz"} - {""}
    if len(names) != 1:
        raise ModelError(f"Path point {point.get('name')} follows {sorted(names)}; expected one.")
    return names.pop()


def _point_location(point: ET.Element, value_rad: float | None = None) -> np.ndarray:
    """The point's location [m] in its body; a moving point's at `value_rad` of its coordinate
    (default mid-range)."""
    location = _numbers(point.findtext("location"))
    coordinate = _moving_coordinate(point)
    if not coordinate:
        return location
    value = MID_RANGE_RAD.get(coordinate, 0.0) if value_rad is None else value_rad
    for axis, name in enumerate(("x", "y", "z")):
        holder = point.find(f"{name}_location")
        if holder is not None and len(holder):
            location[axis] = _function_value(holder[0], value)
    return location


def _as_mujoco_wraps(wrap: OsimWrap) -> list[PathWrap]:
    """MuJoCo objects standing for `wrap`: an elongated ellipsoid gives its cylinder and
    the sphere of its two shorter axes' mean radius, for the fit to choose from."""
    first = _as_mujoco_wrap(wrap)
    if first.kind == "sphere" or wrap.kind != "WrapEllipsoid":
        return [first]
    radius = float(np.sort(wrap.dims_m)[:2].mean())
    sphere = replace(first, kind="sphere", quat=(1.0, 0.0, 0.0, 0.0), radius_m=radius)
    if first.side_m is not None:
        direction = np.array(first.side_m) - np.array(first.pos_m)
        side = np.array(first.pos_m) + direction * radius / first.radius_m
        sphere = replace(sphere, side_m=tuple(side.tolist()))
    return [first, replace(sphere, half_length_m=0.0)]


def _as_mujoco_wrap(wrap: OsimWrap) -> PathWrap:
    dims = wrap.dims_m if wrap.dims_m.size == 3 else np.full(3, wrap.dims_m[0])
    rotation = wrap.rotation
    if wrap.kind == "WrapCylinder":
        kind, radius, half = "cylinder", float(wrap.dims_m[0]), wrap.length_m / 2
    elif wrap.kind == "WrapEllipsoid" and dims.max() >= ELONGATED * np.sort(dims)[1]:
        axis = int(np.argmax(dims))
        others = [k for k in range(3) if k != axis]
        kind, radius, half = "cylinder", float(dims[others].mean()), float(dims[axis])
        # the geom's z along the ellipsoid's long axis
        to_z = {
            0: Rotation.from_euler("y", 90, degrees=True),
            1: Rotation.from_euler("x", -90, degrees=True),
            2: Rotation.identity(),
        }[axis]
        rotation = rotation * to_z
    else:
        kind, radius, half = "sphere", float(dims.mean()), 0.0
    side = None
    quadrant = wrap.quadrant.lower()
    if quadrant not in ("all", ""):
        sign = -1.0 if quadrant.startswith("-") else 1.0
        axis_vector = np.zeros(3)
        axis_vector["xyz".index(quadrant[-1])] = sign
        side_vector = wrap.rotation.apply(axis_vector) * SIDE_DISTANCE_RADII * radius
        side = tuple((wrap.pos_m + side_vector).tolist())
    x, y, z, w = rotation.as_quat()
    return PathWrap(kind, wrap.body, tuple(wrap.pos_m.tolist()), (w, x, y, z), radius, half, side)


@dataclass(frozen=True)
class OsimPath:
    """A muscle's OpenSim path: its points (as sites) and wrap objects with point ranges."""

    muscle: str
    sites: tuple[PathSite | MovingSite, ...]
    wraps: tuple[tuple[PathWrap, int, int], ...]  # (wrap, first point, last point), 0-based


def _as_site(point: ET.Element) -> PathSite | MovingSite:
    """A path point as a fixed site, or as a moving site if it follows shoulder elevation."""
    body = myoarm_body(point.findtext("body").strip())
    coordinate = _moving_coordinate(point)
    if coordinate not in MOVING_RANGE_RAD:
        return PathSite(body, tuple(_point_location(point).tolist()))
    q = np.linspace(*MOVING_RANGE_RAD[coordinate], MOVING_FIT_SAMPLES)
    locations = np.array([_point_location(point, v) for v in q])
    coefficients = np.polynomial.polynomial.polyfit(q, locations, MOVING_SITE_TERMS - 1)
    site = MovingSite(body, coordinate, tuple(tuple(c) for c in coefficients.tolist()))
    deviation = max(
        np.linalg.norm(site.position_m(v) - x) for v, x in zip(q, locations, strict=True)
    )
    if deviation > MOVING_FIT_CHECK_M:
        raise ModelError(
            f"Path point {point.get('name')} moves off a quartic by {deviation * 1e3:.1f} mm."
        )
    return site


def read_osim_paths(folder: Path, muscles: tuple[str, ...]) -> dict[str, OsimPath]:
    """The OpenSim paths of `muscles` from the model file in `folder`."""
    try:
        root = ET.parse(Path(folder) / OSIM_FILE).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"Cannot read the MoBL-ARMS model file in {folder}: {exc}.") from exc
    wraps = _wrap_objects(root)
    out = {}
    for element in root.iter():
        name = element.get("name")
        if name not in muscles or not element.tag.endswith("Muscle_Deprecated"):
            continue
        path = element.find("GeometryPath")
        points = list(path.find("PathPointSet").find("objects"))
        sites = tuple(_as_site(p) for p in points)
        used = []
        wrap_set = path.find("PathWrapSet").find("objects")
        for w in [] if wrap_set is None else wrap_set:
            first, last = (int(v) for v in _numbers(w.findtext("range")))
            if first < 0:
                first, last = 1, len(sites)
            used.append((wraps[w.findtext("wrap_object").strip()], first - 1, last - 1))
        # A torus becomes a via site at its centre after the first point of its range.
        inserted = {
            first: PathSite(t.body, tuple(t.pos_m.tolist()))
            for t, first, _ in used
            if t.kind == "WrapTorus"
        }
        new_index, all_sites = [], []
        for k, site in enumerate(sites):
            new_index.append(len(all_sites))
            all_sites.append(site)
            if k in inserted:
                all_sites.append(inserted[k])
        wrap_list = tuple(
            (mujoco_wrap, new_index[first], new_index[last])
            for w, first, last in used
            if w.kind != "WrapTorus"
            for mujoco_wrap in _as_mujoco_wraps(w)
        )
        out[name] = OsimPath(name, tuple(all_sites), wrap_list)
    return out


def assemble_path(osim: OsimPath, segment_wraps: dict[int, PathWrap]) -> MusclePath:
    """A MuJoCo path: the OpenSim sites with wrap `segment_wraps[k]` between sites k and k+1."""
    elements: list = []
    for k, site in enumerate(osim.sites):
        elements.append(site)
        if k in segment_wraps:
            elements.append(segment_wraps[k])
    return MusclePath(osim.muscle, tuple(elements))


MAX_VARIANTS = 6
WRAPS_PER_SEGMENT = 2  # the wrap objects tried on one segment, most often cut first


def _world(data: mujoco.MjData, model: mujoco.MjModel, body: str, pos: np.ndarray) -> np.ndarray:
    b = model.body(body).id
    return data.xpos[b] + data.xmat[b].reshape(3, 3) @ pos


def _site_world(
    data: mujoco.MjData, model: mujoco.MjModel, site: PathSite | MovingSite
) -> np.ndarray:
    """(3,) where `site` is at data's pose (a right-arm site)."""
    if isinstance(site, PathSite):
        return _world(data, model, site.body, np.array(site.pos_m))
    q = data.qpos[model.jnt_qposadr[model.joint(side_name(f"{site.coordinate}_r", "r")).id]]
    return _world(data, model, site.body, site.position_m(q))


def _closest(
    wrap: PathWrap,
    centre: np.ndarray,
    axis: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    cylinder_half_length_m: float,
) -> tuple[bool, np.ndarray]:
    """Whether the straight segment a–b passes inside the wrap object (a cylinder as long
    as given), and the unit vector (3,) from the centre (or axis) to its closest point."""
    t = np.linspace(0.0, 1.0, 41)[:, None]
    points = a + t * (b - a) - centre
    if wrap.kind == "cylinder":
        along = points @ axis
        points = (points - np.outer(along, axis))[np.abs(along) <= cylinder_half_length_m]
        if not len(points):
            return False, np.zeros(3)
    distance = np.linalg.norm(points, axis=1)
    k = int(np.argmin(distance))
    return bool(distance[k] < wrap.radius_m), points[k] / max(distance[k], 1e-9)


def wrap_variants(model: mujoco.MjModel, qpos: np.ndarray, osim: OsimPath) -> list[MusclePath]:
    """MuJoCo paths for `osim`: each segment takes one of the wrap objects whose range covers
    it and that the straight segment cuts in some of the poses `qpos` (n, nq).

    Cylinders are checked at their drawn length (OpenSim's), then as infinite (MuJoCo's);
    per segment the `WRAPS_PER_SEGMENT` most often cut are tried, in every combination
    (the most often cut first; at most `MAX_VARIANTS` in all). A wrap without a quadrant
    gets a side site on the side the segment passes, on average over the poses where it
    cuts.
    """
    variants: list[MusclePath] = []
    for infinite in (False, True):
        for v in _wrap_variants(model, qpos, osim, infinite=infinite):
            if v not in variants:
                variants.append(v)
    return variants[:MAX_VARIANTS]


SIDE_TURNS = 6  # directions a wrap's side site is turned to, each a further start


def turned_sides(path: MusclePath) -> list[MusclePath]:
    """`path` with one wrap's side site moved, wrap by wrap, to each of `SIDE_TURNS`
    directions `SIDE_DISTANCE_RADII` radii out from the object's centre: a sphere's local
    ±x, ±y and ±z, a cylinder's six directions 60° apart around its axis. The fit tries
    them as starts: where the quadrant (or the side the segment passes on average) puts
    the side site, the path can be held on a side it leaves elsewhere in the grid.
    A turn onto the side site's own place is left out.
    """
    out = []
    for k, wrap in enumerate(path.elements):
        if not isinstance(wrap, PathWrap):
            continue
        w, x, y, z = wrap.quat
        rotation = Rotation.from_quat([x, y, z, w])
        if wrap.kind == "cylinder":
            turns = np.arange(SIDE_TURNS) * 2 * np.pi / SIDE_TURNS
            local = np.column_stack([np.cos(turns), np.sin(turns), np.zeros(SIDE_TURNS)])
        else:
            local = np.vstack([np.eye(3), -np.eye(3)])[[0, 3, 1, 4, 2, 5]]
        for direction in rotation.apply(local):
            side = np.array(wrap.pos_m) + SIDE_DISTANCE_RADII * wrap.radius_m * direction
            if wrap.side_m is not None and np.allclose(side, wrap.side_m, rtol=0.0, atol=1e-9):
                continue
            elements = list(path.elements)
            elements[k] = replace(wrap, side_m=tuple(side.tolist()))
            out.append(MusclePath(path.muscle, tuple(elements)))
    return out


def _wrap_variants(
    model: mujoco.MjModel, qpos: np.ndarray, osim: OsimPath, *, infinite: bool
) -> list[MusclePath]:
    data = mujoco.MjData(model)
    n_seg = len(osim.sites) - 1
    hits = np.zeros((len(osim.wraps), n_seg), dtype=int)
    towards = np.zeros((len(osim.wraps), n_seg, 3))
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        ends = [_site_world(data, model, s) for s in osim.sites]
        for i, (wrap, first, last) in enumerate(osim.wraps):
            b = model.body(wrap.body).id
            rotation = data.xmat[b].reshape(3, 3)
            centre = data.xpos[b] + rotation @ np.array(wrap.pos_m)
            w, x, y, z = wrap.quat
            axis = rotation @ Rotation.from_quat([x, y, z, w]).apply([0.0, 0.0, 1.0])
            for k in range(first, min(last, n_seg)):
                if wrap.body not in (osim.sites[k].body, osim.sites[k + 1].body):
                    continue  # on a third body: see the module docstring
                half = np.inf if infinite else wrap.half_length_m
                cut, direction = _closest(wrap, centre, axis, ends[k], ends[k + 1], half)
                if cut:
                    hits[i, k] += 1
                    towards[i, k] += rotation.T @ direction
    options: list[list[tuple[int, PathWrap]]] = []
    for k in range(n_seg):
        ranked = [i for i in np.argsort(-hits[:, k], kind="stable") if hits[i, k] > 0]
        choices = []
        for i in ranked[:WRAPS_PER_SEGMENT]:
            wrap = osim.wraps[i][0]
            if wrap.side_m is None:
                direction = towards[i, k] / np.linalg.norm(towards[i, k])
                side = np.array(wrap.pos_m) + SIDE_DISTANCE_RADII * wrap.radius_m * direction
                wrap = replace(wrap, side_m=tuple(side.tolist()))
            choices.append((k, wrap))
        if choices:
            options.append(choices)
    return [assemble_path(osim, dict(combo)) for combo in itertools.product(*options)]
