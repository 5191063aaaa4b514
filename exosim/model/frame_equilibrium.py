"""The worn device's static equilibrium per frame (the human's pose prescribed).

The device's coordinates (belt, frame hinges, shoulder hinges, swing hinges, telescopic
slides, cuff balls) are solved by static equilibrium with the cuff welds and the cables as
rigid closures (exosim.model.statics), and with the inclined shoulder axis its carriers'
equalities too (exosim.model.device), each frame warm-started from the last. Reported per
frame: the device's angles, the equilibrium residual and closure violation, a convergence
flag, and the device's wrench on the human at each cuff and at the belt (force and moment,
world frame).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.errors import SettingError
from exosim.exo.skelex import SkelexChain
from exosim.model.compose import ComposedModel
from exosim.model.myoarm import SIDES
from exosim.model.statics import StaticsSolution, StaticsStatus, solve_statics
from exosim.model.worn_statics import HumanPlacement, StackedRows, WornStatics

__all__ = [
    "FrameEquilibrium",
    "FrameStatus",
    "Solutions",
    "Start",
    "Trajectory",
    "checked_poses",
    "closed_start",
    "extrapolated",
    "recent_after",
    "solve_frames",
    "solve_pose",
    "warm_starts",
]

_PREDICTED_MAX_STEP = 0.02  # chosen [rad or m]: a 100 Hz trial's frames move less
_PREDICTED_FROM = 6  # chosen: converged frames a start is extrapolated from (a quintic)


class FrameStatus(enum.Enum):
    """What became of a frame's equilibrium."""

    CONVERGED = "converged"
    NOT_CONVERGED = "not converged"
    CUFF_UNREACHABLE = "cuff cannot reach the arm"


@dataclasses.dataclass(frozen=True)
class FrameEquilibrium:
    """The device's static equilibrium at one human pose. Sides are (right, left).

    Wrenches are the device's on the human, world frame: force [N] then moment [N·m]
    about the point given beside them.

    Attributes:
        flag: converged, not converged, or converged with the cuff out of reach.
        message: why the frame is flagged; empty when it is not.
        status: the static solve's status (iterations, residual, violation).
        device_qpos: (nq − human_nq,) the device's coordinates.
        shoulder_angle_deg: (2,) shoulder element angle θ in the device's frame [deg].
        in_device_range: (2,) θ within the device's range (20°–200°, params.toml).
        swing_deg: (2,) the arm link's swing out of the device's plane [deg].
        link_extension_m: (2,) the arm link's telescopic extension beyond B_a [m].
        hinge_angles_rad: (2, N) frame hinge angles [rad].
        belt_displacement: (6,) the belt's joints (x, y, z [m], yaw, roll, pitch [rad]).
        cable_force_N: (2,) cable tension [N]; 0 when slack or in profile mode.
        cable_slack: (2,) the cable is slack (mechanism mode).
        cuff_point_m: (2, 3) the cuff, world [m].
        cuff_wrench: (2, 6) the device's wrench on each humerus about its cuff point.
        belt_point_m: (3,) the belt's origin, world [m].
        belt_wrench: (6,) the device's wrench on the sacrum about the belt's origin.
        glenoid_m: (2, 3) the glenohumeral centres, world [m].
        shoulder_centre_m: (2, 3) the device's shoulder centres O_r, world [m].
        shoulder_moment_Nm: (2, 3) the cuff wrench's moment about the glenohumeral
            centre, world [N·m].
        elevation_moment_Nm: (2,) its component along the shoulder_elv joint axis: the
            support about the shoulder elevation axis [N·m], positive raising the arm.
        device_torque_Nm: (2,) the cuff force's moment about the shoulder element's
            hinge axis (through O_r, along n) [N·m]: the support torque
            as the device makes it, T(θ) itself in profile mode (the element's balance).
        elastic_energy_J: energy in the frame hinges and belt springs [J].
        multipliers: (m,) the closures' multipliers (warm start).
        active: (m,) the closures' active set.
        seconds: wall time of the frame's solve [s].
    """

    flag: FrameStatus
    message: str
    status: StaticsStatus
    device_qpos: np.ndarray
    shoulder_angle_deg: np.ndarray
    in_device_range: np.ndarray
    swing_deg: np.ndarray
    link_extension_m: np.ndarray
    hinge_angles_rad: np.ndarray
    belt_displacement: np.ndarray
    cable_force_N: np.ndarray
    cable_slack: np.ndarray
    cuff_point_m: np.ndarray
    cuff_wrench: np.ndarray
    belt_point_m: np.ndarray
    belt_wrench: np.ndarray
    glenoid_m: np.ndarray
    shoulder_centre_m: np.ndarray
    shoulder_moment_Nm: np.ndarray
    elevation_moment_Nm: np.ndarray
    device_torque_Nm: np.ndarray
    elastic_energy_J: float
    multipliers: np.ndarray
    active: np.ndarray
    seconds: float

    @property
    def converged(self) -> bool:
        """The static solve converged (the cuff may still be flagged out of reach)."""
        return self.status.converged


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """Equilibria along a sequence of human poses.

    Attributes:
        frames: (n_frames,) one equilibrium per pose.
    """

    frames: tuple[FrameEquilibrium, ...]

    def column(self, name: str) -> np.ndarray:
        """One FrameEquilibrium field over the frames, (n_frames, ...)."""
        return np.array([getattr(frame, name) for frame in self.frames])

    @property
    def converged(self) -> np.ndarray:
        """(n_frames,) each frame's solve converged."""
        return np.array([frame.converged for frame in self.frames])

    @property
    def flagged(self) -> np.ndarray:
        """(n_frames,) frames not cleanly converged (not converged or cuff out of reach)."""
        return np.array([frame.flag is not FrameStatus.CONVERGED for frame in self.frames])

    @property
    def cuff_wrench(self) -> np.ndarray:
        """(n_frames, 2, 6) the device's wrench on the humeri about the cuff points."""
        return self.column("cuff_wrench")

    @property
    def belt_wrench(self) -> np.ndarray:
        """(n_frames, 6) the device's wrench on the sacrum about the belt's origin."""
        return self.column("belt_wrench")


