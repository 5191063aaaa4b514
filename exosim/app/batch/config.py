"""The batch configuration: a TOML file naming trials and the device settings to run.

```toml
[batch]
name = "bc-sweep"              # default: the file's stem
trials = ["mocap/*.c3d"]       # paths or globs, relative to this file's folder or absolute
criterion = "poly3"            # poly3 | poly2 | minmax (default poly3)
window_s = [2.0, 18.0]         # frames summarised [s] (default: all)
stability = true               # glenohumeral stability constraint (default true)
passive_forces = false         # muscles' passive forces act (default false, as OpenSim)
markerset = "plugingait_upper" # bundled name or .toml path (default: chosen per trial)
register = true                # register the model's markers to the trial (default true)

[batch.device]
bc_mm = [20, 35, 50]           # cable arm B_c [mm] (default [35])
ba_mm = [160]                  # support arm B_a [mm] (default [160])
support_mode = ["profile"]     # `exosim.comparison.pipeline.SupportMode` values: profile,
                               # mechanism, ideal (default [TrialSettings' default], now profile)

[batch.subject]
height_m = 1.75                # body height [m] (default 1.75)
mass_kg = 75.0                 # body mass [kg] (default 75)
sex = "male"                   # male | female (default male)
name = "S01"                   # the subject in a multi-subject file (default: none)
body = "subject"               # subject | mobl-arms: MoBL-ARMS's own size and inertia, as
                               # `exosim trial --body` (joint-angle trials, ideal mode;
                               # no height_m or mass_kg then)
```

The batch is every (trial, setting) combination, settings in the order
bc_mm × ba_mm × support_mode; the device, criterion and stability defaults are
`TrialSettings`'s. Unknown keys, values of the wrong type, settings out of the
device's range, patterns matching no file, a trial listed twice (by two patterns,
say) and two trials of one name are errors
(`SettingError`, naming the key and the file), raised before anything runs.
"""

from __future__ import annotations

import glob
import itertools
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from exosim.app.preflight import ANGLE_EXTENSIONS
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.dynamics.recruitment import Criterion
from exosim.errors import SettingError
from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.mocap.io import SUPPORTED_EXTENSIONS
from exosim.model import Subject
from exosim.model.markerset import marker_set_path

__all__ = ["TRIAL_EXTENSIONS", "BatchConfig", "load_batch_config"]

TRIAL_EXTENSIONS = (*SUPPORTED_EXTENSIONS, *ANGLE_EXTENSIONS)
_BATCH_KEYS = (
    "name",
    "trials",
    "criterion",
    "window_s",
    "stability",
    "passive_forces",
    "markerset",
    "register",
    "record",
    "device",
    "subject",
)
_DEVICE_KEYS = ("bc_mm", "ba_mm", "support_mode")
_SUBJECT_KEYS = ("height_m", "mass_kg", "sex", "name", "body")
BODIES = ("subject", "mobl-arms")


@dataclass(frozen=True)
class BatchConfig:
    """A validated batch configuration.

    Attributes:
        path: the configuration file (absolute).
        name: the batch's name.
        trials: the trial files (absolute, sorted, each named by its stem).
        settings: every device setting, each with the batch's criterion, stability
            and window.
        subject: the body size of the person recorded.
        subject_name: the subject to take from a file with several.
        mobl_body: compare on MoBL-ARMS's body (`exosim.app.trial_job.TrialJob`).
        marker_set: a bundled marker-set name, an absolute .toml path, or None to
            choose per trial.
        register: register the model's markers to each trial.
        record: glob patterns over task folders (``<trial>/<setting>``, e.g.
            ``"*/bc35_ba160_profile"``) whose tasks also write a rerun ``review.rrd``.
    """

    path: Path
    name: str
    trials: tuple[Path, ...]
    settings: tuple[TrialSettings, ...]
    subject: Subject = field(default_factory=Subject)
    subject_name: str | None = None
    marker_set: str | None = None
    register: bool = True
    record: tuple[str, ...] = ()
    mobl_body: bool = False

    def to_json(self) -> dict:
        """The configuration as resolved (trials expanded), for batch.json."""
        first = self.settings[0]
        return {
            "path": str(self.path),
            "name": self.name,
            "trials": [str(p) for p in self.trials],
            "criterion": first.criterion.value,
            "window_s": list(first.window_s) if first.window_s is not None else None,
            "stability": first.stability,
            "passive_forces": first.passive_forces,
            "markerset": self.marker_set,
            "register": self.register,
            "device": [
                {"bc_mm": s.bc_mm, "ba_mm": s.ba_mm, "support_mode": s.support_mode.value}
                for s in self.settings
            ],
            "subject": {
                "height_m": self.subject.height_m,
                "mass_kg": self.subject.mass_kg,
                "sex": self.subject.sex,
                "name": self.subject_name,
                "body": BODIES[self.mobl_body],
            },
        }


