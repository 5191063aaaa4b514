"""Throughput of the Free-vs-Exo comparison, stage by stage, on the bundled trial.

The bundled overhead-screwing trial (20 s at 100 Hz, 2000 frames) on one core. The floor
F is one `mj_inverse` of the bilateral model at the trial's states, measured in the same
run (the best of its passes so far: at the start, then between the comparisons); every
stage's cost per frame is given in µs and as a multiple of F: inverse kinematics;
inverse dynamics frame by frame (the reference); the batched pass
(`exosim.dynamics.frame_batch`: one MuJoCo pass per frame giving the inverse dynamics,
and both arms' problems and reactions assembled over runs of frames) against the
frame-by-frame assembly it replaces; static optimisation (poly3, with and without the
stability constraint, both arms), frame by frame and batched over runs of frames
(`exosim.dynamics.recruitment_batch`, stacking the problems included); the worn device's
equilibrium (profile and mechanism modes: the trial's segments in step, as a trial
solves it; one frame at a time, the last frame's stiffness reused and the start
extrapolated from the last six frames, on the whole trial; and Newton's method with
finite differences at every step from the last frame, on its first `DEVICE_FRAMES`
frames), with the composed
model's cost: built with nothing cached (the human's spec included), from the disk
cache, from memory; and the whole comparison (IK once, Free and Exo) in the ideal and
the worn (profile) mode, their ratio, and the rate per condition-frame against OpenSim
4.6's StaticOptimization on MoBL-ARMS (4.35 frames/s on this machine), on one core and,
in wall time, on every core (`--workers`: IK chunks and runs of frames; measured before
the worn device's models are loaded, as an ideal-mode command has none). The worn mode
runs twice: as the first trial of a fresh process (the composed model in the disk cache,
no model in memory) and warm. The whole comparisons and the run on every core are each
the best of three, interleaved (this shared machine's speed drifts by a third from
minute to minute). The comparisons leave out the device's geometry for the
review files, as `exosim trial` does (its runs of frames). The composed models go to a
temporary cache folder, so that the first build is cold.

Run: make bench   (or .venv/bin/python benchmarks/bench_trial.py [--cpu]: CPU time of
the process instead of wall time)
"""

from __future__ import annotations

import importlib
import os
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from exosim.app.batch.run import available_cores
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, support_torque
from exosim.comparison.runs import compare_in_runs
from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.frame_batch import CHUNK_FRAMES, arm_batch, evaluate_frames
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import RecruitmentSettings, solve_frame
from exosim.dynamics.recruitment_batch import FrameRun, solve_frames_from
from exosim.dynamics.segment_steps import SegmentSteps, SteppedSolver
from exosim.exo.profile import setting_gauss5
from exosim.exo.skelex import DeviceSetting
from exosim.mocap.ik import IKSettings
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import MotionProcessing, kinematics_from_markers
from exosim.model import composed_cache, load_human
from exosim.model.compose import ComposeOptions
from exosim.model.composed_cache import load_composed
from exosim.model.device import DeviceOptions, fitted_frame
from exosim.model.device import SupportMode as DeviceMode
from exosim.model.equilibrium_steps import solve_frames_in_step
from exosim.model.frame_equilibrium import solve_frames
from exosim.model.gauss5_cache import cached_setting_gauss5

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"
OPENSIM_FRAMES_PER_S = 4.35  # StaticOptimization on MoBL-ARMS, this machine (README)
DEVICE_FRAMES = 400
REPEATS = 3  # the whole comparisons and the run on every core: the best of so many


clock = time.perf_counter  # wall time; --cpu: the process's CPU time


def timed(function, *args, **kwargs):
    start = clock()
    result = function(*args, **kwargs)
    return result, clock() - start


def floor_us(model: mujoco.MjModel, qpos, qvel, qacc, repeats: int = 3) -> float:
    """F: one mj_inverse at the trial's states, best of `repeats` passes [µs]."""
    data = mujoco.MjData(model)
    best = np.inf
    for _ in range(repeats):
        start = clock()
        for i in range(qpos.shape[0]):
            data.qpos[:], data.qvel[:], data.qacc[:] = qpos[i], qvel[i], qacc[i]
            mujoco.mj_inverse(model, data)
        best = min(best, clock() - start)
    return best / qpos.shape[0] * 1e6


def forget_composed() -> None:
    """Drop what a fresh process would not hold: composed models, fitted chains and T(θ)."""
    composed_cache._memory.clear()
    fitted_frame.cache_clear()
    setting_gauss5.cache_clear()
    cached_setting_gauss5.cache_clear()


FIRST_USE_IMPORTS = ("scipy.interpolate", "scipy.optimize")
"""What exosim imports where first used: imported before the stages, so that no stage's
time holds an import (start-up is bench_startup.py's)."""


def main() -> None:
    for library in FIRST_USE_IMPORTS:
        importlib.import_module(library)
    human = load_human()
    with tempfile.TemporaryDirectory(prefix="bench_trial_") as folder:
        measure(human, folder)


