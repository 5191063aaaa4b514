"""One evaluation of a support profile: `compare` in the ideal mode against `ProfileEvaluator`.

On the bundled screwing trial's true angles (.mot, 2000 frames, no inverse
kinematics), T(θ) the device's fit at B_c 35 / B_a 160 mm:
- `compare` with T as an `IdealTorque` (what an evaluation would cost without reuse:
  MuJoCo's pass, assembly, Free and Exo), given Free (what reusing Free alone saves);
- `ProfileEvaluator`: its preparation (once per trial), an evaluation without and with
  the gradient, on 1 and 2 processes, and with pieces of other sizes (`PIECE_FRAMES`).
Each figure is the best of `--repeat` runs (the machine may be shared).

Run: .venv/bin/python benchmarks/bench_design.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from exosim.comparison import profile_design
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, support_torque
from exosim.comparison.profile_design import ProfileEvaluator
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import read_mot
from exosim.model import load_human

TRUTH = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing_truth.mot"
IDEAL = TrialSettings(support_mode=SupportMode.IDEAL)
OBJECTIVE = {"deltoid": 1.0}


def best_of(repeat: int, work) -> float:
    """The least wall time of `repeat` runs of `work()` [s]."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    human = load_human()
    kinematics = kinematics_from_angles(human, read_mot(TRUTH))
    n = kinematics.times_s.size
    fit = support_torque(IDEAL)
    free = compare(human, kinematics, "bench", IDEAL).free  # warms the caches too
    rows = [
        (
            "compare, ideal (Free and Exo)",
            best_of(args.repeat, lambda: compare(human, kinematics, "b", IDEAL)),
        ),
        (
            "compare, ideal, Free given",
            best_of(args.repeat, lambda: compare(human, kinematics, "b", IDEAL, free=free)),
        ),
    ]
    holder = []
    prepare = best_of(1, lambda: holder.append(ProfileEvaluator(human, kinematics, "bench", IDEAL)))
    rows.append(("evaluator: preparation (once per trial)", prepare))
    evaluator = holder[0]
    torque = fit.torque_Nm(evaluator.angles_deg)
    for label, options in (
        ("evaluation", {}),
        ("evaluation with gradient", {"gradient": True}),
        ("evaluation with gradient, 2 processes", {"gradient": True, "workers": 2}),
    ):
        seconds = best_of(args.repeat, lambda o=options: evaluator.evaluate(torque, OBJECTIVE, **o))
        rows.append((label, seconds))
    for frames in (64, 250, 1000, 2000):
        profile_design.PIECE_FRAMES = frames
        sized = ProfileEvaluator(human, kinematics, "bench", IDEAL)
        seconds = best_of(args.repeat, lambda e=sized: e.evaluate(torque, OBJECTIVE, gradient=True))
        rows.append((f"evaluation with gradient, pieces of {frames} frames", seconds))
    print(f"{n} frames, best of {args.repeat}")
    for label, seconds in rows:
        print(f"{label:<55} {seconds:7.3f} s  {1e6 * seconds / n:8.1f} us/frame")
    values = evaluator.evaluate(torque, OBJECTIVE).values
    print("objectives at B_c 35 / B_a 160 mm:", {k: round(v, 6) for k, v in values.items()})
    assert np.isfinite(list(values.values())).all()


if __name__ == "__main__":
    main()
