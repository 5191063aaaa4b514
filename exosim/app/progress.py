"""A progress bar for the frames of a long run, on a terminal only.

The bar is tqdm's on stderr, as `exosim batch` draws its own: frames done, their rate
and the time left. It appears once the run has lasted `DELAY_S` (a short trial shows
none) and is erased when the run ends, so the summary printed after it stands alone.
With ``quiet``, or when stderr is not a terminal (a pipe, a log file), there is none.
`frame_bar` knows its frames beforehand; `counted_bar` learns them from the run's
first report (inverse kinematics counts its frames once it has read the trial).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TextIO

__all__ = ["DELAY_S", "counted_bar", "frame_bar"]

DELAY_S = 1.0  # chosen: runs shorter than this finish before a bar would help


@contextlib.contextmanager
def frame_bar(
    total: int,
    *,
    desc: str,
    quiet: bool = False,
    stream: TextIO | None = None,
    unit: str = "frame",
) -> Iterator[Callable[[int], None] | None]:
    """A bar of `total` frames while the block runs: yields the function to call with
    the frames done (None when no bar is drawn).

    Args:
        total: the frames the run reports.
        desc: the bar's label (the trial's name).
        quiet: draw no bar.
        stream: where to draw it (default stderr); no bar unless it is a terminal.
        unit: what the bar counts.
    """
    stream = sys.stderr if stream is None else stream
    if quiet or not stream.isatty():
        yield None
        return
    with _bar(total, desc, stream, unit) as bar:
        yield bar.update


@contextlib.contextmanager
def counted_bar(
    *, desc: str, quiet: bool = False, stream: TextIO | None = None, unit: str = "frame"
) -> Iterator[Callable[[int, int], None] | None]:
    """As `frame_bar`, for a run that gives its frames in all as it reports: yields the
    function to call with (frames done since the last call, frames in all), or None.
    The bar starts with the first report: a run that reports nothing draws none.
    `unit` names what is counted (a device design counts its starts)."""
    stream = sys.stderr if stream is None else stream
    if quiet or not stream.isatty():
        yield None
        return
    with contextlib.ExitStack() as stack:
        bars = []

        def report(frames: int, total: int) -> None:
            if not bars:
                bars.append(stack.enter_context(_bar(total, desc, stream, unit)))
            bars[0].total = total
            bars[0].update(frames)

        yield report


def _bar(
    total: int, desc: str, stream: TextIO, unit: str = "frame"
) -> contextlib.AbstractContextManager:
    """tqdm's bar of `total` units on `stream`, shown after `DELAY_S`, erased at the end."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=stream, delay=DELAY_S, leave=False)
