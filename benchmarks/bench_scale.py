"""How a trial's cost grows with its length: `exosim trial` on joint-angle .mot trials.

The bundled overhead-screwing truth (2000 frames at 100 Hz) is played forward and
back until the trial has N frames, written as a .mot, and `exosim trial --support-mode
ideal` runs on it in a fresh process (no inverse kinematics). Per length: the wall time,
the cost per condition-frame (Free and Exo each count), the marginal cost per
condition-frame between consecutive lengths, and the process's peak memory. Time that
grows linearly with the trial gives equal marginal costs.

Run: make bench   (or .venv/bin/python benchmarks/bench_scale.py [--frames 6000,60000])
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot

TRUTH = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing_truth.mot"


def tiled(n_frames: int, out: Path) -> Path:
    """The truth trial forward, then backward, repeated to `n_frames`, as a .mot."""
    source = read_mot(TRUTH)
    cycle = np.concatenate([source.values, source.values[-2:0:-1]])
    values = np.tile(cycle, (-(-n_frames // cycle.shape[0]), 1))[:n_frames]
    step_s = source.times_s[1] - source.times_s[0]
    path = out / f"tiled_{n_frames}.mot"
    write_mot(path, JointAngles(source.names, np.arange(n_frames) * step_s, values))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="2000,20000", help="trial lengths, ascending")
    args = parser.parse_args()
    lengths = sorted(int(n) for n in args.frames.split(","))
    exosim = Path(sys.executable).with_name("exosim")
    print(f"{'frames':>8} {'wall s':>8} {'ms/cond-frame':>14} {'marginal ms':>12} {'peak MB':>8}")
    previous = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in lengths:
            trial = tiled(n, Path(tmp))
            command = [str(exosim), "trial", str(trial), "--support-mode", "ideal"]
            start = time.perf_counter()
            subprocess.run(
                [*command, "--out", str(Path(tmp) / f"out_{n}")],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            wall_s = time.perf_counter() - start
            # the children's peak so far: the largest, as the lengths ascend [kB]
            peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
            marginal = ""
            if previous is not None:
                marginal = f"{(wall_s - previous[1]) / (2 * (n - previous[0])) * 1e3:12.3f}"
            print(
                f"{n:8d} {wall_s:8.1f} {wall_s / (2 * n) * 1e3:14.3f} {marginal:>12} {peak_mb:8.0f}"
            )
            previous = (n, wall_s)


if __name__ == "__main__":
    main()
