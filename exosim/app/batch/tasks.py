"""What runs on a worker: a trial's prepare task and a setting's Exo task, and their records.

A task that raises is recorded as failed with its one-sentence error. Starts are counted with
marker files in ``DIR/.running/`` so that a task whose worker died is retried once. Test hook:
with ``$EXOSIM_BATCH_KILL_ONCE`` naming a file that does not exist yet, the first Exo task to
start creates it and kills its own process (SIGKILL, as the OOM killer would).
"""

from __future__ import annotations

import enum
import json
import os
import secrets
import shutil
import signal
import socket
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path

from exosim.app.outputs import create_exclusive
from exosim.app.provenance import provenance
from exosim.app.trial_job import PreparedTrial, TrialJob, compare_prepared, prepare_trial
from exosim.comparison.pipeline import TrialSettings, free_condition
from exosim.dynamics.analysis import ConditionResult
from exosim.errors import ExosimError
from exosim.mocap.kinematics import TrialKinematics
from exosim.model import HumanOptions, Subject, load_human
from exosim.model.cache import cache_dir
from exosim.review.html_page import Provenance

__all__ = [
    "KILLED_MESSAGE",
    "KILL_ONCE_ENV",
    "MAX_STARTS",
    "ExoSpec",
    "Failure",
    "PrepareSpec",
    "Prepared",
    "TaskRecord",
    "TaskStatus",
    "error_message",
    "exo_task",
    "failed_record",
    "now",
    "prepare_task",
    "start_attempt",
    "start_count",
]

MAX_STARTS = 2  # a task whose worker dies is retried once


KILL_ONCE_ENV = "EXOSIM_BATCH_KILL_ONCE"


KILLED_MESSAGE = (
    "The worker process running this task died twice (killed, or out of memory); run the "
    "trial alone with `exosim trial` to see why."
)


class TaskStatus(enum.Enum):
    """How a task ended."""

    OK = "ok"
    FAILED = "failed"


@dataclass(frozen=True)
class TaskRecord:
    """What became of one (trial, setting) task.

    Attributes:
        trial: the trial's name.
        directory: the task folder, relative to the output folder.
        settings: the comparison's settings.
        status: ok or failed.
        error: the one-sentence error of a failed task ("" if ok).
        reused: the result was already there from an earlier run with the same inputs.
        attempts: how many times the Exo task started (0 if reused, or it never ran).
        timings_s: seconds per stage: prepare_s, free_s (of the trial's prepare
            task), model_s, exo_s, write_s.
        summary: the task's summary.json contents (None if failed).
        worker: host, PID and model cache folder of the process that ran it.
    """

    trial: str
    directory: str
    settings: TrialSettings
    status: TaskStatus
    error: str = ""
    reused: bool = False
    attempts: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)
    summary: dict | None = None
    worker: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PrepareSpec:
    """A trial's prepare task: how to read it and the Free condition's settings."""

    key: str
    trial_path: Path
    settings: TrialSettings
    marker_set: str | None
    subject: Subject
    subject_name: str | None
    register: bool
    running_dir: Path
    mobl_body: bool = False


@dataclass(frozen=True)
class Prepared:
    """A prepared trial, light enough to ship: the model comes back from its options."""

    name: str
    options: HumanOptions
    kinematics: TrialKinematics
    sides: tuple[str, ...]
    free: ConditionResult
    timings_s: dict[str, float]
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Failure:
    message: str


@dataclass(frozen=True)
class ExoSpec:
    """A (trial, setting) task: its settings, folder, and the inputs it was hashed on.

    Attributes:
        command: the batch's command line, which the task's report quotes.
    """

    key: str
    trial: str
    directory: str
    settings: TrialSettings
    task_dir: Path
    task_hash: str
    inputs: dict
    running_dir: Path
    trial_path: Path
    record: bool = False
    command: tuple[str, ...] = ()


def prepare_task(spec: PrepareSpec) -> Prepared | Failure:
    """Read the trial, find its motion and compute the Free condition (on a worker)."""
    start_attempt(spec.running_dir, spec.key)
    try:
        start = time.perf_counter()
        job = TrialJob(
            trial_path=spec.trial_path,
            settings=spec.settings,
            marker_set=spec.marker_set,
            subject_name=spec.subject_name,
            subject=spec.subject,
            register=spec.register,
            mobl_body=spec.mobl_body,
        )
        prepared = prepare_trial(job)
        human = load_human(prepared.human.options)  # what the Exo tasks will run on
        prepared_s = time.perf_counter()
        free = free_condition(human, prepared.kinematics, spec.settings)
        timings = {
            "prepare_s": prepared_s - start,
            "free_s": time.perf_counter() - prepared_s,
        }
        return Prepared(
            name=prepared.name,
            options=prepared.human.options,
            kinematics=prepared.kinematics,
            sides=prepared.sides,
            free=free,
            timings_s=timings,
            warnings=prepared.warnings,
        )
    except Exception as exc:  # a batch records a task's failure and goes on
        return Failure(error_message(exc))


