"""Throughput of the Free-vs-Exo comparison, stage by stage, on the bundled trial.

The bundled overhead-screwing trial (20 s at 100 Hz, 2000 frames) on one core:
inverse kinematics, inverse dynamics, the per-frame problem assembly (MuJoCo's
position, velocity and actuation stages, the tendon-path pulls on the humerus and
the reaction's affine form), static optimisation (poly3, with and without the
stability constraint), the worn device's per-frame equilibrium, and the whole
comparison (IK once, Free and Exo) with the ideal and the worn (profile) device.

Run: make bench   (or .venv/bin/python benchmarks/bench_trial.py)
"""

from __future__ import annotations

import time
from pathlib import Path

from exosim.dynamics.analysis import FrameBuilder
from exosim.dynamics.inverse import dynamics_model, inverse_dynamics
from exosim.dynamics.recruitment import RecruitmentSettings, solve_frame
from exosim.exo.skelex import DeviceSetting
from exosim.mocap import read_trial
from exosim.mocap.kinematics import kinematics_from_markers
from exosim.model import load_human
from exosim.model.compose import ComposeOptions, build_composed, solve_frames
from exosim.pipeline import SupportMode, TrialSettings, compare

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"


def timed(function, *args, **kwargs):
    start = time.perf_counter()
    result = function(*args, **kwargs)
    return result, time.perf_counter() - start


def main() -> None:
    human = load_human()
    trial = read_trial(TRIAL)
    n = trial.n_frames
    kinematics, ik_s = timed(kinematics_from_markers, human, trial)
    model = dynamics_model(human)
    motion = (kinematics.qpos, kinematics.qvel, kinematics.qacc)
    needed, id_s = timed(inverse_dynamics, human, *motion, model=model)
    builder = FrameBuilder(human, model)
    start = time.perf_counter()
    problems = [
        builder.arm_frames((motion[0][i], motion[1][i], motion[2][i]), needed[i], i)
        for i in range(n)
    ]
    build_s = time.perf_counter() - start
    print(f"trial: {n} frames, 2 arms, {model.nu} muscles")
    print(f"inverse kinematics:            {n / ik_s:8.0f} frames/s")
    print(f"inverse dynamics:              {n / id_s:8.0f} frames/s")
    print(f"problem assembly + reaction:   {n / build_s:8.0f} frames/s")
    for stability in (True, False):
        settings = RecruitmentSettings(stability=stability)
        warm = [(None, ()), (None, ())]
        start = time.perf_counter()
        for frame in problems:
            for side, arm in enumerate(frame):
                solution = solve_frame(
                    arm.problem, settings, warm_dual=warm[side][0], warm_active=warm[side][1]
                )
                warm[side] = (solution.dual, solution.active)
        so_s = time.perf_counter() - start
        label = "with" if stability else "without"
        print(f"static optimisation, poly3, {label:7s} stability: {n / so_s:6.0f} frames/s")
    composed, build_s = timed(
        build_composed, DeviceSetting.from_mm(35.0, 160.0), ComposeOptions(human=human.options)
    )
    _, equilibrium_s = timed(solve_frames, composed, kinematics.qpos[:400])
    print(f"worn device: build {build_s:.1f} s, equilibrium {400 / equilibrium_s:6.0f} frames/s")
    for mode in (SupportMode.IDEAL, SupportMode.PROFILE):
        _, whole_s = timed(compare, human, kinematics, "bench", TrialSettings(support_mode=mode))
        print(f"Free + Exo after IK, {mode.value:8s} {whole_s:8.2f} s")
        print(f"whole comparison with IK, {mode.value:8s} {whole_s + ik_s:8.2f} s")


if __name__ == "__main__":
    main()
