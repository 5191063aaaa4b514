"""The support profile a device design aims at: T(θ) read from a file, on an angle grid.

Two formats are read:

- gauss5.json (`exosim profile`'s, README "The command"): one profile (an object with
  "terms") or a list of them, one per setting;
- a CSV with the columns ``shoulder_angle_deg`` and ``support_torque_Nm`` (as
  support_profile.csv), optionally ``bc_mm`` and ``ba_mm``, whose rows then form one
  profile per setting in the order they first appear. The torque is interpolated
  linearly onto the grid, which keeps to the angles the file covers.

A file with several profiles needs `setting_index` (from 0) to say which one is
meant; without it the file is refused rather than a profile taken silently.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from exosim.errors import SettingError
from exosim.exo.profile import Gauss5

__all__ = ["MIN_TARGET_ANGLES", "DesignTarget", "read_target", "target_grid_deg"]

MIN_TARGET_ANGLES = 10
"""Fewest grid angles a target must cover (chosen: fewer cannot show a profile's shape)."""
_CSV_COLUMNS = ("shoulder_angle_deg", "support_torque_Nm")


@dataclasses.dataclass(frozen=True)
class DesignTarget:
    """The torque a design should give.

    Attributes:
        angles_deg: (n,) shoulder flexion, increasing [deg].
        torque_Nm: (n,) wanted support torque T(θ) [N·m].
        source: which file and which of its profiles, in words.
    """

    angles_deg: np.ndarray
    torque_Nm: np.ndarray
    source: str

    def __post_init__(self) -> None:
        if self.angles_deg.shape != self.torque_Nm.shape or self.angles_deg.size < 2:
            raise SettingError("a design target needs matching angles and torques.")
        if not np.all(np.isfinite(self.torque_Nm)):
            raise SettingError(f"the design target {self.source} has non-finite torques.")


def target_grid_deg(
    step_deg: float, *, low_deg: float = 20.0, high_deg: float = 200.0
) -> np.ndarray:
    """Angles from `low_deg` to `high_deg` inclusive in steps of `step_deg` [deg]."""
    if not (math.isfinite(step_deg) and 0 < step_deg <= (high_deg - low_deg) / MIN_TARGET_ANGLES):
        raise SettingError(
            f"the target's angle step must be positive and give at least {MIN_TARGET_ANGLES} "
            f"angles over {low_deg:g}°–{high_deg:g}°, got {step_deg:g}°."
        )
    count = math.floor((high_deg - low_deg) / step_deg + 1e-9) + 1
    return low_deg + step_deg * np.arange(count)


def _choose(entries: list, labels: list[str], path: Path, setting_index: int | None):
    """The one entry the file holds, or the one `setting_index` names."""
    if setting_index is None:
        if len(entries) == 1:
            return entries[0], labels[0]
        raise SettingError(
            f"{path} holds {len(entries)} profiles ({'; '.join(labels)}); choose one with "
            f"--setting-index 0–{len(entries) - 1}."
        )
    if not 0 <= setting_index < len(entries):
        raise SettingError(
            f"--setting-index {setting_index} is not a profile of {path}, which holds "
            f"{len(entries)} (indices 0–{len(entries) - 1})."
        )
    return entries[setting_index], labels[setting_index]


def _setting_label(entry: dict, k: int) -> str:
    if isinstance(entry, dict) and {"bc_mm", "ba_mm"} <= set(entry):
        return f"{k}: B_c {entry['bc_mm']:g} mm, B_a {entry['ba_mm']:g} mm"
    return f"{k}"


def _read_gauss5(path: Path, grid: np.ndarray, setting_index: int | None) -> DesignTarget:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise SettingError(f"the target {path} is not JSON ({exc}); give a gauss5.json.") from None
    entries = data if isinstance(data, list) else [data]
    entries = [e for e in entries if isinstance(e, dict) and "terms" in e]
    if not entries:
        raise SettingError(
            f"the target {path} holds no profile (no object with a 'terms' list); give a "
            "gauss5.json from `exosim profile`."
        )
    labels = [_setting_label(e, k) for k, e in enumerate(entries)]
    entry, label = _choose(entries, labels, path, setting_index)
    try:
        fit = Gauss5.from_terms(entry["terms"])
    except SettingError as exc:
        raise SettingError(f"In {path}: {exc}") from None
    return DesignTarget(grid, fit.torque_Nm(grid), f"{path} (profile {label})")


def _number(text: str, column: str, line: int, path: Path) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not math.isfinite(value):
        raise SettingError(f"{path} line {line}: {column} {text!r} is not a finite number.")
    return value


def _read_csv(path: Path, grid: np.ndarray, setting_index: int | None) -> DesignTarget:
    with path.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
        columns = set(rows[0]) if rows else set()
    if not set(_CSV_COLUMNS) <= columns:
        raise SettingError(
            f"the target {path} has no profile: it needs the columns "
            f"{' and '.join(_CSV_COLUMNS)} and at least one row."
        )
    by_setting: dict[tuple, list[tuple[float, float]]] = {}
    for line, row in enumerate(rows, start=2):
        key = (row.get("bc_mm", ""), row.get("ba_mm", ""))
        angle = _number(row["shoulder_angle_deg"], "shoulder_angle_deg", line, path)
        torque = _number(row["support_torque_Nm"], "support_torque_Nm", line, path)
        by_setting.setdefault(key, []).append((angle, torque))
    labels = [
        f"{k}: B_c {bc} mm, B_a {ba} mm" if bc else f"{k}" for k, (bc, ba) in enumerate(by_setting)
    ]
    points, label = _choose(list(by_setting.values()), labels, path, setting_index)
    angles, torques = np.array(sorted(points)).T
    if np.any(np.diff(angles) <= 0):
        raise SettingError(f"the target {path} gives one angle twice; give each angle once.")
    inside = grid[(grid >= angles[0] - 1e-9) & (grid <= angles[-1] + 1e-9)]
    if inside.size < MIN_TARGET_ANGLES:
        raise SettingError(
            f"the target {path} covers {angles[0]:g}°–{angles[-1]:g}°, only {inside.size} "
            f"angles of the {grid[0]:g}°–{grid[-1]:g}° grid; give at least {MIN_TARGET_ANGLES}."
        )
    return DesignTarget(inside, np.interp(inside, angles, torques), f"{path} (profile {label})")


def read_target(
    path: str | Path, *, step_deg: float = 2.0, setting_index: int | None = None
) -> DesignTarget:
    """T(θ) of a gauss5.json or CSV file on the 20°–200° grid of `step_deg` [deg].

    Raises:
        SettingError: the file is missing or unreadable, holds no profile, holds several
            and `setting_index` does not choose one, or covers too few angles.
    """
    path = Path(path)
    grid = target_grid_deg(step_deg)
    if not path.is_file():
        raise SettingError(f"the target {path} does not exist; give a gauss5.json or a CSV.")
    try:
        if path.suffix.lower() == ".csv":
            return _read_csv(path, grid, setting_index)
        return _read_gauss5(path, grid, setting_index)
    except (OSError, UnicodeDecodeError) as exc:
        raise SettingError(f"cannot read the target {path}: {exc}.") from None
