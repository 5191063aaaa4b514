"""A disk cache of compiled human models, keyed by everything that shapes them.

The key hashes the build options, the contents of the data files the build reads
(muscle table, marker set, anthropometry), the source of the modules that build
the model (every module of `exosim.model`) and the versions of exosim, myo-sim and
MuJoCo. A cached model is MuJoCo's binary model file (.mjb), written to a
temporary name and renamed into place. The directory is ``$EXOSIM_CACHE_DIR``, or
``~/.cache/exosim``.

The uncompiled spec of the model this process built last is kept in memory too: the
device's composition (`exosim.model.composed_cache`) starts from it, so that a new
subject's human is built once, not once for each.
"""

import dataclasses
import hashlib
import json
import os
import tempfile
from importlib.metadata import version
from pathlib import Path

import mujoco

import exosim.exo
from exosim.errors import ModelError
from exosim.model.human import HumanModel, HumanOptions, build_human_spec, human_from_model
from exosim.model.markerset import marker_set_path
from exosim.model.mobl_inertia import MOBL_SEGMENTS_PATH, with_mobl_inertia
from exosim.model.myoarm import quiet_mujoco
from exosim.model.segments import ANTHROPOMETRY_PATH

_memory: dict[str, HumanModel] = {}
_last_spec: dict[str, mujoco.MjSpec] = {}  # at most one: a spec holds its meshes (~75 MB)


def cache_dir() -> Path:
    return Path(os.environ.get("EXOSIM_CACHE_DIR", Path.home() / ".cache" / "exosim")) / "models"


def cache_key(options: HumanOptions) -> str:
    """Hex digest identifying the model `options` build."""
    data_files = [
        Path(options.muscles_path),
        Path(options.muscle_paths_path),
        marker_set_path(options.marker_set),
    ]
    if options.mobl_inertia:
        data_files.append(MOBL_SEGMENTS_PATH)
    builder = sorted(Path(__file__).parent.glob("*.py"))
    payload = {
        "options": dataclasses.asdict(options),
        "files": [
            hashlib.sha256(path.read_bytes()).hexdigest()
            for path in [*data_files, ANTHROPOMETRY_PATH, *builder]
        ],
        "versions": [version(p) for p in ("exosim", "myo-sim", "mujoco")],
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[
        :24
    ]


def load_human(options: HumanOptions | None = None) -> HumanModel:
    """The human model for `options`, from memory, the disk cache, or a fresh build."""
    options = options or HumanOptions()
    key = cache_key(options)
    if key in _memory:
        return _memory[key]
    path = cache_dir() / f"human-{key}.mjb"
    model = _read_cached(path)
    if model is None:
        spec = _build_spec(key, options)
        with quiet_mujoco():
            model = spec.compile()
        if options.mobl_inertia:
            model = with_mobl_inertia(model)
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as tmp:
            mujoco.mj_saveModel(model, tmp.name, None)
        os.replace(tmp.name, path)
    human = human_from_model(model, options)
    _memory[key] = human
    return human


def release_human(options: HumanOptions) -> None:
    """Let this process's copy of the model for `options` go (76 MB, most of it meshes);
    `load_human` reads it from the disk cache again (0.1 s) when it is next asked for."""
    _memory.pop(cache_key(options), None)


def human_spec(options: HumanOptions) -> mujoco.MjSpec:
    """A copy of the human's uncompiled spec for `options`: of the one this process built
    last if it is for `options`, else of a new build (about 6 s)."""
    if options.mobl_inertia:
        raise ModelError(
            "MoBL-ARMS's body is for the ideal support mode: the worn device is built on "
            "the subject's body."
        )
    key = cache_key(options)
    spec = _last_spec.get(key)
    if spec is None:
        spec = _build_spec(key, options)
    return spec.copy()


def _build_spec(key: str, options: HumanOptions) -> mujoco.MjSpec:
    spec, _ = build_human_spec(options)
    _last_spec.clear()
    _last_spec[key] = spec
    return spec


def _read_cached(path: Path) -> mujoco.MjModel | None:
    """The cached model at `path`, or None if it is absent or unreadable (then rebuilt).

    MuJoCo's warnings about a damaged file are dropped: the model is rebuilt anyway.
    """
    if not path.exists():
        return None
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        return mujoco.MjModel.from_binary_path(str(path))
    except ValueError:
        return None
    finally:
        mujoco.set_mju_user_warning(None)


def exo_source_digests() -> list[str]:
    """SHA-256 of each source file of `exosim.exo`, by name: what the device's models
    and profiles are made by (part of the composed models' and T(θ)'s cache keys)."""

    sources = sorted(Path(exosim.exo.__file__).parent.glob("*.py"))
    return [hashlib.sha256(path.read_bytes()).hexdigest() for path in sources]
