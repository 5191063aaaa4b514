"""A trial's review recording for the rerun viewer: the body moving, its muscles, the joint load.

Everything is in MuJoCo's world frame (z up) in metres, on one timeline ``time``, the
trial's time [s]. Entity paths (parts escaped with `rr.escape_entity_path_part`):

- ``body/<body>``: every body that carries bone meshes, one `rr.Transform3D` per
  logged frame (``data.xpos``, ``data.xquat`` after `mj_fwdPosition`, which runs the
  kinematics); ``body/<body>/<geom>``: its meshes, static `rr.Mesh3D` in the body's
  frame with area-weighted vertex normals, logged once (the world's scenery meshes
  are left out). Only the transforms change with time, which keeps the file small.
- ``markers/measured``: the trial's markers, the visible ones of each frame, labelled;
  ``markers/model``: the model's marker sites (``marker_<LABEL>``). `rr.Points3D`.
- ``muscles/free``, ``muscles/exo``: every muscle's path (``wrap_xpos`` after
  `mj_fwdPosition`), one strip per muscle (a pulley would split it), labelled with
  its name and coloured by its activation in that condition, 0 → 1 on viridis
  (`activation_colors`). Both conditions share the motion, so the two subtrees hold
  the same paths and differ in colour only; the blueprint shows each in its own 3D
  view.
- ``glenoid/free/<side>``, ``glenoid/exo/<side>``: the glenohumeral reaction, the
  force the glenoid exerts on the humerus, as an arrow from the glenoid site (the
  joint centre) along the force in the world frame (the glenoid axes times the
  components), `FORCE_SCALE_M_PER_N` long per newton (0.1 mm/N: 1 kN draws 10 cm;
  the reaction reaches about 2 kN with the arms overhead).
- ``device/<name>``: the device's geometry when given (`DeviceFrames`).
- ``plots/shoulder_elevation/<side>`` [deg], ``plots/exo_torque/<side>`` [N·m],
  ``plots/delt1/<side>/<condition>`` (anterior deltoid activation),
  ``plots/gh_<component>/<side>/<condition>`` [N] for the infero-superior,
  antero-posterior (anterior +) and distraction components: `rr.Scalars`, with
  static `rr.SeriesLines` naming and colouring each line.
- ``about``: a text document with the trial, the setting and these scales.

The 3D entities are logged every `every`-th frame of the selection (by default the
step closest to `REVIEW_RATE_HZ`); the plots at every frame of the selection.

The blueprint: the Free and Exo 3D views side by side, the plots below.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.error_utils import catch_and_log_exceptions

from exosim.comparison.pipeline import GH_COMPONENTS, ComparisonResult
from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.model import HumanModel
from exosim.model.myoarm import side_name

__all__ = [
    "FORCE_SCALE_M_PER_N",
    "REVIEW_RATE_HZ",
    "DeviceFrames",
    "activation_colors",
    "default_every",
    "glenoid_force_world",
    "write_review",
]

REVIEW_RATE_HZ = 25.0  # 3D frames per second of trial by default: 500 frames for 20 s
FORCE_SCALE_M_PER_N = 1e-4  # arrow length per newton of force
TIMELINE = "time"
CONDITIONS = ("free", "exo")
CONDITION_RGB = {"free": (90, 140, 230), "exo": (240, 140, 40)}  # plots and arrows
LEFT_SHADE = 0.65  # left-side lines and arrows are darker
MUSCLE_RADIUS_M = 0.002
MARKER_RADIUS_M = {"measured": 0.008, "model": 0.006}
MARKER_RGB = {"measured": (230, 60, 60), "model": (60, 200, 230)}
DEVICE_RGB = (200, 200, 210)
VIRIDIS = np.array(  # viridis at 0, 0.25, 0.5, 0.75, 1
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float
)


@dataclass(frozen=True)
class DeviceFrames:
    """The device's geometry at every frame of the trial, world frame.

    Each entry is logged under ``device/<name>`` (a ``/`` in a name nests it, e.g.
    ``r/cable``), at the frames the recording shows.

    Attributes:
        polylines: name → one (n_points, 3) polyline per trial frame [m] (a sequence
            of n_frames arrays, or an (n_frames, n_points, 3) array): the back
            frame's hinge chain, the cable.
        points: name → one (n_points, 3) array per trial frame [m]: the cable anchor,
            the cuff.
        forces: name → (origins (n_frames, 3) [m], forces (n_frames, 3) [N]): the
            cuff's force on the arm, drawn at the recording's force scale.
    """

    polylines: Mapping[str, Sequence[np.ndarray] | np.ndarray] = field(default_factory=dict)
    points: Mapping[str, Sequence[np.ndarray] | np.ndarray] = field(default_factory=dict)
    forces: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def check(self, n_frames: int) -> None:
        """Raise `TrialError` unless every entry has one value per trial frame."""
        entries = [*self.polylines.items(), *self.points.items()]
        entries += [(name, pair[0]) for name, pair in self.forces.items()]
        entries += [(name, pair[1]) for name, pair in self.forces.items()]
        for name, frames in entries:
            if len(frames) != n_frames:
                raise TrialError(
                    f"The device's {name!r} has {len(frames)} frames and the trial "
                    f"{n_frames}; give one value per trial frame."
                )


def activation_colors(activations: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 sRGB colours of activations in [0, 1] on viridis (clipped)."""
    a = np.clip(np.nan_to_num(np.asarray(activations, float)), 0.0, 1.0)
    stops = np.linspace(0.0, 1.0, len(VIRIDIS))
    rgb = [np.interp(a, stops, VIRIDIS[:, c]) for c in range(3)]
    return np.rint(np.stack(rgb, axis=-1)).astype(np.uint8)


