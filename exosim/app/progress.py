"""A progress bar for the frames of a long run, on a terminal only.

The bar is tqdm's on stderr, as `exosim batch` draws its own: frames done, their rate
and the time left. It appears once the run has lasted `DELAY_S` (a short trial shows
none) and is erased when the run ends, so the summary printed after it stands alone.
With ``quiet``, or when stderr is not a terminal (a pipe, a log file), there is none.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import TextIO

__all__ = ["DELAY_S", "frame_bar"]

DELAY_S = 1.0  # chosen: runs shorter than this finish before a bar would help


@contextlib.contextmanager
def frame_bar(
    total: int, *, desc: str, quiet: bool = False, stream: TextIO | None = None
) -> Iterator[Callable[[int], None] | None]:
    """A bar of `total` frames while the block runs: yields the function to call with
    the frames done (None when no bar is drawn).

    Args:
        total: the frames the run reports.
        desc: the bar's label (the trial's name).
        quiet: draw no bar.
        stream: where to draw it (default stderr); no bar unless it is a terminal.
    """
    stream = sys.stderr if stream is None else stream
    if quiet or not stream.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit="frame", file=stream, delay=DELAY_S, leave=False) as bar:
        yield bar.update
