"""Checks of a trial's inputs made before any work (inverse kinematics takes minutes)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from exosim.errors import TrialError
from exosim.mocap.io import SUPPORTED_EXTENSIONS, read_trial
from exosim.mocap.opensim_files import read_mot

__all__ = [
    "ANGLE_EXTENSIONS",
    "check_mcap_times",
    "check_trial_path",
    "check_window",
    "trial_times_s",
]

ANGLE_EXTENSIONS = (".mot", ".sto")
"""Tables of joint angles a trial can be instead of markers."""


def check_trial_path(path: str | os.PathLike[str], *, markers_only: bool = False) -> Path:
    """`path` as a Path, refused unless it is a trial file of a type exosim reads.

    Raises:
        TrialError: a folder, a missing file, or another file type.
    """
    path = Path(path)
    kinds = SUPPORTED_EXTENSIONS if markers_only else (*SUPPORTED_EXTENSIONS, *ANGLE_EXTENSIONS)
    if path.is_dir():
        raise TrialError(
            f"{path} is a folder, not a trial file; give one of its {', '.join(kinds)} files."
        )
    if path.suffix.lower() not in kinds:
        raise TrialError(
            f"cannot read {path}: unknown extension {path.suffix!r}; supported are "
            f"{', '.join(kinds)}."
        )
    if not path.is_file():
        raise TrialError(f"trial file {path} does not exist.")
    return path


def trial_times_s(path: str | os.PathLike[str], *, subject: str | None = None) -> np.ndarray:
    """(n_frames,) the times of a trial's frames [s], as the comparison sees them."""
    path = Path(path)
    if path.suffix.lower() in ANGLE_EXTENSIONS:
        return read_mot(path).times_s
    return read_trial(path, subject=subject).times_s


def check_window(
    path: str | os.PathLike[str],
    window_s: tuple[float, float] | None,
    *,
    subject: str | None = None,
) -> None:
    """Refuse a summary window that holds no frame of the trial at `path`.

    Raises:
        TrialError: the window lies outside the trial (or the trial cannot be read).
    """
    if window_s is None:
        return
    times = trial_times_s(path, subject=subject)
    start, end = window_s
    if not ((times >= start) & (times <= end)).any():
        raise TrialError(
            f"The window {start:g}–{end:g} s holds no frame of the trial {Path(path).name}, which "
            f"runs {times[0]:.2f}–{times[-1]:.2f} s; choose a window inside it."
        )


def check_mcap_times(path: str | os.PathLike[str], *, subject: str | None = None) -> None:
    """Refuse a trial whose times start before 0 s, which MCAP's unsigned times cannot hold.

    Raises:
        TrialError: the first frame's time is negative (or the trial cannot be read).
    """
    times = trial_times_s(path, subject=subject)
    if times.size and times[0] < 0:
        raise TrialError(
            f"The trial {Path(path).name} starts at {times[0]:g} s and MCAP's times cannot be "
            "negative; shift its times to start at 0 or later for --mcap."
        )
