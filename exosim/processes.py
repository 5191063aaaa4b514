"""Independent pieces of work on forked processes, their progress counted back.

Each piece runs in a process of its own, forked (Linux) when the piece starts, so it
inherits the models and arrays of the calling process without copying them and gives
its memory back when done; only each piece's description and result cross between
processes. Each piece reports its progress (a count of frames) as it
goes, and the counts reach the caller's `progress` in the calling process.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

__all__ = ["available_cores", "forked_map"]

Piece = TypeVar("Piece")
Result = TypeVar("Result")

_POLL_S = 0.1
_job: dict = {}  # what the forked processes inherit: the work and the report queue


def available_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def forked_map(
    work: Callable[[Piece, Callable[[int], None]], Result],
    pieces: Sequence[Piece],
    *,
    workers: int,
    total: int,
    progress: Callable[[int], None] | None = None,
) -> Iterator[Result]:
    """``work(piece, report)`` of every piece on `workers` forked processes, each result
    yielded in the pieces' order as soon as it and those before it are done (the
    caller holds one at a time); ``report(n)`` counts n of the `total` units done.

    A piece's exception is raised here, in the pieces' order.
    """
    context = multiprocessing.get_context("fork")
    reports = context.Queue()
    counter = _Counter(reports, progress)
    _job.update(work=work, reports=reports)
    try:
        # a new process per piece: none grows with the pieces it did before
        with context.Pool(min(workers, len(pieces)), maxtasksperchild=1) as pool:
            results = pool.imap(_do_piece, pieces, chunksize=1)
            for _ in pieces:
                while True:
                    counter.take(timeout_s=0.0)
                    try:
                        result = results.next(timeout=_POLL_S)
                        break
                    except multiprocessing.TimeoutError:
                        continue
                yield result
            while counter.counted < total and counter.take(timeout_s=_POLL_S):
                pass  # a count may arrive just after its piece's result
    finally:
        _job.clear()


def _do_piece(piece):
    """In a forked process: the inherited work on one piece."""
    return _job["work"](piece, _job["reports"].put)


class _Counter:
    """The processes' counts, handed to `progress` as they arrive."""

    def __init__(self, reports: multiprocessing.Queue, progress: Callable[[int], None] | None):
        self.reports, self.progress, self.counted = reports, progress, 0

    def take(self, *, timeout_s: float) -> bool:
        """Pass on every count waiting (the first waited for up to `timeout_s`); False
        when none came."""
        came = False
        while True:
            try:
                done = (
                    self.reports.get(timeout=timeout_s) if not came else self.reports.get_nowait()
                )
            except queue.Empty:
                return came
            came = True
            self.counted += done
            if self.progress is not None:
                self.progress(done)
