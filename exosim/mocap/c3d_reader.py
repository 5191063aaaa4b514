"""A small C3D reader in numpy for the three processor formats (Intel, DEC, MIPS).

Written from the C3D specification (Motion Lab Systems, "The C3D File Format: User
Guide", 2008). ezc3d refuses MIPS (SGI) files and returns a truncated file's complete
frames without complaint, so the project reads every C3D file here and uses ezc3d only
to write (see `exosim.mocap.io.write_c3d`) and, in the tests, as a reference.

Layout, in 512-byte blocks:
    block 1: header, 16-bit words (parameter block, key byte 0x50, point count, ...).
    parameter section: 4 bytes (reserved, 0x50, block count, processor type: 84 Intel,
        85 DEC, 86 MIPS), then groups and parameters linked by 16-bit offsets.
    data section, from block POINT:DATA_START: per frame, each point's X, Y, Z and
        residual word, then the frame's analog samples (sample by sample, channel by
        channel). Words are int16 when POINT:SCALE > 0, float32 when it is negative.

Intel is little-endian IEEE, MIPS big-endian IEEE, DEC little-endian integers with
VAX F-floats (see `_decode_dec_float`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
from collections.abc import Mapping

import numpy as np

from exosim.errors import TrialError

__all__ = ["C3dContents", "Processor", "read_c3d"]

BLOCK_BYTES = 512
KEY_BYTE = 0x50

ParameterValue = np.ndarray | tuple[str, ...]


class Processor(enum.Enum):
    """Processor type byte of the parameter section: byte order and float format."""

    INTEL = 84
    DEC = 85
    MIPS = 86


@dataclasses.dataclass(frozen=True)
class C3dContents:
    """What a C3D file holds, in the file's own units.

    Attributes:
        processor: the format the file was written in.
        point_labels: (n_points,) POINT:LABELS (and LABELS2, ...), stripped.
        points: (n_frames, n_points, 3) coordinates in `point_units`; NaN where the
            residual word is negative (point invalid or occluded).
        point_rate_hz: POINT:RATE [Hz].
        point_units: POINT:UNITS, stripped ("" if absent).
        first_frame: number of the first frame in the header (1-based).
        analog_labels: (n_channels,) ANALOG:LABELS (and LABELS2, ...), stripped.
        analogs: (n_frames * samples_per_frame, n_channels) samples scaled as
            (raw − OFFSET) · SCALE · GEN_SCALE, in ANALOG:UNITS.
        analog_rate_hz: ANALOG:RATE, or POINT:RATE times samples per frame [Hz];
            0 without analog channels.
        parameters: every parameter, keyed "GROUP:NAME" (upper case); numbers as
            arrays shaped by the parameter's dimensions (first fastest, one element
            for a scalar), characters as a tuple of strings.
    """

    processor: Processor
    point_labels: tuple[str, ...]
    points: np.ndarray
    point_rate_hz: float
    point_units: str
    first_frame: int
    analog_labels: tuple[str, ...]
    analogs: np.ndarray
    analog_rate_hz: float
    parameters: Mapping[str, ParameterValue]


class _CorruptParameters(Exception):
    """The parameter section runs past its end or holds an unknown type code."""


def read_c3d(path: str | os.PathLike[str]) -> C3dContents:
    """Read a C3D file written by an Intel, DEC or MIPS processor.

    Raises:
        TrialError: the file is not a C3D file, is truncated, or is inconsistent.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as stream:
            data = stream.read()
    except OSError as error:
        raise TrialError(f"cannot read {name}: {error.strerror}.") from error
    if len(data) < BLOCK_BYTES or data[1] != KEY_BYTE or data[0] == 0:
        raise TrialError(
            f"{name} is not a C3D file (its header lacks the key byte 0x50 or is shorter "
            "than one 512-byte block)."
        )
    parameter_start = (data[0] - 1) * BLOCK_BYTES
    if len(data) < parameter_start + 4:
        raise TrialError(f"{name} is truncated: it ends before its parameter section.")
    try:
        processor = Processor(data[parameter_start + 3])
    except ValueError:
        raise TrialError(
            f"{name} is not a C3D file this reader knows: its processor type byte is "
            f"{data[parameter_start + 3]} (84 Intel, 85 DEC or 86 MIPS expected)."
        ) from None
    codec = _Codec(processor)
    section_end = parameter_start + max(data[parameter_start + 2], 1) * BLOCK_BYTES
    try:
        parameters = _read_parameters(data, parameter_start + 4, min(section_end, len(data)), codec)
    except _CorruptParameters:
        raise TrialError(
            f"{name} is truncated or corrupt: its parameter section ends early or does not "
            "follow the C3D layout."
        ) from None
    return _read_data(name, data, codec, parameters)


