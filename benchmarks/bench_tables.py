"""Cost of writing a comparison's per-frame tables (frames_free.csv, frames_exo.csv).

The bundled overhead-screwing truth (2000 frames, joint angles) is compared in the
ideal mode, then both conditions' tables are formatted as `exosim trial` writes them
(`exosim.app.trial_job._frames_csv`), on one core, in CPU time: the best of three.

Run: make bench   (or .venv/bin/python benchmarks/bench_tables.py)
"""

from __future__ import annotations

import time
from pathlib import Path

from exosim.app.trial_job import _frames_csv
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import read_mot
from exosim.model import load_human

TRUTH = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing_truth.mot"


def main() -> None:
    human = load_human()
    kinematics = kinematics_from_angles(human, read_mot(TRUTH))
    result = compare(human, kinematics, "bench", TrialSettings(support_mode=SupportMode.IDEAL))
    rows = 2 * result.free.times_s.size
    best = float("inf")
    for _ in range(3):
        start = time.process_time()
        size = sum(len(_frames_csv(human, result, c)) for c in (result.free, result.exo))
        best = min(best, time.process_time() - start)
    per_row_us = best / rows * 1e6
    print(f"two tables, {rows} rows, {size / 1e6:.1f} MB: {best:.3f} s, {per_row_us:.1f} us a row")


if __name__ == "__main__":
    main()