def glenoid_force_world(rotation: np.ndarray, components_N: np.ndarray, side: str) -> np.ndarray:
    """(3,) the glenohumeral reaction in the world frame [N].

    Args:
        rotation: (3, 3) the glenoid site's world axes (`glenoid_rotation`).
        components_N: (3,) infero-superior, antero-posterior (anterior +),
            distraction [N] (`exosim.model.glenoid_components`).
        side: "r" or "l".
    """
    infero_superior, anterior, distraction = np.asarray(components_N, float)
    anterior_sign = 1.0 if side == "r" else -1.0  # the site's x is posterior on the left
    return rotation @ np.array([anterior_sign * anterior, infero_superior, distraction])


def default_every(times_s: np.ndarray) -> int:
    """The step between logged 3D frames that comes closest to `REVIEW_RATE_HZ`."""
    if times_s.size < 2:
        return 1
    rate_hz = 1.0 / float(np.mean(np.diff(times_s)))
    return max(1, round(rate_hz / REVIEW_RATE_HZ))


def write_review(
    human: HumanModel,
    comparison: ComparisonResult,
    path: Path,
    *,
    markers_m: np.ndarray | None = None,
    marker_labels: Sequence[str] = (),
    device: DeviceFrames | None = None,
    frames: slice | None = None,
    every: int | None = None,
    force_scale_m_per_N: float = FORCE_SCALE_M_PER_N,
) -> Path:
    """Write the trial's review recording (module docstring) to `path`, headless.

    The file is written under a temporary name in the same folder (created if
    needed) and renamed at the end, so a failure leaves no partial file.

    Args:
        human: the model the comparison ran on.
        comparison: Free against Exo (`exosim.comparison.pipeline.compare`).
        path: the recording, ending in ``.rrd``.
        markers_m: (n_frames, n_markers, 3) the measured markers [m], NaN where
            occluded (`Trial.markers_m`), or None (a .mot trial has none).
        marker_labels: (n_markers,) their labels.
        device: the device's geometry, or None.
        frames: the trial frames to record (all by default).
        every: log the 3D entities every `every`-th selected frame; None for
            `default_every` (25 Hz). The plots hold every selected frame.
        force_scale_m_per_N: arrow length per newton [m/N].

    Returns:
        `path`.

    Raises:
        TrialError: the path does not end in .rrd, the selection holds no frame,
            `every` is below 1, the markers or device do not match the trial's
            frames, the motion does not fit the model, or rerun logging is switched
            off (``RERUN=off``).
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise TrialError(f"The recording {path} must end in .rrd, rerun's file extension.")
    kinematics = comparison.kinematics
    times = np.asarray(kinematics.times_s, float)
    n_frames = times.size
    if kinematics.qpos.shape[1] != human.model.nq:
        raise TrialError(
            f"The motion has {kinematics.qpos.shape[1]} coordinates and the model "
            f"{human.model.nq}; record the comparison with the model it ran on."
        )
    selected = np.arange(n_frames)[frames if frames is not None else slice(None)]
    if selected.size == 0:
        raise TrialError(
            f"The frames {frames} select none of the trial's {n_frames}; choose a slice inside it."
        )
    every = default_every(times) if every is None else every
    if every < 1:
        raise TrialError(f"every = {every}: give 1 or more (log every `every`-th frame).")
    shown = selected[::every]
    if markers_m is not None:
        markers_m = np.asarray(markers_m, float)
        if markers_m.shape != (n_frames, len(marker_labels), 3):
            raise TrialError(
                f"The measured markers are {markers_m.shape}; give (n_frames={n_frames}, "
                f"n_labels={len(marker_labels)}, 3) with one label per marker."
            )
    if device is not None:
        device.check(n_frames)

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary:
        rec = rr.RecordingStream("exosim")  # a fresh recording id: files never merge
        if not rec.is_enabled():
            raise TrialError("rerun logging is switched off (RERUN=off); unset RERUN to record.")
        rec.set_log_time_enabled(False)
        rec.save(temporary)
        try:
            with _strict():
                rec.send_recording_name(comparison.name)
                rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
                _log_about(rec, comparison, every, force_scale_m_per_N)
                _log_meshes(rec, human.model)
                _log_scene(
                    rec, human, comparison, shown, markers_m, marker_labels, force_scale_m_per_N
                )
                if device is not None:
                    _log_device(rec, device, times, shown, force_scale_m_per_N)
                _log_plots(rec, comparison, selected)
                rec.send_blueprint(_blueprint())
            rec.flush()
        finally:
            rec.disconnect()  # closes the file, with its footer
    return path


def _strict() -> catch_and_log_exceptions:
    """Raise on misuse of rerun's API in this thread instead of warning and dropping data."""
    return catch_and_log_exceptions(context="exosim review", strict=True)