def load_batch_config(path: str | Path) -> BatchConfig:
    """Read and check a batch configuration (see the module's docstring for the keys).

    Raises:
        SettingError: the file cannot be read, is not TOML, has an unknown key, a
            value of the wrong type or out of range, names no trial, or has a trial
            pattern that matches no file.
        ModelError: the subject's height, mass or sex is out of range, or the marker
            set is unknown.
    """
    path = Path(path).absolute()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SettingError(f"Cannot read the batch config {path}: {exc.strerror}.") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SettingError(f"The batch config {path} is not valid TOML ({exc}).") from None
    where = _Where(path.name)
    _check_keys(data, ("batch",), where("top level"))
    if "batch" not in data:
        raise SettingError(f"{path.name} has no [batch] table; start the file with [batch].")
    batch = _table(data, "batch", where("top level"))
    _check_keys(batch, _BATCH_KEYS, where("[batch]"))
    device = _table(batch, "device", where("[batch]"))
    _check_keys(device, _DEVICE_KEYS, where("[batch.device]"))
    subject_table = _table(batch, "subject", where("[batch]"))
    _check_keys(subject_table, _SUBJECT_KEYS, where("[batch.subject]"))

    at = where("[batch]")
    name = _get(batch, "name", str, "a string", at, path.stem)
    if not name.strip() or any(c in name for c in "/\\") or name in (".", ".."):
        raise SettingError(f'name {name!r} in {at} must be a plain folder name, e.g. "bc-sweep".')
    criterion = _choice(batch, "criterion", Criterion, at, TrialSettings().criterion)
    stability = _get(batch, "stability", bool, "true or false", at, TrialSettings().stability)
    passive = _get(
        batch, "passive_forces", bool, "true or false", at, TrialSettings().passive_forces
    )
    register = _get(batch, "register", bool, "true or false", at, True)
    record = _get(batch, "record", list, "a list of task-folder patterns", at, [])
    if not all(isinstance(pattern, str) for pattern in record):
        raise SettingError(
            f'record in {at} must list task-folder patterns, e.g. ["*/bc35_ba160_profile"].'
        )
    window = _window(batch, at)
    marker_set = _marker_set(batch, path.parent, at)
    trials = _trials(batch, path.parent, at)

    at = where("[batch.device]")
    defaults = TrialSettings()
    bc_mm = _numbers(device, "bc_mm", at, [defaults.bc_mm])
    ba_mm = _numbers(device, "ba_mm", at, [defaults.ba_mm])
    modes = _choices(device, "support_mode", SupportMode, at, [defaults.support_mode])
    settings = _settings(bc_mm, ba_mm, modes, criterion, stability, passive, window, at)

    at = where("[batch.subject]")
    subject = Subject(
        height_m=_number(subject_table, "height_m", at, 1.75),
        mass_kg=_number(subject_table, "mass_kg", at, 75.0),
        sex=_get(subject_table, "sex", str, "'male' or 'female'", at, "male"),
    )
    subject_name = _get(subject_table, "name", str, "a string", at, None)
    body = _get(subject_table, "body", str, " or ".join(map(repr, BODIES)), at, BODIES[0])
    if body not in BODIES:
        raise _wrong("body", at, " or ".join(map(repr, BODIES)), body)
    mobl_body = body == "mobl-arms"
    if mobl_body:
        _check_mobl_body(trials, settings, subject_table, at)
    return BatchConfig(
        path=path,
        name=name,
        trials=trials,
        settings=settings,
        subject=subject,
        subject_name=subject_name,
        marker_set=marker_set,
        register=register,
        record=tuple(record),
        mobl_body=mobl_body,
    )


