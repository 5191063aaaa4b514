"""The batch job: every (trial, device setting) of a config, in parallel, resumable.

The configuration (`exosim.app.batch_config`) names trials and settings; the batch is
every combination. The task graph: per trial one *prepare* task (read the trial, find
its motion, compute the Free condition, which every setting shares), then per
setting one *Exo* task depending on it (the Exo condition, the trial job's files).
The prepare task ships what an Exo task needs to rebuild its inputs cheaply: the
model's `HumanOptions` (the model comes back from `load_human`'s memory or disk
cache, ``$EXOSIM_CACHE_DIR``, in ~0.1 s; the registered marker sites of a C3D trial
do not affect dynamics, so Free and Exo both run on the rebuilt model), the joint
motion and the Free `ConditionResult`, small numpy arrays, rather than the ~75 MB
pickled `HumanModel`.

Executors: ``local`` (default), a `ProcessPoolExecutor` of spawned processes (MuJoCo
and fork do not mix), one per core unless told; ``dask``, a Dask distributed cluster
at a scheduler address, or a `LocalCluster` started for the run (processes, one
thread each). Workers run BLAS on one thread (the cores are the parallelism; Dask's
nanny does the same). Local workers leave Ctrl-C to the batch, which stops them, and
exit within a second when the batch's process dies. A remote cluster's workers must
see the trials and the output folder at the same paths (a shared file system) and run
the same exosim.

In the output folder DIR:

- ``DIR/<trial>/bc<B_c>_ba<B_a>_<mode>/``: the trial job's files
  (`exosim.app.trial_job.write_trial_outputs`) and ``task.json`` (the inputs' hash and
  the inputs, timings, the worker); written to a staging folder and renamed into
  place, so a task folder with a task.json is complete;
- ``DIR/summary.csv``: a row per (trial, setting), in config order: ``trial``,
  ``bc_mm``, ``ba_mm``, ``support_mode``, ``criterion``, ``status`` (ok or failed),
  ``error``, then the summary.json figures flattened to ``<object>_<field>``
  (``anterior_deltoid_reduction_pct_mean``, ``flagged_frames_exo``, ...) and
  ``frames``; floats as Python's shortest round-trip text;
- ``DIR/batch.json``: the resolved config, package versions, executor, and each
  task's status, error, attempts, timings and whether it was reused.

Resume: a task whose folder holds a task.json with the same hash is reused, not run.
The hash covers the trial file's bytes, the setting, criterion, window, stability,
passive forces,
subject, marker set (name and file bytes), registration, the human model's cache key
(its data files and builder source, `exosim.model.cache.cache_key`), the device
parameters as read, and the versions of exosim, MuJoCo and myo-sim. Failed tasks
leave no folder and run again next time.

Isolation: a task that raises is recorded as failed with its one-sentence error and
the others go on. A task whose worker process dies (killed, out of memory) is retried
once: the local pool is rebuilt and every task that had started in it runs again; a
task that was running when a worker died twice fails. On a `LocalCluster` the
scheduler's ``allowed_failures`` is 1, the same rule (a remote scheduler applies its
own ``distributed.scheduler.allowed-failures``, 3 by default). Starts are counted
with marker files in ``DIR/.running/``, removed at the end.

Two batches cannot write to one folder at once: ``DIR/.batch.lock`` is created
exclusively and holds the owner's PID and host; a lock whose PID is dead on this host
is taken over.

Test hook: with ``$EXOSIM_BATCH_KILL_ONCE`` naming a file that does not exist yet, the
first Exo task to start creates it and kills its own process (SIGKILL, as the OOM
killer would), to test the retry.
"""

from __future__ import annotations

import contextlib
import csv
import enum
import fnmatch
import functools
import hashlib
import io
import json
import os
import secrets
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field, replace
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from multiprocessing import get_context
from pathlib import Path

from exosim.app.batch_config import BatchConfig, load_batch_config
from exosim.app.outputs import create_exclusive, folder_lock
from exosim.app.preflight import trial_times_s
from exosim.app.trial_job import PreparedTrial, TrialJob, compare_prepared, prepare_trial
from exosim.comparison.pipeline import TrialSettings, free_condition
from exosim.dynamics.analysis import ConditionResult
from exosim.errors import ExosimError, SettingError, TrialError
from exosim.exo.params import load_parameters
from exosim.mocap.io import atomic_path
from exosim.mocap.kinematics import TrialKinematics
from exosim.model import HumanOptions, Subject, load_human
from exosim.model.cache import cache_dir, cache_key
from exosim.model.markerset import marker_set_path

