"""A trial's design objectives as a function of the ideal support torque, evaluated fast.

`compare` in the ideal mode (`exosim.comparison.pipeline`) runs, for every T(θ), the
whole chain: MuJoCo's pass over the frames, the inverse dynamics, the problems'
assembly (moment arms, Hill forces, path pulls, the reaction's affine form), Free's
static optimisation and Exo's. Only Exo's optimisation depends on T: T enters one
number per frame and arm, the target of the shoulder elevation's equation. So
`ProfileEvaluator` does the rest once per trial (the Free condition, and Exo's
problems without the support) and an evaluation of T subtracts T from those targets
and solves Exo's problems alone.

Each frame's Exo problem starts from the Free condition's optimum at that frame
(`solve_frames_from`), not from its neighbour's, so its solution depends on nothing
but its own problem and T: the frames can be split into pieces over processes and
the result is the same on any number of them. It equals `compare`'s to the solver's
tolerance (the equations to 1e-6 N·m), not bit for bit: `compare` starts each frame
from its segment's previous one (`exosim.dynamics.segment_steps`).

With the gradient asked for, each optimum also gives its activations' derivatives in
T (`exosim.comparison.profile_gradient`), and from them each objective's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from exosim.comparison.objectives import Objective, design_objectives
from exosim.comparison.pipeline import (
    DEVICE_RANGE_DEG,
    ComparisonResult,
    TrialSettings,
    selected_frames,
    trial_window,
)
from exosim.comparison.profile_gradient import (
    ObjectiveFrames,
    activation_sensitivity,
    objective_gradient,
)
from exosim.dynamics.analysis import ARM_JOINTS, ConditionResult, FrameBuilder, condition_result
from exosim.dynamics.frame_batch import CHUNK_FRAMES, arm_batch, evaluate_frames
from exosim.dynamics.inverse import dynamics_model
from exosim.dynamics.recruitment import Criterion, RecruitmentSettings
from exosim.dynamics.recruitment_batch import FrameRun, solve_frames_from
from exosim.dynamics.segment_steps import SegmentSteps, SteppedSolver
from exosim.errors import SettingError
from exosim.mocap.kinematics import TrialKinematics
from exosim.model import HumanModel
from exosim.processes import forked_map

__all__ = ["PIECE_FRAMES", "ProfileEvaluator", "TrialEvaluation"]

PIECE_FRAMES = 500
"""Frames solved in one batch, and one process's share (chosen; fixed, so that the
pieces do not depend on the number of processes). An evaluation with its gradient on
the bundled trial took 0.22 s in pieces of 500, 0.24 s in pieces of 250 to 2000, and
0.29 s in `CHUNK_FRAMES`' 64 (`benchmarks/bench_design.py`, best of 3, machine quiet)."""
_ELEVATION = 1  # the shoulder elevation's row in an arm's equations (ARM_JOINTS)


@dataclass(frozen=True)
class TrialEvaluation:
    """One trial's design objectives at one T(θ).

    Attributes:
        values: every objective of `OBJECTIVES` [their units].
        objective: the combined objective asked for.
        gradient_Nm: (n, 2) d objective / d T at each frame and arm [per N·m] (None
            when not asked for; zeros on arms the trial does not move).
        comparison: Free against Exo at this T.
    """

    values: dict[str, float]
    objective: float
    gradient_Nm: np.ndarray | None
    comparison: ComparisonResult


@dataclass(frozen=True)
class _Piece:
    """Exo's problems of a piece of frames, both arms stacked (arm 0's frames first),
    before the support, with each problem's start (Free's optimum)."""

    frames: np.ndarray
    run: FrameRun
    gh_base_N: np.ndarray  # (2c, 3)
    gh_per_activation_N: np.ndarray  # (2c, 3, m)
    warm_dual: np.ndarray  # (2c, k)
    warm_active: np.ndarray  # (2c, n_c)


