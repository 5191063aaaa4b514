"""How a trial's cost grows with its length: `exosim trial` on joint-angle or marker trials.

The bundled overhead-screwing truth (2000 frames at 100 Hz) is played forward and
back until the trial has N frames, written as a .mot, and `exosim trial --support-mode
ideal --workers W` runs on it in a fresh process (no inverse kinematics). With
`--markers`, the bundled recording's 23 markers are played so instead, written as a C3D
(its registration and inverse kinematics then run too). Per length:
the wall time, the cost per condition-frame (Free and Exo each count), the marginal
cost per condition-frame between consecutive lengths, and the peak memory of the
command with its worker processes: the largest sum of their proportional set sizes
(PSS: a page shared by k processes counts 1/k in each), sampled every 0.2 s. Time
that grows linearly with the trial gives equal marginal costs.

Run: make bench   (or .venv/bin/python benchmarks/bench_scale.py [--frames 6000,60000]
[--workers 1] [--markers])
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from exosim.mocap.trial import Trial

MOCAP = Path(__file__).resolve().parents[1] / "mocap"
TRUTH = MOCAP / "overhead_screwing_truth.mot"
RECORDING = MOCAP / "overhead_screwing.c3d"


def _played(values: np.ndarray, n_frames: int) -> np.ndarray:
    """`values` (time first) forward, then backward, repeated to `n_frames` frames."""
    cycle = np.concatenate([values, values[-2:0:-1]])
    return np.tile(cycle, (-(-n_frames // cycle.shape[0]), *([1] * (values.ndim - 1))))[:n_frames]


def tiled(n_frames: int, out: Path) -> Path:
    """The truth trial played to `n_frames`, as a .mot."""
    source = read_mot(TRUTH)
    step_s = source.times_s[1] - source.times_s[0]
    path = out / f"tiled_{n_frames}.mot"
    values = _played(source.values, n_frames)
    write_mot(path, JointAngles(source.names, np.arange(n_frames) * step_s, values))
    return path


def tiled_markers(n_frames: int, out: Path) -> Path:
    """The bundled recording's markers played to `n_frames`, as a C3D in mm (the
    recording has no analog channels)."""
    source = read_trial(RECORDING)
    path = out / f"tiled_{n_frames}.c3d"
    markers_m = _played(source.markers_m, n_frames)
    write_c3d(path, Trial(path.stem, source.marker_labels, markers_m, source.rate_hz), units="mm")
    return path


def _tree(pid: int) -> list[int]:
    """`pid` and its descendants, as far as /proc lists them now (the children of
    every thread: a process pool forks its workers from a thread of its own)."""
    pids = [pid]
    for parent in pids:
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                pids += [int(child) for child in (task / "children").read_text().split()]
            except OSError:
                continue
    return pids


def _pss_mb(pid: int) -> float:
    """The proportional set size of `pid` [MB], 0 when it is gone."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return 0.0
    line = next(line for line in text.splitlines() if line.startswith("Pss:"))
    return int(line.split()[1]) / 1024


def run_measured(command: list[str]) -> tuple[float, float]:
    """(wall time [s], peak PSS of the process tree [MB]) of `command`."""
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL)
    peak_mb = 0.0
    while process.poll() is None:
        peak_mb = max(peak_mb, sum(_pss_mb(pid) for pid in _tree(process.pid)))
        time.sleep(0.2)
    if process.returncode:
        raise SystemExit(f"{' '.join(command)} failed with exit status {process.returncode}")
    return time.perf_counter() - start, peak_mb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="2000,20000", help="trial lengths, ascending")
    parser.add_argument("--workers", type=int, default=2, help="exosim trial --workers")
    parser.add_argument("--markers", action="store_true", help="marker trials (C3D), with IK")
    args = parser.parse_args()
    lengths = sorted(int(n) for n in args.frames.split(","))
    exosim = Path(sys.executable).with_name("exosim")
    kind = "C3D markers" if args.markers else ".mot angles"
    print(f"exosim trial --support-mode ideal --workers {args.workers} ({kind})")
    print(f"{'frames':>8} {'wall s':>8} {'ms/cond-frame':>14} {'marginal ms':>12} {'peak MB':>8}")
    previous = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in lengths:
            trial = (tiled_markers if args.markers else tiled)(n, Path(tmp))
            command = [str(exosim), "trial", str(trial), "--support-mode", "ideal"]
            command += ["--workers", str(args.workers), "--out", str(Path(tmp) / f"out_{n}")]
            wall_s, peak_mb = run_measured(command)
            marginal = ""
            if previous is not None:
                marginal = f"{(wall_s - previous[1]) / (2 * (n - previous[0])) * 1e3:12.3f}"
            trial.unlink()
            print(
                f"{n:8d} {wall_s:8.1f} {wall_s / (2 * n) * 1e3:14.3f} {marginal:>12} {peak_mb:8.0f}"
            )
            previous = (n, wall_s)


if __name__ == "__main__":
    main()