class _Codec:
    """Decodes 16-bit integers and 32-bit floats for one processor type."""

    def __init__(self, processor: Processor) -> None:
        self.processor = processor
        self.byte_order = ">" if processor is Processor.MIPS else "<"

    def int16(self, raw: bytes) -> np.ndarray:
        return np.frombuffer(raw, dtype=f"{self.byte_order}i2").astype(np.int64)

    def uint16(self, raw: bytes) -> np.ndarray:
        return np.frombuffer(raw, dtype=f"{self.byte_order}u2").astype(np.int64)

    def float32(self, raw: bytes) -> np.ndarray:
        if self.processor is Processor.DEC:
            return _decode_dec_float(raw)
        return np.frombuffer(raw, dtype=f"{self.byte_order}f4").astype(np.float64)

    def data_words(self, raw: memoryview, *, is_float: bool) -> np.ndarray:
        """The data section's words as they are stored (a view of `raw`, no copy): int16,
        or float32 (DEC's decoded to float64)."""
        if not is_float:
            return np.frombuffer(raw, dtype=f"{self.byte_order}i2")
        if self.processor is Processor.DEC:
            return _decode_dec_float(raw)
        return np.frombuffer(raw, dtype=f"{self.byte_order}f4")


def _decode_dec_float(raw: bytes) -> np.ndarray:
    """DEC VAX F-floats to float64, exactly.

    A VAX F-float is stored as two little-endian 16-bit words, the word holding sign,
    exponent and high fraction first. Swapping the words gives the IEEE single layout
    (sign, 8-bit exponent, 23-bit fraction), but with exponent bias 128 and mantissa
    0.1f instead of bias 127 and 1.f: value = IEEE value / 4. Decoding the fields
    directly gives the same numbers without IEEE's special exponents (an exponent of
    255 is an ordinary value for VAX); a zero exponent is zero.
    """
    words = np.frombuffer(raw, dtype="<u2").reshape(-1, 2).astype(np.uint32)
    bits = (words[:, 0] << 16) | words[:, 1]
    exponent = ((bits >> 23) & 0xFF).astype(np.int64)
    mantissa = 0.5 + (bits & 0x7FFFFF).astype(np.float64) / 2.0**24
    value = np.ldexp(mantissa, exponent - 128)
    value[exponent == 0] = 0.0
    return np.where(bits >> 31 == 1, -value, value)


def _read_parameters(
    data: bytes, position: int, end: int, codec: _Codec
) -> dict[str, ParameterValue]:
    """Walk the linked list of groups and parameters; key them "GROUP:NAME"."""
    group_names: dict[int, str] = {}
    by_group: list[tuple[int, str, ParameterValue]] = []
    while position + 2 <= end:
        n_chars = _int8(data[position])
        group_id = _int8(data[position + 1])
        if n_chars == 0 or group_id == 0:
            break
        name_end = position + 2 + abs(n_chars)
        if name_end + 2 > end:
            raise _CorruptParameters
        name = data[position + 2 : name_end].decode("latin-1").strip().upper()
        next_offset = int(codec.int16(data[name_end : name_end + 2])[0])
        body = name_end + 2
        if group_id < 0:
            group_names[-group_id] = name
        else:
            by_group.append((group_id, name, _parameter_value(data, body, end, codec)))
        if next_offset <= 0:
            break
        position = name_end + next_offset
    parameters: dict[str, ParameterValue] = {}
    for group_id, name, value in by_group:
        parameters[f"{group_names.get(group_id, str(group_id))}:{name}"] = value
    return parameters