def exo_task(prepared: Prepared | Failure, spec: ExoSpec) -> TaskRecord:
    """The Exo condition at one setting, written to the task's folder (on a worker)."""
    failed = TaskRecord(spec.trial, spec.directory, spec.settings, TaskStatus.FAILED)
    if isinstance(prepared, Failure):
        return replace(failed, error=prepared.message)
    attempt = start_attempt(spec.running_dir, spec.key)
    _kill_hook()
    worker = {"host": socket.gethostname(), "pid": os.getpid(), "model_cache": str(cache_dir())}
    try:
        start = time.perf_counter()
        human = load_human(prepared.options)
        model_s = time.perf_counter()
        trial = PreparedTrial(
            prepared.name, human, prepared.kinematics, prepared.sides, None, prepared.warnings
        )
        outcome = compare_prepared(trial, spec.settings, free=prepared.free)
        summary = outcome.summary()
        exo_s = time.perf_counter()
        timings = {
            **prepared.timings_s,
            "model_s": model_s - start,
            "exo_s": exo_s - model_s,
        }
        task_json = {
            "hash": spec.task_hash,
            "inputs": spec.inputs,
            "worker": worker,
            "attempts": attempt,
            "finished": now(),
        }
        review = _review_writer(outcome, spec) if spec.record else None
        made_by = provenance(
            spec.command, trial_path=spec.trial_path, trial_sha256=spec.inputs["trial_sha256"]
        )
        _write_task_dir(
            outcome, spec.task_dir, task_json, timings, exo_s, provenance=made_by, review=review
        )
        return TaskRecord(
            spec.trial,
            spec.directory,
            spec.settings,
            TaskStatus.OK,
            attempts=attempt,
            timings_s=timings,
            summary=summary,
            worker=worker,
        )
    except Exception as exc:  # a batch records a task's failure and goes on
        return replace(failed, error=error_message(exc), attempts=attempt, worker=worker)


def error_message(exc: Exception) -> str:
    if isinstance(exc, ExosimError):
        return str(exc)
    return f"Unexpected {type(exc).__name__}: {exc}; please report it with the trial."


def _review_writer(outcome, spec: ExoSpec) -> Callable[[Path], None]:
    """Writes the task's rerun recording into a folder (measured markers if the trial has)."""
    from exosim.mocap.io import read_trial
    from exosim.review.recording import write_review

    trial = None
    if spec.trial_path.suffix.lower() not in (".mot", ".sto"):
        trial = read_trial(spec.trial_path)

    def write(folder: Path) -> None:
        write_review(
            outcome.human,
            outcome.comparison,
            folder / "review.rrd",
            markers_m=trial.markers_m if trial is not None else None,
            marker_labels=trial.marker_labels if trial is not None else (),
        )

    return write


def _write_task_dir(
    outcome,
    task_dir: Path,
    task_json: dict,
    timings: dict,
    since: float,
    *,
    provenance: Provenance,
    review: Callable[[Path], None] | None = None,
):
    """The trial job's files and task.json, staged beside `task_dir` and renamed into place.

    `timings` gains ``write_s``, the time from `since` (a `time.perf_counter` value) to
    the files being written; task.json holds the timings. `review`, if given, writes
    the recording into the staging folder too.
    """
    from exosim.app.trial_job import write_trial_outputs  # its figures import matplotlib

    parent = task_dir.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{task_dir.name}.", suffix=".staging", dir=parent))
    old = parent / f".{task_dir.name}.{secrets.token_hex(4)}.old"
    try:
        staging.chmod(0o755)
        write_trial_outputs(outcome, staging, provenance=provenance)
        if review is not None:
            review(staging)
        timings["write_s"] = time.perf_counter() - since
        task_json = {**task_json, "timings_s": timings}
        (staging / "task.json").write_text(json.dumps(task_json, indent=2) + "\n")
        if task_dir.exists():  # an earlier run's result for other inputs
            os.replace(task_dir, old)
        os.replace(staging, task_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)


def start_attempt(running_dir: Path, key: str) -> int:
    """Mark a start of task `key`; returns which start it is (1, 2, ...)."""
    running_dir.mkdir(parents=True, exist_ok=True)
    attempt = 1
    while not create_exclusive(running_dir / f"{key}.{attempt}"):
        attempt += 1
    return attempt


def start_count(running_dir: Path, key: str) -> int:
    if not running_dir.is_dir():
        return 0
    return sum(1 for p in running_dir.iterdir() if p.name.rpartition(".")[0] == key)


def _kill_hook() -> None:
    """Test hook (see the module's docstring): the first Exo task kills its own process."""
    marker = os.environ.get(KILL_ONCE_ENV)
    if marker and create_exclusive(Path(marker), str(os.getpid())):
        os.kill(os.getpid(), signal.SIGKILL)


def failed_record(spec: ExoSpec, message: str, attempts: int = 0) -> TaskRecord:
    return TaskRecord(
        spec.trial,
        spec.directory,
        spec.settings,
        TaskStatus.FAILED,
        error=message,
        attempts=attempts,
    )


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
