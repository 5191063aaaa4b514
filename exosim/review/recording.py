"""A trial's review recording for the rerun viewer: the body moving, its muscles, the joint load.

Everything is in MuJoCo's world frame (z up) in metres, on one timeline ``time``, the
trial's time [s]; the scene's poses, paths and forces come from
`exosim.review.scene_frames`. Entity paths (parts escaped with
`rr.escape_entity_path_part`):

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
- ``device/<name>``: the worn device's geometry (`DeviceFrames`, the comparison's own
  in the worn modes unless another is given).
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

from collections.abc import Sequence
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
from exosim.model.device_frames import DeviceFrames
from exosim.model.myoarm import side_name
from exosim.review.scene_frames import (
    CONDITIONS,
    FORCE_SCALE_M_PER_N,
    SceneFrames,
    activation_colors,
    condition_rgb,
    mesh_bodies,
    review_frames,
    scene_frames,
)

__all__ = ["write_review"]

TIMELINE = "time"
MUSCLE_RADIUS_M = 0.002
MARKER_RADIUS_M = {"measured": 0.008, "model": 0.006}
MARKER_RGB = {"measured": (230, 60, 60), "model": (60, 200, 230)}
DEVICE_RGB = (200, 200, 210)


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
        device: the device's geometry; None for the comparison's (worn modes; the
            ideal mode has none).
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
    review = review_frames(
        human,
        comparison,
        frames=frames,
        every=every,
        markers_m=markers_m,
        marker_labels=marker_labels,
        device=device,
    )
    times = np.asarray(comparison.kinematics.times_s, float)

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
                _log_about(rec, comparison, review.every, force_scale_m_per_N)
                _log_meshes(rec, human.model)
                scene = scene_frames(human, comparison, review.shown)
                _log_scene(rec, scene, review.markers_m, marker_labels, force_scale_m_per_N)
                if review.device is not None:
                    _log_device(rec, review.device, times, review.shown, force_scale_m_per_N)
                _log_plots(rec, comparison, review.selected)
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
    for body, geoms in mesh_bodies(model).items():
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


def _log_scene(
    rec: rr.RecordingStream,
    scene: SceneFrames,
    markers_m: np.ndarray | None,
    marker_labels: Sequence[str],
    force_scale_m_per_N: float,
) -> None:
    """Body transforms, markers, muscle paths and glenoid arrows at the shown frames."""
    n = scene.frames.size
    time = [rr.TimeColumn(TIMELINE, duration=scene.times_s)]
    for k, body in enumerate(scene.bodies):
        xyzw = scene.body_quat_wxyz[:, k][:, [1, 2, 3, 0]]  # MuJoCo's quaternions are (w, x, y, z)
        rec.send_columns(
            _entity("body", body),
            indexes=time,
            columns=rr.Transform3D.columns(translation=scene.body_pos_m[:, k], quaternion=xyzw),
        )
    style = rr.Points3D.from_fields(
        labels=scene.marker_labels, radii=MARKER_RADIUS_M["model"], colors=MARKER_RGB["model"]
    )
    rec.log("markers/model", style, static=True)
    positions = rr.Points3D.columns(positions=scene.model_markers_m.reshape(-1, 3))
    rec.send_columns(
        "markers/model",
        indexes=time,
        columns=positions.partition(np.full(n, len(scene.marker_labels))),
    )
    if markers_m is not None:
        _log_measured(rec, markers_m[scene.frames], marker_labels, time)

    owners = scene.strip_muscles
    same_strips = all(np.array_equal(m, owners[0]) for m in owners)
    names = [scene.muscles[m] for m in owners[0]] if same_strips else None
    strips = [strip for frame in scene.strips for strip in frame]
    for condition in CONDITIONS:
        entity = f"muscles/{condition}"
        style = rr.LineStrips3D.from_fields(labels=names, radii=MUSCLE_RADIUS_M)
        rec.log(entity, style, static=True)
        activations = scene.activations[condition]
        colors = np.concatenate(
            [activation_colors(activations[i, m]) for i, m in enumerate(owners)]
        )
        paths = rr.LineStrips3D.columns(strips=strips, colors=colors)
        rec.send_columns(entity, indexes=time, columns=paths.partition([m.size for m in owners]))
        for side in scene.glenoid_m:
            entity = f"glenoid/{condition}/{side}"
            label = f"GH reaction, {condition.capitalize()} {side}"
            style = rr.Arrows3D.from_fields(
                colors=condition_rgb(condition, side), radii=0.006, labels=label
            )
            rec.log(entity, style, static=True)
            columns = rr.Arrows3D.columns(
                origins=scene.glenoid_m[side],
                vectors=scene.gh_force_N[condition, side] * force_scale_m_per_N,
            )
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
            f"plots/exo_torque/{side}", torque, f"device torque {side}", condition_rgb("exo", side)
        )
        deltoid = comparison.free.muscles.index(side_name("DELT1", side))
        for condition in CONDITIONS:
            result = getattr(comparison, condition)
            label = f"{condition.capitalize()} {side}"
            rgb = condition_rgb(condition, side)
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
