"""The batch's plan: per trial the tasks still to run, and the content hashes that resume it.

A task whose folder holds a task.json with the same hash is reused, not run.
"""

from __future__ import annotations

import fnmatch
import functools
import hashlib
import json
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from exosim.app.batch.config import BatchConfig
from exosim.app.batch.tasks import ExoSpec, PrepareSpec, TaskRecord, TaskStatus
from exosim.app.preflight import trial_times_s
from exosim.app.provenance import package_version
from exosim.comparison.pipeline import TrialSettings
from exosim.errors import SettingError, TrialError
from exosim.exo.params import load_parameters
from exosim.model import HumanOptions
from exosim.model.cache import cache_key
from exosim.model.markerset import marker_set_path
from exosim.model.mobl_inertia import mobl_body_options

__all__ = [
    "HASHED_VERSIONS",
    "RUNNING_DIR",
    "Plan",
    "batch_inputs",
    "check_windows",
    "code_sha256",
    "inputs_hash",
    "plan_tasks",
    "remove_leftovers",
    "setting_dirname",
    "task_inputs",
    "tree_sha256",
    "trial_hashes",
]

HASHED_VERSIONS = ("exosim", "mujoco", "myo-sim")  # what the numbers depend on


RUNNING_DIR = ".running"


def setting_dirname(settings: TrialSettings) -> str:
    """The task folder's name for a setting: ``bc35_ba160_ideal``."""
    return f"bc{settings.bc_mm:g}_ba{settings.ba_mm:g}_{settings.support_mode.value}"


@dataclass(frozen=True)
class Plan:
    """A trial's tasks still to run."""

    prepare: PrepareSpec
    exos: tuple[ExoSpec, ...]


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def batch_inputs(config: BatchConfig) -> dict:
    """What every task's numbers depend on besides its trial and setting."""
    marker_set = None
    if config.marker_set is not None:
        marker_set = {
            "name": config.marker_set,
            "sha256": _file_sha256(marker_set_path(config.marker_set)),
        }
    first = config.settings[0]
    return {
        "criterion": first.criterion.value,
        "window_s": list(first.window_s) if first.window_s is not None else None,
        "stability": first.stability,
        "passive_forces": first.passive_forces,
        "subject": {
            "height_m": config.subject.height_m,
            "mass_kg": config.subject.mass_kg,
            "sex": config.subject.sex,
            "name": config.subject_name,
            "body": "mobl-arms" if config.mobl_body else "subject",
        },
        "marker_set": marker_set,
        "register": config.register,
        "model": cache_key(_human_options(config)),
        "device_parameters": _device_parameters_sha256(),
        "code": code_sha256(),
        "versions": {name: package_version(name) for name in HASHED_VERSIONS},
    }


def _human_options(config: BatchConfig) -> HumanOptions:
    """The options of the model the batch's tasks run on."""
    if config.mobl_body:
        return mobl_body_options(config.subject.sex)
    return HumanOptions(subject=config.subject)


def task_inputs(shared: dict, trial_sha256: str, settings: TrialSettings) -> dict:
    """Everything a task's numbers depend on (the trial by content, not by path)."""
    setting = {
        "bc_mm": settings.bc_mm,
        "ba_mm": settings.ba_mm,
        "support_mode": settings.support_mode.value,
    }
    return {"trial_sha256": trial_sha256, "setting": setting, **shared}


def tree_sha256(root: Path) -> str:
    """The Python source under `root` by content and by each file's path in it."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def code_sha256() -> str:
    """exosim's own source: a task computed by other code (another summary, another
    solver) is not reused."""
    return tree_sha256(Path(__file__).resolve().parents[2])


@functools.cache
def _device_parameters_sha256() -> str:
    """The device's parameters (params.toml and calibrated.toml, as read) by content."""
    data = asdict(load_parameters())
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def inputs_hash(inputs: dict) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def _reused_summary(task_dir: Path, task_hash: str) -> tuple[dict, dict] | None:
    """(summary, task.json) of a finished task folder with this hash, else None."""
    try:
        task = json.loads((task_dir / "task.json").read_text())
        if task.get("hash") != task_hash:
            return None
        return json.loads((task_dir / "summary.json").read_text()), task
    except (OSError, ValueError, AttributeError):
        return None


