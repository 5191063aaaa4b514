"""A disk cache of each setting's T(θ), the five-term Gaussian fit of its support torque.

`exosim.exo.profile.setting_gauss5` solves the closed chain at 181 angles and fits five
Gaussians to it, about 0.4 s; a process of `exosim trial --support-mode ideal` or a
batch task in ideal mode needed it once before any frame. What comes out depends only
on what the key hashes: the setting, the device parameters' values, the source of
`exosim.exo` and the versions of numpy and SciPy (the solver and the fit). An entry is
``gauss5-KEY.json`` beside the models' cache (`exosim.model.cache.cache_dir`): the key,
the terms and the fit's errors, floats as their shortest exact repr, so a cached T(θ)
equals a fresh one bit for bit. It is written to a temporary name and renamed into place; an
entry that does not parse or holds another key is rebuilt and replaced.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from importlib.metadata import version
from pathlib import Path

from exosim.errors import SettingError
from exosim.exo.params import SkelexParameters
from exosim.exo.profile import Gauss5, setting_gauss5
from exosim.exo.skelex import DeviceSetting
from exosim.files import atomic_path
from exosim.model.cache import cache_dir, exo_source_digests

__all__ = ["cached_setting_gauss5", "gauss5_key"]


def gauss5_key(setting: DeviceSetting, params: SkelexParameters) -> str:
    """Hex digest identifying the T(θ) these inputs give."""
    payload = {
        "setting": dataclasses.asdict(setting),
        "params": dataclasses.asdict(params),
        "exo": exo_source_digests(),
        "numpy": version("numpy"),
        "scipy": version("scipy"),
    }
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


@functools.lru_cache(maxsize=64)
def cached_setting_gauss5(setting: DeviceSetting, params: SkelexParameters) -> Gauss5:
    """`setting_gauss5(setting, params)`, from memory, the disk cache or a fresh fit."""
    key = gauss5_key(setting, params)
    path = cache_dir() / f"gauss5-{key}.json"
    fit = _read_entry(path, key)
    if fit is None:
        fit = setting_gauss5(setting, params)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as temporary:
            entry = {
                "key": key,
                "terms": fit.terms(),
                "rms_error_Nm": fit.rms_error_Nm,
                "max_error_Nm": fit.max_error_Nm,
            }
            temporary.write_text(json.dumps(entry), encoding="utf-8")
    return fit


def _read_entry(path: Path, key: str) -> Gauss5 | None:
    """The entry at `path` if it parses and is for `key`, else None (then rebuilt)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data["key"] != key:
            return None
        errors = {name: float(data[name]) for name in ("rms_error_Nm", "max_error_Nm")}
        return dataclasses.replace(Gauss5.from_terms(data["terms"]), **errors)
    except (OSError, ValueError, UnicodeDecodeError, KeyError, TypeError, SettingError):
        return None
