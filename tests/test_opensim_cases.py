"""Free and Exo against OpenSim 4.6 on MoBL-ARMS, on the cases of validation/opensim/.

OpenSim's results are committed there (`summary.csv`, made by `make_reference.py`);
exosim runs the same `.mot` files as `run_exosim.py` does. The two differ in the
subject (exosim's default 1.75 m, 75 kg against MoBL-ARMS's masses), in MoBL-ARMS's
phantom-body inertia (which exosim leaves out) and in the paths' remaining errors, so
the bounds are those of two models of one shoulder, not of one model twice: the
anterior deltoid within 0.03 of activation and the glenohumeral force within 20 %,
each reduction within 10 points.
"""

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from exosim.app.trial_job import TrialJob, compare_prepared, prepare_trial
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.dynamics.recruitment import Criterion

CASES_DIR = Path(__file__).resolve().parents[1] / "validation" / "opensim"
DELT1_TOLERANCE = 0.03
GH_TOLERANCE = 0.20
REDUCTION_TOLERANCE_PCT = 10.0


def _opensim(case: str) -> dict[str, dict[str, float]]:
    with open(CASES_DIR / "summary.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["case"] == case]
    return {
        r["condition"]: {"DELT1": float(r["DELT1_mean"]), "gh": float(r["gh_force_mean_N"])}
        for r in rows
    }


def _reclined(case: str, folder: Path) -> Path:
    spec = importlib.util.spec_from_file_location("run_exosim", CASES_DIR / "run_exosim.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.reclined_copy(CASES_DIR / f"{case}.mot", folder)


def _reduction_pct(free: float, exo: float) -> float:
    return 100.0 * (1.0 - exo / free)


@pytest.mark.parametrize("case", ["overhead", "rest", "flexion", "abduction"])
def test_free_and_exo_agree_with_opensim(case, tmp_path):
    settings = TrialSettings(
        support_mode=SupportMode.IDEAL,
        support_profile=CASES_DIR / "support_gauss.json",
        criterion=Criterion.POLY2,
        stability=False,
    )
    job = TrialJob(_reclined(case, tmp_path), settings=settings)
    result = compare_prepared(prepare_trial(job), settings).comparison
    right = list(result.free.muscles).index("DELT1")
    ours = {
        condition: {
            "DELT1": float(np.mean(outcome.activations[:, right])),
            "gh": float(np.mean(outcome.gh_magnitude_N[:, 0])),
        }
        for condition, outcome in (("free", result.free), ("exo", result.exo))
    }
    theirs = _opensim(case)
    assert ours["free"]["DELT1"] == pytest.approx(theirs["free"]["DELT1"], abs=DELT1_TOLERANCE)
    assert ours["free"]["gh"] == pytest.approx(theirs["free"]["gh"], rel=GH_TOLERANCE)
    for quantity in ("DELT1", "gh"):
        mine = _reduction_pct(ours["free"][quantity], ours["exo"][quantity])
        reference = _reduction_pct(theirs["free"][quantity], theirs["exo"][quantity])
        assert mine == pytest.approx(reference, abs=REDUCTION_TOLERANCE_PCT), quantity
