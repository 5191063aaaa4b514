"""The Dask executor: the task graph on a cluster at a scheduler, or a LocalCluster."""

from __future__ import annotations

import contextlib
import secrets
from collections.abc import Callable, Iterator

from exosim.app.batch.plan import Plan
from exosim.app.batch.tasks import (
    KILLED_MESSAGE,
    MAX_STARTS,
    TaskRecord,
    error_message,
    exo_task,
    failed_record,
    prepare_task,
)
from exosim.errors import ExosimError, SettingError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "connect",
    "dask_client",
    "local_cluster",
    "map_completed",
    "run_dask",
]

CONNECT_TIMEOUT_S = 5.0  # to a Dask scheduler


def connect(scheduler: str):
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


def local_cluster(workers: int, *, trim_memory: bool = True):
    """A LocalCluster of `workers` processes, one thread each, retrying a killed task once.

    With `trim_memory` False the workers do not get Dask's MALLOC_TRIM_THRESHOLD_
    (65536: freed memory handed back to the system at once), which made a design
    profile evaluation take 0.49–0.53 s on a worker instead of 0.28–0.31 s (the
    screwing trial, one worker).

    Raises:
        ExosimError: the cluster did not start.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    environ = (
        {} if trim_memory else {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
    )
    try:
        with dask.config.set(environ):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
                scheduler_kwargs={"allowed_failures": MAX_STARTS - 1},
            )
    except RuntimeError as exc:
        raise ExosimError(
            f"Could not start a local Dask cluster of {workers} workers ({exc}); give a "
            "running one with --scheduler, or use --executor local."
        ) from None
    return cluster, Client(cluster, set_as_default=False)


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int, *, trim_memory: bool = True):
    """A client of the cluster at `scheduler`, or of a LocalCluster of `workers` started
    (and closed) for the block (`trim_memory` as `local_cluster` takes it)."""
    if scheduler is not None:
        client = connect(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    cluster, client = local_cluster(workers, trim_memory=trim_memory)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def map_completed(client, function: Callable, calls: list[tuple]) -> Iterator:
    """``function(*call)`` of every call on the cluster, each result yielded as it
    finishes; a call's exception is raised here."""
    from distributed import as_completed

    token = secrets.token_hex(4)  # keys unique on a shared scheduler
    name = getattr(function, "__name__", "call")
    futures = [
        client.submit(function, *call, key=f"{name}-{k}-{token}", pure=False)
        for k, call in enumerate(calls)
    ]
    for future in as_completed(futures, loop=client.loop):
        result = future.result()
        future.release()
        yield result


def run_dask(client, plans: list[Plan], on_record: Callable[[TaskRecord], None]) -> None:
    """Submit the task graph (prepare, then Exo per setting) and collect the records."""
    from distributed import KilledWorker, as_completed

    token = secrets.token_hex(4)  # keys unique on a shared scheduler
    futures = {}
    for plan in plans:
        prepared = client.submit(
            prepare_task, plan.prepare, key=f"prepare-{plan.prepare.key}-{token}", pure=False
        )
        for spec in plan.exos:
            future = client.submit(
                exo_task, prepared, spec, key=f"exo-{spec.key}-{token}", pure=False
            )
            futures[future] = spec
    for future in as_completed(list(futures), loop=client.loop):
        spec = futures.pop(future)
        try:
            record = future.result()
        except Exception as exc:
            message = KILLED_MESSAGE if isinstance(exc, KilledWorker) else error_message(exc)
            record = failed_record(spec, message)
        on_record(record)
        future.release()
