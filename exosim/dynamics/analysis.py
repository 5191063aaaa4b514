"""One condition of a trial, frame by frame: inverse dynamics, muscles, joint reaction.

For each frame: the generalized forces the motion needs (`inverse.py`), less what
the device supplies; per arm, the activations that supply the rest
(`recruitment.py`), with the glenohumeral reaction kept inside the glenoid
(`reaction.py`); the reaction itself in the glenoid frame. The two arms are
separate problems: no muscle of one arm acts on the other's coordinates. Each
muscle's force at full activation and its passive force are those of a rigid-tendon
Hill muscle (`hill.py`) at the frame's musculotendon length and velocity.

A frame is flagged when its optimisation did not converge (by the dual Newton
method or its interior-point fallback, `recruitment.py`) or a reserve actuator
carries more than `FLAG_RESERVE_NM` (chosen: 1 N·m, about 2 % of the shoulder's
elevation torque holding the arm forward), so that frames the muscles cannot
balance are counted, never hidden.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from exosim.dynamics.frame_batch import (
    CHUNK_FRAMES,
    _at_com,
    arm_batch,
    evaluate_frames,
    retarget,
)
from exosim.dynamics.hill import HillMuscles
from exosim.dynamics.inverse import (
    BodyWrench,
    device_generalized_forces,
    dynamics_model,
    inverse_dynamics,
)
from exosim.dynamics.reaction import (
    REACTION_BODY,
    PathGeometry,
    glenoid_rotation,
    path_pull_directions,
    stability_facets,
    subtree_mask,
)
from exosim.dynamics.recruitment import (
    FrameProblem,
    RecruitmentSettings,
    SolveStatus,
    solve_frame,
)
from exosim.dynamics.segment_steps import SegmentSteps, SteppedSolver
from exosim.errors import ModelError
from exosim.model import HumanModel
from exosim.model.glenoid import glenoid_components
from exosim.model.muscles import load_muscle_table
from exosim.model.myoarm import SIDES, side_name
from exosim.model.reference import CROSSED

__all__ = [
    "ARM_JOINTS",
    "SHOULDER_MUSCLES",
    "ArmFrame",
    "ConditionLoads",
    "ConditionResult",
    "FrameBuilder",
    "IdealTorque",
    "analyse_condition",
    "analyse_condition_frame_by_frame",
    "analyse_conditions",
    "condition_result",
]

ARM_JOINTS = (
    "elv_angle_r",
    "shoulder_elv_r",
    "shoulder_rot_r",
    "elbow_flexion_r",
    "pro_sup_r",
    "deviation_r",
    "flexion_r",
)
FLAG_RESERVE_NM = 1.0
SHOULDER_MUSCLES = frozenset(m for m, crossed in CROSSED.items() if "shoulder_elv" in crossed)
"""The muscles that cross the glenohumeral joint in MoBL-ARMS (`exosim.model.reference`)."""


@dataclass(frozen=True)
class IdealTorque:
    """A support torque about each shoulder's elevation coordinate (the `ideal` mode).

    Attributes:
        torque_Nm: T(θ) [N·m] of the elevation θ [deg], vectorised.
    """

    torque_Nm: Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ConditionResult:
    """Per-frame results of one condition (Free or Exo).

    Attributes:
        times_s: (n,) [s].
        muscles: actuator names, in column order of `activations`.
        activations: (n, n_muscles) in [0, 1]; NaN for an arm whose frame FAILED.
        reserves_Nm: (n, 2, 7) reserve torques per side and arm coordinate (NaN when
            FAILED).
        status: (n, 2) `SolveStatus` values per side.
        residual_Nm: (n, 2) largest equation error per side.
        relaxation_N: (n, 2) how far the stability facets' limits were raised for the
            side's frame to have a solution (RELAXED frames), 0 elsewhere [N].
        gh_N: (n, 2, 3) glenohumeral reaction per side: infero-superior,
            antero-posterior (anterior +), distraction [N] (NaN when FAILED).
        exo_torque_Nm: (n, 2) the device's torque about each shoulder's elevation [N·m].
        shoulder_elevation_deg: (n, 2) [deg].
        flagged: (n,) a side did not converge (or was RELAXED) or leaned on its reserves.
        shoulder_effort: (n, 2) per side, Σ a³ over the muscles that cross the shoulder
            (`SHOULDER_MUSCLES`), poly3's cost restricted to them (NaN when FAILED).
    """

    times_s: np.ndarray
    muscles: tuple[str, ...]
    activations: np.ndarray
    reserves_Nm: np.ndarray
    status: np.ndarray
    residual_Nm: np.ndarray
    gh_N: np.ndarray
    exo_torque_Nm: np.ndarray
    shoulder_elevation_deg: np.ndarray
    flagged: np.ndarray
    relaxation_N: np.ndarray
    shoulder_effort: np.ndarray

    @property
    def gh_magnitude_N(self) -> np.ndarray:
        """(n, 2) [N]."""
        return np.linalg.norm(self.gh_N, axis=2)


class _ArmProblem:
    """The fixed parts of one arm's problem: rows, muscles, reaction body, facets."""

    def __init__(self, human: HumanModel, model: mujoco.MjModel, side: str) -> None:
        self.side = side
        dofs = [model.jnt_dofadr[model.joint(side_name(j, side)).id] for j in ARM_JOINTS]
        independent = list(human.coupling.independent_dofs)
        self.rows = np.array([independent.index(d) for d in dofs])
        self.elevation_row = self.rows[1]
        self.elevation_qpos = model.jnt_qposadr[model.joint(side_name("shoulder_elv_r", side)).id]
        self.muscles = np.array(
            [a for a in range(model.nu) if _side_of(model.actuator(a).name) == side]
        )
        self.root = model.body(side_name(REACTION_BODY, side)).id
        self.inside = subtree_mask(model, self.root)
        self.facets = stability_facets()


