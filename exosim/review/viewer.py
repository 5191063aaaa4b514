"""Opening a review recording: the rerun viewer where there is one, directions where not.

The viewer is rerun's native binary, the one the ``rerun-sdk`` package bundles
(``rerun_cli/rerun``) or a ``rerun`` on the PATH. It needs a display: on Linux,
``DISPLAY`` (X11) or ``WAYLAND_DISPLAY``; macOS and Windows always have one. The
viewer is started detached (its own session, no stdin/stdout), so the command
returns at once and closing the terminal leaves the viewer open.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

from exosim.errors import TrialError

__all__ = ["RRD_MAGIC", "check_recording", "find_viewer", "has_display", "view"]

RRD_MAGIC = b"RRF"  # an .rrd file starts with RRF and a format digit (RRF2 in rerun 0.41)
WEB_VIEWER = "https://app.rerun.io"


def check_recording(path: str | os.PathLike[str]) -> Path:
    """The path of a rerun recording, checked.

    Raises:
        TrialError: the file does not exist, is a folder, does not end in .rrd or
            does not start like a rerun recording.
    """
    path = Path(path)
    if not path.exists():
        raise TrialError(
            f"{path} does not exist; give a recording written by `exosim trial --rerun FILE.rrd`."
        )
    if path.is_dir():
        raise TrialError(f"{path} is a folder; give the .rrd recording inside it.")
    if path.suffix != ".rrd":
        raise TrialError(f"{path} is not a rerun recording (.rrd); give a file ending in .rrd.")
    with open(path, "rb") as stream:
        head = stream.read(len(RRD_MAGIC))
    if head != RRD_MAGIC:
        raise TrialError(
            f"{path} does not start like a rerun recording (it may be truncated or another "
            "format); write it again with `exosim trial --rerun`."
        )
    return path


def find_viewer() -> Path | None:
    """The rerun viewer binary: rerun-sdk's bundled one, else ``rerun`` on the PATH."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.submodule_search_locations:
        suffix = ".exe" if sys.platform.startswith("win") else ""
        for folder in spec.submodule_search_locations:
            bundled = Path(folder) / f"rerun{suffix}"
            if bundled.is_file() and os.access(bundled, os.X_OK):
                return bundled
    found = shutil.which("rerun")
    return Path(found) if found else None


def has_display() -> bool:
    """Whether a window can be opened here (Linux: DISPLAY or WAYLAND_DISPLAY set)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _elsewhere(path: Path) -> str:
    try:
        version = importlib.metadata.version("rerun-sdk")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - rerun-sdk is a dependency
        version = "0.41.0"
    return (
        f"copy {path} to a machine with rerun (pip install rerun-sdk=={version}) and run "
        f"`rerun {path.name}`, or open it at {WEB_VIEWER}."
    )


def view(path: str | os.PathLike[str]) -> str:
    """Open a recording in the rerun viewer, or say how to open it elsewhere.

    Returns:
        One sentence: that the viewer was started, or, without a display or a
        viewer, how to open the file on another machine.

    Raises:
        TrialError: the file is not a rerun recording (`check_recording`).
    """
    path = check_recording(path)
    if not has_display():
        return f"No display here; {_elsewhere(path)}"
    viewer = find_viewer()
    if viewer is None:
        return f"No rerun viewer here; {_elsewhere(path)}"
    detach: dict = (
        {"creationflags": subprocess.DETACHED_PROCESS}
        if sys.platform.startswith("win")
        else {"start_new_session": True}
    )
    process = subprocess.Popen(
        [str(viewer), str(path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        **detach,
    )
    return f"Opened {path} in the rerun viewer (process {process.pid})."