def measure(human, cache_folder: str) -> None:
    trial = read_trial(TRIAL)
    n = trial.n_frames
    kinematics, ik_s = timed(kinematics_from_markers, human, trial)
    os.environ["EXOSIM_CACHE_DIR"] = cache_folder  # from here on, for the composed models
    model = dynamics_model(human)
    motion = (kinematics.qpos, kinematics.qvel, kinematics.qacc)
    floor = [floor_us(model, *motion)]  # the best F so far

    def row(label: str, seconds: float, frames: int = n) -> None:
        us = seconds / frames * 1e6
        print(f"{label:46s} {frames / seconds:8.0f} frames/s {us:9.1f} us {us / floor[0]:7.2f} F")

    print(f"trial: {n} frames, 2 arms, {model.nu} muscles, one core")
    print(f"floor F = one mj_inverse:                      {floor[0]:.1f} us")
    row("inverse kinematics", ik_s)
    needed, id_s = timed(inverse_dynamics, human, *motion, model=model)
    row("inverse dynamics, frame by frame (reference)", id_s)
    builder = FrameBuilder(human, model)
    start = clock()
    problems = [
        builder.arm_frames((motion[0][i], motion[1][i], motion[2][i]), needed[i], i)
        for i in range(n)
    ]
    row("problem assembly + reaction, frame by frame", clock() - start)
    start = clock()
    for first in range(0, n, CHUNK_FRAMES):
        frames = np.arange(first, min(n, first + CHUNK_FRAMES))
        batch = evaluate_frames(builder, *motion, frames, ((),))
        for i, arm in enumerate(builder.arms):
            arm_batch(batch, arm, i, batch.inverse_N, 0)
    row("batched: inverse dynamics + assembly + reaction", clock() - start)
    for stability in (True, False):
        settings = RecruitmentSettings(stability=stability)
        warm = [(None, ()), (None, ())]
        start = clock()
        for frame in problems:
            for side, arm in enumerate(frame):
                solution = solve_frame(
                    arm.problem, settings, warm_dual=warm[side][0], warm_active=warm[side][1]
                )
                warm[side] = (solution.dual, solution.active)
        label = "with" if stability else "without"
        row(f"static optimisation, both arms, {label} stability", clock() - start)
        for label, layout in (
            (f"runs of {CHUNK_FRAMES} frames", solve_in_runs),
            (f"{CHUNK_FRAMES} segments in step", solve_in_segments),
        ):
            start = clock()
            iterations = layout(problems, settings)
            seconds = clock() - start
            row(f"  batched, {label}", seconds)
            print(
                f"    Newton iterations a problem: mean {iterations.mean():.2f}, "
                f"99th percentile {np.percentile(iterations, 99):.0f}, most {iterations.max()}"
            )
    every_core(human, trial, n)  # before the worn device's models make this process larger
    poses = kinematics.qpos[:DEVICE_FRAMES]
    setting = DeviceSetting.from_mm(TrialSettings().bc_mm, TrialSettings().ba_mm)
    for mode in (DeviceMode.PROFILE, DeviceMode.MECHANISM):
        options = ComposeOptions(human=human.options, device=DeviceOptions(support_mode=mode))
        composed, build_s = timed(load_composed, setting, options)  # nothing cached yet
        forget_composed()
        _, disk_s = timed(load_composed, setting, options)
        _, memory_s = timed(load_composed, setting, options)
        _, step_s = timed(solve_frames_in_step, composed, kinematics.qpos)
        _, secant_s = timed(solve_frames, composed, kinematics.qpos)
        _, newton_s = timed(solve_frames, composed, poses, reuse_stiffness=False, predict=False)
        print(
            f"worn device, {mode.value}: build {build_s:.1f} s, from the disk cache "
            f"{disk_s:.2f} s, from memory {memory_s * 1e3:.1f} ms"
        )
        row(f"  equilibrium, {mode.value}, segments in step", step_s)
        row(f"  equilibrium, {mode.value}, one frame at a time", secant_s)
        row(f"  equilibrium, {mode.value}, Newton (reference)", newton_s, DEVICE_FRAMES)
    runs = [  # "fresh": a new process's first trial; "warm": the model in memory
        ("ideal", SupportMode.IDEAL),
        ("profile, fresh", SupportMode.PROFILE),
        ("profile, warm", SupportMode.PROFILE),
    ]
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    setting_gauss5.cache_clear()  # once per setting, not per frame: shown apart
    setting = DeviceSetting.from_mm(settings.bc_mm, settings.ba_mm)
    _, sweep_s = timed(setting_gauss5, setting, settings.device_parameters())
    cached_setting_gauss5.cache_clear()
    support_torque(settings)  # into the disk cache
    cached_setting_gauss5.cache_clear()
    _, fit_s = timed(support_torque, settings)
    print(f"T(θ) of the setting: sweep and fit {sweep_s:.2f} s, from the disk cache {fit_s:.3f} s")
    whole = {label: np.inf for label, _ in runs}
    for _ in range(REPEATS):  # interleaved, so that a slow spell of the machine hits all
        for label, mode in runs:
            if label == "profile, fresh":
                forget_composed()
            settings = TrialSettings(support_mode=mode)
            _, frames_s = timed(
                compare, human, kinematics, "bench", settings, device_geometry=False
            )
            whole[label] = min(whole[label], frames_s)
        floor[0] = min(floor[0], floor_us(model, *motion, repeats=1))
    print(f"floor F, the best of the first and the repetitions' passes: {floor[0]:.1f} us")
    whole["ideal"] += fit_s  # the ideal mode's T(θ), read from the disk cache
    for label, _ in runs:
        row(f"Free + Exo after IK, {label}", whole[label])
        print(f"whole comparison with IK, {label:13s} {whole[label] + ik_s:8.2f} s")
    for label in ("profile, fresh", "profile, warm"):
        print(f"{label} / ideal, Free + Exo after IK: {whole[label] / whole['ideal']:6.2f}")
    per_condition_s = (ik_s + whole["ideal"]) / (2 * n)  # IK shared by both
    print(
        f"per condition-frame, ideal, IK shared:        {per_condition_s * 1e3:.3f} ms, "
        f"{1.0 / (OPENSIM_FRAMES_PER_S * per_condition_s):.0f}x OpenSim's StaticOptimization"
    )