def _side_of(name: str) -> str:
    return "l" if name.endswith("_l") else "r"


@dataclass(frozen=True)
class ConditionLoads:
    """What the device does in one condition: nothing (Free), loads on the body (the
    worn modes) or a torque about the shoulder elevation (the ideal mode)."""

    wrenches: tuple[BodyWrench, ...] = ()
    ideal: IdealTorque | None = None


def analyse_condition(
    human: HumanModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    times_s: np.ndarray,
    *,
    settings: RecruitmentSettings,
    wrenches: tuple[BodyWrench, ...] = (),
    ideal: IdealTorque | None = None,
) -> ConditionResult:
    """Inverse dynamics, static optimisation and joint reaction for every frame.

    Args:
        human: the human model.
        qpos, qvel, qacc: (n, nq), (n, nv), (n, nv) the motion.
        times_s: (n,) frame times [s].
        settings: the recruitment settings.
        wrenches: the device's loads on the body (profile and mechanism modes).
        ideal: a torque about the shoulder elevation instead (the ideal mode).
    """
    loads = (ConditionLoads(wrenches=wrenches, ideal=ideal),)
    return analyse_conditions(human, qpos, qvel, qacc, times_s, settings=settings, loads=loads)[0]


def analyse_conditions(
    human: HumanModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    times_s: np.ndarray,
    *,
    settings: RecruitmentSettings,
    loads: tuple[ConditionLoads, ...],
    step_frames: int = CHUNK_FRAMES,
    progress: Callable[[int], None] | None = None,
) -> tuple[ConditionResult, ...]:
    """`analyse_condition` of several conditions of one motion, sharing its kinematics.

    The frames are cut into at most `step_frames` consecutive segments
    (`segment_steps.py`), walked through in step: a step takes the next frame of every
    segment. One MuJoCo pass per frame serves every condition, a step's problems are
    assembled as arrays (`frame_batch.py`), and every condition's and arm's problems of
    the step are optimised in one batch (`recruitment_batch.py`), each warm-started
    from its segment's previous frames of the same condition and arm (`SteppedSolver`;
    a segment's first frame from none). Memory beyond the results is bounded by the step's width.
    `progress`, when given, is called with the number of frames of each step done.

    Raises:
        ModelError: a wrench names a body the model does not have.
    """
    model = dynamics_model(human)
    for load in loads:
        for wrench in load.wrenches:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, wrench.body) < 0:
                raise ModelError(f"The device loads body {wrench.body!r}, which the model lacks.")
    builder = FrameBuilder(human, model, passive_forces=settings.passive_forces)
    arms = builder.arms
    n, k = qpos.shape[0], len(loads)
    exo_torque = np.zeros((k, n, 2))
    for c, load in enumerate(loads):
        if load.ideal is not None:
            for i, arm in enumerate(arms):
                exo_torque[c, :, i] = load.ideal.torque_Nm(np.degrees(qpos[:, arm.elevation_qpos]))
    activations = np.zeros((k, n, model.nu))
    reserves = np.zeros((k, n, 2, len(ARM_JOINTS)))
    status = np.empty((k, n, 2), dtype=object)
    residual = np.zeros((k, n, 2))
    relaxation = np.zeros((k, n, 2))
    gh = np.zeros((k, n, 2, 3))
    rows = [arm.elevation_row for arm in arms]
    segments = SegmentSteps.of(n, step_frames)
    solver = SteppedSolver(segments, k * len(arms), len(ARM_JOINTS), arms[0].facets.shape[0])
    for step in range(segments.length):
        live, frames = segments.step(step)
        batch = evaluate_frames(
            builder, qpos, qvel, qacc, frames, tuple(load.wrenches for load in loads)
        )
        problems, unloaded = [], None  # the first condition without device loads' problems
        for c, load in enumerate(loads):
            needed = batch.inverse_N.copy()
            if load.ideal is not None:
                for i, arm in enumerate(arms):
                    needed[:, arm.elevation_row] -= exo_torque[c, frames, i]
            if load.wrenches:
                needed -= batch.device_N[c]
                exo_torque[c, frames] = batch.device_N[c][:, rows]
                problems.extend(arm_batch(batch, arm, i, needed, c) for i, arm in enumerate(arms))
            elif unloaded is None:
                unloaded = [arm_batch(batch, arm, i, needed, c) for i, arm in enumerate(arms)]
                problems.extend(unloaded)
            else:  # the same reaction without loads (`evaluate_frames`): only the targets differ
                problems.extend(
                    retarget(p, arm, needed) for p, arm in zip(unloaded, arms, strict=True)
                )
        solutions = solver.solve(live, problems, settings)
        for pair, (arm_problems, solution) in enumerate(zip(problems, solutions, strict=True)):
            c, i = divmod(pair, len(arms))
            activations[c, frames[:, None], arms[i].muscles] = solution.activations
            reserves[c, frames, i] = solution.reserves_Nm
            status[c, frames, i] = solution.status
            residual[c, frames, i] = solution.residual_Nm
            relaxation[c, frames, i] = solution.relaxation_N
            gh[c, frames, i] = arm_problems.gh_base_N + np.einsum(
                "fcm,fm->fc", arm_problems.gh_per_activation_N, solution.activations
            )
        if progress is not None:
            progress(frames.size)
    return tuple(
        condition_result(
            model,
            arms,
            qpos,
            times_s,
            activations[c],
            reserves[c],
            status[c],
            residual[c],
            gh[c],
            exo_torque[c],
            relaxation[c],
        )
        for c in range(k)
    )


