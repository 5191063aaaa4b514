"""Free and Exo against OpenSim 4.6 on MoBL-ARMS, on the cases of validation/opensim/.

OpenSim's results are committed there (`summary.csv`, made by `make_reference.py`);
exosim runs the same `.mot` files as `run_exosim.py --mobl-body` does, on MoBL-ARMS's
body (its size and segment inertia: `exosim trial --body mobl-arms`). The two still
differ in MoBL-ARMS's phantom-body inertia (which exosim leaves out), in the paths'
remaining errors and in what a muscle can give (OpenSim's StaticOptimization counts a
stretched muscle's passive fibre force as capacity, `validation/opensim/README.md`),
so the bounds are those of two models of one shoulder, not of one model twice: the
anterior deltoid within 0.03 of activation and the glenohumeral force within 20 %,
each reduction within 10 points. `rotation`, `reach` and `across` were added after the
paths were fitted and the first four cases compared.
"""

import csv
import functools
import tempfile
from pathlib import Path

import numpy as np
import pytest

from exosim.app import cli
from exosim.app.trial_job import TrialJob, compare_prepared, prepare_trial
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.dynamics.recruitment import Criterion
from tests.opensim_cases import CASES, CASES_DIR, reclined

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


def _reduction_pct(free: float, exo: float) -> float:
    return 100.0 * (1.0 - exo / free)


@functools.cache
def _means(case: str) -> dict[str, dict[str, float]]:
    """exosim's right-arm mean DELT1 activation and GH force, Free and Exo, on MoBL's body."""
    settings = TrialSettings(
        support_mode=SupportMode.IDEAL,
        support_profile=CASES_DIR / "support_gauss.json",
        criterion=Criterion.POLY2,
        stability=False,
    )
    with tempfile.TemporaryDirectory() as folder:
        job = TrialJob(reclined(case, Path(folder)), settings=settings, mobl_body=True)
        prepared = prepare_trial(job)
    result = compare_prepared(prepared, settings).comparison
    right = list(result.free.muscles).index("DELT1")
    return {
        condition: {
            "DELT1": float(np.mean(outcome.activations[:, right])),
            "gh": float(np.mean(outcome.gh_magnitude_N[:, 0])),
        }
        for condition, outcome in (("free", result.free), ("exo", result.exo))
    }


@pytest.mark.parametrize("case", CASES)
def test_free_condition_agrees_with_opensim(case):
    ours, theirs = _means(case)["free"], _opensim(case)["free"]
    assert ours["DELT1"] == pytest.approx(theirs["DELT1"], abs=DELT1_TOLERANCE)
    assert ours["gh"] == pytest.approx(theirs["gh"], rel=GH_TOLERANCE)


@pytest.mark.parametrize(
    ("case", "quantity"),
    [(case, "DELT1") for case in CASES]
    + [(case, "gh") for case in CASES if case != "across"]
    + [
        pytest.param(
            "across",
            "gh",
            marks=pytest.mark.xfail(
                strict=True,
                reason="across the body exosim's Exo condition loads SUBSC more than "
                "OpenSim's (116 N against 91 N), where SUBSC's path misses MoBL-ARMS's at "
                "planes 90-120 deg, and OpenSim's TRIlong draws capacity from its passive "
                "fibre force: GH reduced 18 % against 40 % (validation/opensim/README.md)",
            ),
        )
    ],
)
def test_support_reduces_as_in_opensim(case, quantity):
    ours, theirs = _means(case), _opensim(case)
    mine = _reduction_pct(ours["free"][quantity], ours["exo"][quantity])
    reference = _reduction_pct(theirs["free"][quantity], theirs["exo"][quantity])
    assert mine == pytest.approx(reference, abs=REDUCTION_TOLERANCE_PCT)


def test_the_command_runs_on_mobl_arms_body(tmp_path):
    """`exosim trial --body mobl-arms` compares on the body these tests use."""
    out = tmp_path / "out"
    args = ["trial", str(reclined("rest", tmp_path)), "--out", str(out), "--quiet"]
    args += ["--support-mode", "ideal", "--support-profile", str(CASES_DIR / "support_gauss.json")]
    args += ["--criterion", "poly2", "--no-stability", "--body", "mobl-arms"]
    assert cli.main(args) == 0
    with open(out / "frames_free.csv", newline="") as f:
        delt1 = [float(row["DELT1"]) for row in csv.DictReader(f)]
    assert np.mean(delt1) == pytest.approx(_means("rest")["free"]["DELT1"], abs=1e-6)
