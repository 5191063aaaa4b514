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
import itertools
import math
import time
from collections.abc import Callable

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.errors import SettingError
from exosim.exo.skelex import SkelexChain
from exosim.model.compose import ComposedModel
from exosim.model.myoarm import SIDES
from exosim.model.statics import StaticsStatus, solve_statics
from exosim.model.worn_statics import WornStatics

__all__ = ["FrameEquilibrium", "FrameStatus", "Trajectory", "solve_frames"]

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


def _guess(composed: ComposedModel, problem: WornStatics, data):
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
    return q, multipliers, active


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


def _extrapolated(composed: ComposedModel, recent: list[FrameEquilibrium]):
    """The start one frame on from the last two to `_PREDICTED_FROM` converged frames
    (`recent`, oldest first): the device's coordinates moved on from the last along the
    polynomial through them (in the dofs' tangent space, so that the cuff balls stay
    unit quaternions: the frames' steps extrapolated one order lower), the multipliers
    likewise where the closure was active in all of them (else the last's), the last's
    active set. None when the predicted step moves a coordinate more than
    `_PREDICTED_MAX_STEP` (poses further apart than a trial's frames: the last
    equilibrium is the safer start)."""
    model = composed.device_model
    step, between = np.zeros(model.nv), np.zeros(model.nv)
    weights = _differences(len(recent) - 1)
    for weight, (before, after) in zip(weights.tolist(), itertools.pairwise(recent), strict=True):
        mujoco.mj_differentiatePos(model, between, 1.0, before.device_qpos, after.device_qpos)
        step += weight * between
    if float(np.abs(step).max()) > _PREDICTED_MAX_STEP:
        return None
    last = recent[-1]
    q = last.device_qpos.copy()
    mujoco.mj_integratePos(model, q, step, 1.0)
    predicted = _differences(len(recent)) @ np.array([frame.multipliers for frame in recent])
    every = np.array([frame.active for frame in recent]).all(axis=0)
    return q, np.where(every, predicted, last.multipliers), last.active


