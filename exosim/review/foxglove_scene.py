"""The analysed trial as an MCAP file for Foxglove: the body, its muscles, the joint load, plots.

Every scene message is one of Foxglove's published schemas, Protobuf-encoded with the
official definitions (`foxglove_schemas_protobuf`); each schema is stored in the file
as the FileDescriptorSet of its ``.proto`` and those it imports. Everything is in
MuJoCo's world frame (z up, frame ``world``), in metres; log and publish times, and
the messages' ``timestamp``, are the trial's time in nanoseconds. Topics:

- ``/tf`` (`foxglove.FrameTransforms`): ``world`` → each body that carries bone
  meshes (frame named after the body), its pose in the world.
- ``/markers`` (`foxglove.PointCloud`): the measured markers visible in the frame;
  ``/markers/model``: the model's marker sites. Float32 x, y, z, in the labels' order.
- ``/skeleton`` (`foxglove.SceneUpdate`): the bones, a line from each body's origin
  to its nearest ancestor's among those bodies.
- ``/muscles/free``, ``/muscles/exo`` (`foxglove.SceneUpdate`): one entity per muscle
  (id its name, metadata its activation), its path as line strips coloured by its
  activation in that condition, 0 → 1 on viridis.
- ``/gh_force/free``, ``/gh_force/exo`` (`foxglove.SceneUpdate`): the glenohumeral
  reaction (glenoid on humerus), one arrow per arm (entity ``r``, ``l``) from the
  joint centre along the force, `FORCE_SCALE_M_PER_N` long per newton; deleted in a
  frame whose optimisation failed.
- ``/device`` (`foxglove.SceneUpdate`): the worn device (`DeviceFrames`): its parts as
  lines, the cuffs and belt as spheres, the cuff forces as arrows at the same scale.
- ``/series`` (JSON, schema ``exosim.TrialSeries``): at every frame, ``time_s``,
  ``shoulder_flexion_deg`` and ``exo_torque_Nm`` per side (``r``, ``l``), and per
  condition and side ``delt1`` (anterior deltoid activation) and ``gh_force_N``
  (reaction magnitude); a failed frame's value is null. Plot paths such as
  ``/series.delt1.exo.r``.

The 3D topics hold every `every`-th frame (25 Hz by default), ``/series`` every frame;
``/markers`` is there when measured markers are given, ``/device`` when the device is.
A metadata record ``exosim`` names the trial, the setting and the scales.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message
from mcap.writer import Writer

from exosim.comparison.pipeline import ComparisonResult
from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.model import HumanModel
from exosim.model.device_frames import DeviceFrames
from exosim.model.myoarm import side_name
from exosim.review.foxglove_messages import (
    WORLD,
    add_arrow,
    add_line,
    add_sphere,
    file_descriptor_set,
    point_cloud,
    scene_entity,
    set_xyz,
)
from exosim.review.scene_frames import (
    CONDITIONS,
    FORCE_SCALE_M_PER_N,
    ReviewFrames,
    SceneFrames,
    activation_colors,
    condition_rgb,
    review_frames,
    scene_frames,
)

__all__ = ["SERIES_SCHEMA", "TOPICS", "write_foxglove_scene"]

TOPICS = {
    "/tf": FrameTransforms,
    "/markers": PointCloud,
    "/markers/model": PointCloud,
    "/skeleton": SceneUpdate,
    "/muscles/free": SceneUpdate,
    "/muscles/exo": SceneUpdate,
    "/gh_force/free": SceneUpdate,
    "/gh_force/exo": SceneUpdate,
    "/device": SceneUpdate,
}
"""The scene's topics and their messages' classes (official Foxglove schemas)."""
SERIES_TOPIC = "/series"
_SIDES = {"type": "object", "properties": {s: {"type": ["number", "null"]} for s in "rl"}}
_CONDITIONS = {"type": "object", "properties": {c: _SIDES for c in CONDITIONS}}
SERIES_SCHEMA: dict[str, Any] = {
    "title": "exosim.TrialSeries",
    "description": "The trial's series at one frame: per side r and l, per condition.",
    "type": "object",
    "properties": {
        "time_s": {"type": "number"},
        "shoulder_flexion_deg": _SIDES,
        "exo_torque_Nm": _SIDES,
        "delt1": _CONDITIONS,
        "gh_force_N": _CONDITIONS,
    },
}
"""JSON schema of the ``/series`` messages."""

SKELETON_RGBA = (0.9, 0.9, 0.85, 1.0)
DEVICE_RGBA = (0.78, 0.78, 0.82, 1.0)
MARKER_SIZE_M = {"cuff": 0.02, "belt": 0.03}
LINE_THICKNESS_M = {"skeleton": 0.008, "muscle": 0.003, "device": 0.008}


def write_foxglove_scene(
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
    """Write the analysed trial (module docstring) to `path`, atomically.

    Args:
        human: the model the comparison ran on.
        comparison: Free against Exo (`exosim.comparison.pipeline.compare`).
        path: the file, ending in ``.mcap``.
        markers_m: (n_frames, n_markers, 3) the measured markers [m], NaN where
            occluded (`Trial.markers_m`), or None (a .mot trial has none).
        marker_labels: (n_markers,) their labels.
        device: the device's geometry; None for the comparison's (worn modes; the
            ideal mode has none).
        frames: the trial frames to write (all by default).
        every: write the 3D topics every `every`-th selected frame; None for 25 Hz.
        force_scale_m_per_N: arrow length per newton [m/N].

    Returns:
        `path`.

    Raises:
        TrialError: the path does not end in .mcap, a frame's time is before 0, the
            selection holds no frame, `every` is below 1, the markers or device do not
            match the trial's frames, or the motion does not fit the model.
    """
    path = Path(path)
    if path.suffix != ".mcap":
        raise TrialError(f"The scene {path} must end in .mcap, Foxglove's file extension.")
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
    if times[review.selected[0]] < 0:
        raise TrialError(
            f"The trial starts at {times[review.selected[0]]:g} s; MCAP's times cannot be "
            "negative, so give a trial whose times start at 0 or later."
        )
    scene = scene_frames(human, comparison, review.shown)

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="exosim")
        leave_out = {"/markers"} if review.markers_m is None else set()
        leave_out |= {"/device"} if review.device is None else set()
        channels = _register_channels(writer, [t for t in TOPICS if t not in leave_out])
        writer.add_metadata("exosim", _about(comparison, review.every, force_scale_m_per_N))
        for topic, time_ns, data in _messages(comparison, review, scene, force_scale_m_per_N):
            writer.add_message(channels[topic], time_ns, data, time_ns)
        writer.finish()
    return path


def _messages(
    comparison: ComparisonResult,
    review: ReviewFrames,
    scene: SceneFrames,
    force_scale_m_per_N: float,
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, time [ns], serialised message) of every message, in time order."""
    times_ns = np.rint(np.asarray(comparison.kinematics.times_s) * 1e9).astype(np.int64)
    shown_at = {int(frame): i for i, frame in enumerate(review.shown)}
    markers_m, device = review.markers_m, review.device
    for frame in review.selected:
        time_ns = int(times_ns[frame])
        yield SERIES_TOPIC, time_ns, _series(comparison, frame)
        i = shown_at.get(int(frame))
        if i is None:
            continue
        messages = _scene_messages(scene, i, time_ns, force_scale_m_per_N)
        if markers_m is not None:
            visible = np.isfinite(markers_m[frame]).all(axis=1)
            messages["/markers"] = point_cloud(time_ns, markers_m[frame][visible])
        if device is not None:
            messages["/device"] = _device_update(device, frame, time_ns, force_scale_m_per_N)
        for topic, message in messages.items():
            yield topic, time_ns, message.SerializeToString()


