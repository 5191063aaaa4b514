"""How a result was made: the command line, exosim's git commit, the packages' versions."""

from __future__ import annotations

import functools
import subprocess
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from exosim.review.html_page import Provenance

__all__ = ["REPORTED_PACKAGES", "package_version", "provenance", "source_commit"]

REPORTED_PACKAGES = ("exosim", "mujoco", "myo-sim", "numpy", "scipy")
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the checkout holding exosim/
GIT_TIMEOUT_S = 5.0


def package_version(name: str) -> str | None:
    """The installed version of package `name`, None if it is not installed."""
    try:
        return version(name)
    except PackageNotFoundError:
        return None


@functools.cache
def source_commit() -> str | None:
    """The git commit exosim runs from, "… (with uncommitted changes)" when its tracked
    files differ from it; None when exosim is not run from a git checkout (asked once
    per process)."""
    if not (SOURCE_ROOT / ".git").exists():
        return None
    try:
        commit = _git("rev-parse", "HEAD")
        changed = _git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{commit} (with uncommitted changes)" if changed else commit


def _git(*args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(SOURCE_ROOT), *args],
        capture_output=True,
        text=True,
        timeout=GIT_TIMEOUT_S,
        check=True,
    )
    return done.stdout.strip()


def provenance(
    command: Sequence[str] | None = None,
    *,
    trial_path: str | Path | None = None,
    trial_sha256: str | None = None,
) -> Provenance:
    """This process's provenance: `command` (default ``sys.argv``), the commit, the
    versions of Python and `REPORTED_PACKAGES`, and the trial when there is one."""
    versions = {"python": sys.version.split()[0]}
    versions.update({name: package_version(name) for name in REPORTED_PACKAGES})
    return Provenance(
        command=tuple(sys.argv if command is None else command),
        versions=versions,
        commit=source_commit(),
        trial_path=None if trial_path is None else str(trial_path),
        trial_sha256=trial_sha256,
    )
