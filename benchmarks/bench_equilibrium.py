"""The worn device's equilibrium over a trial: in step against frame by frame.

The bundled overhead-screwing trial, or another (`--trial`, its subject fitted unscaled
to its markers), its first `--frames` (all by default; its inverse kinematics once); the
study's setting, profile and mechanism modes, on one core: CPU time a frame of
`solve_frames_in_step` at each number of segments asked for (`--segments`; segments of
at least 100 frames, so 2000 frames hold at most 20; fewer than four are solved frame by
frame) and of `solve_frames` (one frame at a time, the stiffness reused and the start
extrapolated), the best of `--repeats`, interleaved; the Newton steps a frame; how far
the two paths' cuff wrenches lie apart (and whether their flags differ); how many frames
the path in step solves frame by frame. `--profile` prints where its time goes
(cProfile, the default segments).

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_equilibrium.py
     [--segments 4,8,16,20] [--frames N] [--trial FILE.c3d] [--repeats 3] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

import numpy as np

from exosim.comparison.pipeline import TrialSettings
from exosim.exo.skelex import DeviceSetting
from exosim.mocap.calibration import fit_subject
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import clean_markers, kinematics_from_markers
from exosim.model import HumanOptions, equilibrium_steps, load_human
from exosim.model.compose import ComposeOptions
from exosim.model.composed_cache import load_composed
from exosim.model.device import DeviceOptions, SupportMode
from exosim.model.equilibrium_steps import MAX_SEGMENTS, segment_bounds, solve_frames_in_step
from exosim.model.frame_equilibrium import solve_frames

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"


def cpu_us_per_frame(function, *args, **kwargs) -> tuple[float, object]:
    """CPU time of one call a frame [µs], and its result."""
    start = time.process_time()
    result = function(*args, **kwargs)
    return (time.process_time() - start) / len(args[1]) * 1e6, result


def handed_over(composed, poses) -> tuple[int, float]:
    """How many frames `solve_frames_in_step` solves frame by frame (`solve_pose`: the
    first, the later segments' cold first frames, the seams' frames, those the steps hand
    over), and the share of warm frames its steps handed over by the probe's last step."""
    calls, probe = [], []
    solve_pose, step = equilibrium_steps.solve_pose, equilibrium_steps._Steps.step

    def counted(*args, **kwargs):
        calls.append(1)
        return solve_pose(*args, **kwargs)

    def probed(steps, index):
        handed, tried = step(steps, index)
        if index < equilibrium_steps.PROBE_STEPS:
            probe.append((handed, tried))
        return handed, tried

    equilibrium_steps.solve_pose, equilibrium_steps._Steps.step = counted, probed
    try:
        solve_frames_in_step(composed, poses)
    finally:
        equilibrium_steps.solve_pose, equilibrium_steps._Steps.step = solve_pose, step
    handed, tried = np.sum(probe, axis=0) if probe else (0, 0)
    return len(calls), handed / max(tried, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", default=f"4,8,{MAX_SEGMENTS},20")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--frames", type=int, default=None, help="the trial's first N frames")
    parser.add_argument(
        "--trial", type=Path, default=None, help="another C3D trial, its subject fitted unscaled"
    )
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    counts = [int(c) for c in args.segments.split(",")]
    if args.trial is None:
        human = load_human()
        poses = kinematics_from_markers(human, read_trial(TRIAL)).qpos[: args.frames]
    else:
        trial = read_trial(args.trial)
        human = fit_subject(HumanOptions(), clean_markers(trial), scale=False).human
        poses = kinematics_from_markers(human, trial).qpos[: args.frames]
    setting = DeviceSetting.from_mm(TrialSettings().bc_mm, TrialSettings().ba_mm)
    print(f"trial: {len(poses)} frames, one core, CPU time, best of {args.repeats}")
    for mode in (SupportMode.PROFILE, SupportMode.MECHANISM):
        options = ComposeOptions(human=human.options, device=DeviceOptions(support_mode=mode))
        composed = load_composed(setting, options)
        solve_frames_in_step(composed, poses[:200])  # first calls' allocations, out of the timing
        best = {count: np.inf for count in ["one frame at a time", *counts]}
        results = {}
        for _ in range(args.repeats):
            seconds, results["one frame at a time"] = cpu_us_per_frame(
                solve_frames, composed, poses
            )
            best["one frame at a time"] = min(best["one frame at a time"], seconds)
            for count in counts:
                seconds, results[count] = cpu_us_per_frame(
                    solve_frames_in_step, composed, poses, max_segments=count
                )
                best[count] = min(best[count], seconds)
        reference = results["one frame at a time"]
        for label, us in best.items():
            trajectory = results[label]
            steps = np.mean([frame.status.iterations for frame in trajectory.frames])
            apart = np.abs(trajectory.cuff_wrench - reference.cuff_wrench).max()
            flags = [f.flag for f in trajectory.frames] == [f.flag for f in reference.frames]
            name = label if isinstance(label, str) else f"in step, at most {label} segments"
            print(
                f"{mode.value:9s} {name:34s} {us:7.1f} us a frame  {steps:5.2f} Newton steps"
                f"  cuff wrenches {apart:.1e} N from one frame at a time"
                f"{'' if flags else ', FLAGS DIFFER'}; {int(trajectory.flagged.sum())} flagged"
            )
        alone, probe = handed_over(composed, poses)
        segments = len(segment_bounds(len(poses)))
        print(
            f"{mode.value:9s} in step, {segments} segments: {alone} frames solved frame by "
            f"frame, {alone / len(poses):.1%} of the trial's (first frames and seams "
            f"included); warm frames handed over in the first "
            f"{equilibrium_steps.PROBE_STEPS} steps: {probe:.1%}"
        )
        if args.profile:
            profiler = cProfile.Profile()
            profiler.runcall(solve_frames_in_step, composed, poses)
            pstats.Stats(profiler).sort_stats("cumulative").print_stats(25)


if __name__ == "__main__":
    main()
