"""The batch's lock: ``DIR/.batch.lock``, so that two batches never write to one folder."""

from __future__ import annotations

import contextlib
from pathlib import Path

from exosim.app.outputs import folder_lock

__all__ = ["LOCK_NAME", "batch_lock"]

LOCK_NAME = ".batch.lock"


def batch_lock(out_dir: Path) -> contextlib.AbstractContextManager[Path]:
    """Hold ``DIR/.batch.lock`` for the block (`exosim.app.outputs.folder_lock`).

    Raises:
        ExosimError: another running batch holds the lock (or one on another host).
    """
    return folder_lock(Path(out_dir), name=LOCK_NAME, owner="batch")
