"""Inverse-kinematics throughput: frames per second on one core, Plug-in Gait markers.

Solves the bundled overhead-screwing trial (2000 frames, 23 markers, 23 independent
coordinates), warm-started frame to frame, and reports frames per second, iterations
per frame and the time per iteration, and MuJoCo's kinematics on the bones-only copy
the solver uses and on the full model, to show what bounds the speed.

Run: make bench   (or .venv/bin/python benchmarks/bench_ik.py [--repeats N])
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from exosim.mocap.ik import MarkerIK
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import clean_markers
from exosim.model import load_human

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"


def kinematics_us(model: mujoco.MjModel, qpos: np.ndarray, repeats: int = 2000) -> float:
    """One `mj_kinematics` of `model` at `qpos` [µs]."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    start = time.perf_counter()
    for _ in range(repeats):
        mujoco.mj_kinematics(model, data)
    return (time.perf_counter() - start) / repeats * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    human = load_human()
    trial = clean_markers(read_trial(TRIAL))
    solver = MarkerIK(human, trial.marker_labels)
    solver.solve(trial.markers_m[:50])  # warm up
    best, result = np.inf, None
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = solver.solve(trial.markers_m)
        best = min(best, time.perf_counter() - start)
    frames = trial.n_frames
    iterations = float(np.mean(result.iterations))
    skeleton_us, full_us = (
        kinematics_us(model, result.qpos[0]) for model in (solver.kinematics.model, human.model)
    )
    per_iteration_us = best / frames / (iterations + 1) * 1e6  # + the final residual pass
    print(f"trial: {frames} frames, {len(solver.labels)} markers, best of {args.repeats}")
    print(f"frames per second (one core):   {frames / best:8.0f}")
    print(f"time per frame:                 {best / frames * 1e6:8.1f} us")
    print(f"iterations per frame (mean):    {iterations:8.2f}")
    print(f"time per iteration:             {per_iteration_us:8.1f} us")
    print(f"mj_kinematics, bones only:      {skeleton_us:8.1f} us")
    print(f"mj_kinematics, full model:      {full_us:8.1f} us")
    print(f"mean RMS marker error:          {np.nanmean(result.rms_m) * 1e3:8.2f} mm")


if __name__ == "__main__":
    main()