def condition_result(
    model, arms, qpos, times_s, activations, reserves, status, residual, gh, exo_torque, relaxation
) -> ConditionResult:
    """A condition's `ConditionResult` from its per-frame arrays (`FrameBuilder.arms` as
    `arms`; shapes as the result's attributes): flags and shoulder effort derived."""
    solved = (status == SolveStatus.CONVERGED) | (status == SolveStatus.FALLBACK)
    flagged = ~solved.all(axis=1) | (np.abs(reserves).max(axis=(1, 2)) > FLAG_RESERVE_NM)
    names = tuple(model.actuator(a).name for a in range(model.nu))
    shoulder = [
        [a for a in arm.muscles if names[a].removesuffix("_l") in SHOULDER_MUSCLES] for arm in arms
    ]
    effort = np.stack([(activations[:, m] ** 3).sum(axis=1) for m in shoulder], axis=1)
    return ConditionResult(
        times_s=times_s,
        muscles=names,
        activations=activations,
        reserves_Nm=reserves,
        status=status,
        residual_Nm=residual,
        gh_N=gh,
        exo_torque_Nm=exo_torque,
        shoulder_elevation_deg=np.degrees(qpos[:, [arm.elevation_qpos for arm in arms]]),
        flagged=flagged,
        relaxation_N=relaxation,
        shoulder_effort=effort,
    )


def analyse_condition_frame_by_frame(
    human: HumanModel,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    times_s: np.ndarray,
    *,
    settings: RecruitmentSettings,
    wrenches: tuple[BodyWrench, ...] = (),
    ideal: IdealTorque | None = None,
) -> ConditionResult:
    """`analyse_condition` one frame at a time (`FrameBuilder.arm_frames`), same
    arguments: the reference the batched path is tested against."""
    model = dynamics_model(human)
    needed = inverse_dynamics(human, qpos, qvel, qacc, model=model)
    builder = FrameBuilder(human, model, wrenches, passive_forces=settings.passive_forces)
    arms = builder.arms
    n = qpos.shape[0]
    exo_torque = np.zeros((n, 2))
    if ideal is not None:
        for i, arm in enumerate(arms):
            exo_torque[:, i] = ideal.torque_Nm(np.degrees(qpos[:, arm.elevation_qpos]))
            needed[:, arm.elevation_row] -= exo_torque[:, i]
    if wrenches:
        device = device_generalized_forces(human, qpos, wrenches, model=model)
        needed -= device
        exo_torque = device[:, [arm.elevation_row for arm in arms]]
    activations = np.zeros((n, model.nu))
    reserves = np.zeros((n, 2, len(ARM_JOINTS)))
    status = np.empty((n, 2), dtype=object)
    residual = np.zeros((n, 2))
    relaxation = np.zeros((n, 2))
    gh = np.zeros((n, 2, 3))
    warm = [(None, ()) for _ in arms]
    for frame in range(n):
        state = (qpos[frame], qvel[frame], qacc[frame])
        for i, arm_frame in enumerate(builder.arm_frames(state, needed[frame], frame)):
            arm = arms[i]
            solution = solve_frame(
                arm_frame.problem, settings, warm_dual=warm[i][0], warm_active=warm[i][1]
            )
            if solution.status is not SolveStatus.FAILED:
                warm[i] = (solution.dual, solution.active)
            activations[frame, arm.muscles] = solution.activations
            reserves[frame, i] = solution.reserves_Nm
            status[frame, i] = solution.status
            residual[frame, i] = solution.residual_Nm
            relaxation[frame, i] = solution.relaxation_N
            gh[frame, i] = (
                arm_frame.gh_base_N + arm_frame.gh_per_activation_N @ solution.activations
            )
    return condition_result(
        model,
        arms,
        qpos,
        times_s,
        activations,
        reserves,
        status,
        residual,
        gh,
        exo_torque,
        relaxation,
    )


