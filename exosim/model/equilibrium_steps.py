"""The worn device's equilibria over a trial, its segments solved in step.

A trial's frames are cut into consecutive segments (`segment_bounds`), each a sequence
of its own as `solve_frames` solves a trial: every frame after a segment's first starts
from the segment's previous equilibria (their extrapolation, and the last frame's
stiffness). A step takes the next frame of every segment, and the warm-started frames'
secant Newton steps (`solve_statics` with a neighbouring stiffness) are taken together:
per frame only MuJoCo's calls (the device's kinematics and Jacobians,
`WornStatics.evaluate_many`), the rows, the KKT systems, the line search and Broyden's
updates as array operations over the step.

What does not go as a warm-started frame usually goes is solved as `solve_frames`
solves it (`solve_pose`, from the same starts and stiffness): a frame whose stiffness
would be recomputed (a step longer than `SECANT_MAX_STEP`, or one that leaves more than
`STALE_MERIT_RATIO` of the merit), whose line search fails, whose cables change between
taut and slack, or which does not converge. A segment's first frame starts cold (the
trial's first as `solve_frames` starts it; a later one secant-updated from the segment
before's stiffness). The device may hold more than one equilibrium at a pose (where the
cuff cannot reach the arm), so at each seam the frames before a segment are continued
into it, frame by frame, until they reach the equilibrium it found there (within
`SEAM_TOL`); a segment whose cold start failed is their sequel throughout. After
`PROBE_STEPS` steps, a trial of which the steps handed more than `HANDOVER_LIMIT` of
the warm frames over (fast motion, the cuffs out of reach) goes on frame by frame: the
first segment continues to the trial's end in place of the others. Every frame meets
`solve_statics`' tolerances, so the equilibria are `solve_frames`' to within them
(tested).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.model.compose import ComposedModel
from exosim.model.frame_equilibrium import (
    Solutions,
    Start,
    Trajectory,
    checked_poses,
    closed_start,
    extrapolated,
    recent_after,
    solve_frames,
    solve_pose,
    warm_starts,
)
from exosim.model.statics import (
    CLOSURE_TOL,
    FORCE_TOL,
    LENGTH_WEIGHT,
    MAX_ITERATIONS,
    MAX_STEP,
    SECANT_MAX_STEP,
    STALE_MERIT_RATIO,
    StaticsSolution,
    StaticsStatus,
)
from exosim.model.worn_statics import HumanPlacement, StackedRows, WornStatics

__all__ = [
    "MAX_SEGMENTS",
    "MIN_SEGMENTS",
    "MIN_SEGMENT_FRAMES",
    "segment_bounds",
    "solve_frames_in_step",
]

MAX_SEGMENTS = 16  # chosen: measured, benchmarks/bench_equilibrium.py (README, Speed)
MIN_SEGMENTS = 4  # measured: with fewer, the steps' fixed costs outweigh what they share
MIN_SEGMENT_FRAMES = 100  # chosen: a segment's cold first frame costs about ten frames'
PROBE_STEPS = 8  # chosen: the steps after which a trial they do not suit goes frame by frame
HANDOVER_LIMIT = 0.25  # chosen: the bundled trial's steps hand over 0-1.8 % of the warm
# frames in the first eight, the shared tennis serve's 45-51 % (bench_equilibrium.py)
SEAM_TOL = 1e-6  # chosen [rad or m]: 75 times the largest spread measured between two
# starts' equilibria (1.3e-8, tests/model/test_frame_equilibrium.py)


def segment_bounds(
    n_frames: int,
    min_segment_frames: int = MIN_SEGMENT_FRAMES,
    max_segments: int = MAX_SEGMENTS,
) -> list[tuple[int, int]]:
    """(start, stop) of each segment: consecutive, every frame once, as equal as can be,
    at most `max_segments` and none shorter than `min_segment_frames` (one for a
    shorter trial)."""
    count = max(1, min(max_segments, n_frames // min_segment_frames))
    edges = np.linspace(0, n_frames, count + 1).round().astype(int).tolist()
    return list(itertools.pairwise(edges))


def solve_frames_in_step(
    composed: ComposedModel,
    human_qpos: npt.ArrayLike,
    *,
    min_segment_frames: int = MIN_SEGMENT_FRAMES,
    max_segments: int = MAX_SEGMENTS,
    progress: Callable[[int], None] | None = None,
) -> Trajectory:
    """The device's static equilibrium at each human pose, the trial's segments in step:
    `solve_frames`' equilibria (to its tolerances) and flags, in the poses' order; a
    trial of fewer than `MIN_SEGMENTS` segments frame by frame (`solve_frames`).

    Args:
        composed: the human wearing the device.
        human_qpos: (human_nq,) or (n_frames, human_nq) human poses.
        min_segment_frames, max_segments: the shortest segment and the most segments
            (`segment_bounds`).
        progress: called with counts of frames as they are done (n_frames in all), when
            given.

    Raises:
        SettingError: the poses have the wrong shape or are not finite.
    """
    poses = checked_poses(composed, human_qpos)
    bounds = segment_bounds(len(poses), min_segment_frames, max_segments)
    if len(bounds) < MIN_SEGMENTS:
        return solve_frames(composed, human_qpos, progress=progress)
    steps = _Steps(composed, poses, bounds, progress)
    handed = tried = 0
    for step in range(max(stop - start for start, stop in bounds)):
        step_handed, step_tried = steps.step(step)
        handed, tried = handed + step_handed, tried + step_tried
        if step + 1 == PROBE_STEPS and handed > HANDOVER_LIMIT * tried:
            steps.in_order_from(bounds[0][0] + step + 1)  # the steps would not pay
            return steps.solutions.trajectory(composed)
    steps.seams()
    return steps.solutions.trajectory(composed)


class _Steps:
    """The segments' state between steps: each one's last converged frames and last
    stiffness, an MjData each for its stacked evaluations, and the frames' solutions."""

    def __init__(
        self,
        composed: ComposedModel,
        poses: np.ndarray,
        bounds: list[tuple[int, int]],
        progress: Callable[[int], None] | None,
    ) -> None:
        self.composed, self.bounds, self.progress = composed, bounds, progress
        self.problem = problem = WornStatics(composed)
        self.placed = problem.human.place_all(poses)
        self.datas = [mujoco.MjData(problem.model) for _ in bounds]
        self.guess_data = mujoco.MjData(problem.model)
        self.solutions = Solutions(problem, len(poses))
        self.recent: list[list[Start]] = [[] for _ in bounds]
        self.stiffness: list[np.ndarray | None] = [None] * len(bounds)
        self.deferred: list[int] = []  # segments whose cold first frame failed
        self._counted = np.zeros(len(poses), dtype=bool)  # frames `progress` was told of

    def step(self, step: int) -> tuple[int, int]:
        """The `step`-th frame of every segment (not deferred); returns how many
        warm-started frames the stacked secant steps handed to `alone`, of how many."""
        problem, recent, stiffness = self.problem, self.recent, self.stiffness
        started = time.perf_counter()
        live = [
            s
            for s, (start, stop) in enumerate(self.bounds)
            if start + step < stop and s not in self.deferred
        ]
        if not live:
            return 0, 0
        warm = [s for s in live if recent[s] and stiffness[s] is not None]
        frame = {s: self.bounds[s][0] + step for s in live}
        for s in warm:
            here = _at(self.placed, frame[s])
            self.datas[s].mocap_pos[problem.stand_ins] = here.xpos
            self.datas[s].mocap_quat[problem.stand_ins] = here.xquat
        predicted = extrapolated(problem.model, [recent[s] for s in warm])
        firsts = [
            start if start is not None else recent[s][-1]
            for start, s in zip(predicted, warm, strict=True)
        ]
        solved = _secant_in_step(
            problem, [self.datas[s] for s in warm], firsts, [stiffness[s] for s in warm]
        )
        by_segment = dict(zip(warm, solved, strict=True))
        seconds = (time.perf_counter() - started) / len(live)
        done = []
        for s in live:
            result = by_segment.get(s)
            if result is not None:
                solution, rows, i = result
                here = _at(self.placed, frame[s])
                self.solutions.put_stacked(
                    frame[s], solution, rows, i, self.datas[s], here, seconds
                )
            else:
                alone_since = time.perf_counter()
                solution = self.alone(s, frame[s], cold_secant=step == 0)
                if step == 0 and s > 0 and not solution.status.converged:
                    self.deferred.append(s)  # solved as the segment before goes on (seams)
                    continue
                elapsed = seconds + time.perf_counter() - alone_since
                self.solutions.put(frame[s], solution, elapsed)
            self.record(s, solution)
            done.append(frame[s])
        self._report(done)
        return sum(by_segment[s] is None for s in warm), len(warm)

    def alone(self, s: int, frame: int, cold_secant: bool = False) -> StaticsSolution:
        """Frame `frame` of segment s as `solve_frames` solves it after the segment's
        frames before it (the problem left placed at it). With `cold_secant`, a later
        segment's first frame starts with the segment before's stiffness, secant-updated
        (its first step refreshes it: one finite-difference stiffness in place of one a
        Newton step), from the analytic device's closed configuration, or in mechanism
        mode, where that solves the analytic device's beams (19 ms), from the segment
        before's first equilibrium; the seams check where it led."""
        problem, recent, stiffness = self.problem, self.recent, self.stiffness
        problem.put(_at(self.placed, frame))
        if recent[s]:
            starts, warm = warm_starts(self.composed, recent[s], predict=True), stiffness[s]
        elif cold_secant and s > 0 and stiffness[s - 1] is not None:
            if problem.mechanism and recent[s - 1]:  # its closed start solves the beams
                start = recent[s - 1][-1]
            else:
                start = closed_start(self.composed, problem, self.guess_data)
            starts, warm = [start], stiffness[s - 1]
        else:
            starts, warm = [], None
        return solve_pose(self.composed, problem, self.guess_data, starts, warm)

    def record(self, s: int, solution: StaticsSolution) -> None:
        """Segment s went on by one frame, its solution `solution`."""
        self.stiffness[s] = solution.stiffness
        self.recent[s] = recent_after(self.recent[s], solution)

    def seams(self) -> None:
        """The frames before each segment continued into it until they reach the
        equilibria it found (the device may hold more than one at a pose): from there on
        its frames are their sequel's. A deferred segment is their sequel throughout."""
        for s in range(1, len(self.bounds)):
            first, stop = self.bounds[s]
            own_end = self.recent[s], self.stiffness[s]
            self.recent[s], self.stiffness[s] = self.recent[s - 1], self.stiffness[s - 1]
            for frame in range(first, stop):
                started = time.perf_counter()
                solution = self.alone(s, frame)
                same = s not in self.deferred and _same_equilibrium(
                    self.problem.model, solution, self.solutions, frame
                )
                if same:
                    self.solutions.seconds[frame] += time.perf_counter() - started
                    self.recent[s], self.stiffness[s] = own_end
                    break
                self.solutions.put(frame, solution, time.perf_counter() - started)
                self.record(s, solution)
                self._report([frame])

    def in_order_from(self, first: int) -> None:
        """The first segment goes on, frame by frame, from frame `first` to the trial's
        end, in place of every later segment."""
        for frame in range(first, len(self._counted)):
            started = time.perf_counter()
            solution = self.alone(0, frame)
            self.solutions.put(frame, solution, time.perf_counter() - started)
            self.record(0, solution)
            self._report([frame])

    def _report(self, frames: list[int]) -> None:
        """Tell `progress` of the frames among `frames` it was not told of before."""
        new = [frame for frame in frames if not self._counted[frame]]
        self._counted[new] = True
        if self.progress is not None and new:
            self.progress(len(new))