class Start(NamedTuple):
    """Where a frame's solve starts: the device's coordinates (nq,), the multipliers (m,)
    and the active set (m,)."""

    device_qpos: np.ndarray
    multipliers: np.ndarray
    active: np.ndarray


def closed_start(composed: ComposedModel, problem: WornStatics, data) -> Start:
    """A closed configuration to start from, the device's coordinates (device nq,): each
    frame bent as the analytic device bends it at the shoulder angle the arm gives, the
    arm link pointed at the cuff's place. data: an MjData of the device alone to work in
    (not the problem's, which keeps its last evaluation); the human's stand-ins are put
    where the problem's are."""
    model, params = composed.device_model, composed.params
    analytic = SkelexChain(params)
    lo, hi = params.angle_range_rad
    offset = params.shoulder_centre_in_top_frame_m
    n = params.n_elements
    q = model.qpos0.copy()
    data.mocap_pos[:], data.mocap_quat[:] = problem.data.mocap_pos, problem.data.mocap_quat
    multipliers = np.zeros(problem.one_sided.size)
    active = np.ones(problem.one_sided.size, dtype=bool)
    for _ in range(2):  # bending the frame moves the swing centre: close twice
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for k, side in enumerate(problem.sides):
            R_D = data.xmat[side.base].reshape(3, 3)
            point, _ = side.target(data)
            v = side.in_element(R_D.T @ (point - data.xpos[side.swing_body]))
            reach = float(np.linalg.norm(v))
            theta = math.atan2(v[0], -v[1])
            swing = math.asin(max(-1.0, min(1.0, -v[2] / reach)))
            if problem.mechanism:
                state = analytic.solve(composed.setting, min(max(theta, lo), hi))
                chain_eq = composed.chain.equilibrium(
                    state.unknowns[n : n + 2], load_offset_m=offset
                )
                angles = chain_eq.angles_rad
                support, cable = state.support_force_N, state.cable_force_N
                active[12 + k] = not state.cable_slack
                multipliers[12 + k] = cable
            else:
                angles = composed.chain.rest_angles_rad
                support = float(problem.gauss5.torque_Nm(math.degrees(theta))) / reach
            q[side.hinge_q] = angles
            frame_turn = float(np.sum(angles - composed.chain.rest_angles_rad))
            if side.axis_q is None:
                q[side.shoulder_q] = theta - frame_turn
            else:  # the carrier turns the frame's turn back
                q[side.axis_q], q[side.shoulder_q] = -frame_turn, theta
            q[side.swing_q] = swing
            q[side.slide_q] = reach - composed.setting.ba_m
            normal = R_D @ side.from_element(np.array([math.cos(theta), math.sin(theta), 0.0]))
            multipliers[6 * k : 6 * k + 3] = -support / max(math.cos(swing), 0.2) * normal
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    for side in problem.sides:
        _, R_target = side.target(data)
        R_ball = data.xmat[side.arm_link].reshape(3, 3).T @ R_target
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R_ball.reshape(-1))
        q[side.ball_q : side.ball_q + 4] = quat
    return Start(q, multipliers, active)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b row by row of two (2, 3) arrays, in floats (np.cross costs tens of µs on so
    few)."""
    rows = [
        (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)
        for (a0, a1, a2), (b0, b1, b2) in zip(a.tolist(), b.tolist(), strict=True)
    ]
    return np.array(rows)


@functools.cache
def _differences(count: int) -> np.ndarray:
    """The weights (oldest first) that extrapolate the polynomial through `count` equally
    spaced values one spacing on, (−1)^(count−1−i)·C(count, i): [−1, 2] the line's
    through two, [1, −3, 3] the quadratic's through three."""
    return np.array([(-1.0) ** (count - 1 - i) * math.comb(count, i) for i in range(count)])