@dataclass(frozen=True)
class ArmFrame:
    """One arm's static optimisation in one frame, and its reaction as R₀ + K a.

    Attributes:
        problem: the optimisation.
        gh_base_N: (3,) the glenohumeral reaction with the muscles inactive (passive
            forces acting), in glenoid components [N].
        gh_per_activation_N: (3, m) its change per unit activation of each muscle [N].
    """

    problem: FrameProblem
    gh_base_N: np.ndarray
    gh_per_activation_N: np.ndarray


class FrameBuilder:
    """Builds each frame's per-arm problems from MuJoCo's quantities at that frame."""

    def __init__(
        self,
        human: HumanModel,
        model: mujoco.MjModel,
        wrenches: tuple[BodyWrench, ...] = (),
        *,
        passive_forces: bool = False,
    ) -> None:
        self.human, self.model, self.wrenches = human, model, wrenches
        self.passive_forces = passive_forces
        self.arms = [_ArmProblem(human, model, side) for side in SIDES]
        self.data = mujoco.MjData(model)
        self.geometry = PathGeometry(model)
        self.moment = np.zeros((model.nu, model.nv))
        self.bodies = [model.body(w.body).id for w in wrenches]
        table = load_muscle_table(Path(human.options.muscles_path))
        self.hill = HillMuscles.from_model(model, table)

    def arm_frames(
        self, state: tuple[np.ndarray, np.ndarray, np.ndarray], needed: np.ndarray, frame: int
    ) -> list[ArmFrame]:
        """The problems of both arms at `state` (qpos, qvel, qacc), needing `needed`."""
        model, data = self.model, self.data
        data.qpos[:], data.qvel[:], data.qacc[:] = state
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        data.xfrc_applied[:] = 0.0
        for wrench, body in zip(self.wrenches, self.bodies, strict=True):  # about this pose's COM
            data.xfrc_applied[body] += _at_com(data, body, wrench, frame)
        forces = self.hill.forces(data.actuator_length, data.actuator_velocity)
        gain = -forces.active_N  # MuJoCo's sign: a pull is negative
        bias = -forces.passive_N if self.passive_forces else np.zeros_like(gain)
        mujoco.mju_sparse2dense(
            self.moment,
            data.actuator_moment,
            data.moment_rownnz,
            data.moment_rowadr,
            data.moment_colind,
        )
        projected = (self.moment @ self.human.coupling.jacobian(state[0])).T  # (n_ind, nu)
        data.actuator_force[:] = 0.0  # the reaction without muscles; they enter as K a
        mujoco.mj_rnePostConstraint(model, data)
        points = self.geometry.points(data)  # the same paths for both arms' subtrees
        out = []
        for arm in self.arms:
            block = projected[np.ix_(arm.rows, arm.muscles)]
            to_glenoid = _glenoid_map(model, data, arm.side)
            pull = path_pull_directions(self.geometry, data, arm.inside, points=points)
            pull = pull[arm.muscles]  # (m, 3)
            base = to_glenoid @ (data.cfrc_int[arm.root][3:] + pull.T @ bias[arm.muscles])
            per_activation = to_glenoid @ (pull.T * gain[arm.muscles])
            problem = FrameProblem(
                gain=block * gain[arm.muscles],
                target=needed[arm.rows] - block @ bias[arm.muscles],
                stability=(arm.facets @ per_activation, -arm.facets @ base),
            )
            out.append(ArmFrame(problem, base, per_activation))
        return out


def _glenoid_map(model: mujoco.MjModel, data: mujoco.MjData, side: str) -> np.ndarray:
    """(3, 3) from a world force to (infero-superior, antero-posterior, distraction)."""
    # comps = P(Rᵀ f) for the site axes R: applying P to the rows of R gives (P Rᵀ)ᵀ.
    return glenoid_components(glenoid_rotation(model, data, side), side).T
