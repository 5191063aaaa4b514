"""Store a trial in MCAP for replay in Foxglove, and read it back.

Channels, all JSON-encoded with JSON schemas:
    /markers: one `foxglove.PointCloud` per frame, frame "world", identity pose,
        points as little-endian float32 x, y, z (stride 12) in marker order; NaN for
        occluded markers.
    /markers/labels: one message at time 0: labels, rate_hz, subject, units ("m"),
        n_frames, analog_labels, analog_rate_hz.
    /joint_angles: one message per time: time_s, names, values ([rad] or [m]).
    /analogs: one message per analog sample: time_s, values.
NaN in JSON values is written as null. Log times are nanoseconds from the first frame.
"""

from __future__ import annotations

import base64
import json
import math
import os
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import Writer

from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.mocap.opensim_files import JointAngles
from exosim.mocap.trial import Trial

__all__ = [
    "ANALOGS_TOPIC",
    "JOINT_ANGLES_TOPIC",
    "LABELS_TOPIC",
    "MARKERS_TOPIC",
    "POINT_CLOUD_SCHEMA",
    "read_trial_mcap",
    "write_trial_mcap",
]

MARKERS_TOPIC = "/markers"
LABELS_TOPIC = "/markers/labels"
JOINT_ANGLES_TOPIC = "/joint_angles"
ANALOGS_TOPIC = "/analogs"

FLOAT32 = 7
"""foxglove.NumericType FLOAT32."""
FLOAT64 = 8
"""foxglove.NumericType FLOAT64."""

_VECTOR = {
    "type": "object",
    "properties": {axis: {"type": "number"} for axis in "xyz"},
}
POINT_CLOUD_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PointCloud",
    "description": "A collection of N-dimensional points.",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
        },
        "frame_id": {"type": "string"},
        "pose": {
            "title": "foxglove.Pose",
            "type": "object",
            "properties": {
                "position": {"title": "foxglove.Vector3", **_VECTOR},
                "orientation": {
                    "title": "foxglove.Quaternion",
                    "type": "object",
                    "properties": {axis: {"type": "number"} for axis in "xyzw"},
                },
            },
        },
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": {
            "type": "array",
            "items": {
                "title": "foxglove.PackedElementField",
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "offset": {"type": "integer", "minimum": 0},
                    "type": {"title": "foxglove.NumericType", "type": "integer"},
                },
            },
        },
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
"""JSON schema of foxglove.PointCloud (the fields this module writes)."""

_LABELS_SCHEMA = {
    "title": "exosim.MarkerLabels",
    "type": "object",
    "properties": {
        "labels": {"type": "array", "items": {"type": "string"}},
        "rate_hz": {"type": "number"},
        "subject": {"type": ["string", "null"]},
        "units": {"type": "string"},
        "n_frames": {"type": "integer"},
        "analog_labels": {"type": "array", "items": {"type": "string"}},
        "analog_rate_hz": {"type": "number"},
    },
}
_NUMBERS = {"type": "array", "items": {"type": ["number", "null"]}}
_JOINT_ANGLES_SCHEMA = {
    "title": "exosim.JointAngles",
    "type": "object",
    "properties": {
        "time_s": {"type": "number"},
        "names": {"type": "array", "items": {"type": "string"}},
        "values": _NUMBERS,
    },
}
_ANALOGS_SCHEMA = {
    "title": "exosim.Analogs",
    "type": "object",
    "properties": {"time_s": {"type": "number"}, "values": _NUMBERS},
}

_FIELDS = [
    {"name": "x", "offset": 0, "type": FLOAT32},
    {"name": "y", "offset": 4, "type": FLOAT32},
    {"name": "z", "offset": 8, "type": FLOAT32},
]
_IDENTITY_POSE = {
    "position": {"x": 0.0, "y": 0.0, "z": 0.0},
    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
}


