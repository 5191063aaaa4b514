"""Inverse kinematics of a trial a block of frames at a time, on one process or several.

Frame after frame, a fit starts where the previous frames lead, so a trial is a
sequence. Its fits are reduced to arrays (`TrialFits`) a block of `BLOCK_FRAMES` at a
time, so a trial of any length never holds more than a block of per-frame fit objects.

On several processes the trial is cut into chunks, each solved on its own as a trial
of its own: `WARM_UP_FRAMES` before its first frame it starts cold
(`MarkerIK.first_frame_start`'s poses) and those frames' fits are dropped. The
proximal term's pull towards the previous frame fades within a frame wherever markers
see a coordinate (their stiffness is 400 times its weight or more), and held
coordinates start at the same pose in every chunk, so after the warm-up a chunk's fits
are the whole sequence's to within the step tolerance. Frames given their own starts
(`qpos_start`) need no warm-up and are split as they are, into shorter chunks.

The processes are forked (`exosim.processes`), so they inherit the solver and the
markers without copying them; each reports its frames as it goes and returns its
chunk's arrays.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from exosim.mocap.ik_frame import FrameFit
from exosim.processes import forked_map

if TYPE_CHECKING:
    from exosim.mocap.ik import MarkerIK

__all__ = [
    "BLOCK_FRAMES",
    "MAX_CHUNK_FRAMES",
    "MIN_CHUNK_FRAMES",
    "MIN_STARTED_CHUNK_FRAMES",
    "WARM_UP_FRAMES",
    "TrialFits",
    "chunk_bounds",
    "fit_frames_apart",
    "fit_in_chunks",
]

WARM_UP_FRAMES = 10  # chosen: the pull of a cold start fades within one frame (above)
MIN_CHUNK_FRAMES = 1000  # measured: 2000 frames take 0.21-0.23 s as two chunks, 0.33-0.38 s as one
MIN_STARTED_CHUNK_FRAMES = 200
"""Chunks of frames with their own starts need no warm-up, so they may be shorter
(chosen; measured: the registration's passes over 400 frames as two chunks took
`register_markers` 0.575 s against 0.624 s as one, medians of six runs each)."""
MAX_CHUNK_FRAMES = 20_000  # chosen: a chunk's arrays (0.4 kB a frame) cross as 8 MB
CHUNKS_PER_WORKER = 4  # smaller chunks near the end keep every process busy
BLOCK_FRAMES = 50  # frames between reductions to arrays and progress reports (chosen)


@dataclass(frozen=True)
class TrialFits:
    """The fits of a trial's frames, as arrays.

    Attributes:
        independent_qpos: (n_frames, n) the solutions' entries no coupling sets
            (`CoupledCoordinates.independent_qpos`, 24 of the model's 68: the rest
            follow from them bit for bit, `CoupledCoordinates.expand`).
        marker_error_m: (n_frames, k) distance model–measured of the used markers [m],
            NaN where a marker is not visible.
        rms_m: (n_frames,) RMS over the visible markers [m].
        max_m: (n_frames,) largest marker error [m].
        iterations: (n_frames,) iterations used.
        converged: (n_frames,) a stopping rule was met.
    """

    independent_qpos: np.ndarray
    marker_error_m: np.ndarray
    rms_m: np.ndarray
    max_m: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray

    @classmethod
    def empty(cls, n_frames: int, n_independent: int, n_markers: int) -> TrialFits:
        """Arrays for `n_frames` frames, to be filled by `put`."""
        return cls(
            independent_qpos=np.empty((n_frames, n_independent)),
            marker_error_m=np.empty((n_frames, n_markers)),
            rms_m=np.empty(n_frames),
            max_m=np.empty(n_frames),
            iterations=np.empty(n_frames, int),
            converged=np.empty(n_frames, bool),
        )

    def put(
        self,
        start: int,
        fits: list[FrameFit],
        targets_m: np.ndarray,
        visible: np.ndarray,
        independent: np.ndarray,
    ) -> None:
        """Frames `start`… of `fits`, fitted to `targets_m` (len(fits), k, 3) [m] where
        `visible` (len(fits), k); `independent` the qpos entries kept."""
        rows = slice(start, start + len(fits))
        markers = np.array([fit.markers_m for fit in fits])
        errors = np.where(visible, np.linalg.norm(markers - targets_m, axis=2), np.nan)
        self.marker_error_m[rows] = errors
        self.rms_m[rows] = np.sqrt(np.nanmean(errors**2, axis=1))
        self.max_m[rows] = np.nanmax(errors, axis=1)
        self.independent_qpos[rows] = np.array([fit.qpos for fit in fits])[:, independent]
        self.iterations[rows] = [fit.iterations for fit in fits]
        self.converged[rows] = [fit.converged for fit in fits]

    def copy_into(self, whole: TrialFits, start: int) -> None:
        """These frames into `whole`'s frames `start`…."""
        rows = slice(start, start + self.iterations.size)
        for field in dataclasses.fields(self):
            getattr(whole, field.name)[rows] = getattr(self, field.name)