def _register_channels(writer: Writer, topics: Sequence[str]) -> dict[str, int]:
    """Topic → channel id: the scene's `topics`, each with its official schema, and
    ``/series``."""
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    for topic in topics:
        name = TOPICS[topic].DESCRIPTOR.full_name
        if name not in schemas:
            data = file_descriptor_set(TOPICS[topic].DESCRIPTOR)
            schemas[name] = writer.register_schema(name, "protobuf", data)
        channels[topic] = writer.register_channel(topic, "protobuf", schemas[name])
    series = writer.register_schema(
        SERIES_SCHEMA["title"], "jsonschema", json.dumps(SERIES_SCHEMA).encode()
    )
    channels[SERIES_TOPIC] = writer.register_channel(SERIES_TOPIC, "json", series)
    return channels


def _scene_messages(
    scene: SceneFrames, i: int, time_ns: int, force_scale_m_per_N: float
) -> dict[str, Message]:
    """The body's topics at the `i`-th shown frame: frames, model markers, bones,
    muscles and glenohumeral arrows."""
    transforms = FrameTransforms()
    for k, body in enumerate(scene.bodies):
        transform = transforms.transforms.add(parent_frame_id=WORLD, child_frame_id=body)
        transform.timestamp.FromNanoseconds(time_ns)
        set_xyz(transform.translation, scene.body_pos_m[i, k])
        w, x, y, z = scene.body_quat_wxyz[i, k]
        transform.rotation.x, transform.rotation.y = x, y
        transform.rotation.z, transform.rotation.w = z, w
    messages: dict[str, Message] = {
        "/tf": transforms,
        "/markers/model": point_cloud(time_ns, scene.model_markers_m[i]),
    }
    skeleton = SceneUpdate()
    bones = scene_entity(skeleton, "skeleton", time_ns)
    children = np.flatnonzero(scene.skeleton_parent >= 0)
    ends = np.stack(
        [scene.body_pos_m[i, scene.skeleton_parent[children]], scene.body_pos_m[i, children]],
        axis=1,
    )
    add_line(bones, ends.reshape(-1, 3), SKELETON_RGBA, LINE_THICKNESS_M["skeleton"], list_=True)
    messages["/skeleton"] = skeleton
    messages.update(_muscle_updates(scene, i, time_ns))
    for condition in CONDITIONS:
        update = SceneUpdate()
        for side, origins in scene.glenoid_m.items():
            force_N = scene.gh_force_N[condition, side][i]
            if not np.all(np.isfinite(force_N)):
                deletion = update.deletions.add(type=SceneEntityDeletion.MATCHING_ID, id=side)
                deletion.timestamp.FromNanoseconds(time_ns)
                continue
            entity = scene_entity(update, side, time_ns)
            entity.metadata.add(key="force_N", value=f"{np.linalg.norm(force_N):.1f}")
            rgba = (*(np.array(condition_rgb(condition, side)) / 255.0), 1.0)
            add_arrow(entity, origins[i], force_N * force_scale_m_per_N, rgba)
        messages[f"/gh_force/{condition}"] = update
    return messages


