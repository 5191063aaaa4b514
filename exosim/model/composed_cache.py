"""A disk cache of composed models (the human wearing the device), keyed by what shapes them.

Building a composed model takes seconds: the human's spec (myo-sim's composition and
exosim's edits make 785 calls of `MjSpec.delete`, each several milliseconds on a spec
this size), the device's placement and two compilations. What
comes out depends only on what the key hashes: the human model's key
(`exosim.model.cache.cache_key`: its options, data files, the source of `exosim.model`
and the versions of exosim, myo-sim and MuJoCo), the setting, the compose options, the
device parameters' values, the source of `exosim.exo` and numpy's version. The two
models used last stay in memory as well.

An entry is two files. ``composed-KEY.bin``, what a worn trial reads: the SHA-256 of
the rest, the length of the layout, the layout (every `ComposedModel` field but the
models, their loader and the spec, with the key, pickled), then the device alone
(`ComposedModel.device_model`) as MuJoCo's binary model file (.mjb), some 0.2 MB; the
human alone is `exosim.model.cache.load_human`'s for the options' human (the spec the
composed model is built from). ``composed-KEY.full.bin``, read only when the composed
model itself is asked for (`ComposedModel.model`, 76 MB with the human's meshes): the
SHA-256 of the key and the model, then the model's .mjb. Each is written to a temporary
name and renamed into place (`exosim.files.atomic_path`). An entry whose digest or key
does not match, or that does not load, is rebuilt and replaced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
from importlib.metadata import version
from pathlib import Path

import mujoco
import numpy as np

from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.skelex import DeviceSetting
from exosim.files import atomic_path
from exosim.model.cache import cache_dir, cache_key, exo_source_digests, human_spec, load_human
from exosim.model.compose import ComposedModel, ComposeOptions, build_composed

__all__ = ["composed_key", "load_composed"]

_DIGEST_BYTES = 32  # SHA-256
_LENGTH_BYTES = 8  # the layout's length, little-endian
_UNCACHED_FIELDS = ("device_model", "human_model", "spec", "load_model")
_MJB_NAME = "composed.mjb"  # the model's name in the in-memory file system it loads from

_MEMORY_ENTRIES = 2  # a composed model holds its meshes (about 76 MB); a batch worker meets many
_memory: dict[str, ComposedModel] = {}  # the last used last


def composed_key(setting: DeviceSetting, options: ComposeOptions, params: SkelexParameters) -> str:
    """Hex digest identifying the composed model these inputs build."""
    payload = {
        "human": cache_key(options.human),
        "setting": dataclasses.asdict(setting),
        "options": dataclasses.asdict(options),
        "params": dataclasses.asdict(params),
        "exo": exo_source_digests(),
        "numpy": version("numpy"),
    }
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def load_composed(
    setting: DeviceSetting,
    options: ComposeOptions | None = None,
    *,
    params: SkelexParameters | None = None,
) -> ComposedModel:
    """The human wearing the device, from memory, the disk cache, or a fresh build.

    As `exosim.model.compose.build_composed`, whose errors it raises, but the result's
    spec is None (`export_composed` builds the spec when it is wanted).
    """
    options = options or ComposeOptions()
    params = params if params is not None else load_parameters()
    key = composed_key(setting, options, params)
    composed = _memory.pop(key, None)
    if composed is None:
        path = cache_dir() / f"composed-{key}.bin"
        composed = _read_entry(path, key)
        if composed is None:
            composed = dataclasses.replace(_build(setting, options, params), spec=None)
            _write_entry(path, key, composed)
    _memory[key] = composed
    while len(_memory) > _MEMORY_ENTRIES:
        del _memory[next(iter(_memory))]
    return composed


def _build(
    setting: DeviceSetting, options: ComposeOptions, params: SkelexParameters
) -> ComposedModel:
    spec = human_spec(options.human)
    return build_composed(setting, options, params=params, human_spec=spec)


def _full_path(path: Path) -> Path:
    """Where the composed model of the entry at `path` is kept."""
    return path.with_suffix(".full.bin")


def _write_entry(path: Path, key: str, composed: ComposedModel) -> None:
    layout = {
        field.name: getattr(composed, field.name)
        for field in dataclasses.fields(composed)
        if field.name not in _UNCACHED_FIELDS
    }
    header = pickle.dumps((key, layout), protocol=pickle.HIGHEST_PROTOCOL)
    prefix = len(header).to_bytes(_LENGTH_BYTES, "little") + header
    _write_digested(_full_path(path), _mjb(composed.model), covered=key.encode())
    _write_digested(path, _mjb(composed.device_model), stored=prefix)


def _mjb(model: mujoco.MjModel) -> np.ndarray:
    """The model as MuJoCo's binary model file."""
    out = np.empty(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, out)
    return out


def _write_digested(path: Path, mjb: np.ndarray, *, stored: bytes = b"", covered: bytes = b""):
    """The SHA-256 of `covered`, `stored` and `mjb`, then `stored`, then `mjb`."""
    digest = hashlib.sha256(covered)
    digest.update(stored)
    digest.update(mjb)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        stream.write(digest.digest())
        stream.write(stored)
        stream.write(mjb)


def _read_digested(path: Path, covered: bytes = b"") -> memoryview | None:
    """What follows the digest in the file at `path`, if the digest is its and
    `covered`'s; else (or no such file) None."""
    try:
        data = memoryview(path.read_bytes())
    except FileNotFoundError:
        return None
    body = data[_DIGEST_BYTES:]
    digest = hashlib.sha256(covered)
    digest.update(body)
    if len(data) < _DIGEST_BYTES or digest.digest() != data[:_DIGEST_BYTES]:
        return None
    return body


def _loaded(mjb: memoryview) -> mujoco.MjModel | None:
    """The model in `mjb`, None if it does not load (MuJoCo's warnings dropped: it is
    rebuilt anyway)."""
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        return mujoco.MjModel.from_binary_path(_MJB_NAME, {_MJB_NAME: bytes(mjb)})
    except ValueError:
        return None
    finally:
        mujoco.set_mju_user_warning(None)


def _read_entry(path: Path, key: str) -> ComposedModel | None:
    """The entry at `path` if it is whole and for `key`, else None (then rebuilt); its
    composed model is read from the second file when first asked for, and rebuilt (both
    files replaced) if that file is missing or damaged."""
    body = _read_digested(path)
    if body is None or len(body) < _LENGTH_BYTES:
        return None
    end = _LENGTH_BYTES + int.from_bytes(body[:_LENGTH_BYTES], "little")
    try:
        stored_key, layout = pickle.loads(body[_LENGTH_BYTES:end])
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
        return None
    device_model = _loaded(body[end:])
    if stored_key != key or device_model is None:
        return None

    def load_model() -> mujoco.MjModel:
        full = _read_digested(_full_path(path), key.encode())
        model = None if full is None else _loaded(full)
        if model is None:
            composed = _build(layout["setting"], layout["options"], layout["params"])
            _write_entry(path, key, composed)
            model = composed.model
        return model

    human_model = load_human(layout["options"].human).model
    return ComposedModel(
        device_model=device_model,
        human_model=human_model,
        spec=None,
        load_model=load_model,
        **layout,
    )
