"""Writing a file atomically: to a temporary name beside it, renamed into place on success."""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from exosim.errors import TrialError

__all__ = ["atomic_path"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str | None = None) -> Iterator[Path]:
    """A temporary path next to `path` that replaces it when the block succeeds.

    The temporary file ends in `suffix` (`path`'s extension by default; some writers
    insist on theirs), is
    flushed to disk before the rename, and is removed if the block raises, so a
    failed write leaves neither a partial file nor the temporary one.

    Raises:
        TrialError: the target folder does not exist.
    """
    target = Path(path)
    if not target.parent.is_dir():
        raise TrialError(f"cannot write {target}: the folder {target.parent} does not exist.")
    ending = target.suffix if suffix is None else suffix
    temporary = target.with_name(f".{target.stem}.{secrets.token_hex(6)}.tmp{ending}")
    os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        yield temporary
        with open(temporary, "rb+") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