def write_trial_mcap(
    path: str | os.PathLike[str], trial: Trial, *, joint_angles: JointAngles | None = None
) -> None:
    """Write a trial (and optionally its joint angles) as MCAP, atomically.

    Marker positions are stored as float32, so they read back as the float32-rounded
    input.

    Raises:
        TrialError: joint-angle times before 0 (MCAP log times are unsigned).
    """
    if joint_angles is not None and joint_angles.times_s.size and joint_angles.times_s[0] < 0:
        raise TrialError("cannot write joint angles with times before 0 s to MCAP.")
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="exosim")

        def channel(topic: str, schema: dict[str, Any]) -> int:
            data = json.dumps(schema).encode()
            schema_id = writer.register_schema(schema["title"], "jsonschema", data)
            return writer.register_channel(topic, "json", schema_id)

        def add(channel_id: int, time_ns: int, message: dict[str, Any]) -> None:
            data = json.dumps(message, allow_nan=False).encode()
            writer.add_message(channel_id, log_time=time_ns, data=data, publish_time=time_ns)

        labels_channel = channel(LABELS_TOPIC, _LABELS_SCHEMA)
        markers_channel = channel(MARKERS_TOPIC, POINT_CLOUD_SCHEMA)
        add(
            labels_channel,
            0,
            {
                "labels": list(trial.marker_labels),
                "rate_hz": float(trial.rate_hz),
                "subject": trial.subject,
                "units": "m",
                "n_frames": trial.n_frames,
                "analog_labels": list(trial.analog_labels),
                "analog_rate_hz": float(trial.analog_rate_hz),
            },
        )
        for frame, time_ns in enumerate(_nanoseconds(trial.times_s)):
            points = np.ascontiguousarray(trial.markers_m[frame], dtype="<f4").tobytes()
            cloud = {
                "timestamp": {"sec": time_ns // 10**9, "nsec": time_ns % 10**9},
                "frame_id": "world",
                "pose": _IDENTITY_POSE,
                "point_stride": 12,
                "fields": _FIELDS,
                "data": base64.b64encode(points).decode("ascii"),
            }
            add(markers_channel, time_ns, cloud)
        if joint_angles is not None:
            angles_channel = channel(JOINT_ANGLES_TOPIC, _JOINT_ANGLES_SCHEMA)
            names = list(joint_angles.names)
            times_s = joint_angles.times_s
            for time_ns, time_s, row in zip(
                _nanoseconds(times_s), times_s.tolist(), joint_angles.values, strict=True
            ):
                add(
                    angles_channel,
                    time_ns,
                    {"time_s": time_s, "names": names, "values": _json(row)},
                )
        if trial.analog_labels:
            analogs_channel = channel(ANALOGS_TOPIC, _ANALOGS_SCHEMA)
            analog_times_s = np.arange(trial.analogs.shape[0]) / trial.analog_rate_hz
            for time_ns, time_s, row in zip(
                _nanoseconds(analog_times_s), analog_times_s.tolist(), trial.analogs, strict=True
            ):
                add(analogs_channel, time_ns, {"time_s": time_s, "values": _json(row)})
        writer.finish()


def read_trial_mcap(path: str | os.PathLike[str]) -> tuple[Trial, JointAngles | None]:
    """Read a trial written by `write_trial_mcap`.

    Returns:
        The trial (name from the file's stem) and its joint angles, or None if the
        file has none.

    Raises:
        TrialError: the file is missing, not MCAP, or lacks or garbles the channels
            above.
    """
    file = Path(path)
    if not file.is_file():
        raise TrialError(f"{file} does not exist.")
    try:
        with open(file, "rb") as stream:
            messages = list(_messages(stream))
        return _decode(file, messages)
    except (McapError, OSError, ValueError, KeyError, TypeError, EOFError, struct.error) as error:
        raise TrialError(
            f"{file} is not a readable trial MCAP: it is truncated, corrupt or another kind "
            f"of file ({type(error).__name__}: {error})."
        ) from error


def _decode(
    file: Path, messages: list[tuple[str, int, dict[str, Any]]]
) -> tuple[Trial, JointAngles | None]:
    """Trial and joint angles from the decoded messages of the channels above."""
    by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for topic, time_ns, message in messages:
        by_topic.setdefault(topic, []).append((time_ns, message))
    if not by_topic.get(LABELS_TOPIC):
        raise TrialError(f"{file} has no {LABELS_TOPIC} message; it was not written by exosim.")
    meta = by_topic[LABELS_TOPIC][0][1]
    if meta.get("units") != "m":
        raise TrialError(f"{file}: marker units {meta.get('units')!r}, expected 'm'.")
    labels = tuple(meta["labels"])
    clouds = by_topic.get(MARKERS_TOPIC, [])
    if len(clouds) != meta["n_frames"]:
        raise TrialError(
            f"{file}: {len(clouds)} {MARKERS_TOPIC} messages for {meta['n_frames']} frames."
        )
    markers_m = np.stack([_points(file, cloud, len(labels)) for _, cloud in clouds])
    analog_labels = tuple(meta.get("analog_labels", ()))
    analog_rows = [message["values"] for _, message in by_topic.get(ANALOGS_TOPIC, [])]
    analogs = _array(analog_rows, len(analog_labels), where=f"{file}, {ANALOGS_TOPIC}")
    trial = Trial(
        name=file.stem,
        marker_labels=labels,
        markers_m=markers_m,
        rate_hz=float(meta["rate_hz"]),
        analog_labels=analog_labels,
        analogs=analogs,
        analog_rate_hz=float(meta.get("analog_rate_hz", 0.0)),
        subject=meta.get("subject"),
    )
    angle_messages = [message for _, message in by_topic.get(JOINT_ANGLES_TOPIC, [])]
    if not angle_messages:
        return trial, None
    names = tuple(angle_messages[0]["names"])
    joint_angles = JointAngles(
        names=names,
        times_s=np.array([float(message["time_s"]) for message in angle_messages]),
        values=_array(
            [message["values"] for message in angle_messages],
            len(names),
            where=f"{file}, {JOINT_ANGLES_TOPIC}",
        ),
    )
    return trial, joint_angles


def _messages(stream: Any) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log time [ns], decoded JSON) of every message, in log-time order."""
    reader = make_reader(stream)
    for _, channel, message in reader.iter_messages(log_time_order=True):
        if channel.message_encoding != "json":
            continue
        yield channel.topic, message.log_time, json.loads(message.data)


def _points(file: Path, cloud: dict[str, Any], n_markers: int) -> np.ndarray:
    """(n_markers, 3) float64 positions from one PointCloud's x, y, z fields."""
    buffer = base64.b64decode(cloud["data"])
    stride = int(cloud["point_stride"])
    if stride <= 0 or len(buffer) != stride * n_markers:
        raise TrialError(
            f"{file}: a point cloud holds {len(buffer)} bytes, not {n_markers} points of "
            f"{stride} bytes."
        )
    fields = {field["name"]: field for field in cloud["fields"]}
    columns = []
    for axis in "xyz":
        field = fields.get(axis)
        if field is None or field["type"] not in (FLOAT32, FLOAT64):
            raise TrialError(f"{file}: point field {axis!r} is missing or not float32/float64.")
        dtype = np.dtype("<f4" if field["type"] == FLOAT32 else "<f8")
        column = np.ndarray(
            shape=(n_markers,),
            dtype=dtype,
            buffer=buffer,
            offset=int(field["offset"]),
            strides=(stride,),
        )
        columns.append(column.astype(np.float64))
    return np.stack(columns, axis=1)


def _nanoseconds(times_s: np.ndarray) -> list[int]:
    return [int(t) for t in np.round(np.asarray(times_s) * 1e9)]


def _json(row: np.ndarray) -> list[float | None]:
    """A row of floats for JSON: NaN as null."""
    return [None if math.isnan(v) else v for v in row.tolist()]


def _array(rows: list[list[float | None]], n_columns: int, *, where: str) -> np.ndarray:
    """(n_rows, n_columns) float64 from JSON rows, null as NaN."""
    values = [[np.nan if v is None else float(v) for v in row] for row in rows]
    if any(len(row) != n_columns for row in values):
        raise TrialError(f"{where}: a message holds a number of values other than {n_columns}.")
    return np.array(values, dtype=np.float64).reshape(len(values), n_columns)
