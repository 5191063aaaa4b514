"""The batch's progress on stderr: a tqdm bar of tasks, or a log line per task."""

from __future__ import annotations

import sys

from exosim.app.batch.tasks import TaskRecord, TaskStatus

__all__ = ["BatchProgress"]


class BatchProgress:
    """A tqdm bar (tasks done, failed, time left) or, quiet or off a terminal (a log file,
    a cluster job), a log line per task; stderr."""

    def __init__(self, name: str, total: int, reused: int, *, quiet: bool) -> None:
        quiet = quiet or not sys.stderr.isatty()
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