def check_windows(config: BatchConfig) -> None:
    """Refuse a window outside a trial before any task runs (a trial that cannot be read
    is left to its task, which records the error)."""
    window = config.settings[0].window_s
    if window is None:
        return
    for trial in config.trials:
        try:
            times = trial_times_s(trial, subject=config.subject_name)
        except TrialError:
            continue
        if not ((times >= window[0]) & (times <= window[1])).any():
            raise SettingError(
                f"window_s {window[0]:g}–{window[1]:g} s of {config.path.name} holds no frame of "
                f"{trial.name}, which runs {times[0]:.2f}–{times[-1]:.2f} s; choose a window "
                "inside every trial."
            )


def trial_hashes(config: BatchConfig) -> dict[Path, str]:
    """The SHA-256 of every trial file.

    Raises:
        TrialError: a trial cannot be read.
    """
    hashes = {}
    for path in config.trials:
        try:
            hashes[path] = _file_sha256(path)
        except OSError as exc:
            raise TrialError(f"Cannot read the trial {path}: {exc.strerror}.") from None
    return hashes


def plan_tasks(
    config: BatchConfig,
    trial_hashes: dict[Path, str],
    out_dir: Path,
    *,
    command: tuple[str, ...] = (),
) -> tuple[list[Plan], dict[str, TaskRecord]]:
    """The tasks to run, per trial, and the records of those already done (`command`, the
    batch's command line, for the tasks' reports)."""
    running_dir = out_dir / RUNNING_DIR
    shared = batch_inputs(config)
    plans, reused = [], {}
    for trial_path in config.trials:
        name = trial_path.stem
        trial_sha256 = trial_hashes[trial_path]
        exos = []
        for settings in config.settings:
            directory = f"{name}/{setting_dirname(settings)}"
            record = any(fnmatch.fnmatch(directory, pattern) for pattern in config.record)
            inputs = {**task_inputs(shared, trial_sha256, settings), "record": record}
            task_hash = inputs_hash(inputs)
            found = _reused_summary(out_dir / directory, task_hash)
            if found is not None:
                summary, task = found
                reused[directory] = TaskRecord(
                    name,
                    directory,
                    settings,
                    TaskStatus.OK,
                    reused=True,
                    timings_s=task.get("timings_s", {}),
                    summary=summary,
                    worker=task.get("worker", {}),
                )
                continue
            exos.append(
                ExoSpec(
                    key=f"{name}--{setting_dirname(settings)}",
                    trial=name,
                    directory=directory,
                    settings=settings,
                    task_dir=out_dir / directory,
                    task_hash=task_hash,
                    inputs={**inputs, "trial_path": str(trial_path)},
                    running_dir=running_dir,
                    trial_path=trial_path,
                    record=record,
                    command=command,
                )
            )
        if exos:
            prepare = PrepareSpec(
                key=f"{name}--prepare",
                trial_path=trial_path,
                settings=config.settings[0],  # criterion and stability are the batch's
                marker_set=config.marker_set,
                subject=config.subject,
                subject_name=config.subject_name,
                register=config.register,
                running_dir=running_dir,
                mobl_body=config.mobl_body,
            )
            plans.append(Plan(prepare, tuple(exos)))
    return plans, reused


def remove_leftovers(out_dir: Path, config: BatchConfig) -> None:
    """Staging and replaced task folders a killed worker left (hidden, never results)."""
    for trial in config.trials:
        folder = out_dir / trial.stem
        if folder.is_dir():
            for pattern in (".*.staging", ".*.old"):
                for leftover in folder.glob(pattern):
                    shutil.rmtree(leftover, ignore_errors=True)