def extrapolated(model: mujoco.MjModel, recents: list[list[Start]]) -> list[Start | None]:
    """Each sequence's start one frame on from its last two to `_PREDICTED_FROM`
    converged frames (a `recents` entry, oldest first): the device's coordinates moved on
    from the last along the polynomial through them (in the dofs' tangent space, so that
    the cuff balls stay unit quaternions: the frames' steps extrapolated one order
    lower), the multipliers likewise where the closure was active in all of them (else
    the last's), the last's active set. None for fewer than two frames, or when the
    predicted step moves a coordinate more than `_PREDICTED_MAX_STEP` (poses further
    apart than a trial's frames: the last equilibrium is the safer start). Sequences of
    the same length are extrapolated together."""
    starts: list[Start | None] = [None] * len(recents)
    lengths = sorted({len(recent) for recent in recents} - {0, 1})
    for length in lengths:
        members = [i for i, recent in enumerate(recents) if len(recent) == length]
        q = np.array([[frame.device_qpos for frame in recents[i]] for i in members])
        lam = np.array([[frame.multipliers for frame in recents[i]] for i in members])
        active = np.array([[frame.active for frame in recents[i]] for i in members])
        between = np.empty((len(members), length - 1, model.nv))
        for k in range(len(members)):
            for j in range(length - 1):
                mujoco.mj_differentiatePos(model, between[k, j], 1.0, q[k, j], q[k, j + 1])
        step = np.einsum("j,kjv->kv", _differences(length - 1), between)
        predicted = np.einsum("j,kjm->km", _differences(length), lam)
        every = active.all(axis=1)
        lam_start = np.where(every, predicted, lam[:, -1])
        near = np.abs(step).max(axis=1) <= _PREDICTED_MAX_STEP
        for k in np.flatnonzero(near).tolist():
            moved = q[k, -1].copy()
            mujoco.mj_integratePos(model, moved, step[k], 1.0)
            starts[members[k]] = Start(moved, lam_start[k], active[k, -1])
    return starts


