"""Start-up and the whole `exosim trial` command, each in a fresh process, against OpenSim.

Start-up: a fresh interpreter imports what `exosim trial` imports before it reads the
trial (the command, the trial job and its summary, the checks, the provenance) and
loads the human model from the disk cache. The child reports its imports and the
model load; the parent times the whole process (the interpreter's start and exit
included). An empty interpreter, `exosim --help` and `exosim trial --help` are timed
the same way.

Whole command: `exosim trial mocap/overhead_screwing_truth.mot --support-mode ideal`
(joint angles, no inverse kinematics) and the same on `mocap/overhead_screwing.c3d`
(markers: registration and inverse kinematics), each a fresh process doing all it
does: start-up, the comparison, the figures, the tables and the report written. Per
condition-frame (Free and Exo each count a frame) against OpenSim 4.6's
StaticOptimization on MoBL-ARMS, 4.35 frames/s on this machine: frames × 2 / wall
time / 4.35.

The models go to a temporary cache folder, which one run of each trial fills first
(not counted). Each row is over --repeats fresh processes, taken in turn: the
fastest, median and slowest wall time, and the median CPU time of the process and its
children (the machine is shared: CPU time is the steadier); the ratio to OpenSim is
given by wall time and, beside it, by the median CPU time.

Run: make bench   (or .venv/bin/python benchmarks/bench_startup.py [--repeats 5])
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from exosim.mocap.io import read_trial
from exosim.mocap.opensim_files import read_mot

MOCAP = Path(__file__).resolve().parents[1] / "mocap"
TRIALS = {
    ".mot, ideal": MOCAP / "overhead_screwing_truth.mot",
    ".c3d with IK, ideal": MOCAP / "overhead_screwing.c3d",
}
OPENSIM_FRAMES_PER_S = 4.35  # StaticOptimization on MoBL-ARMS, this machine (README)

STARTUP = """
import time
start = time.perf_counter()
import exosim.app.cli, exosim.app.preflight, exosim.app.progress, exosim.app.provenance
import exosim.app.trial_job, exosim.app.trial_summary
imported = time.perf_counter()
from exosim.model import load_human  # imported already, by the trial job
load_human()
print(imported - start, time.perf_counter() - imported)
"""
"""What `exosim trial` does before it reads the trial: its imports [s], then the
default subject's model from the disk cache [s]."""


def run(command: list[str]) -> tuple[float, float, str]:
    """Wall time [s], CPU time of the process and its children [s], and its output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    wall_s = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall_s, cpu_s, done.stdout


def spread(values: list[float]) -> str:
    """min / median / max, to 2 decimals."""
    return f"{min(values):5.2f} {statistics.median(values):6.2f} {max(values):6.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="fresh processes per row")
    args = parser.parse_args()
    exosim = str(Path(sys.executable).with_name("exosim"))
    frames = {
        label: read_mot(path).times_s.size if path.suffix == ".mot" else read_trial(path).n_frames
        for label, path in TRIALS.items()
    }
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as folder:
        os.environ["EXOSIM_CACHE_DIR"] = str(Path(folder) / "cache")
        trial_commands = {
            label: [exosim, "trial", str(path), "--support-mode", "ideal", "--quiet"]
            for label, path in TRIALS.items()
        }
        for command in trial_commands.values():  # fill the model cache
            run([*command, "--out", str(Path(folder) / "warm")])
        commands = {
            "python -c pass": [sys.executable, "-c", "pass"],
            "exosim --help": [exosim, "--help"],
            "exosim trial --help": [exosim, "trial", "--help"],
            "start-up (imports, model from the cache)": [sys.executable, "-c", STARTUP],
            **{
                f"exosim trial {label}": [*command, "--out", str(Path(folder) / "out")]
                for label, command in trial_commands.items()
            },
        }
        wall = {name: [] for name in commands}
        cpu = {name: [] for name in commands}
        parts = {"imports": [], "model from the disk cache": []}
        for _ in range(args.repeats):
            for name, command in commands.items():
                wall_s, cpu_s, out = run(command)
                wall[name].append(wall_s)
                cpu[name].append(cpu_s)
                if command[-1] == STARTUP:
                    for part, seconds in zip(parts, out.split(), strict=True):
                        parts[part].append(float(seconds))
    print(f"{args.repeats} fresh processes each; the model in the disk cache")
    print(f"{'':46s} {'wall s: min median  max':>23} {'CPU s':>7}  x OpenSim: wall (min-max), CPU")
    for name in commands:
        row, ratio = name, ""
        label = name.removeprefix("exosim trial ")
        if label in frames:
            per_s = [2 * frames[label] / s / OPENSIM_FRAMES_PER_S for s in wall[name]]
            by_cpu = 2 * frames[label] / statistics.median(cpu[name]) / OPENSIM_FRAMES_PER_S
            ratio = (
                f"  {statistics.median(per_s):4.0f}x ({min(per_s):.0f}-{max(per_s):.0f}), "
                f"{by_cpu:.0f}x"
            )
            row = f"{name} ({frames[label]} frames)"
        print(f"{row:46s} {spread(wall[name]):>23} {statistics.median(cpu[name]):7.2f}{ratio}")
        if name.startswith("start-up"):
            for part, seconds in parts.items():
                print(f"  {part:44s} {spread(seconds):>23}")


if __name__ == "__main__":
    main()
