"""Batch throughput against workers and tasks, local pool and Dask, and per-task overhead.

Tasks are short: 250-frame cuts of the bundled screwing trial's true angles (.mot, so
no inverse kinematics), four device settings per trial; 4 tasks = 1 trial, 8 tasks =
2 trials. Each batch runs into a fresh folder (nothing reused), twice, the faster
counting (the machine may be shared). Per batch: wall time,
tasks per second, and the overhead per task, (wall · workers − work) / tasks, where
work is what the tasks report doing (prepare and Free once per trial, then model
load, Exo and writing per task): what the machinery costs (process start and imports,
the LocalCluster, shipping the Free condition, scheduling, idle workers at the end).

Then the fixed costs that bound a short task: a fresh interpreter importing
exosim.app.batch and the trial job (once per worker process), the model from the disk
cache (once per worker process, then from memory), and starting a LocalCluster.

Run: .venv/bin/python benchmarks/bench_batch.py [--workers 1 2] [--tasks 4 8]
     [--repeat 2] [--support-mode ideal|profile|mechanism]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from exosim.app.batch import run_batch
from exosim.comparison.pipeline import SupportMode
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from exosim.model import load_human

TRUTH = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing_truth.mot"
CUTS_S = ((8.0, 10.5), (10.5, 13.0))  # arms raised, 250 frames each
SETTINGS_PER_TRIAL = 4


def write_inputs(folder: Path, n_trials: int, support_mode: str) -> Path:
    """n_trials short .mot cuts and a batch.toml of four settings each."""
    truth = read_mot(TRUTH)
    for i, (start, end) in enumerate(CUTS_S[:n_trials]):
        frames = (truth.times_s >= start) & (truth.times_s < end)
        angles = JointAngles(truth.names, truth.times_s[frames], truth.values[frames])
        write_mot(folder / f"cut{i}.mot", angles)
    config = folder / "batch.toml"
    config.write_text(
        '[batch]\nname = "bench"\ntrials = ["cut*.mot"]\n'
        "[batch.device]\nbc_mm = [20, 30, 40, 50]\nba_mm = [160]\n"
        f'support_mode = ["{support_mode}"]\n'
    )
    return config


def work_s(batch_json: Path) -> float:
    """Seconds the tasks report working: per trial prepare + Free, per task the rest."""
    tasks = json.loads(batch_json.read_text())["tasks"]
    total, trials = 0.0, {}
    for task in tasks:
        t = task["timings_s"]
        trials[task["trial"]] = t["prepare_s"] + t["free_s"]
        total += t["model_s"] + t["exo_s"] + t["write_s"]
    return total + sum(trials.values())


def fixed_costs() -> dict[str, float]:
    code = (
        "import time; t = time.perf_counter(); import exosim.app.batch, exosim.app.trial_job; "
        "i = time.perf_counter() - t; from exosim.model import load_human; "
        "t = time.perf_counter(); load_human(); print(i, time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    import_s, model_s = (float(v) for v in out.stdout.split())
    from distributed import Client, LocalCluster

    start = time.perf_counter()
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster, set_as_default=False) as client,
    ):
        client.wait_for_workers(2)
        cluster_s = time.perf_counter() - start
    return {"import_s": import_s, "model_s": model_s, "cluster_s": cluster_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--tasks", type=int, nargs="+", default=[4, 8], choices=[4, 8])
    parser.add_argument("--repeat", type=int, default=2, help="runs per case; the fastest counts")
    parser.add_argument(
        "--support-mode",
        default="ideal",
        choices=[m.value for m in SupportMode],
        help="ideal (default: short tasks) or a worn mode (each task builds the worn device)",
    )
    args = parser.parse_args()
    load_human()  # the disk cache holds the model before any worker starts
    cache = os.environ.get("EXOSIM_CACHE_DIR", "~/.cache/exosim")
    print(f"{os.cpu_count()} cores; support mode {args.support_mode}; model cache {cache}")
    print(
        f"{'executor':>8} {'workers':>7} {'tasks':>5} {'wall s':>7} {'tasks/s':>8} "
        f"{'work s':>7} {'overhead s/task':>16}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n_tasks in args.tasks:
            folder = Path(tmp) / f"in{n_tasks}"
            folder.mkdir()
            config = write_inputs(folder, n_tasks // SETTINGS_PER_TRIAL, args.support_mode)
            for executor in ("local", "dask"):
                for workers in args.workers:
                    runs = []
                    for repeat in range(args.repeat):
                        out = Path(tmp) / f"out-{executor}-{workers}-{n_tasks}-{repeat}"
                        start = time.perf_counter()
                        result = run_batch(
                            config, out_dir=out, executor=executor, workers=workers, quiet=True
                        )
                        runs.append((time.perf_counter() - start, work_s(result.batch_json)))
                        assert not result.failed, result.failed[0].error
                    wall, work = min(runs)
                    overhead = (wall * workers - work) / n_tasks
                    print(
                        f"{executor:>8} {workers:>7} {n_tasks:>5} {wall:7.1f} "
                        f"{n_tasks / wall:8.2f} {work:7.1f} {overhead:16.2f}",
                        flush=True,
                    )
    costs = fixed_costs()
    print(
        f"per worker process: import exosim.app.batch + trial job {costs['import_s']:.2f} s, "
        f"model from the disk cache {costs['model_s']:.2f} s; LocalCluster of 2 started in "
        f"{costs['cluster_s']:.1f} s"
    )


if __name__ == "__main__":
    main()
