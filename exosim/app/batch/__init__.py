"""The batch job: every (trial, device setting) of a config, in parallel, resumable.

The configuration (`exosim.app.batch.config`) names trials and settings; the batch is
every combination. The task graph: per trial one *prepare* task (read the trial, find
its motion, compute the Free condition, which every setting shares), then per
setting one *Exo* task depending on it (the Exo condition, the trial job's files).
The prepare task ships what an Exo task needs to rebuild its inputs cheaply: the
model's `HumanOptions` (the model comes back from `load_human`'s memory or disk
cache, ``$EXOSIM_CACHE_DIR``, in ~0.1 s; the registered marker sites of a C3D trial
do not affect dynamics, so Free and Exo both run on the rebuilt model), the joint
motion (with a marker trial's inverse kinematics, for the residuals in each task's
summary) and the Free `ConditionResult`, numpy arrays, rather than the ~75 MB pickled
`HumanModel`.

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
  task's status, error, attempts, timings and whether it was reused;
- ``DIR/report.html``: every task in one sortable table, each row linking to its task's
  ``report.html`` (`exosim.review.batch_report_html`).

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

Modules: `config` (the TOML file), `plan` (tasks and the resume hashes), `tasks` (what runs
on a worker), `local_executor` and `dask_executor`, `lock`, `progress`, `reports`
(summary.csv, batch.json, report.html) and `run` (`run_batch`, `exosim batch`).
"""

from exosim.app.batch.lock import batch_lock
from exosim.app.batch.plan import setting_dirname
from exosim.app.batch.run import BatchResult, Executor, report_lines, run_batch, run_batch_command
from exosim.app.batch.tasks import TaskRecord, TaskStatus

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