__all__ = [
    "BatchResult",
    "Executor",
    "TaskRecord",
    "TaskStatus",
    "batch_lock",
    "report_lines",
    "run_batch",
    "run_batch_command",
    "setting_dirname",
]

LEADING_COLUMNS = ("trial", "bc_mm", "ba_mm", "support_mode", "criterion", "status", "error")
VERSIONED_PACKAGES = ("exosim", "mujoco", "myo-sim", "numpy", "dask", "distributed", "tqdm")
HASHED_VERSIONS = ("exosim", "mujoco", "myo-sim")  # what the numbers depend on
CONNECT_TIMEOUT_S = 5.0  # to a Dask scheduler
MAX_STARTS = 2  # a task whose worker dies is retried once
PARENT_CHECK_S = 1.0  # how often a local worker checks that the batch still runs
LOCK_NAME = ".batch.lock"
RUNNING_DIR = ".running"
KILL_ONCE_ENV = "EXOSIM_BATCH_KILL_ONCE"
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
KILLED_MESSAGE = (
    "The worker process running this task died twice (killed, or out of memory); run the "
    "trial alone with `exosim trial` to see why."
)


class Executor(enum.Enum):
    """Where the tasks run."""

    LOCAL = "local"
    DASK = "dask"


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
class BatchResult:
    """A finished batch: every task's record, in config order, and the files written."""

    out_dir: Path
    records: tuple[TaskRecord, ...]
    summary_csv: Path
    batch_json: Path

    @property
    def failed(self) -> tuple[TaskRecord, ...]:
        return tuple(r for r in self.records if r.status is TaskStatus.FAILED)


# --- what travels to the workers --------------------------------------------------------


@dataclass(frozen=True)
class _PrepareSpec:
    """A trial's prepare task: how to read it and the Free condition's settings."""

    key: str
    trial_path: Path
    settings: TrialSettings
    marker_set: str | None
    subject: Subject
    subject_name: str | None
    register: bool
    running_dir: Path


@dataclass(frozen=True)
class _Prepared:
    """A prepared trial, light enough to ship: the model comes back from its options."""

    name: str
    options: HumanOptions
    kinematics: TrialKinematics
    sides: tuple[str, ...]
    free: ConditionResult
    timings_s: dict[str, float]
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Failure:
    message: str


@dataclass(frozen=True)
class _ExoSpec:
    """A (trial, setting) task: its settings, folder, and the inputs it was hashed on."""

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


def _prepare_task(spec: _PrepareSpec) -> _Prepared | _Failure:
    """Read the trial, find its motion and compute the Free condition (on a worker)."""
    _start_attempt(spec.running_dir, spec.key)
    try:
        start = time.perf_counter()
        job = TrialJob(
            trial_path=spec.trial_path,
            settings=spec.settings,
            marker_set=spec.marker_set,
            subject_name=spec.subject_name,
            subject=spec.subject,
            register=spec.register,
        )
        prepared = prepare_trial(job)
        human = load_human(prepared.human.options)  # what the Exo tasks will run on
        prepared_s = time.perf_counter()
        free = free_condition(human, prepared.kinematics, spec.settings)
        timings = {
            "prepare_s": prepared_s - start,
            "free_s": time.perf_counter() - prepared_s,
        }
        return _Prepared(
            name=prepared.name,
            options=prepared.human.options,
            kinematics=replace(prepared.kinematics, ik=None),  # IK residuals not needed
            sides=prepared.sides,
            free=free,
            timings_s=timings,
            warnings=prepared.warnings,
        )
    except Exception as exc:  # a batch records a task's failure and goes on
        return _Failure(_message(exc))