def _parameter_value(data: bytes, body: int, end: int, codec: _Codec) -> ParameterValue:
    """Decode one parameter's value: type byte, dimension count, dimensions, data."""
    if body + 2 > end:
        raise _CorruptParameters
    type_code = _int8(data[body])
    n_dims = data[body + 1]
    dims = tuple(data[body + 2 : body + 2 + n_dims])
    start = body + 2 + n_dims
    count = math.prod(dims)
    stop = start + abs(type_code) * count
    if type_code not in (-1, 1, 2, 4) or stop > end:
        raise _CorruptParameters
    raw = data[start:stop]
    if type_code == -1:
        if n_dims <= 1:
            return (raw.decode("latin-1").rstrip(" \x00"),)
        length = dims[0]
        if length == 0:
            return ("",) * math.prod(dims[1:])
        return tuple(
            raw[i : i + length].decode("latin-1").rstrip(" \x00")
            for i in range(0, len(raw), length)
        )
    if type_code == 1:
        values = np.frombuffer(raw, dtype=np.uint8).astype(np.int64)
    elif type_code == 2:
        values = codec.int16(raw)
    else:
        values = codec.float32(raw)
    return values.reshape(dims if dims else (1,), order="F")


def _read_data(
    name: str, data: bytes, codec: _Codec, parameters: Mapping[str, ParameterValue]
) -> C3dContents:
    """Decode the header words and the data section they describe."""
    header = codec.uint16(data[:24])
    n_points = int(header[1])
    n_analog_values = int(header[2])
    first_frame, last_frame = int(header[3]), int(header[4])
    data_start = int(header[8]) or _unsigned(parameters, "POINT:DATA_START", 0)
    n_frames = max(last_frame - first_frame + 1, 0)
    if "TRIAL:ACTUAL_START_FIELD" in parameters and "TRIAL:ACTUAL_END_FIELD" in parameters:
        start_field = _field(parameters["TRIAL:ACTUAL_START_FIELD"])
        end_field = _field(parameters["TRIAL:ACTUAL_END_FIELD"])
        first_frame, n_frames = start_field, max(end_field - start_field + 1, 0)
    used = _unsigned(parameters, "POINT:USED", n_points)
    if used != n_points:
        raise TrialError(
            f"{name} is inconsistent: its header says {n_points} points, POINT:USED says {used}."
        )
    scale = _number(parameters, "POINT:SCALE", float(codec.float32(data[12:16])[0]))
    rate_hz = _number(parameters, "POINT:RATE", float(codec.float32(data[20:24])[0]))

    n_channels = _unsigned(parameters, "ANALOG:USED", 0)
    if n_analog_values and not n_channels:
        n_channels = n_analog_values // max(int(header[9]), 1)
    if n_channels and n_analog_values % n_channels:
        raise TrialError(
            f"{name} is inconsistent: {n_analog_values} analog values per frame do not "
            f"divide among ANALOG:USED = {n_channels} channels."
        )
    samples_per_frame = n_analog_values // n_channels if n_channels else 0

    is_float = scale < 0.0
    word_bytes = 4 if is_float else 2
    frame_words = 4 * n_points + n_analog_values
    offset = (data_start - 1) * BLOCK_BYTES
    needed = n_frames * frame_words * word_bytes
    if data_start < 1 or len(data) < offset + needed:
        complete = max(len(data) - offset, 0) // max(frame_words * word_bytes, 1)
        raise TrialError(
            f"{name} is truncated: its header says {n_frames} frames but the file holds "
            f"only {min(complete, n_frames)} complete frames."
        )
    # The words are read in place and converted to float64 once, points and analogs
    # apart, so that a long trial's file is not held in several copies.
    words = codec.data_words(memoryview(data)[offset : offset + needed], is_float=is_float)
    words = words.reshape(n_frames, frame_words)

    point_words = words[:, : 4 * n_points].reshape(n_frames, n_points, 4)
    points = point_words[:, :, :3].astype(np.float64)
    if not is_float:
        points *= scale
    points[point_words[:, :, 3] < 0.0] = np.nan

    analogs = words[:, 4 * n_points :].reshape(n_frames * samples_per_frame, n_channels)
    analogs = analogs.astype(np.float64)
    if n_channels:
        analogs = _scale_analogs(name, analogs, parameters, is_float=is_float)
        analog_rate_hz = _number(parameters, "ANALOG:RATE", rate_hz * samples_per_frame)
    else:
        analog_rate_hz = 0.0

    return C3dContents(
        processor=codec.processor,
        point_labels=_labels(name, parameters, "POINT", n_points),
        points=points,
        point_rate_hz=rate_hz,
        point_units=_first_string(parameters, "POINT:UNITS"),
        first_frame=first_frame,
        analog_labels=_labels(name, parameters, "ANALOG", n_channels),
        analogs=analogs,
        analog_rate_hz=analog_rate_hz,
        parameters=parameters,
    )