class Solutions:
    """The frames' solutions and what their reports read at them, filled frame by frame
    in any order (`put`, `put_stacked`), reported at once (`trajectory`).

    Attributes (a leading (n_frames,) each; sides (right, left)):
        device_qpos, multipliers, active: the solutions.
        statuses: the static solves' statuses.
        seconds: the frames' solve times [s].
        angles_rad: (2,) the shoulder elements' angles θ [rad].
        cuff_point_m, shoulder_centre_m, hinge_axis, glenoid_m, elevation_axis: (2, 3),
            world [m] or unit.
        belt_point_m: (3,) world [m].
        belt_jacobian_T: (6, 6) the transpose of the belt's Jacobian on its joints.
        belt_springs: (6,) the belt's joints' spring forces [N or N·m].
    """

    def __init__(self, problem: WornStatics, n_frames: int) -> None:
        nq, m, n = problem.model.nq, problem.one_sided.size, n_frames
        self.problem = problem
        self.device_qpos, self.multipliers = np.empty((n, nq)), np.empty((n, m))
        self.active = np.empty((n, m), dtype=bool)
        self.statuses: list[StaticsStatus | None] = [None] * n
        self.seconds, self.angles_rad = np.empty(n), np.empty((n, 2))
        self.cuff_point_m, self.shoulder_centre_m = np.empty((n, 2, 3)), np.empty((n, 2, 3))
        self.hinge_axis, self.belt_point_m = np.empty((n, 2, 3)), np.empty((n, 3))
        self.glenoid_m, self.elevation_axis = np.empty((n, 2, 3)), np.empty((n, 2, 3))
        self.belt_jacobian_T, self.belt_springs = np.empty((n, 6, 6)), np.empty((n, 6))
        self._jacobian = np.zeros((6, problem.model.nv))

    def put(self, frame: int, solution: StaticsSolution, seconds: float) -> None:
        """Frame `frame`'s solution, the problem placed at its pose (evaluated there)."""
        problem = self.problem
        rows, data = problem.evaluate(solution.qpos), problem.data
        self._solution(frame, solution.qpos, solution.multipliers, solution.active)
        self.statuses[frame], self.seconds[frame] = solution.status, seconds
        self.angles_rad[frame] = problem.angles_rad(data)
        self.cuff_point_m[frame] = data.site_xpos[problem.cuff_sites]
        self.shoulder_centre_m[frame] = data.xpos[problem.shoulder_bodies]
        self.hinge_axis[frame] = problem.hinge_axes(data)
        self.belt_point_m[frame] = data.xpos[problem.belt]
        self.glenoid_m[frame], self.elevation_axis[frame] = (
            problem.glenoid_m,
            problem.elevation_axis,
        )
        self._belt(frame, data, rows.force)

    def put_stacked(
        self,
        frame: int,
        solution: StaticsSolution,
        rows: StackedRows,
        i: int,
        data: mujoco.MjData,
        placed: HumanPlacement,
        seconds: float,
    ) -> None:
        """Frame `frame`'s solution, the i-th configuration of the stacked evaluation
        `rows` (its MjData `data` left there), the human placed as `placed`."""
        self._solution(frame, solution.qpos, solution.multipliers, solution.active)
        self.statuses[frame], self.seconds[frame] = solution.status, seconds
        self.angles_rad[frame] = rows.angles_rad[i]
        self.cuff_point_m[frame] = rows.cuff_point_m[i]
        self.shoulder_centre_m[frame] = rows.shoulder_centre_m[i]
        self.hinge_axis[frame] = rows.hinge_axis[i]
        self.belt_point_m[frame] = rows.belt_point_m[i]
        self.glenoid_m[frame], self.elevation_axis[frame] = placed.glenoid_m, placed.elevation_axis
        self._belt(frame, data, rows.force[i])

    def _solution(self, frame: int, qpos, multipliers, active) -> None:
        self.device_qpos[frame] = qpos
        self.multipliers[frame] = multipliers
        self.active[frame] = active

    def _belt(self, frame: int, data, force: np.ndarray) -> None:
        problem = self.problem
        jacobian = self._jacobian
        mujoco.mj_jacBody(problem.model, data, jacobian[:3], jacobian[3:], problem.belt)
        self.belt_jacobian_T[frame] = jacobian[:, problem.belt_columns].T
        self.belt_springs[frame] = force[problem.belt_columns]  # the belt's joints: springs

    def trajectory(self, composed: ComposedModel) -> Trajectory:
        """Every frame's report (`FrameEquilibrium`), from the arrays at once."""
        problem, params, sides = self.problem, composed.params, self.problem.sides
        q, lam, active = self.device_qpos, self.multipliers, self.active
        n = q.shape[0]
        lo, hi = params.angle_range_rad
        swing = q[:, [side.swing_q for side in sides]]
        extension = q[:, [side.slide_q for side in sides]]
        no_cable = np.zeros((n, 2), dtype=bool)
        taut = active[:, 12:14] if problem.mechanism else no_cable
        wrench = -lam[:, :12].reshape(n, 2, 6)  # the device's on each humerus: force, moment
        force, torque = wrench[..., :3], wrench[..., 3:]
        point = self.cuff_point_m
        about_gh = np.cross(point - self.glenoid_m, force) + torque
        about_hinge = np.cross(point - self.shoulder_centre_m, force) + torque
        on_belt = _belt_wrenches(self.belt_jacobian_T, self.belt_springs)
        energy = problem.elastic_energy_J(q)
        theta = self.angles_rad
        columns = {
            "shoulder_angle_deg": np.degrees(theta),
            "in_device_range": (lo - 1e-9 <= theta) & (theta <= hi + 1e-9),
            "swing_deg": np.degrees(swing),
            "link_extension_m": extension,
            "hinge_angles_rad": np.stack([q[:, side.hinge_q] for side in sides], axis=1),
            "belt_displacement": q[:, problem.belt_q],
            "cable_force_N": np.where(taut, lam[:, 12:14] if problem.mechanism else 0.0, 0.0),
            "cable_slack": ~taut if problem.mechanism else no_cable,
            "cuff_wrench": wrench,
            "belt_wrench": -on_belt,
            "shoulder_moment_Nm": about_gh,
            "elevation_moment_Nm": np.sum(about_gh * self.elevation_axis, axis=-1),
            "device_torque_Nm": np.sum(about_hinge * self.hinge_axis, axis=-1),
        }
        frames = []
        for f in range(n):
            status = self.statuses[f]
            flag, message = _flag(composed, status, extension[f].tolist(), swing[f].tolist())
            frames.append(
                FrameEquilibrium(
                    flag=flag,
                    message=message,
                    status=status,
                    device_qpos=q[f],
                    cuff_point_m=point[f],
                    belt_point_m=self.belt_point_m[f],
                    glenoid_m=self.glenoid_m[f],
                    shoulder_centre_m=self.shoulder_centre_m[f],
                    elastic_energy_J=float(energy[f]),
                    multipliers=lam[f],
                    active=active[f],
                    seconds=float(self.seconds[f]),
                    **{name: column[f] for name, column in columns.items()},
                )
            )
        return Trajectory(tuple(frames))