def _muscle_updates(scene: SceneFrames, i: int, time_ns: int) -> dict[str, SceneUpdate]:
    """``/muscles/<condition>`` at the `i`-th shown frame: the same paths, each condition's
    colours and activations."""
    paths = SceneUpdate()
    entities: dict[int, SceneEntity] = {}
    for strip, muscle in zip(scene.strips[i], scene.strip_muscles[i], strict=True):
        entity = entities.get(muscle)
        if entity is None:
            entity = entities[muscle] = scene_entity(paths, scene.muscles[muscle], time_ns)
        add_line(entity, strip, (0.0, 0.0, 0.0, 1.0), LINE_THICKNESS_M["muscle"])
    updates = {}
    for condition in CONDITIONS:
        update = SceneUpdate()
        update.CopyFrom(paths)
        activation = scene.activations[condition][i]
        rgb = (activation_colors(activation) / 255.0).tolist()
        for entity, muscle in zip(update.entities, entities, strict=True):
            entity.metadata.add(key="activation", value=f"{activation[muscle]:.3f}")
            color = Color(r=rgb[muscle][0], g=rgb[muscle][1], b=rgb[muscle][2], a=1.0)
            for line in entity.lines:
                line.color.CopyFrom(color)
        updates[f"/muscles/{condition}"] = update
    return updates


def _device_update(
    device: DeviceFrames, frame: int, time_ns: int, force_scale_m_per_N: float
) -> SceneUpdate:
    """The device's parts at one trial frame."""
    update = SceneUpdate()
    for name, polylines in device.polylines.items():
        entity = scene_entity(update, name, time_ns)
        points = np.asarray(polylines[frame], float).reshape(-1, 3)
        add_line(entity, points, DEVICE_RGBA, LINE_THICKNESS_M["device"])
    for name, points in device.points.items():
        entity = scene_entity(update, name, time_ns)
        size = MARKER_SIZE_M["belt" if name == "belt" else "cuff"]
        for point in np.asarray(points[frame], float).reshape(-1, 3):
            add_sphere(entity, point, size, DEVICE_RGBA)
    for name, (origins, forces) in device.forces.items():
        entity = scene_entity(update, name, time_ns)
        vector = np.asarray(forces, float)[frame] * force_scale_m_per_N
        add_arrow(entity, np.asarray(origins, float)[frame], vector, DEVICE_RGBA)
    return update


def _series(comparison: ComparisonResult, frame: int) -> bytes:
    """The ``/series`` message of one trial frame (JSON, NaN as null)."""
    free, exo = comparison.free, comparison.exo
    sides = comparison.sides

    def per_side(values: np.ndarray) -> dict[str, float | None]:
        return {s: _number(values[("r", "l").index(s)]) for s in sides}

    def delt1(result) -> dict[str, float | None]:
        return {
            s: _number(result.activations[frame, result.muscles.index(side_name("DELT1", s))])
            for s in sides
        }

    message = {
        "time_s": float(comparison.kinematics.times_s[frame]),
        "shoulder_flexion_deg": per_side(free.shoulder_elevation_deg[frame]),
        "exo_torque_Nm": per_side(exo.exo_torque_Nm[frame]),
        "delt1": {"free": delt1(free), "exo": delt1(exo)},
        "gh_force_N": {
            "free": per_side(np.linalg.norm(free.gh_N[frame], axis=1)),
            "exo": per_side(np.linalg.norm(exo.gh_N[frame], axis=1)),
        },
    }
    return json.dumps(message, allow_nan=False).encode()


def _about(comparison: ComparisonResult, every: int, force_scale_m_per_N: float) -> dict:
    s = comparison.settings
    return {
        "trial": comparison.name,
        "setting": f"B_c {s.bc_mm:g} mm, B_a {s.ba_mm:g} mm, {s.support_mode.value} support",
        "criterion": s.criterion.value + (", stability constraint" if s.stability else ""),
        "scene_every_nth_frame": str(every),
        "force_scale_m_per_N": f"{force_scale_m_per_N:g}",
        "colours": "muscles by activation 0 to 1 (viridis); forces blue Free, orange Exo",
    }


def _number(value: float) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None
