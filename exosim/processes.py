"""Independent pieces of work on forked processes, their progress counted back.

The processes are forked (Linux), so they inherit the models and arrays of the
calling process without copying them; only each piece's description and result
cross between processes. Each piece reports its progress (a count of frames) as it
goes, and the counts reach the caller's `progress` in the calling process.
"""

from __future__ import annotations

import multiprocessing
import queue
from collections.abc import Callable, Sequence
from multiprocessing.pool import AsyncResult
from typing import TypeVar

__all__ = ["forked_map"]

Piece = TypeVar("Piece")
Result = TypeVar("Result")

_POLL_S = 0.1
_job: dict = {}  # what the forked processes inherit: the work and the report queue


def forked_map(
    work: Callable[[Piece, Callable[[int], None]], Result],
    pieces: Sequence[Piece],
    *,
    workers: int,
    total: int,
    progress: Callable[[int], None] | None = None,
) -> list[Result]:
    """``work(piece, report)`` of every piece on `workers` forked processes, results in
    the pieces' order; ``report(n)`` counts n of the `total` units done.

    A piece's exception is raised here once the others are done or stopped.
    """
    context = multiprocessing.get_context("fork")
    reports = context.Queue()
    _job.update(work=work, reports=reports)
    try:
        with context.Pool(min(workers, len(pieces))) as pool:
            pending = pool.map_async(_do_piece, pieces, chunksize=1)
            _pass_reports(reports, progress, pending, total)
            return pending.get()
    finally:
        _job.clear()


def _do_piece(piece):
    """In a forked process: the inherited work on one piece."""
    return _job["work"](piece, _job["reports"].put)


def _pass_reports(
    reports: multiprocessing.Queue,
    progress: Callable[[int], None] | None,
    pending: AsyncResult,
    total: int,
) -> None:
    """Hand the processes' counts to `progress` until the pieces are done and every
    unit is counted (a count may arrive just after its piece's result)."""
    counted = 0
    while counted < total or not pending.ready():
        try:
            done = reports.get(timeout=_POLL_S)
        except queue.Empty:
            if pending.ready():
                return  # a failed piece: its error comes with the results
            continue
        counted += done
        if progress is not None:
            progress(done)
