"""Inverse-kinematics throughput: frames per second on one core, Plug-in Gait markers.

Solves the bundled overhead-screwing trial (2000 frames, 23 markers, 23 independent
coordinates), warm-started frame to frame, and reports frames per second, iterations
per frame and the time per iteration, split between MuJoCo's kinematics and the rest
(Jacobian assembly, the normal equations, bounds), to show what bounds the speed.

Run: make bench   (or .venv/bin/python benchmarks/bench_ik.py [--repeats N])
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from exosim.mocap import MarkerIK, read_trial
from exosim.mocap.kinematics import clean_markers
from exosim.model import load_human

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"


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
    data = mujoco.MjData(human.model)
    data.qpos[:] = result.qpos[0]
    start = time.perf_counter()
    for _ in range(2000):
        mujoco.mj_kinematics(human.model, data)
    kinematics_us = (time.perf_counter() - start) / 2000 * 1e6
    per_iteration_us = best / frames / (iterations + 1) * 1e6  # + the final residual pass
    print(f"trial: {frames} frames, {len(solver.labels)} markers, best of {args.repeats}")
    print(f"frames per second (one core):   {frames / best:8.0f}")
    print(f"time per frame:                 {best / frames * 1e6:8.1f} us")
    print(f"iterations per frame (mean):    {iterations:8.2f}")
    print(f"time per iteration:             {per_iteration_us:8.1f} us")
    print(f"  of which mj_kinematics:       {kinematics_us:8.1f} us")
    print(f"mean RMS marker error:          {np.nanmean(result.rms_m) * 1e3:8.2f} mm")


if __name__ == "__main__":
    main()