def _scale_analogs(
    name: str, raw: np.ndarray, parameters: Mapping[str, ParameterValue], *, is_float: bool
) -> np.ndarray:
    """(raw − OFFSET) · SCALE · GEN_SCALE per channel; unsigned integers if FORMAT says so."""
    n_channels = raw.shape[1]
    unsigned = _first_string(parameters, "ANALOG:FORMAT").upper() == "UNSIGNED"
    if unsigned and not is_float:
        raw = np.where(raw < 0, raw + 65536, raw)
    offset = _per_channel(name, parameters, "OFFSET", n_channels, default=0.0)
    if unsigned:
        offset = np.where(offset < 0, offset + 65536, offset)
    scale = _per_channel(name, parameters, "SCALE", n_channels, default=1.0)
    general = _number(parameters, "ANALOG:GEN_SCALE", 1.0)
    return (raw - offset) * scale * general


def _per_channel(
    name: str,
    parameters: Mapping[str, ParameterValue],
    key: str,
    n_channels: int,
    *,
    default: float,
) -> np.ndarray:
    """ANALOG:<key> (with <key>2, <key>3, ...) as (n_channels,); one value applies to all."""
    values = _concatenated(parameters, "ANALOG", key)
    if not values:
        return np.full(n_channels, default)
    array = np.array(values, dtype=float)
    if array.size == 1:
        return np.full(n_channels, array[0])
    if array.size < n_channels:
        raise TrialError(
            f"{name} is inconsistent: ANALOG:{key} has {array.size} values for {n_channels} "
            "analog channels."
        )
    return array[:n_channels]


def _labels(
    name: str, parameters: Mapping[str, ParameterValue], group: str, count: int
) -> tuple[str, ...]:
    """The first `count` of <group>:LABELS, LABELS2, ..., stripped."""
    labels = [str(label).strip() for label in _concatenated(parameters, group, "LABELS")]
    if len(labels) < count:
        raise TrialError(
            f"{name} is inconsistent: {group}:LABELS lists {len(labels)} labels for {count} "
            f"{'points' if group == 'POINT' else 'channels'}; label them all and export again."
        )
    return tuple(labels[:count])


def _concatenated(parameters: Mapping[str, ParameterValue], group: str, key: str) -> list:
    """<group>:<key> followed by <key>2, <key>3, ... (used past 255 entries), flattened."""
    values: list = []
    suffix = 1
    while (full := f"{group}:{key}{suffix if suffix > 1 else ''}") in parameters:
        value = parameters[full]
        values.extend(value if isinstance(value, tuple) else np.ravel(value, order="F"))
        suffix += 1
    return values


def _first_string(parameters: Mapping[str, ParameterValue], key: str) -> str:
    """The first string of a character parameter, stripped; "" if absent or empty."""
    value = parameters.get(key, ())
    return value[0].strip() if isinstance(value, tuple) and value else ""


def _number(parameters: Mapping[str, ParameterValue], key: str, default: float) -> float:
    value = parameters.get(key)
    if value is None or isinstance(value, tuple) or np.size(value) == 0:
        return default
    return float(np.ravel(value)[0])


def _unsigned(parameters: Mapping[str, ParameterValue], key: str, default: int) -> int:
    """A 16-bit count read as unsigned (counts above 32767 are stored as negative int16)."""
    value = _number(parameters, key, float(default))
    return int(value) + 65536 if value < 0 else int(value)


def _int8(byte: int) -> int:
    """A byte read as a signed 8-bit integer."""
    return byte - 256 if byte > 127 else byte


def _field(value: ParameterValue) -> int:
    """TRIAL:ACTUAL_*_FIELD: two unsigned 16-bit words, low word first."""
    words = [int(v) % 65536 for v in np.ravel(value)] + [0, 0]
    return words[0] + 65536 * words[1]