def _same_equilibrium(
    model: mujoco.MjModel, solution: StaticsSolution, solutions: Solutions, frame: int
) -> bool:
    """The solution is the frame's stored one: both converged, their coordinates within
    `SEAM_TOL` of each other in the dofs' tangent space (or both not converged)."""
    stored = solutions.statuses[frame]
    if not (solution.status.converged and stored.converged):
        return solution.status.converged == stored.converged
    apart = np.zeros(model.nv)
    mujoco.mj_differentiatePos(model, apart, 1.0, solution.qpos, solutions.device_qpos[frame])
    return float(np.abs(apart).max()) <= SEAM_TOL


def _at(placed: HumanPlacement, frame: int) -> HumanPlacement:
    """The human's placement at one frame of the placements of every frame."""
    return HumanPlacement(*(field[frame] for field in placed))


def _take(rows: StackedRows, keep: np.ndarray) -> StackedRows:
    """The stacked rows of the configurations `keep` (indices or mask)."""
    return StackedRows(*(field[keep] for field in rows))


def _residuals(rows: StackedRows, lam: np.ndarray, active: np.ndarray):
    """(k, n) the force residual and (k, m) the active closures' violation."""
    force = rows.force + np.einsum("km,kmn->kn", lam, rows.force_jacobian)
    return force, np.where(active, rows.value, 0.0)


