"""Foxglove's messages built from numpy: point clouds, scene entities, lines and arrows.

The messages are the official Protobuf classes (`foxglove_schemas_protobuf`), in the
frame ``world``; positions in metres, colours as (r, g, b, a) in [0, 1], times in
nanoseconds. `file_descriptor_set` gives the schema an MCAP file stores for a message.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import Descriptor
from google.protobuf.message import Message

__all__ = [
    "WORLD",
    "add_arrow",
    "add_line",
    "add_sphere",
    "file_descriptor_set",
    "point_cloud",
    "rotation_from_x",
    "scene_entity",
    "set_rgba",
    "set_xyz",
]

WORLD = "world"
ARROW_DIAMETER_M = {"shaft": 0.008, "head": 0.02}
ARROW_HEAD_FRACTION = 0.2  # of its length, at most ARROW_HEAD_MAX_M
ARROW_HEAD_MAX_M = 0.03


def file_descriptor_set(descriptor: Descriptor) -> bytes:
    """The MCAP schema of a Protobuf message: its file's FileDescriptorSet, with every
    file it imports, dependencies first."""
    files: list[descriptor_pb2.FileDescriptorProto] = []
    seen: set[str] = set()

    def add(file) -> None:
        if file.name in seen:
            return
        seen.add(file.name)
        for dependency in file.dependencies:
            add(dependency)
        proto = descriptor_pb2.FileDescriptorProto()
        file.CopyToProto(proto)
        files.append(proto)

    add(descriptor.file)
    return descriptor_pb2.FileDescriptorSet(file=files).SerializeToString()


def point_cloud(time_ns: int, points_m: np.ndarray) -> PointCloud:
    """A cloud of (n, 3) points [m] as float32 x, y, z (stride 12 bytes), in order."""
    cloud = PointCloud(frame_id=WORLD, point_stride=12)
    cloud.timestamp.FromNanoseconds(time_ns)
    cloud.pose.orientation.w = 1.0
    for offset, axis in enumerate("xyz"):
        cloud.fields.add(name=axis, offset=4 * offset, type=PackedElementField.FLOAT32)
    cloud.data = np.ascontiguousarray(points_m, dtype="<f4").tobytes()
    return cloud


def scene_entity(update: SceneUpdate, entity_id: str, time_ns: int) -> SceneEntity:
    """A new entity of `update` in the world frame; it stays until replaced."""
    entity = update.entities.add(frame_id=WORLD, id=entity_id)
    entity.timestamp.FromNanoseconds(time_ns)
    return entity


def add_line(
    entity: SceneEntity,
    points_m: np.ndarray,
    rgba: Sequence[float],
    thickness_m: float,
    *,
    list_: bool = False,
) -> None:
    """A line through `points_m` (pairs of them with `list_`)."""
    line = entity.lines.add(
        type=LinePrimitive.LINE_LIST if list_ else LinePrimitive.LINE_STRIP,
        thickness=thickness_m,
    )
    line.pose.orientation.w = 1.0
    for x, y, z in np.asarray(points_m, float).tolist():
        line.points.add(x=x, y=y, z=z)
    set_rgba(line.color, rgba)


def add_arrow(
    entity: SceneEntity, origin_m: np.ndarray, vector_m: np.ndarray, rgba: Sequence[float]
) -> None:
    """An arrow from `origin_m` along `vector_m` (its length included)."""
    length = float(np.linalg.norm(vector_m))
    head = min(ARROW_HEAD_FRACTION * length, ARROW_HEAD_MAX_M)
    arrow = entity.arrows.add(
        shaft_length=length - head,
        shaft_diameter=ARROW_DIAMETER_M["shaft"],
        head_length=head,
        head_diameter=ARROW_DIAMETER_M["head"],
    )
    _set_pose(arrow.pose, origin_m, rotation_from_x(vector_m))
    set_rgba(arrow.color, rgba)


def add_sphere(
    entity: SceneEntity, centre_m: np.ndarray, diameter_m: float, rgba: Sequence[float]
) -> None:
    """A sphere of `diameter_m` at `centre_m`."""
    sphere = entity.spheres.add()
    _set_pose(sphere.pose, centre_m, np.array([0.0, 0.0, 0.0, 1.0]))
    set_xyz(sphere.size, (diameter_m, diameter_m, diameter_m))
    set_rgba(sphere.color, rgba)


def rotation_from_x(vector: np.ndarray) -> np.ndarray:
    """(4,) the unit quaternion (x, y, z, w) turning +x onto `vector` (identity for 0)."""
    length = float(np.linalg.norm(vector))
    if length == 0.0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    d = np.asarray(vector, float) / length
    if d[0] < -1.0 + 1e-12:  # opposite to +x: half a turn about z
        return np.array([0.0, 0.0, 1.0, 0.0])
    q = np.array([0.0, -d[2], d[1], 1.0 + d[0]])  # (x̂ × d, 1 + x̂·d), then normalised
    return q / np.linalg.norm(q)


def _set_pose(pose: Pose, position: np.ndarray, quaternion_xyzw: np.ndarray) -> None:
    set_xyz(pose.position, position)
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w


def set_xyz(vector: Message, values: Sequence[float]) -> None:
    """Set a foxglove.Vector3 or foxglove.Point3."""
    x, y, z = values
    vector.x, vector.y, vector.z = float(x), float(y), float(z)


def set_rgba(color: Color, rgba: Sequence[float]) -> None:
    """Set a foxglove.Color from (r, g, b, a) in [0, 1]."""
    r, g, b, a = rgba
    color.r, color.g, color.b, color.a = float(r), float(g), float(b), float(a)
