"""The local executor: a pool of spawned processes, rebuilt when a worker dies."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

from exosim.app.batch.plan import (
    Plan,
)
from exosim.app.batch.tasks import (
    KILLED_MESSAGE,
    MAX_STARTS,
    ExoSpec,
    Failure,
    Prepared,
    TaskRecord,
    error_message,
    exo_task,
    failed_record,
    prepare_task,
    start_count,
)
from exosim.errors import ExosimError

__all__ = ["BLAS_THREAD_VARIABLES", "PARENT_CHECK_S", "run_local", "start_worker"]

PARENT_CHECK_S = 1.0  # how often a local worker checks that the batch still runs


BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def run_local(plans: list[Plan], workers: int, on_record: Callable[[TaskRecord], None]):
    """Run the plans on a pool of spawned processes, rebuilding it if a worker dies.

    When a worker dies the pool breaks and every task in it is lost; those that had
    started count a start, and run again in a new pool unless that was their second.
    """
    to_prepare: list[Plan] = list(plans)
    to_compare: list[tuple[Prepared, ExoSpec]] = []
    while to_prepare or to_compare:
        pending = len(to_compare) + sum(len(p.exos) for p in to_prepare)
        with _single_threaded_children():
            pool = ProcessPoolExecutor(
                max_workers=min(workers, pending),
                mp_context=get_context("spawn"),
                initializer=start_worker,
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
            starts = start_count(plan.prepare.running_dir, plan.prepare.key)
            started += starts
            if starts >= MAX_STARTS:
                for spec in plan.exos:
                    on_record(failed_record(spec, KILLED_MESSAGE))
            else:
                to_prepare.append(plan)
        for prepared, spec in round_.lost_compare:
            starts = start_count(spec.running_dir, spec.key)
            started += starts
            if starts >= MAX_STARTS:
                on_record(failed_record(spec, KILLED_MESSAGE, attempts=starts))
            else:
                to_compare.append((prepared, spec))
        if (to_prepare or to_compare) and not started and not round_.completed:
            raise ExosimError(
                "The batch's worker processes die before starting any task; run `exosim trial` "
                "on one trial to see why, and guard a script that runs a batch with `if __name__ "
                '== "__main__":` (the workers import it).'
            )


def start_worker(parent_pid: int) -> None:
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
        self.lost_prepare: list[Plan] = []
        self.lost_compare: list[tuple[Prepared, ExoSpec]] = []
        self.completed = 0

    def run(self, plans: list[Plan], compares: list[tuple[Prepared, ExoSpec]]) -> None:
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
                    result = (
                        failed_record(item[1], error_message(exc))
                        if is_exo
                        else Failure(error_message(exc))
                    )
                self.completed += 1
                if is_exo:
                    self.on_record(result)
                elif isinstance(result, Failure):  # every setting fails with the trial
                    for spec in item.exos:
                        self.on_record(exo_task(result, spec))
                else:
                    for spec in item.exos:
                        self._submit_exo(result, spec)

    def _submit_prepare(self, plan: Plan) -> None:
        try:
            self.futures[self.pool.submit(prepare_task, plan.prepare)] = (False, plan)
        except BrokenProcessPool:
            self.lost_prepare.append(plan)

    def _submit_exo(self, prepared: Prepared, spec: ExoSpec) -> None:
        try:
            self.futures[self.pool.submit(exo_task, prepared, spec)] = (True, (prepared, spec))
        except BrokenProcessPool:
            self.lost_compare.append((prepared, spec))