def _entity(*parts: str) -> str:
    return "/".join(rr.escape_entity_path_part(p) for part in parts for p in part.split("/"))


def _mesh_bodies(model: mujoco.MjModel) -> dict[int, list[int]]:
    """Body id → its mesh geoms, for bodies other than the world."""
    geoms = np.flatnonzero(
        (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_bodyid > 0)
    )
    bodies: dict[int, list[int]] = {}
    for geom in geoms:
        bodies.setdefault(int(model.geom_bodyid[geom]), []).append(int(geom))
    return bodies


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) area-weighted unit normals of a triangle mesh's vertices."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    face_normals = np.cross(v1 - v0, v2 - v0)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-12)


def _log_meshes(rec: rr.RecordingStream, model: mujoco.MjModel) -> None:
    """Every body's bone meshes, once, static, in the body's frame."""
    for body, geoms in _mesh_bodies(model).items():
        for geom in geoms:
            mesh = model.geom_dataid[geom]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            vertices = model.mesh_vert[start : start + count].astype(float)
            face_start, face_count = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            faces = model.mesh_face[face_start : face_start + face_count]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
            rot = rot.reshape(3, 3)
            vertices_body = vertices @ rot.T + model.geom_pos[geom]
            material = model.geom_matid[geom]
            rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]
            name = model.geom(geom).name or model.mesh(mesh).name
            rec.log(
                _entity("body", model.body(body).name, name),
                rr.Mesh3D(
                    vertex_positions=vertices_body.astype(np.float32),
                    triangle_indices=faces.astype(np.uint32),
                    vertex_normals=_vertex_normals(vertices_body, faces).astype(np.float32),
                    albedo_factor=np.asarray(rgba, np.float32),
                ),
                static=True,
            )


