"""Where a command writes: output paths checked before any work, folders locked while written.

A command checks every output path first (`check_output_dir`, `check_output_file`),
so that a path it cannot write is refused in one sentence before minutes of work.
While it writes, it holds the folder (`output_folder`): a lock file created
exclusively, holding the owner's PID and host, so that two runs into one folder do
not lose one result set silently; hidden staging folders a killed run left there are
removed; a folder the run created is removed again if the run fails before writing
into it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator, Sequence
from datetime import UTC, datetime
from pathlib import Path

from exosim.errors import ExosimError, SettingError

__all__ = [
    "LOCK_NAME",
    "check_output_dir",
    "check_output_file",
    "create_exclusive",
    "folder_lock",
    "output_folder",
    "staging_folder",
]

LOCK_NAME = ".exosim.lock"


def _existing_ancestor(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path.cwd()


def check_output_dir(path: str | os.PathLike[str], *, option: str = "--out") -> Path:
    """`path` as a Path, refused unless it is a folder or can be created as one.

    Raises:
        SettingError: `path` is a file, lies under a file, or cannot be written.
    """
    path = Path(path)
    ancestor = _existing_ancestor(path.absolute())
    if ancestor == path.absolute() and not path.is_dir():
        raise SettingError(f"{option} {path} is a file, not a folder; give a folder to write into.")
    if not ancestor.is_dir():
        raise SettingError(
            f"{option} {path} cannot be a folder: {ancestor} is a file; choose another folder."
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SettingError(
            f"{option} {path} cannot be written: {ancestor} is not writable; choose another folder."
        )
    return path


def check_output_file(
    path: str | os.PathLike[str], *, option: str, suffixes: Sequence[str]
) -> Path:
    """`path` as a Path, refused unless it ends in one of `suffixes` in a writable folder.

    The folder need not exist (it is created when the file is written).

    Raises:
        SettingError: another suffix, a folder at `path`, or a folder that cannot be made.
    """
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise SettingError(
            f"{option} {path} does not end in {' or '.join(suffixes)}; give a file name such as "
            f"out{suffixes[0]}."
        )
    if path.is_dir():
        raise SettingError(f"{option} {path} is a folder; give a file name inside it.")
    check_output_dir(path.parent, option=f"{option}'s folder")
    return path


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def create_exclusive(path: Path, text: str = "") -> bool:
    """Create `path` if it does not exist; False if it does."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as stream:
        stream.write(text)
    return True


def _lock_owner(path: Path) -> tuple[int, str] | None:
    """(PID, host) of the lock's holder if it may be running, None if the lock is stale."""
    try:
        data = json.loads(path.read_text())
        pid, host = int(data["pid"]), str(data["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return None  # gone, or half-written by a process that died
    if host != socket.gethostname():
        return pid, host  # cannot tell whether it runs: refuse
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return pid, host  # alive, another user's
    return pid, host


@contextlib.contextmanager
def folder_lock(
    folder: Path, *, name: str = LOCK_NAME, owner: str = "exosim run"
) -> Iterator[Path]:
    """Hold ``folder/name`` for the block: created exclusively, holding PID and host.

    A lock left by a process that is no longer running on this host is taken over.

    Raises:
        ExosimError: another running `owner` holds the lock (or one on another host).
    """
    path = Path(folder) / name
    text = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": _now()})
    for _ in range(3):
        if create_exclusive(path, text):
            break
        holder = _lock_owner(path)
        if holder is not None:
            pid, host = holder
            raise ExosimError(
                f"Another {owner} (PID {pid} on {host}) is writing to {path.parent}; wait for it "
                f"to finish, or remove {path} if it is not running."
            )
        path.unlink(missing_ok=True)  # stale: its process is gone
    else:
        raise ExosimError(f"Cannot take the lock {path}; remove it and run again.")
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


@contextlib.contextmanager
def output_folder(
    folder: str | os.PathLike[str], *, stale: Sequence[str] = (), option: str = "--out"
) -> Iterator[Path]:
    """The checked, created and locked output folder for the block.

    Hidden entries matching the `stale` glob patterns (staging folders of a killed
    run) are removed once the lock is held. If the block raises and the folder was
    created for it and is still empty, the folder is removed.

    Raises:
        SettingError: the folder cannot be made (see `check_output_dir`).
        ExosimError: another run holds the folder.
    """
    folder = check_output_dir(folder, option=option)
    created = [p for p in (folder.absolute(), *folder.absolute().parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SettingError(f"Cannot create the folder {folder}: {exc.strerror}.") from None
    try:
        with folder_lock(folder):
            for pattern in stale:
                for leftover in folder.glob(pattern):
                    if leftover.is_dir():
                        shutil.rmtree(leftover, ignore_errors=True)
                    else:
                        leftover.unlink(missing_ok=True)
            yield folder
    except BaseException:
        for path in created:  # innermost first
            with contextlib.suppress(OSError):
                path.rmdir()
        raise


@contextlib.contextmanager
def staging_folder(out_dir: Path, *, prefix: str = ".trial-") -> Iterator[Path]:
    """A hidden folder inside `out_dir` (created if needed) for the block's files,
    removed at its end: the files are moved out of it only when all are written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=prefix, dir=out_dir))
    try:
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)