def chunk_bounds(
    n_frames: int, workers: int, min_frames: int = MIN_CHUNK_FRAMES
) -> list[tuple[int, int]]:
    """(first, end) of the chunks `n_frames` frames are cut into for `workers` processes:
    consecutive, covering every frame once, each at least `min_frames` long and, when the
    trial is cut, at most `MAX_CHUNK_FRAMES`."""
    chunks = max(1, min(workers * CHUNKS_PER_WORKER, n_frames // min_frames))
    if chunks > 1:
        chunks = max(chunks, -(-n_frames // MAX_CHUNK_FRAMES))
    edges = np.linspace(0, n_frames, chunks + 1).round().astype(int)
    return list(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))


def fit_in_chunks(
    solver: MarkerIK,
    markers_m: np.ndarray,
    visible: np.ndarray,
    *,
    workers: int,
    qpos_start: np.ndarray | None = None,
    progress: Callable[[int], None] | None = None,
) -> TrialFits:
    """`solver.fit_frames` of every frame, in chunks on `workers` processes (one chunk,
    or one worker, solves in this process, block after block).

    Args:
        markers_m: (n_frames, n_labels, 3) the trial's markers, all its labels [m].
        visible: (n_frames, k) which of the solver's markers each frame sees.
    """
    n_frames = markers_m.shape[0]
    whole = _empty_fits(solver, n_frames)
    shortest = MIN_CHUNK_FRAMES if qpos_start is None else MIN_STARTED_CHUNK_FRAMES
    bounds = chunk_bounds(n_frames, workers, shortest)
    if workers == 1 or len(bounds) == 1:
        _fit_range(solver, markers_m, visible, qpos_start, (0, n_frames), whole, progress)
        return whole

    def fit_chunk(chunk: tuple[int, int], report: Callable[[int], None]) -> TrialFits:
        first, end = chunk
        fits = _empty_fits(solver, end - first)
        _fit_range(solver, markers_m, visible, qpos_start, chunk, fits, report)
        return fits

    chunks = forked_map(fit_chunk, bounds, workers=workers, total=n_frames, progress=progress)
    for (first, _), fits in zip(bounds, chunks, strict=True):
        fits.copy_into(whole, first)
    return whole


def fit_frames_apart(
    solver: MarkerIK,
    markers_m: np.ndarray,
    visible: np.ndarray,
    frames: np.ndarray,
    *,
    workers: int,
    progress: Callable[[int], None] | None = None,
) -> TrialFits:
    """The fits of the trial's `frames` alone (increasing indices), each solved as a
    one-frame chunk: `WARM_UP_FRAMES` before it the fit starts cold (at the trial's
    start, none); the frames shared among `workers` processes. Arguments as
    `fit_in_chunks`'; `progress` counts the frames fitted."""
    frames = np.asarray(frames, dtype=int)
    groups = [group for group in np.array_split(frames, workers) if group.size]
    if len(groups) == 1:
        return _fit_apart(solver, markers_m, visible, frames, progress)

    def fit_group(group: np.ndarray, report: Callable[[int], None]) -> TrialFits:
        return _fit_apart(solver, markers_m, visible, group, report)

    whole = _empty_fits(solver, frames.size)
    parts = forked_map(fit_group, groups, workers=workers, total=frames.size, progress=progress)
    first = 0
    for group, part in zip(groups, parts, strict=True):
        part.copy_into(whole, first)
        first += group.size
    return whole


def _fit_apart(
    solver: MarkerIK,
    markers_m: np.ndarray,
    visible: np.ndarray,
    frames: np.ndarray,
    report: Callable[[int], None] | None,
) -> TrialFits:
    """`fit_frames_apart` of `frames` in this process."""
    fits, one = _empty_fits(solver, frames.size), _empty_fits(solver, 1)
    for k, frame in enumerate(frames.tolist()):
        _fit_range(solver, markers_m, visible, None, (frame, frame + 1), one, report)
        one.copy_into(fits, k)
    return fits


def _empty_fits(solver: MarkerIK, n_frames: int) -> TrialFits:
    """`TrialFits.empty` for `n_frames` of `solver`'s fits."""
    n_independent = solver.human.coupling.independent_qpos.size
    return TrialFits.empty(n_frames, n_independent, solver.columns.size)


def _fit_range(
    solver: MarkerIK,
    markers_m: np.ndarray,
    visible: np.ndarray,
    qpos_start: np.ndarray | None,
    bounds: tuple[int, int],
    into: TrialFits,
    report: Callable[[int], None] | None,
) -> None:
    """The fits of frames first…end − 1 into `into` (its row 0 frame `first`), solved as
    a trial of their own after `WARM_UP_FRAMES` (none with `qpos_start`, none at the
    trial's start) whose fits are dropped; each block fitted counted to `report`."""
    first, end = bounds
    begin = first if qpos_start is not None else max(0, first - WARM_UP_FRAMES)
    columns = solver.columns
    independent = solver.human.coupling.independent_qpos
    fits = solver.fit_frames(
        _frames(markers_m, columns, visible, begin, end),
        qpos_start=None if qpos_start is None else qpos_start[begin:end],
    )
    for _ in itertools.islice(fits, first - begin):  # the warm-up
        pass
    for start in range(first, end, BLOCK_FRAMES):
        stop = min(start + BLOCK_FRAMES, end)
        block = list(itertools.islice(fits, stop - start))
        targets = markers_m[start:stop, columns]
        into.put(start - first, block, targets, visible[start:stop], independent)
        if report is not None:
            report(stop - start)


def _frames(
    markers_m: np.ndarray, columns: np.ndarray, visible: np.ndarray, begin: int, end: int
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(k, 3) targets [m] and (k,) visibility of frames begin…end − 1."""
    for frame in range(begin, end):
        yield markers_m[frame, columns], visible[frame]
