"""The demo: the bundled overhead-screwing trial, Free against Exo, beside the study.

Runs `exosim trial ... --rerun` on ``mocap/overhead_screwing.c3d`` at the study's setting
(B_c = 35 mm, B_a = 160 mm), summarising the arms-raised hold (6–15 s), and prints
the reductions beside the study's (`exosim.comparison.study`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from exosim.app.provenance import provenance
from exosim.app.trial_job import (
    TrialJob,
    TrialOutcome,
    compare_prepared,
    prepare_trial,
    write_trial_outputs,
)
from exosim.comparison.pipeline import TrialSettings
from exosim.comparison.study import STUDY_REDUCTIONS_PCT
from exosim.review.recording import write_review

__all__ = ["DEMO_TRIAL", "comparison_lines", "run_demo"]

DEMO_TRIAL = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing.c3d"
DEMO_WINDOW_S = (6.0, 15.0)  # the bundled trial's hold with the arms raised


def run_demo(
    out_dir: Path, *, command: Sequence[str] | None = None
) -> tuple[TrialOutcome, list[Path]]:
    """Run the demo comparison; write its files and ``review.rrd`` into `out_dir` (the
    report quoting `command`, default ``sys.argv``)."""
    settings = TrialSettings(bc_mm=35.0, ba_mm=160.0, window_s=DEMO_WINDOW_S)
    prepared = prepare_trial(TrialJob(trial_path=DEMO_TRIAL, settings=settings))
    outcome = compare_prepared(prepared, settings)
    written = write_trial_outputs(
        outcome, out_dir, provenance=provenance(command, trial_path=DEMO_TRIAL)
    )
    written.append(
        write_review(
            outcome.human,
            outcome.comparison,
            Path(out_dir) / "review.rrd",
            markers_m=prepared.trial.markers_m,
            marker_labels=prepared.trial.marker_labels,
        )
    )
    return outcome, written


def comparison_lines(outcome: TrialOutcome) -> list[str]:
    """Reductions [%] of the demo beside the study's, right and left arm."""
    data = outcome.summary()
    lines = [f"{'reduction with the device, %':34}{'study':>16}{'exosim right':>14}{'left':>10}"]
    for key, study in STUDY_REDUCTIONS_PCT.items():
        left_key = key.replace("gh_", "gh_l_") if key.startswith("gh_") else f"{key}_l"
        study_text = f"{study.mean_pct:.2f} ({study.sd_pct:.2f})"
        right = data[key]["reduction_pct_mean"]
        left = data[left_key]["reduction_pct_mean"] if left_key in data else float("nan")
        lines.append(f"{study.label:34}{study_text:>16}{right:14.1f}{left:10.1f}")
    return lines
