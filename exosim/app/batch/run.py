"""`run_batch` and `exosim batch`: plan, run on an executor, write the reports."""

from __future__ import annotations

import enum
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from exosim.app.batch.config import BatchConfig, load_batch_config
from exosim.app.batch.dask_executor import connect, local_cluster, run_dask
from exosim.app.batch.local_executor import run_local
from exosim.app.batch.lock import batch_lock
from exosim.app.batch.plan import (
    RUNNING_DIR,
    check_windows,
    plan_tasks,
    remove_leftovers,
    setting_dirname,
    trial_hashes,
)
from exosim.app.batch.progress import BatchProgress
from exosim.app.batch.reports import (
    batch_json_text,
    batch_report_text,
    summary_csv_text,
    write_text,
)
from exosim.app.batch.tasks import TaskRecord, TaskStatus, now
from exosim.app.provenance import provenance
from exosim.errors import SettingError
from exosim.processes import available_cores

__all__ = [
    "BatchResult",
    "Executor",
    "available_cores",
    "report_lines",
    "run_batch",
    "run_batch_command",
]


class Executor(enum.Enum):
    """Where the tasks run."""

    LOCAL = "local"
    DASK = "dask"


@dataclass(frozen=True)
class BatchResult:
    """A finished batch: every task's record, in config order, and the files written."""

    out_dir: Path
    records: tuple[TaskRecord, ...]
    summary_csv: Path
    batch_json: Path
    report_html: Path

    @property
    def failed(self) -> tuple[TaskRecord, ...]:
        return tuple(r for r in self.records if r.status is TaskStatus.FAILED)


def run_batch(
    config: BatchConfig | str | Path,
    *,
    out_dir: str | Path,
    executor: Executor | str = Executor.LOCAL,
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    command: Sequence[str] | None = None,
) -> BatchResult:
    """Run every (trial, setting) task of `config` not already done in `out_dir`.

    Args:
        config: a checked config, or the path of its TOML file.
        out_dir: the batch's folder (created; shared by reruns, which resume).
        executor: local (a process pool) or dask.
        scheduler: a Dask scheduler's address (dask only); None starts a LocalCluster.
        workers: processes (local, or the LocalCluster's); default one per core.
        quiet: a log line per finished task instead of a progress bar (both on stderr).
        command: the command line the reports quote (default ``sys.argv``).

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
    workers = int(workers) if workers is not None else available_cores()
    out_dir = Path(out_dir).absolute()
    hashes = trial_hashes(config)
    check_windows(config)
    client = connect(scheduler) if scheduler is not None else None
    cluster = None
    started, clock = now(), time.perf_counter()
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
            remove_leftovers(out_dir, config)
            made_by = provenance(command)
            plans, records = plan_tasks(config, hashes, out_dir, command=made_by.command)
            total = len(config.trials) * len(config.settings)
            progress = BatchProgress(config.name, total, len(records), quiet=quiet)

            def on_record(record: TaskRecord) -> None:
                records[record.directory] = record
                progress(record)

            try:
                if plans and executor is Executor.LOCAL:
                    run_local(plans, workers, on_record)
                elif plans:
                    if client is None:
                        cluster, client = local_cluster(workers)
                    run_dask(client, plans, on_record)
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
                "finished": now(),
                "seconds": time.perf_counter() - clock,
            }
            summary_csv, batch_json = out_dir / "summary.csv", out_dir / "batch.json"
            report_html = out_dir / "report.html"
            write_text(summary_csv, summary_csv_text(ordered))
            write_text(batch_json, batch_json_text(config, run, ordered))
            write_text(report_html, batch_report_text(config, run, ordered, out_dir, made_by))
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return BatchResult(out_dir, tuple(ordered), summary_csv, batch_json, report_html)


def run_batch_command(
    config_path: str | Path,
    *,
    executor: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    out: str | Path | None = None,
    quiet: bool = False,
    record: Callable[[str], None] = print,
    command: Sequence[str] | None = None,
) -> int:
    """`exosim batch`: run the batch and report it; returns the exit status.

    Args:
        out: the output folder; default ``results/batch/<batch name>``.
        record: where the report's lines go (stdout by default).
        command: the command line the reports quote (default ``sys.argv``).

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
        command=command,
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
        f"wrote {result.summary_csv}, {result.batch_json} and {result.report_html}"
    )
    return lines