def _check_mobl_body(
    trials: tuple[Path, ...], settings: tuple[TrialSettings, ...], subject: dict, at: str
) -> None:
    """What `body = "mobl-arms"` needs: joint-angle trials, the ideal mode, no body size."""
    markers = [p.name for p in trials if p.suffix.lower() not in ANGLE_EXTENSIONS]
    if markers:
        raise SettingError(
            f'body = "mobl-arms" in {at} takes joint-angle trials (.mot or .sto), not '
            f"{', '.join(markers)}."
        )
    if any(s.support_mode is not SupportMode.IDEAL for s in settings):
        raise SettingError(
            f'body = "mobl-arms" in {at} compares in the ideal support mode only; set '
            'support_mode = ["ideal"] in [batch.device].'
        )
    sized = [key for key in ("height_m", "mass_kg") if key in subject]
    if sized:
        raise SettingError(
            f'body = "mobl-arms" in {at} has MoBL-ARMS\'s own size and masses; leave out '
            f"{' and '.join(sized)}."
        )


class _Where:
    """Names a table of the config file in messages: "[batch.device] of sweep.toml"."""

    def __init__(self, file_name: str) -> None:
        self.file_name = file_name

    def __call__(self, table: str) -> str:
        return f"{table} of {self.file_name}"


def _check_keys(table: dict, known: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in known:
            raise SettingError(
                f"Unknown key {key!r} in {where}; the known keys are {', '.join(known)}."
            )


def _type_name(value: object) -> str:
    return {bool: "a boolean", str: "a string", int: "an integer", float: "a number"}.get(
        type(value), f"a {type(value).__name__}"
    )


def _wrong(key: str, where: str, expected: str, value: object) -> SettingError:
    return SettingError(
        f"{key} in {where} must be {expected}, not {value!r} ({_type_name(value)})."
    )


def _table(parent: dict, key: str, where: str) -> dict:
    value = parent.get(key, {})
    if not isinstance(value, dict):
        raise SettingError(f"{key} in {where} must be a table ([{key}]), not {value!r}.")
    return value


def _get(table: dict, key: str, kind: type, expected: str, where: str, default):
    if key not in table:
        return default
    value = table[key]
    if not isinstance(value, kind):
        raise _wrong(key, where, expected, value)
    return value


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(table: dict, key: str, where: str, default: float) -> float:
    value = table.get(key, default)
    if not _is_number(value):
        raise _wrong(key, where, "a number", value)
    return float(value)


def _list(table: dict, key: str, where: str, expected: str, check: Callable[[object], bool]):
    value = table[key]
    if not isinstance(value, list) or not value or not all(check(v) for v in value):
        raise _wrong(key, where, expected, value)
    for item in value:
        if value.count(item) > 1:
            raise SettingError(f"{key} in {where} lists {item!r} twice; give each value once.")
    return value


def _numbers(table: dict, key: str, where: str, default: list[float]) -> list[float]:
    if key not in table:
        return default
    example = "a non-empty list of numbers, e.g. [20, 35, 50]"
    return [float(v) for v in _list(table, key, where, example, _is_number)]


def _choice(table: dict, key: str, enum: type, where: str, default):
    if key not in table:
        return default
    return _member(table[key], key, enum, where)


def _choices(table: dict, key: str, enum: type, where: str, default: list) -> list:
    if key not in table:
        return default
    names = ", ".join(repr(m.value) for m in enum)
    values = _list(table, key, where, f"a non-empty list of {names}", lambda v: isinstance(v, str))
    return [_member(v, key, enum, where) for v in values]


def _member(value: object, key: str, enum: type, where: str):
    names = ", ".join(repr(m.value) for m in enum)
    if not isinstance(value, str):
        raise _wrong(key, where, f"one of {names}", value)
    try:
        return enum(value)
    except ValueError:
        raise SettingError(f"{key} {value!r} in {where} is not one of {names}.") from None


def _window(table: dict, where: str) -> tuple[float, float] | None:
    if "window_s" not in table:
        return None
    value = table["window_s"]
    if not (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)):
        raise _wrong("window_s", where, "[START, END] in seconds, e.g. [2.0, 18.0]", value)
    start, end = float(value[0]), float(value[1])
    if not start < end:
        raise SettingError(
            f"window_s in {where} is empty ({start:g}–{end:g} s); give [START, END] with "
            "START < END."
        )
    return start, end