def _exo_task(prepared: _Prepared | _Failure, spec: _ExoSpec) -> TaskRecord:
    """The Exo condition at one setting, written to the task's folder (on a worker)."""
    failed = TaskRecord(spec.trial, spec.directory, spec.settings, TaskStatus.FAILED)
    if isinstance(prepared, _Failure):
        return replace(failed, error=prepared.message)
    attempt = _start_attempt(spec.running_dir, spec.key)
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
            "finished": _now(),
        }
        review = _review_writer(outcome, spec) if spec.record else None
        _write_task_dir(outcome, spec.task_dir, task_json, timings, exo_s, review=review)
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
        return replace(failed, error=_message(exc), attempts=attempt, worker=worker)


def _message(exc: Exception) -> str:
    if isinstance(exc, ExosimError):
        return str(exc)
    return f"Unexpected {type(exc).__name__}: {exc}; please report it with the trial."


def _review_writer(outcome, spec: _ExoSpec) -> Callable[[Path], None]:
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
        write_trial_outputs(outcome, staging)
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


def _remove_leftovers(out_dir: Path, config: BatchConfig) -> None:
    """Staging and replaced task folders a killed worker left (hidden, never results)."""
    for trial in config.trials:
        folder = out_dir / trial.stem
        if folder.is_dir():
            for pattern in (".*.staging", ".*.old"):
                for leftover in folder.glob(pattern):
                    shutil.rmtree(leftover, ignore_errors=True)


def _start_attempt(running_dir: Path, key: str) -> int:
    """Mark a start of task `key`; returns which start it is (1, 2, ...)."""
    running_dir.mkdir(parents=True, exist_ok=True)
    attempt = 1
    while not create_exclusive(running_dir / f"{key}.{attempt}"):
        attempt += 1
    return attempt


def _starts(running_dir: Path, key: str) -> int:
    if not running_dir.is_dir():
        return 0
    return sum(1 for p in running_dir.iterdir() if p.name.rpartition(".")[0] == key)


def _kill_hook() -> None:
    """Test hook (see the module's docstring): the first Exo task kills its own process."""
    marker = os.environ.get(KILL_ONCE_ENV)
    if marker and create_exclusive(Path(marker), str(os.getpid())):
        os.kill(os.getpid(), signal.SIGKILL)


# --- planning: hashes, reuse --------------------------------------------------------------


def setting_dirname(settings: TrialSettings) -> str:
    """The task folder's name for a setting: ``bc35_ba160_ideal``."""
    return f"bc{settings.bc_mm:g}_ba{settings.ba_mm:g}_{settings.support_mode.value}"


@dataclass(frozen=True)
class _Plan:
    """A trial's tasks still to run."""

    prepare: _PrepareSpec
    exos: tuple[_ExoSpec, ...]


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _package_version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _batch_inputs(config: BatchConfig) -> dict:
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
        },
        "marker_set": marker_set,
        "register": config.register,
        "model": cache_key(HumanOptions(subject=config.subject)),
        "device_parameters": _device_parameters_sha256(),
        "versions": {name: _package_version(name) for name in HASHED_VERSIONS},
    }


def _task_inputs(shared: dict, trial_sha256: str, settings: TrialSettings) -> dict:
    """Everything a task's numbers depend on (the trial by content, not by path)."""
    setting = {
        "bc_mm": settings.bc_mm,
        "ba_mm": settings.ba_mm,
        "support_mode": settings.support_mode.value,
    }
    return {"trial_sha256": trial_sha256, "setting": setting, **shared}


@functools.cache
def _device_parameters_sha256() -> str:
    """The device's parameters (params.toml and calibrated.toml, as read) by content."""
    data = asdict(load_parameters())
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _inputs_hash(inputs: dict) -> str:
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


def _check_windows(config: BatchConfig) -> None:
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


def _trial_hashes(config: BatchConfig) -> dict[Path, str]:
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


def _plan(
    config: BatchConfig, trial_hashes: dict[Path, str], out_dir: Path
) -> tuple[list[_Plan], dict[str, TaskRecord]]:
    """The tasks to run, per trial, and the records of those already done."""
    running_dir = out_dir / RUNNING_DIR
    shared = _batch_inputs(config)
    plans, reused = [], {}
    for trial_path in config.trials:
        name = trial_path.stem
        trial_sha256 = trial_hashes[trial_path]
        exos = []
        for settings in config.settings:
            directory = f"{name}/{setting_dirname(settings)}"
            record = any(fnmatch.fnmatch(directory, pattern) for pattern in config.record)
            inputs = {**_task_inputs(shared, trial_sha256, settings), "record": record}
            task_hash = _inputs_hash(inputs)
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
                _ExoSpec(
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
                )
            )
        if exos:
            prepare = _PrepareSpec(
                key=f"{name}--prepare",
                trial_path=trial_path,
                settings=config.settings[0],  # criterion and stability are the batch's
                marker_set=config.marker_set,
                subject=config.subject,
                subject_name=config.subject_name,
                register=config.register,
                running_dir=running_dir,
            )
            plans.append(_Plan(prepare, tuple(exos)))
    return plans, reused