def _belt_wrenches(jacobian_T: np.ndarray, springs: np.ndarray) -> np.ndarray:
    """(k, 6) the wrench W on the belt whose work its springs do, J_beltᵀ W = τ_springs,
    per frame; the least-squares wrench where the belt's joints are at a singular pose."""
    try:
        return np.linalg.solve(jacobian_T, springs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        pairs = zip(jacobian_T, springs, strict=True)
        return np.array([np.linalg.lstsq(J, tau)[0] for J, tau in pairs])


def _flag(
    composed: ComposedModel, status: StaticsStatus, extension: list[float], swing: list[float]
) -> tuple[FrameStatus, str]:
    """A frame's flag and why: not converged, or the cuff out of the arm link's reach."""
    if not status.converged:
        return FrameStatus.NOT_CONVERGED, status.message
    travel, most_swing = composed.options.max_link_travel_m, composed.options.max_swing_deg
    for side, ext, sw in zip(SIDES, extension, swing, strict=True):
        if abs(ext) > travel or abs(math.degrees(sw)) > most_swing:
            return FrameStatus.CUFF_UNREACHABLE, (
                f"the {side} cuff cannot reach the arm: the arm link would extend "
                f"{ext * 1000:+.0f} mm (travel ±{travel * 1000:.0f} mm) and swing "
                f"{math.degrees(sw):+.0f}° (at most ±{most_swing:.0f}°)"
            )
    return FrameStatus.CONVERGED, ""


def checked_poses(composed: ComposedModel, human_qpos: npt.ArrayLike) -> np.ndarray:
    """(n_frames, human_nq) the human poses, couplings applied.

    Raises:
        SettingError: the poses have the wrong shape or are not finite.
    """
    poses = np.asarray(human_qpos, dtype=float)
    if poses.ndim == 1:
        poses = poses[None]
    if poses.ndim != 2 or poses.shape[1] != composed.human_nq:
        raise SettingError(
            f"human poses must have shape (n_frames, {composed.human_nq}), got shape "
            f"{np.shape(human_qpos)}; give the human model's qpos per frame."
        )
    if not np.all(np.isfinite(poses)):
        raise SettingError("a human pose is not finite; fill or drop the frame first.")
    return composed.coupling.apply(poses)


def warm_starts(composed: ComposedModel, recent: list, predict: bool) -> list[Start]:
    """The starts a frame tries after the `recent` converged frames (oldest first, at
    most `_PREDICTED_FROM`, each with device_qpos, multipliers, active): their
    extrapolation (`extrapolated`, with `predict` and two or more), then the last."""
    predicted = extrapolated(composed.device_model, [recent])[0] if predict else None
    starts = [] if predicted is None else [predicted]
    last = recent[-1]
    return [*starts, Start(last.device_qpos.copy(), last.multipliers, last.active)]


def solve_pose(
    composed: ComposedModel,
    problem: WornStatics,
    guess_data: mujoco.MjData,
    starts: list[Start],
    stiffness: np.ndarray | None,
) -> StaticsSolution:
    """The equilibrium at the pose the problem is placed at, from each start in turn
    (with the neighbouring `stiffness`, secant-updated, when given), then from the
    analytic device's closed configuration (`closed_start`) with Newton's own: the first that
    converges, or the last."""
    for start in starts:
        solution = solve_statics(problem, *start, stiffness=stiffness)
        if solution.status.converged:
            return solution
    return solve_statics(problem, *closed_start(composed, problem, guess_data))


def solve_frames(
    composed: ComposedModel,
    human_qpos: npt.ArrayLike,
    *,
    warm_start: bool = True,
    reuse_stiffness: bool = True,
    predict: bool = True,
    progress: Callable[[int], None] | None = None,
) -> Trajectory:
    """The device's static equilibrium at each human pose, in order, one frame at a time
    (the reference of `exosim.model.equilibrium_steps`).

    Every human coordinate is prescribed (couplings applied); the device's are solved.
    Each frame starts from the previous frames' equilibria (warm_start) or, for the
    first frame and after a failure, from a closed configuration built from the
    analytic device; a frame that does not converge is retried from that and, if it
    still fails, kept with flag NOT_CONVERGED. Nothing is raised for a frame.

    Args:
        composed: the human wearing the device.
        human_qpos: (human_nq,) or (n_frames, human_nq) human poses.
        warm_start: start each frame from the last.
        reuse_stiffness: a warm-started frame's Newton steps start from the last
            frame's stiffness, secant-updated (`solve_statics`), instead of finite
            differences at every step: the same tolerances, about a tenth of the
            model evaluations.
        predict: a frame after two to `_PREDICTED_FROM` converged ones starts from
            their equilibria extrapolated (`extrapolated`), then from the last alone
            if that fails.
        progress: called with 1 after each frame, when given.

    Raises:
        SettingError: the poses have the wrong shape or are not finite.
    """
    poses = checked_poses(composed, human_qpos)
    problem = WornStatics(composed)
    guess_data = mujoco.MjData(composed.device_model)
    solutions = Solutions(problem, len(poses))
    recent: list[Start] = []  # the last converged frames, oldest first
    stiffness = None  # the last frame's, to start the next from
    for frame, pose in enumerate(poses):
        started = time.perf_counter()
        problem.place(pose)
        starts = warm_starts(composed, recent, predict) if warm_start and recent else []
        solution = solve_pose(
            composed, problem, guess_data, starts, stiffness if reuse_stiffness else None
        )
        stiffness = solution.stiffness
        recent = recent_after(recent, solution)
        solutions.put(frame, solution, time.perf_counter() - started)
        if progress is not None:
            progress(1)
    return solutions.trajectory(composed)


def recent_after(recent: list[Start], solution: StaticsSolution) -> list[Start]:
    """The last converged frames after one more frame's solution (none after a failure)."""
    if not solution.status.converged:
        return []
    solved = Start(solution.qpos, solution.multipliers, solution.active)
    return [*recent[1 - _PREDICTED_FROM :], solved]
