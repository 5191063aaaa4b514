"""Size and writing time of the review files of the bundled trial.

`exosim trial mocap/overhead_screwing.c3d --window-s 6 15` (profile mode, B_c 35 mm,
the device worn), then the rerun recording (`--rerun`) and the Foxglove scene
(`--mcap`) written from it at their default 25 Hz of 3D frames, each twice; the best
time of the two and the file's size are printed.

Run: make bench   (or .venv/bin/python benchmarks/bench_review.py)
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from exosim.app.trial_job import TrialJob, compare_prepared, prepare_trial
from exosim.comparison.pipeline import TrialSettings
from exosim.review.foxglove_scene import write_foxglove_scene
from exosim.review.recording import write_review

TRIAL = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"


def main() -> None:
    job = TrialJob(trial_path=TRIAL, settings=TrialSettings(window_s=(6.0, 15.0)))
    started = time.perf_counter()
    prepared = prepare_trial(job)
    outcome = compare_prepared(prepared, job.settings)
    frames = prepared.kinematics.times_s.size
    seconds = time.perf_counter() - started
    print(f"bundled trial, {frames} frames: IK and comparison {seconds:.1f} s")
    trial = prepared.trial
    markers = {"markers_m": trial.markers_m, "marker_labels": trial.marker_labels}
    with tempfile.TemporaryDirectory() as folder:
        for label, write, name in (
            ("rerun recording (--rerun)", write_review, "review.rrd"),
            ("Foxglove scene (--mcap)", write_foxglove_scene, "scene.mcap"),
        ):
            times = []
            for _ in range(2):
                start = time.perf_counter()
                path = write(outcome.human, outcome.comparison, Path(folder) / name, **markers)
                times.append(time.perf_counter() - start)
            size_mb = path.stat().st_size / 1e6
            print(f"{label:28}{size_mb:8.1f} MB{min(times):8.2f} s")


if __name__ == "__main__":
    main()