class ProfileEvaluator:
    """A trial's Free condition and Exo's problems, ready for any ideal support T(θ).

    Args:
        human, kinematics, name, sides: the trial, as `compare` takes it.
        settings: the comparison's settings (the recruitment, the window); the support
            mode and the setting are not read.
        progress: called with the frames done while the problems are assembled.

    Raises:
        SettingError: the min/max criterion (a linear programme: no smooth optimum).
        TrialError: the window holds no frame.
    """

    def __init__(
        self,
        human: HumanModel,
        kinematics: TrialKinematics,
        name: str,
        settings: TrialSettings,
        *,
        sides: tuple[str, ...] = ("r", "l"),
        progress: Callable[[int], None] | None = None,
    ) -> None:
        if settings.criterion is Criterion.MINMAX:
            raise SettingError(
                "A support profile is designed with the poly3 or poly2 criterion; min/max "
                "has no smooth optimum to follow."
            )
        self.name, self.settings, self.sides, self.kinematics = name, settings, sides, kinematics
        self.recruitment = RecruitmentSettings(
            criterion=settings.criterion,
            stability=settings.stability,
            passive_forces=settings.passive_forces,
        )
        self.model = dynamics_model(human)
        self.builder = FrameBuilder(human, self.model, passive_forces=settings.passive_forces)
        self.arms = self.builder.arms
        self.window = trial_window(kinematics.times_s, settings.window_s)
        self.pieces, self.free = self._assemble(progress)
        both = ComparisonResult(
            name, settings, kinematics, self.free, self.free, self.window, sides
        )
        self.selected = selected_frames(both)
        low, high = DEVICE_RANGE_DEG
        self.angles_deg = np.clip(self.free.shoulder_elevation_deg, low, high)  # (n, 2)
        self.objective_frames = ObjectiveFrames.of(both, self.selected, self.arms)

    @property
    def frames(self) -> int:
        """The trial's frame count."""
        return self.kinematics.times_s.size

    def _assemble(self, progress) -> tuple[list[_Piece], ConditionResult]:
        """One pass over the frames: every frame's problems, and Free solved as `compare`
        solves it (`SteppedSolver` over `CHUNK_FRAMES` segments)."""
        q = self.kinematics
        n, nu, arms = self.frames, self.model.nu, self.arms
        parts: list[list] = [[] for _ in arms]
        solutions: list[list] = [[] for _ in arms]
        segments = SegmentSteps.of(n, CHUNK_FRAMES)
        solver = SteppedSolver(segments, len(arms), len(ARM_JOINTS), arms[0].facets.shape[0])
        order = []
        for step in range(segments.length):
            live, frames = segments.step(step)
            batch = evaluate_frames(self.builder, q.qpos, q.qvel, q.qacc, frames, ((),))
            problems = [arm_batch(batch, arm, i, batch.inverse_N, 0) for i, arm in enumerate(arms)]
            solved = solver.solve(live, problems, self.recruitment)
            for i in range(len(arms)):
                parts[i].append(problems[i])
                solutions[i].append(solved[i])
            order.append(frames)
            if progress is not None:
                progress(frames.size)
        in_time = np.argsort(np.concatenate(order))  # the steps' frames, in time order

        def joined(items, field):
            return np.concatenate([getattr(item, field) for item in items])[in_time]

        activations = np.zeros((n, nu))
        columns = {}
        for i, arm in enumerate(arms):
            activations[:, arm.muscles] = joined(solutions[i], "activations")
            for field in ("gain", "target", "facets", "limits", "gh_base_N", "gh_per_activation_N"):
                columns[i, field] = joined(parts[i], field)
            for field in ("dual", "active"):
                columns[i, field] = joined(solutions[i], field)
        per_arm = [
            {
                name: joined(solutions[i], name)
                for name in ("reserves_Nm", "status", "residual_Nm", "relaxation_N")
            }
            for i in range(len(arms))
        ]
        gh = np.stack(
            [
                columns[i, "gh_base_N"]
                + np.einsum(
                    "fcm,fm->fc", columns[i, "gh_per_activation_N"], activations[:, arm.muscles]
                )
                for i, arm in enumerate(arms)
            ],
            axis=1,
        )
        free = condition_result(
            self.model,
            arms,
            q.qpos,
            q.times_s,
            activations,
            *(
                np.stack([arm[name] for arm in per_arm], axis=1)
                for name in ("reserves_Nm", "status", "residual_Nm")
            ),
            gh,
            np.zeros((n, 2)),
            np.stack([arm["relaxation_N"] for arm in per_arm], axis=1),
        )
        pieces = []
        for start in range(0, n, PIECE_FRAMES):
            rows = slice(start, min(n, start + PIECE_FRAMES))

            def stacked(field, rows=rows):
                return np.concatenate([columns[i, field][rows] for i in range(len(arms))])

            pieces.append(
                _Piece(
                    frames=np.arange(n)[rows],
                    run=FrameRun(*(stacked(f) for f in ("gain", "target", "facets", "limits"))),
                    gh_base_N=stacked("gh_base_N"),
                    gh_per_activation_N=stacked("gh_per_activation_N"),
                    warm_dual=stacked("dual"),
                    warm_active=stacked("active"),
                )
            )
        return pieces, free

    def evaluate(
        self,
        torque_Nm: np.ndarray,
        objective: Objective,
        *,
        gradient: bool = False,
        workers: int = 1,
    ) -> TrialEvaluation:
        """The objectives with T about each shoulder's elevation.

        Args:
            torque_Nm: (n, 2) the support at each frame and arm [N·m], T at
                `angles_deg` (the elevations held inside 20°–200°).
            objective: the combination to return (`parse_objective`'s).
            gradient: also d objective / d T at each frame and arm.
            workers: processes the pieces of frames are solved on.
        """
        torque = np.asarray(torque_Nm, dtype=float)
        if workers > 1 and len(self.pieces) > 1:
            solved = list(
                forked_map(
                    lambda index, report: self._solve(index, torque, gradient),
                    range(len(self.pieces)),
                    workers=workers,
                    total=0,
                )
            )
        else:
            solved = [self._solve(index, torque, gradient) for index in range(len(self.pieces))]
        part = {key: np.concatenate([s[key] for s in solved]) for key in solved[0]}
        n, arms = self.frames, self.arms
        activations = np.zeros((n, self.model.nu))
        for i, arm in enumerate(arms):
            activations[:, arm.muscles] = part["activations"][:, i]
        exo = condition_result(
            self.model,
            arms,
            self.kinematics.qpos,
            self.kinematics.times_s,
            activations,
            part["reserves_Nm"],
            part["status"],
            part["residual_Nm"],
            part["gh_N"],
            torque,
            part["relaxation_N"],
        )
        comparison = ComparisonResult(
            self.name,
            self.settings,
            self.kinematics,
            self.free,
            exo,
            self.window,
            self.sides,
        )
        values = design_objectives(comparison, self.selected)
        total = float(sum(weight * values[name] for name, weight in objective.items()))
        derivative = None
        if gradient:
            activations = np.stack([exo.activations[:, arm.muscles] for arm in arms], axis=1)
            derivative = objective_gradient(
                self.objective_frames,
                objective,
                activations=activations,
                gh_N=exo.gh_N,
                effort=exo.shoulder_effort,
                activation_rate=part["activation_per_Nm"],
                gh_rate=part["gh_per_Nm"],
            )
        return TrialEvaluation(values, total, derivative, comparison)

    def _solve(self, index: int, torque: np.ndarray, gradient: bool) -> dict[str, np.ndarray]:
        """Piece `index`'s Exo optimum under `torque`, (c, 2, ...) arrays; with
        `gradient`, ``activation_per_Nm`` (c, 2, m) da/dT."""
        piece = self.pieces[index]
        c, arms = piece.frames.size, len(self.arms)
        target = piece.run.target.copy()
        target[:, _ELEVATION] -= torque[piece.frames].T.reshape(-1)  # arm 0's frames first
        run = dataclasses.replace(piece.run, target=target)
        solution = solve_frames_from(
            run, self.recruitment, warm_dual=piece.warm_dual, warm_active=piece.warm_active
        )
        a = solution.activations
        gh = piece.gh_base_N + np.einsum("pcm,pm->pc", piece.gh_per_activation_N, a)

        def per_arm(values: np.ndarray) -> np.ndarray:
            return values.reshape(arms, c, *values.shape[1:]).swapaxes(0, 1)

        out = {
            "activations": per_arm(a),
            "reserves_Nm": per_arm(solution.reserves_Nm),
            "status": per_arm(solution.status),
            "residual_Nm": per_arm(solution.residual_Nm),
            "relaxation_N": per_arm(solution.relaxation_N),
            "gh_N": per_arm(gh),
        }
        if gradient:
            slope = activation_sensitivity(
                run, solution.active, a, self.recruitment, row=_ELEVATION
            )
            out["activation_per_Nm"] = per_arm(slope)
            out["gh_per_Nm"] = per_arm(np.einsum("pcm,pm->pc", piece.gh_per_activation_N, slope))
        return out