def _muscles(model: mujoco.MjModel, names: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """The model's muscles (tendon-driven actuators the results name): names, tendons."""
    muscles = [
        a
        for a in range(model.nu)
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON
        and model.actuator(a).name in names
    ]
    tendons = model.actuator_trnid[muscles, 0]
    return [model.actuator(a).name for a in muscles], np.asarray(tendons, dtype=int)


def _muscle_strips(data: mujoco.MjData, tendons: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Each tendon's path at data's pose, split at pulleys: strips, and each one's muscle."""
    points = data.wrap_xpos.reshape(-1, 3)
    objects = data.wrap_obj.reshape(-1)
    strips, owners = [], []
    for muscle, tendon in enumerate(tendons):
        start, count = data.ten_wrapadr[tendon], data.ten_wrapnum[tendon]
        piece: list[int] = []
        for k in range(start, start + count + 1):
            if k < start + count and objects[k] != -2:  # -2: a pulley ends the strip
                piece.append(k)
                continue
            if len(piece) >= 2:
                strips.append(points[piece].copy())
                owners.append(muscle)
            piece = []
    return strips, np.array(owners, dtype=int)


def _log_scene(
    rec: rr.RecordingStream,
    human: HumanModel,
    comparison: ComparisonResult,
    shown: np.ndarray,
    markers_m: np.ndarray | None,
    marker_labels: Sequence[str],
    force_scale_m_per_N: float,
) -> None:
    """Body transforms, markers, muscle paths and glenoid arrows at the shown frames."""
    model = human.model
    data = mujoco.MjData(model)
    bodies = list(_mesh_bodies(model))
    model_labels = [m.label for m in human.marker_set.markers]
    sites = [model.site(f"marker_{label}").id for label in model_labels]
    glenoids = {s: model.site(side_name("glenoid_r", s)).id for s in comparison.sides}
    muscle_names, tendons = _muscles(model, comparison.free.muscles)
    columns = {
        c: np.array([getattr(comparison, c).muscles.index(m) for m in muscle_names], dtype=int)
        for c in CONDITIONS
    }
    n = shown.size
    xpos = np.zeros((n, len(bodies), 3))
    xquat = np.zeros((n, len(bodies), 4))
    model_markers = np.zeros((n, len(sites), 3))
    strips: list[np.ndarray] = []
    strip_muscles: list[np.ndarray] = []  # per frame: each strip's muscle
    strip_colors: dict[str, list[np.ndarray]] = {c: [] for c in CONDITIONS}
    arrows = {(c, s): np.zeros((2, n, 3)) for c in CONDITIONS for s in comparison.sides}
    for i, frame in enumerate(shown):
        data.qpos[:] = comparison.kinematics.qpos[frame]
        mujoco.mj_fwdPosition(model, data)
        xpos[i] = data.xpos[bodies]
        xquat[i] = data.xquat[bodies]
        model_markers[i] = data.site_xpos[sites]
        frame_strips, owners = _muscle_strips(data, tendons)
        strips += frame_strips
        strip_muscles.append(owners)
        for condition in CONDITIONS:
            result = getattr(comparison, condition)
            activations = result.activations[frame, columns[condition][owners]]
            strip_colors[condition].append(activation_colors(activations))
            for side, site in glenoids.items():
                rotation = data.site_xmat[site].reshape(3, 3)
                gh_N = result.gh_N[frame, ("r", "l").index(side)]
                force = glenoid_force_world(rotation, gh_N, side)
                arrows[condition, side][:, i] = data.site_xpos[site], force * force_scale_m_per_N

    time = [rr.TimeColumn(TIMELINE, duration=comparison.kinematics.times_s[shown])]
    for k, body in enumerate(bodies):
        xyzw = xquat[:, k][:, [1, 2, 3, 0]]  # MuJoCo's quaternions are (w, x, y, z)
        rec.send_columns(
            _entity("body", model.body(body).name),
            indexes=time,
            columns=rr.Transform3D.columns(translation=xpos[:, k], quaternion=xyzw),
        )
    style = rr.Points3D.from_fields(
        labels=model_labels, radii=MARKER_RADIUS_M["model"], colors=MARKER_RGB["model"]
    )
    rec.log("markers/model", style, static=True)
    positions = rr.Points3D.columns(positions=model_markers.reshape(-1, 3))
    rec.send_columns(
        "markers/model", indexes=time, columns=positions.partition(np.full(n, len(sites)))
    )
    if markers_m is not None:
        _log_measured(rec, markers_m[shown], marker_labels, time)

    same_strips = all(np.array_equal(m, strip_muscles[0]) for m in strip_muscles)
    names = [muscle_names[m] for m in strip_muscles[0]] if same_strips else None
    counts = [m.size for m in strip_muscles]
    for condition in CONDITIONS:
        entity = f"muscles/{condition}"
        style = rr.LineStrips3D.from_fields(labels=names, radii=MUSCLE_RADIUS_M)
        rec.log(entity, style, static=True)
        colors = np.concatenate(strip_colors[condition])
        paths = rr.LineStrips3D.columns(strips=strips, colors=colors)
        rec.send_columns(entity, indexes=time, columns=paths.partition(counts))
        for side in comparison.sides:
            entity = f"glenoid/{condition}/{side}"
            label = f"GH reaction, {condition.capitalize()} {side}"
            style = rr.Arrows3D.from_fields(
                colors=_condition_rgb(condition, side), radii=0.006, labels=label
            )
            rec.log(entity, style, static=True)
            origins, vectors = arrows[condition, side]
            columns = rr.Arrows3D.columns(origins=origins, vectors=vectors)
            rec.send_columns(entity, indexes=time, columns=columns)


def _log_measured(
    rec: rr.RecordingStream, markers_m: np.ndarray, labels: Sequence[str], index: list
) -> None:
    """The visible measured markers of each shown frame, labelled."""
    visible = np.isfinite(markers_m).all(axis=2)
    label_array = np.array(labels, dtype=object)
    rec.log(
        "markers/measured",
        rr.Points3D.from_fields(radii=MARKER_RADIUS_M["measured"], colors=MARKER_RGB["measured"]),
        static=True,
    )
    rec.send_columns(
        "markers/measured",
        indexes=index,
        columns=rr.Points3D.columns(
            positions=markers_m[visible].reshape(-1, 3),
            labels=[str(label) for frame in visible for label in label_array[frame]],
        ).partition(visible.sum(axis=1)),
    )


def _log_device(
    rec: rr.RecordingStream,
    device: DeviceFrames,
    times: np.ndarray,
    shown: np.ndarray,
    force_scale_m_per_N: float,
) -> None:
    """The device's polylines, points and forces at the shown frames."""
    index = [rr.TimeColumn(TIMELINE, duration=times[shown])]
    for name, frames in device.polylines.items():
        strips = [np.asarray(frames[f], float).reshape(-1, 3) for f in shown]
        entity = _entity("device", name)
        rec.log(entity, rr.LineStrips3D.from_fields(colors=DEVICE_RGB, radii=0.004), static=True)
        rec.send_columns(entity, indexes=index, columns=rr.LineStrips3D.columns(strips=strips))
    for name, frames in device.points.items():
        points = [np.asarray(frames[f], float).reshape(-1, 3) for f in shown]
        entity = _entity("device", name)
        rec.log(entity, rr.Points3D.from_fields(colors=DEVICE_RGB, radii=0.008), static=True)
        rec.send_columns(
            entity,
            indexes=index,
            columns=rr.Points3D.columns(positions=np.concatenate(points)).partition(
                [len(p) for p in points]
            ),
        )
    for name, (origins, forces) in device.forces.items():
        entity = _entity("device", name)
        rec.log(entity, rr.Arrows3D.from_fields(colors=DEVICE_RGB, radii=0.005), static=True)
        rec.send_columns(
            entity,
            indexes=index,
            columns=rr.Arrows3D.columns(
                origins=np.asarray(origins, float)[shown],
                vectors=np.asarray(forces, float)[shown] * force_scale_m_per_N,
            ),
        )


def _condition_rgb(condition: str, side: str) -> tuple[int, int, int]:
    shade = 1.0 if side == "r" else LEFT_SHADE
    return tuple(round(c * shade) for c in CONDITION_RGB[condition])


def _log_plots(rec: rr.RecordingStream, comparison: ComparisonResult, selected: np.ndarray) -> None:
    """The time series at every selected frame."""
    index = [rr.TimeColumn(TIMELINE, duration=comparison.kinematics.times_s[selected])]

    def series(entity: str, values: np.ndarray, name: str, rgb: tuple[int, int, int]) -> None:
        rec.log(entity, rr.SeriesLines(names=name, colors=rgb), static=True)
        rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values))

    for side in comparison.sides:
        i = ("r", "l").index(side)
        grey = (200, 200, 200) if side == "r" else (140, 140, 140)
        elevation = comparison.free.shoulder_elevation_deg[selected, i]
        series(f"plots/shoulder_elevation/{side}", elevation, f"elevation {side}", grey)
        torque = comparison.exo.exo_torque_Nm[selected, i]
        series(
            f"plots/exo_torque/{side}", torque, f"device torque {side}", _condition_rgb("exo", side)
        )
        deltoid = comparison.free.muscles.index(side_name("DELT1", side))
        for condition in CONDITIONS:
            result = getattr(comparison, condition)
            label = f"{condition.capitalize()} {side}"
            rgb = _condition_rgb(condition, side)
            series(
                f"plots/delt1/{side}/{condition}", result.activations[selected, deltoid], label, rgb
            )
            for c, component in enumerate(GH_COMPONENTS):
                values = result.gh_N[selected, i, c]
                series(f"plots/gh_{component}/{side}/{condition}", values, label, rgb)