def _settings(
    bc_mm: list[float],
    ba_mm: list[float],
    modes: list[SupportMode],
    criterion: Criterion,
    stability: bool,
    passive_forces: bool,
    window: tuple[float, float] | None,
    where: str,
) -> tuple[TrialSettings, ...]:
    """Every combination, each checked against the device's range."""
    chain = SkelexChain(load_parameters())
    settings = []
    try:
        for bc, ba, mode in itertools.product(bc_mm, ba_mm, modes):
            setting = TrialSettings(
                bc_mm=bc,
                ba_mm=ba,
                support_mode=mode,
                criterion=criterion,
                stability=stability,
                passive_forces=passive_forces,
                window_s=window,
            )
            chain.check_setting(DeviceSetting.from_mm(bc, ba))
            settings.append(setting)
    except SettingError as exc:
        raise SettingError(f"{where}: {exc}") from None
    return tuple(settings)


def _marker_set(table: dict, folder: Path, where: str) -> str | None:
    value = _get(table, "markerset", str, "a marker-set name or a .toml path", where, None)
    if value is None:
        return None
    if not value.endswith(".toml"):
        marker_set_path(value)  # ModelError naming the bundled sets for an unknown name
        return value
    path = folder / value
    if not path.is_file():
        raise SettingError(f"The marker set {path} named in {where} does not exist.")
    return str(path)


def _trials(table: dict, folder: Path, where: str) -> tuple[Path, ...]:
    patterns = table.get("trials", [])
    if patterns == []:
        raise SettingError(
            f'{where} names no trials; list paths or globs, e.g. trials = ["mocap/*.c3d"].'
        )
    if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
        raise _wrong("trials", where, 'a list of paths or globs, e.g. ["mocap/*.c3d"]', patterns)
    found: dict[Path, str] = {}
    for pattern in patterns:
        full = Path(pattern) if Path(pattern).is_absolute() else folder / pattern
        matches = sorted(Path(p) for p in glob.glob(str(full), recursive=True))
        files = [p.absolute() for p in matches if p.is_file()]
        if not files:
            raise SettingError(
                f"The trial pattern {pattern!r} in {where} matches no file (looked for {full})."
            )
        for file in files:
            if file.suffix.lower() not in TRIAL_EXTENSIONS:
                raise SettingError(
                    f"{file} (from {pattern!r} in {where}) is not a trial; trials end in "
                    f"{', '.join(TRIAL_EXTENSIONS)}."
                )
            if file in found:
                raise SettingError(
                    f"{file} is listed twice in {where} (by {found[file]!r} and {pattern!r}); "
                    "list each trial once."
                )
            found[file] = pattern
    by_name: dict[str, Path] = {}
    for file in found:
        if file.stem in by_name:
            raise SettingError(
                f"Two trials in {where} are named {file.stem!r} ({by_name[file.stem]} and "
                f"{file}); results are filed by name, so rename one."
            )
        by_name[file.stem] = file
    return tuple(sorted(found, key=lambda p: p.stem))
