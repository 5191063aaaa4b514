"""Inverse kinematics of a long trial in chunks of frames, on several processes.

Frame after frame, a fit starts where the previous frames lead, so a trial is a
sequence; it is cut into chunks, each solved on its own as a trial of its own:
`WARM_UP_FRAMES` before its first frame it starts cold (`MarkerIK.first_frame_start`'s
poses) and those frames' fits are dropped. The proximal term's pull towards the
previous frame fades within a frame wherever markers see a coordinate (their
stiffness is 400 times its weight or more), and held coordinates start at the same
pose in every chunk, so after the warm-up a chunk's fits are the whole sequence's to
within the step tolerance. Frames given their own starts (`qpos_start`) need no
warm-up and are split as they are.

The processes are forked (`exosim.processes`), so they inherit the solver and the
markers without copying them; each reports its frames as it goes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from exosim.mocap.ik_frame import FrameFit
from exosim.processes import forked_map

if TYPE_CHECKING:
    from exosim.mocap.ik import MarkerIK

__all__ = ["MIN_CHUNK_FRAMES", "WARM_UP_FRAMES", "chunk_bounds", "fit_in_chunks"]

WARM_UP_FRAMES = 10  # chosen: the pull of a cold start fades within one frame (above)
MIN_CHUNK_FRAMES = 2000  # measured: a shorter trial solves faster on one process
CHUNKS_PER_WORKER = 4  # smaller chunks near the end keep every process busy


def chunk_bounds(n_frames: int, workers: int) -> list[tuple[int, int]]:
    """(first, end) of the chunks `n_frames` frames are cut into for `workers` processes:
    consecutive, covering every frame once, each at least `MIN_CHUNK_FRAMES` long."""
    chunks = max(1, min(workers * CHUNKS_PER_WORKER, n_frames // MIN_CHUNK_FRAMES))
    edges = np.linspace(0, n_frames, chunks + 1).round().astype(int)
    return list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))


def fit_in_chunks(
    solver: MarkerIK,
    targets_m: np.ndarray,
    visible: np.ndarray,
    *,
    workers: int,
    qpos_start: np.ndarray | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[FrameFit]:
    """`solver.fit_frames` of every frame, in chunks on `workers` processes (one chunk,
    or one worker, solves in this process)."""
    bounds = chunk_bounds(targets_m.shape[0], workers)
    if workers == 1 or len(bounds) == 1:
        return solver.fit_frames(targets_m, visible, qpos_start=qpos_start, progress=progress)

    def fit_chunk(chunk: tuple[int, int], report: Callable[[int], None]) -> list[FrameFit]:
        return _fit_chunk(solver, targets_m, visible, qpos_start, chunk, report)

    chunks = forked_map(
        fit_chunk, bounds, workers=workers, total=targets_m.shape[0], progress=progress
    )
    return [fit for chunk in chunks for fit in chunk]


def _fit_chunk(
    solver: MarkerIK,
    targets_m: np.ndarray,
    visible: np.ndarray,
    qpos_start: np.ndarray | None,
    bounds: tuple[int, int],
    report: Callable[[int], None],
) -> list[FrameFit]:
    """In a forked process: the fits of frames first…end − 1, after the warm-up, each
    frame fitted counted to `report` (the warm-up's not)."""
    first, end = bounds
    begin = first if qpos_start is not None else max(0, first - WARM_UP_FRAMES)
    skipped = [first - begin]  # warm-up frames not to report

    def count(frames: int) -> None:
        counted = max(0, frames - skipped[0])
        skipped[0] = max(0, skipped[0] - frames)
        if counted:
            report(counted)

    fits = solver.fit_frames(
        targets_m[begin:end],
        visible[begin:end],
        qpos_start=None if qpos_start is None else qpos_start[begin:end],
        progress=count,
    )
    return fits[first - begin :]