def _merit(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """(k,) the line search's merit, as `solve_statics` weighs it."""
    return np.sum(r1 * r1, axis=1) + LENGTH_WEIGHT * np.sum(r2 * r2, axis=1)


def _kkt(rows: StackedRows, stiffness: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(k, n + m, n + m) the KKT matrices; an inactive closure's row and column hold its
    multiplier at zero."""
    k, m, n = rows.gradient.shape
    kkt = np.zeros((k, n + m, n + m))
    kkt[:, :n, :n] = stiffness
    kkt[:, :n, n:] = (rows.force_jacobian * active[..., None]).swapaxes(1, 2)
    kkt[:, n:, :n] = rows.gradient * active[..., None]
    diagonal = np.arange(n, n + m)
    kkt[:, diagonal, diagonal] = ~active
    return kkt


def _solved_systems(kkt: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k, n + m) the KKT systems' solutions and (k,) which were solved (not singular)."""
    try:
        return np.linalg.solve(kkt, rhs[..., None])[..., 0], np.ones(rhs.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        delta, solved = np.zeros_like(rhs), np.zeros(rhs.shape[0], dtype=bool)
        for i in range(rhs.shape[0]):
            try:
                delta[i], solved[i] = np.linalg.solve(kkt[i], rhs[i]), True
            except np.linalg.LinAlgError:
                pass
        return delta, solved


def _secant_in_step(
    problem: WornStatics,
    datas: list[mujoco.MjData],
    starts: list[Start],
    stiffness: list[np.ndarray],
) -> list[tuple[StaticsSolution, StackedRows, int] | None]:
    """The secant-updated Newton steps of `solve_statics` from each start and stiffness,
    the i-th in datas[i] (its stand-ins placed), all at once. Per start, its solution,
    the stacked rows at it and its index there, or None where the solve does not go as
    a warm start usually goes (the module's docstring), for `solve_pose` to take."""
    k = len(datas)
    results: list[tuple[StaticsSolution, StackedRows, int] | None] = [None] * k
    if k == 0:
        return results
    model, one_sided = problem.model, problem.one_sided
    n = model.nv
    index = np.arange(k)  # each row's start
    q = np.array([start.device_qpos for start in starts])
    active = np.array([start.active for start in starts]) | ~one_sided
    lam = np.where(active, np.array([start.multipliers for start in starts]), 0.0)
    K = np.array(stiffness)
    rows = problem.evaluate_many(datas, q)
    r1, r2 = _residuals(rows, lam, active)
    stale = np.zeros(k, dtype=bool)
    for iteration in range(MAX_ITERATIONS + 1):
        res, viol = np.abs(r1).max(axis=1), np.abs(r2).max(axis=1)
        done = (res < FORCE_TOL) & (viol < CLOSURE_TOL)  # False where not finite
        release = one_sided & active & (lam < 0.0)
        take_up = one_sided & ~active & (rows.value > CLOSURE_TOL)
        switching = (release | take_up).any(axis=1)
        for i in np.flatnonzero(done & ~switching).tolist():
            status = StaticsStatus(True, iteration, float(res[i]), float(viol[i]))
            solution = StaticsSolution(q[i], lam[i], active[i], status, K[i])
            results[index[i]] = (solution, rows, i)
        keep = np.flatnonzero(~done & ~stale & np.isfinite(res) & np.isfinite(viol))
        if keep.size == 0 or iteration == MAX_ITERATIONS:
            break
        index, q, lam, active, K, r1, r2 = (a[keep] for a in (index, q, lam, active, K, r1, r2))
        rows, datas = _take(rows, keep), [datas[i] for i in keep.tolist()]
        delta, solved = _solved_systems(_kkt(rows, K, active), -np.concatenate([r1, r2], axis=1))
        dq, dlam = delta[:, :n], delta[:, n:]
        longest = np.abs(dq).max(axis=1)
        alpha = np.minimum(1.0, MAX_STEP / np.maximum(longest, 1e-300))
        current = _merit(r1, r2)
        pending = np.flatnonzero(solved & (longest <= SECANT_MAX_STEP))
        taken, tried = [], []  # per line-search try: the rows taken, and their evaluation
        for _ in range(2):  # a stale stiffness is refreshed, not searched (solve_statics)
            if pending.size == 0:
                break
            q_try = q[pending].copy()
            for row, i in enumerate(pending.tolist()):
                mujoco.mj_integratePos(model, q_try[row], alpha[i] * dq[i], 1.0)
            rows_try = problem.evaluate_many([datas[i] for i in pending.tolist()], q_try)
            lam_try = lam[pending] + alpha[pending, None] * dlam[pending]
            r1_try, r2_try = _residuals(rows_try, lam_try, active[pending])
            merit = _merit(r1_try, r2_try)
            good = merit < current[pending] * (1 - 1e-4 * alpha[pending])
            taken.append(pending[good])
            tried.append(
                (
                    q_try[good],
                    lam_try[good],
                    _take(rows_try, good),
                    r1_try[good],
                    r2_try[good],
                    merit[good],
                )
            )
            pending = pending[~good]
            alpha[pending] /= 2
        if not taken:
            break
        order = np.concatenate(taken)
        q_new, lam_new, rows_parts, r1_new, r2_new, merit_new = zip(*tried, strict=True)
        rows_new = StackedRows(*(np.concatenate(parts) for parts in zip(*rows_parts, strict=True)))
        q_new, lam_new = np.concatenate(q_new), np.concatenate(lam_new)
        r1_new, r2_new = np.concatenate(r1_new), np.concatenate(r2_new)
        # Broyden: the stiffness maps each step to the change of r1 it made
        step = alpha[order, None] * dq[order]
        before, _ = _residuals(_take(rows, order), lam_new, active[order])
        K = K[order]
        change = r1_new - before - np.einsum("kij,kj->ki", K, step)
        K += np.einsum("ki,kj->kij", change, step / np.sum(step * step, axis=1, keepdims=True))
        stale = np.concatenate(merit_new) > STALE_MERIT_RATIO * current[order]
        index, active, datas = index[order], active[order], [datas[i] for i in order.tolist()]
        q, lam, rows, r1, r2 = q_new, lam_new, rows_new, r1_new, r2_new
    return results