def _log_about(
    rec: rr.RecordingStream, comparison: ComparisonResult, every: int, force_scale_m_per_N: float
) -> None:
    s = comparison.settings
    text = (
        f"# {comparison.name}: Free against Exo\n\n"
        f"Device setting B_c {s.bc_mm:g} mm, B_a {s.ba_mm:g} mm, {s.support_mode.value} support; "
        f"{s.criterion.value}{', stability constraint' if s.stability else ''}.\n\n"
        f"3D: every {every}. frame. Muscles coloured by activation 0 → 1 (viridis). "
        f"Glenohumeral reaction (glenoid on humerus) drawn {force_scale_m_per_N * 1e3:g} mm per N "
        "from the joint centre; blue Free, orange Exo. Plots at every frame.\n"
    )
    rec.log("about", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def _blueprint() -> rrb.Blueprint:
    """Free and Exo 3D views side by side, the plots under them."""
    shared = ["+ /body/**", "+ /markers/**", "+ /device/**"]
    views_3d = [
        rrb.Spatial3DView(
            name=condition.capitalize(),
            origin="/",
            contents=[*shared, f"+ /muscles/{condition}/**", f"+ /glenoid/{condition}/**"],
        )
        for condition in CONDITIONS
    ]
    plots = [
        rrb.TimeSeriesView(name="Shoulder elevation [deg]", origin="/plots/shoulder_elevation"),
        rrb.TimeSeriesView(name="Anterior deltoid activation", origin="/plots/delt1"),
        rrb.TimeSeriesView(name="Device torque [N·m]", origin="/plots/exo_torque"),
    ]
    plots += [
        rrb.TimeSeriesView(
            name=f"GH {component.replace('_', '-')} [N]", origin=f"/plots/gh_{component}"
        )
        for component in GH_COMPONENTS
    ]
    plots.append(rrb.TextDocumentView(name="About", origin="/about"))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*views_3d),
            rrb.Grid(*plots, grid_columns=4),
            row_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, expanded=True),
        collapse_panels=False,
    )
