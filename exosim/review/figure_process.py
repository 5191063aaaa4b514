"""A trial's figures drawn by a process of their own, forked before the trial is computed.

Importing matplotlib takes about 0.3 s. Forked at the start of a trial, the figure
process imports it while the trial's inverse kinematics and comparison run (much of it
on a core they leave idle), then waits for the curves (`exosim.review.figure_curves`)
and draws them: the figures are `plot_comparison`'s, byte for byte. Only the curves and
the figures' names cross between the processes.
"""

from __future__ import annotations

import multiprocessing
import signal
from pathlib import Path
from types import TracebackType

from exosim.review.figure_curves import FigureCurves

__all__ = ["FigureProcess"]

_JOIN_S = 5.0  # how long a finished figure process is given to exit (chosen)


class FigureProcess:
    """The figure process, as a context manager: forked on entry, stopped on exit."""

    def __init__(self) -> None:
        self._process: multiprocessing.process.BaseProcess | None = None
        self._connection = None

    def __enter__(self) -> FigureProcess:
        context = multiprocessing.get_context("fork")
        ours, theirs = context.Pipe()
        self._process = context.Process(target=_serve, args=(theirs,), daemon=True)
        self._process.start()
        theirs.close()
        self._connection = ours
        return self

    def draw(self, curves: FigureCurves, folder: Path) -> list[str]:
        """Draw the figures of `curves` into `folder`; their file names.

        Raises:
            RuntimeError: the figure process failed or is gone.
        """
        try:
            self._connection.send((curves, Path(folder)))
            drawn, value = self._connection.recv()
        except (EOFError, OSError) as error:
            raise RuntimeError("the figure process stopped before drawing the figures") from error
        if not drawn:
            raise RuntimeError(f"the figures could not be drawn: {value}")
        return value

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if error is None:  # done: told to stop, once it has imported what it draws with
            try:
                self._connection.send(None)
            except OSError:
                pass
            self._process.join(_JOIN_S)
        self._connection.close()
        if self._process.is_alive():  # the trial failed or was interrupted: no waiting
            self._process.terminate()
            self._process.join()


def _serve(connection) -> None:
    """In the figure process: import matplotlib, then draw what arrives until told to
    stop (None) or the trial's process is gone. An interrupt (Ctrl-C) is the trial's
    process's to handle: it stops this one on its way out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from exosim.review.comparison_figures import draw_comparison  # matplotlib, here

    while True:
        try:
            job = connection.recv()
        except EOFError:
            return
        if job is None:
            return
        try:
            connection.send((True, draw_comparison(*job)))
        except Exception as error:  # sent back, raised in the trial's process
            connection.send((False, f"{type(error).__name__}: {error}"))