def solve_in_runs(problems, settings) -> np.ndarray:
    """Both arms' problems in runs of `CHUNK_FRAMES` consecutive frames, every frame of a
    run warm-started from the previous run's last solution (how the trial solved them
    before `SteppedSolver`); the iterations (n, 2)."""
    n, first = len(problems), problems[0][0].problem
    last = np.zeros((2, first.target.size)), np.zeros((2, first.stability[1].size), dtype=bool)
    iterations = np.zeros((n, 2), dtype=int)
    for start in range(0, n, CHUNK_FRAMES):
        frames = np.arange(start, min(n, start + CHUNK_FRAMES))
        run = FrameRun.from_problems(
            [problems[f][side].problem for side in range(2) for f in frames]
        )
        solved = solve_frames_from(
            run,
            settings,
            warm_dual=np.repeat(last[0], frames.size, axis=0),
            warm_active=np.repeat(last[1], frames.size, axis=0),
        )
        ends = [frames.size - 1, 2 * frames.size - 1]
        if np.isfinite(solved.dual[ends]).all():
            last = solved.dual[ends], np.zeros_like(last[1])
            last[1][:, : solved.active.shape[1]] = solved.active[ends]
        iterations[frames] = solved.iterations.reshape(2, -1).T
    return iterations


def solve_in_segments(problems, settings) -> np.ndarray:
    """Both arms' problems as `analyse_conditions` solves them (`SteppedSolver` over
    `CHUNK_FRAMES` segments); the iterations (n, 2)."""
    n, first = len(problems), problems[0][0].problem
    segments = SegmentSteps.of(n, CHUNK_FRAMES)
    solver = SteppedSolver(segments, 2, first.target.size, first.stability[1].size)
    iterations = np.zeros((n, 2), dtype=int)
    for step in range(segments.length):
        live, frames = segments.step(step)
        runs = [
            FrameRun.from_problems([problems[f][side].problem for f in frames]) for side in range(2)
        ]
        for side, solved in enumerate(solver.solve(live, runs, settings)):
            iterations[frames, side] = solved.iterations
    return iterations


def every_core(human, trial, n: int) -> None:
    """IK and the ideal comparison on every core, in wall time (CPU time would miss the
    worker processes), each the best of `REPEATS`: the per-condition-frame rate against
    OpenSim's."""
    cores = available_cores()
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    support_torque(settings)  # the setting's T(θ) into the disk cache, as a command finds it
    processing = MotionProcessing(ik=IKSettings(workers=cores))
    ik_s = compare_s = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        kinematics = kinematics_from_markers(human, trial, processing=processing)
        ik_s = min(ik_s, time.perf_counter() - start)
        start = time.perf_counter()
        compare_in_runs(human, kinematics, "bench", settings, workers=cores)
        compare_s = min(compare_s, time.perf_counter() - start)
    per_condition_s = (ik_s + compare_s) / (2 * n)
    print(
        f"on {cores} processes, wall time: IK {ik_s:.2f} s, Free + Exo ideal {compare_s:.2f} s, "
        f"per condition-frame {per_condition_s * 1e3:.3f} ms, "
        f"{1.0 / (OPENSIM_FRAMES_PER_S * per_condition_s):.0f}x OpenSim's StaticOptimization"
    )
    # what the processes cost each other: one process's share of the runs, alone
    frames = -(-n // cores)
    share = kinematics.frames(0, frames)
    alone_s = np.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        compare(human, share, "bench", settings, device_geometry=False)
        alone_s = min(alone_s, time.perf_counter() - start)
    print(
        f"  one process's share ({frames} frames) alone: {alone_s:.2f} s; "
        f"all {cores} at once take {compare_s / alone_s:.2f} times as long"
    )


if __name__ == "__main__":
    if "--cpu" in sys.argv[1:]:  # robust to other work on a shared machine
        clock = time.process_time
    main()