def _failed(spec: _ExoSpec, message: str, attempts: int = 0) -> TaskRecord:
    return TaskRecord(
        spec.trial,
        spec.directory,
        spec.settings,
        TaskStatus.FAILED,
        error=message,
        attempts=attempts,
    )


# --- executors ----------------------------------------------------------------------------


def _run_local(plans: list[_Plan], workers: int, on_record: Callable[[TaskRecord], None]):
    """Run the plans on a pool of spawned processes, rebuilding it if a worker dies.

    When a worker dies the pool breaks and every task in it is lost; those that had
    started count a start, and run again in a new pool unless that was their second.
    """
    to_prepare: list[_Plan] = list(plans)
    to_compare: list[tuple[_Prepared, _ExoSpec]] = []
    while to_prepare or to_compare:
        pending = len(to_compare) + sum(len(p.exos) for p in to_prepare)
        with _single_threaded_children():
            pool = ProcessPoolExecutor(
                max_workers=min(workers, pending),
                mp_context=get_context("spawn"),
                initializer=_start_worker,
                initargs=(os.getpid(),),
            )
            round_ = _LocalRound(pool, on_record)
            try:
                round_.run(to_prepare, to_compare)
            except BaseException:  # Ctrl-C: stop the running tasks, drop the queued ones
                workers_running = list((getattr(pool, "_processes", None) or {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for process in workers_running:
                    process.terminate()
                raise
            pool.shutdown()
        to_prepare, to_compare = [], []
        started = 0
        for plan in round_.lost_prepare:
            starts = _starts(plan.prepare.running_dir, plan.prepare.key)
            started += starts
            if starts >= MAX_STARTS:
                for spec in plan.exos:
                    on_record(_failed(spec, KILLED_MESSAGE))
            else:
                to_prepare.append(plan)
        for prepared, spec in round_.lost_compare:
            starts = _starts(spec.running_dir, spec.key)
            started += starts
            if starts >= MAX_STARTS:
                on_record(_failed(spec, KILLED_MESSAGE, attempts=starts))
            else:
                to_compare.append((prepared, spec))
        if (to_prepare or to_compare) and not started and not round_.completed:
            raise ExosimError(
                "The batch's worker processes die before starting any task; run `exosim trial` "
                "on one trial to see why, and guard a script that runs a batch with `if __name__ "
                '== "__main__":` (the workers import it).'
            )


def _start_worker(parent_pid: int) -> None:
    """A pool worker's start: Ctrl-C is left to the parent, and the worker exits when the
    parent is gone (killed, say), checked every PARENT_CHECK_S."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(1)

    threading.Thread(target=watch, name="exosim-parent-watch", daemon=True).start()


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Processes spawned in the block run BLAS on one thread, as Dask's workers do.

    One worker per core is the parallelism; BLAS threads on top would oversubscribe the
    cores. (Dask's nanny sets the same variables, ``distributed.nanny.pre-spawn-environ``.)
    Variables the user set are kept.
    """
    added = [name for name in BLAS_THREAD_VARIABLES if name not in os.environ]
    os.environ.update(dict.fromkeys(added, "1"))
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


class _LocalRound:
    """One pool's life: prepare tasks, then each trial's Exo tasks as its Free is ready."""

    def __init__(self, pool: ProcessPoolExecutor, on_record: Callable[[TaskRecord], None]):
        self.pool, self.on_record = pool, on_record
        self.futures: dict[Future, tuple[bool, object]] = {}  # future -> (is_exo, item)
        self.lost_prepare: list[_Plan] = []
        self.lost_compare: list[tuple[_Prepared, _ExoSpec]] = []
        self.completed = 0

    def run(self, plans: list[_Plan], compares: list[tuple[_Prepared, _ExoSpec]]) -> None:
        for plan in plans:
            self._submit_prepare(plan)
        for prepared, spec in compares:
            self._submit_exo(prepared, spec)
        while self.futures:
            done, _ = wait(self.futures, return_when=FIRST_COMPLETED)
            for future in done:
                is_exo, item = self.futures.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool:
                    (self.lost_compare if is_exo else self.lost_prepare).append(item)
                    continue
                except Exception as exc:  # the pool could not pickle a task or its result
                    result = _failed(item[1], _message(exc)) if is_exo else _Failure(_message(exc))
                self.completed += 1
                if is_exo:
                    self.on_record(result)
                elif isinstance(result, _Failure):  # every setting fails with the trial
                    for spec in item.exos:
                        self.on_record(_exo_task(result, spec))
                else:
                    for spec in item.exos:
                        self._submit_exo(result, spec)

    def _submit_prepare(self, plan: _Plan) -> None:
        try:
            self.futures[self.pool.submit(_prepare_task, plan.prepare)] = (False, plan)
        except BrokenProcessPool:
            self.lost_prepare.append(plan)

    def _submit_exo(self, prepared: _Prepared, spec: _ExoSpec) -> None:
        try:
            self.futures[self.pool.submit(_exo_task, prepared, spec)] = (True, (prepared, spec))
        except BrokenProcessPool:
            self.lost_compare.append((prepared, spec))


def _connect(scheduler: str):
    """A Dask client of the cluster at `scheduler`, connected within CONNECT_TIMEOUT_S."""
    from distributed import Client

    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).rstrip(".") or type(exc).__name__
        raise SettingError(
            f"Cannot reach the Dask scheduler at {scheduler!r} within {CONNECT_TIMEOUT_S:g} s "
            f"({reason}); check the address and that the scheduler is running."
        ) from None


def _local_cluster(workers: int):
    """A LocalCluster of `workers` processes, one thread each, retrying a killed task once."""
    import logging

    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
        scheduler_kwargs={"allowed_failures": MAX_STARTS - 1},
    )
    return cluster, Client(cluster, set_as_default=False)


def _run_dask(client, plans: list[_Plan], on_record: Callable[[TaskRecord], None]) -> None:
    """Submit the task graph (prepare, then Exo per setting) and collect the records."""
    from distributed import KilledWorker, as_completed

    token = secrets.token_hex(4)  # keys unique on a shared scheduler
    futures = {}
    for plan in plans:
        prepared = client.submit(
            _prepare_task, plan.prepare, key=f"prepare-{plan.prepare.key}-{token}", pure=False
        )
        for spec in plan.exos:
            future = client.submit(
                _exo_task, prepared, spec, key=f"exo-{spec.key}-{token}", pure=False
            )
            futures[future] = spec
    for future in as_completed(list(futures), loop=client.loop):
        spec = futures.pop(future)
        try:
            record = future.result()
        except Exception as exc:
            message = KILLED_MESSAGE if isinstance(exc, KilledWorker) else _message(exc)
            record = _failed(spec, message)
        on_record(record)
        future.release()


# --- the lock -----------------------------------------------------------------------------


def batch_lock(out_dir: Path) -> contextlib.AbstractContextManager[Path]:
    """Hold ``DIR/.batch.lock`` for the block (`exosim.app.outputs.folder_lock`).

    Raises:
        ExosimError: another running batch holds the lock (or one on another host).
    """
    return folder_lock(Path(out_dir), name=LOCK_NAME, owner="batch")


# --- progress and outputs -----------------------------------------------------------------


class _Progress:
    """A tqdm bar (tasks done, failed, time left) or, quiet, a log line per task; stderr."""

    def __init__(self, name: str, total: int, reused: int, *, quiet: bool) -> None:
        self.quiet, self.total = quiet, total
        self.done, self.failed = reused, 0
        self.bar = None
        if quiet:
            if reused:
                self._log(f"{name}: {reused} of {total} tasks already done, reused")
        else:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=reused, desc=name, unit="task", file=sys.stderr, delay=0.1
            )
            self.bar.set_postfix(failed=0, refresh=False)

    def __call__(self, record: TaskRecord) -> None:
        if record.status is TaskStatus.OK:
            self.done += 1
        else:
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update()
            return
        count = self.done + self.failed
        if record.status is TaskStatus.OK:
            seconds = sum(record.timings_s.get(k, 0.0) for k in ("model_s", "exo_s", "write_s"))
            self._log(f"[{count}/{self.total}] {record.directory}: ok ({seconds:.1f} s)")
        else:
            self._log(f"[{count}/{self.total}] {record.directory}: failed: {record.error}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    @staticmethod
    def _log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)