def _frame(
    composed: ComposedModel, problem: WornStatics, solution, seconds: float
) -> FrameEquilibrium:
    model, data, params = composed.device_model, problem.data, composed.params
    from scipy.linalg import lapack  # here: a trial without the worn device imports no SciPy

    q = solution.qpos
    rows = problem.evaluate(q)  # leaves problem.data at the solution
    lam, active = solution.multipliers, solution.active
    lo, hi = params.angle_range_rad
    sides = problem.sides
    theta = problem.angles_rad(data)
    swing = [float(q[side.swing_q]) for side in sides]
    extension = [float(q[side.slide_q]) for side in sides]
    taut = [bool(problem.mechanism and active[12 + k]) for k in range(2)]
    wrench = -lam[:12].reshape(2, 6)  # the device's on each humerus: force, moment
    force, torque = wrench[:, :3], wrench[:, 3:]
    point = data.site_xpos[problem.cuff_sites]
    glenoid = problem.glenoid_m
    centre = data.xpos[problem.shoulder_bodies]
    about_gh = _cross(point - glenoid, force) + torque
    about_hinge = _cross(point - centre, force) + torque
    elevation_axis = problem.elevation_axis
    hinge_axis = problem.hinge_axes(data)
    # the belt's springs act on it as a wrench W from the sacrum: J_beltᵀ W = τ_springs
    belt_jacobian = np.zeros((6, model.nv))
    mujoco.mj_jacBody(model, data, belt_jacobian[:3], belt_jacobian[3:], problem.belt)
    J_belt_T = belt_jacobian[:, problem.belt_columns].T
    springs = rows.force[problem.belt_columns]  # the belt's joints carry springs alone
    _, _, on_belt, info = lapack.dgesv(J_belt_T, springs)
    if info != 0:  # the belt's joints at a singular pose: the least-squares wrench
        on_belt = np.linalg.lstsq(J_belt_T, springs)[0]
    flag, message = FrameStatus.CONVERGED, ""
    travel, most_swing = composed.options.max_link_travel_m, composed.options.max_swing_deg
    if not solution.status.converged:
        flag, message = FrameStatus.NOT_CONVERGED, solution.status.message
    else:
        for side, ext, sw in zip(SIDES, extension, swing, strict=True):
            if abs(ext) > travel or abs(math.degrees(sw)) > most_swing:
                flag = FrameStatus.CUFF_UNREACHABLE
                message = (
                    f"the {side} cuff cannot reach the arm: the arm link would extend "
                    f"{ext * 1000:+.0f} mm (travel ±{travel * 1000:.0f} mm) and swing "
                    f"{math.degrees(sw):+.0f}° (at most ±{most_swing:.0f}°)"
                )
                break
    return FrameEquilibrium(
        flag=flag,
        message=message,
        status=solution.status,
        device_qpos=q.copy(),
        shoulder_angle_deg=np.degrees(theta),
        in_device_range=np.array([lo - 1e-9 <= t <= hi + 1e-9 for t in theta]),
        swing_deg=np.degrees(swing),
        link_extension_m=np.array(extension),
        hinge_angles_rad=np.array([q[side.hinge_q] for side in sides]),
        belt_displacement=q[problem.belt_q],
        cable_force_N=np.where(taut, lam[12:14] if problem.mechanism else 0.0, 0.0),
        cable_slack=np.array([problem.mechanism and not t for t in taut]),
        cuff_point_m=point,
        cuff_wrench=wrench,
        belt_point_m=data.xpos[problem.belt].copy(),
        belt_wrench=-on_belt,
        glenoid_m=glenoid,
        shoulder_centre_m=centre,
        shoulder_moment_Nm=about_gh,
        elevation_moment_Nm=np.sum(about_gh * elevation_axis, axis=1),
        device_torque_Nm=np.sum(about_hinge * hinge_axis, axis=1),
        elastic_energy_J=problem.elastic_energy_J(q),
        multipliers=lam.copy(),
        active=active.copy(),
        seconds=seconds,
    )


def solve_frames(
    composed: ComposedModel,
    human_qpos: npt.ArrayLike,
    *,
    warm_start: bool = True,
    reuse_stiffness: bool = True,
    predict: bool = True,
    progress: Callable[[int], None] | None = None,
) -> Trajectory:
    """The device's static equilibrium at each human pose, in order.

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
            their equilibria extrapolated (`_extrapolated`), then from the last alone
            if that fails.
        progress: called with 1 after each frame, when given.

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
    poses = composed.coupling.apply(poses)
    problem = WornStatics(composed)
    guess_data = mujoco.MjData(composed.device_model)
    frames: list[FrameEquilibrium] = []
    stiffness = None  # the last frame's, to start the next from
    for pose in poses:
        started = time.perf_counter()
        problem.place(pose)
        starts = []
        if warm_start and frames and frames[-1].converged:
            last = frames[-1]
            recent = [last]
            while len(recent) < _PREDICTED_FROM and len(frames) > len(recent):
                if not frames[-1 - len(recent)].converged:
                    break
                recent.insert(0, frames[-1 - len(recent)])
            if predict and len(recent) > 1:
                predicted = _extrapolated(composed, recent)
                starts += [] if predicted is None else [predicted]
            starts.append((last.device_qpos.copy(), last.multipliers, last.active))
        starts.append(None)
        for start in starts:
            q, multipliers, active = (
                start if start is not None else _guess(composed, problem, guess_data)
            )
            warm = stiffness if start is not None and reuse_stiffness else None
            solution = solve_statics(problem, q, multipliers, active, stiffness=warm)
            if solution.status.converged:
                break
        stiffness = solution.stiffness
        frames.append(_frame(composed, problem, solution, time.perf_counter() - started))
        if progress is not None:
            progress(1)
    return Trajectory(tuple(frames))