def _flat_figures(summary: dict | None) -> dict[str, object]:
    """summary.json's numbers as ``<object>_<field>`` columns (and ``frames``)."""
    out: dict[str, object] = {}
    for key, value in (summary or {}).items():
        if key in ("setting", "stability", "passive_forces"):
            continue  # in the leading columns and batch.json
        if isinstance(value, dict):
            for field_name, number in value.items():
                if isinstance(number, int | float):
                    out[f"{key}_{field_name}"] = number
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[key] = value
    return out


def _summary_csv(records: Iterable[TaskRecord]) -> str:
    rows = []
    for r in records:
        s = r.settings
        row: dict[str, object] = {
            "trial": r.trial,
            "bc_mm": f"{s.bc_mm:g}",
            "ba_mm": f"{s.ba_mm:g}",
            "support_mode": s.support_mode.value,
            "criterion": s.criterion.value,
            "status": r.status.value,
            "error": r.error,
        }
        row.update(_flat_figures(r.summary))
        rows.append(row)
    columns = list(LEADING_COLUMNS)
    for row in rows:
        columns += [c for c in row if c not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n", restval="")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    return buffer.getvalue()


def _batch_json(config: BatchConfig, run: dict, records: list[TaskRecord]) -> str:
    tasks = [
        {
            "trial": r.trial,
            "directory": r.directory,
            "bc_mm": r.settings.bc_mm,
            "ba_mm": r.settings.ba_mm,
            "support_mode": r.settings.support_mode.value,
            "status": r.status.value,
            "error": r.error,
            "reused": r.reused,
            "attempts": r.attempts,
            "timings_s": r.timings_s,
            "worker": r.worker,
        }
        for r in records
    ]
    counts = {
        "tasks": len(records),
        "ok": sum(r.status is TaskStatus.OK for r in records),
        "failed": sum(r.status is TaskStatus.FAILED for r in records),
        "reused": sum(r.reused for r in records),
    }
    data = {
        "config": config.to_json(),
        "versions": {
            "python": sys.version.split()[0],
            **{name: _package_version(name) for name in VERSIONED_PACKAGES},
        },
        **run,
        "counts": counts,
        "tasks": tasks,
    }
    return json.dumps(data, indent=2) + "\n"


def _write_text(path: Path, text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


# --- the batch ----------------------------------------------------------------------------


def run_batch(
    config: BatchConfig | str | Path,
    *,
    out_dir: str | Path,
    executor: Executor | str = Executor.LOCAL,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
) -> BatchResult:
    """Run every (trial, setting) task of `config` not already done in `out_dir`.

    Args:
        config: a checked config, or the path of its TOML file.
        out_dir: the batch's folder (created; shared by reruns, which resume).
        executor: local (a process pool) or dask.
        scheduler: a Dask scheduler's address (dask only); None starts a LocalCluster.
        workers: processes (local, or the LocalCluster's); default one per core.
        quiet: a log line per finished task instead of a progress bar (both on stderr).

    The workers are spawned processes, which import the calling script: a script that
    runs a batch must do so under ``if __name__ == "__main__":``.

    Raises:
        SettingError: a bad config or option, or an unreachable scheduler (nothing is
            written then).
        TrialError: a trial file cannot be read (nothing is written then).
        ExosimError: another batch is writing to `out_dir`.
    """
    if not isinstance(config, BatchConfig):
        config = load_batch_config(config)
    try:
        executor = Executor(executor)
    except ValueError:
        raise SettingError(f"The executor must be local or dask, not {executor!r}.") from None
    if scheduler is not None and executor is not Executor.DASK:
        raise SettingError("A scheduler address needs the dask executor (--executor dask).")
    if workers is not None and scheduler is not None:
        raise SettingError(
            "--workers sizes a cluster started for the run; the cluster at --scheduler has its "
            "own workers, so drop one of the two."
        )
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers):
        raise SettingError(f"The number of workers must be a whole number, not {workers!r}.")
    if workers is not None and workers < 1:
        raise SettingError(f"The number of workers must be at least 1, not {workers}.")
    workers = int(workers) if workers is not None else _cores()
    out_dir = Path(out_dir).absolute()
    trial_hashes = _trial_hashes(config)
    _check_windows(config)
    client = _connect(scheduler) if scheduler is not None else None
    cluster = None
    started, clock = _now(), time.perf_counter()
    try:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SettingError(
                f"Cannot create the output folder {out_dir}: {exc.strerror}."
            ) from None
        with batch_lock(out_dir):
            running_dir = out_dir / RUNNING_DIR
            shutil.rmtree(running_dir, ignore_errors=True)  # an interrupted run's
            _remove_leftovers(out_dir, config)
            plans, records = _plan(config, trial_hashes, out_dir)
            total = len(config.trials) * len(config.settings)
            progress = _Progress(config.name, total, len(records), quiet=quiet)

            def on_record(record: TaskRecord) -> None:
                records[record.directory] = record
                progress(record)

            try:
                if plans and executor is Executor.LOCAL:
                    _run_local(plans, workers, on_record)
                elif plans:
                    if client is None:
                        cluster, client = _local_cluster(workers)
                    _run_dask(client, plans, on_record)
            finally:
                progress.close()
                shutil.rmtree(running_dir, ignore_errors=True)
            ordered = [
                records[f"{trial.stem}/{setting_dirname(settings)}"]
                for trial in config.trials
                for settings in config.settings
            ]
            run = {
                "executor": executor.value,
                "scheduler": scheduler,
                "workers": workers if scheduler is None else None,
                "started": started,
                "finished": _now(),
                "seconds": time.perf_counter() - clock,
            }
            summary_csv, batch_json = out_dir / "summary.csv", out_dir / "batch.json"
            _write_text(summary_csv, _summary_csv(ordered))
            _write_text(batch_json, _batch_json(config, run, ordered))
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return BatchResult(out_dir, tuple(ordered), summary_csv, batch_json)


def run_batch_command(
    config_path: str | Path,
    *,
    executor: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    out: str | Path | None = None,
    quiet: bool = False,
    record: Callable[[str], None] = print,
) -> int:
    """`exosim batch`: run the batch and report it; returns the exit status.

    Args:
        out: the output folder; default ``results/batch/<batch name>``.
        record: where the report's lines go (stdout by default).

    Returns:
        0 if every task succeeded, 1 if any failed (each failure is reported).

    Raises:
        ExosimError: a bad config or option, an unreachable scheduler, or another
            batch writing to the folder (nothing is written then).
    """
    config = load_batch_config(config_path)
    out_dir = Path(out) if out is not None else Path("results") / "batch" / config.name
    result = run_batch(
        config,
        out_dir=out_dir,
        executor=executor,
        scheduler=scheduler,
        workers=workers,
        quiet=quiet,
    )
    for line in report_lines(result):
        record(line)
    return 1 if result.failed else 0


def report_lines(result: BatchResult) -> list[str]:
    """Per task its anterior-deltoid and GH-magnitude reductions, or its error; the files."""
    lines = [f"{'task':44}{'deltoid red. %':>16}{'GH force red. %':>17}"]
    for r in result.records:
        if r.summary is None:
            lines.append(f"{r.directory:44}  failed: {r.error}")
            continue
        side = "" if "anterior_deltoid" in r.summary else "_l"  # the left arm alone
        deltoid = r.summary[f"anterior_deltoid{side}"]["reduction_pct_mean"]
        gh = r.summary[f"gh{side}_magnitude"]["reduction_pct_mean"]
        lines.append(
            f"{r.directory:44}{deltoid:16.1f}{gh:17.1f}" + ("  (reused)" if r.reused else "")
        )
    ok = len(result.records) - len(result.failed)
    reused = sum(r.reused for r in result.records)
    lines.append(
        f"{len(result.records)} tasks: {ok} ok ({reused} reused), {len(result.failed)} failed; "
        f"wrote {result.summary_csv} and {result.batch_json}"
    )
    return lines
