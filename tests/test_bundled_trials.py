"""Every bundled trial, in every support mode at the ends of the B_c range, solves every frame.

To keep the suite short, the ideal mode runs on every `STRIDE[ideal]`-th frame and the
worn modes, whose device equilibrium costs about 15 ms a frame, on every
`STRIDE[worn]`-th (0.2 s apart): each frame's state (positions, velocities and
accelerations differentiated at the trial's full rate) is exactly the trial's, only
the warm starts come from further back.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from exosim.app.trial_job import TrialJob, prepare_trial
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, free_condition, summary
from exosim.dynamics.recruitment import SolveStatus

MOCAP_DIR = Path(__file__).resolve().parents[1] / "mocap"
TRIALS = sorted(MOCAP_DIR.glob("*.c3d"))
STRIDE = {"ideal": 5, "worn": 20}
SOLVED = {SolveStatus.CONVERGED, SolveStatus.FALLBACK}


def test_the_bundled_trials_are_found():
    assert {p.name for p in TRIALS} >= {"overhead_screwing.c3d", "arm_elevation_sweep.c3d"}


@pytest.fixture(scope="module", params=TRIALS, ids=lambda p: p.stem)
def prepared(request):
    return prepare_trial(TrialJob(trial_path=request.param))


def _every(kinematics, stride: int):
    return dataclasses.replace(
        kinematics,
        times_s=kinematics.times_s[::stride],
        qpos=kinematics.qpos[::stride],
        qvel=kinematics.qvel[::stride],
        qacc=kinematics.qacc[::stride],
        ik=None,
    )


def _assert_every_frame_solved(result) -> None:
    for label, condition in (("Free", result.free), ("Exo", result.exo)):
        statuses = {s for s in condition.status.ravel()}
        assert statuses <= SOLVED, (label, statuses)
        assert np.isfinite(condition.activations).all(), label
        assert np.isfinite(condition.gh_N).all(), label
    data = summary(result)
    assert data["failed_frames"] == {"free": 0, "exo": 0}
    for side in result.sides:
        key = "anterior_deltoid" if side == "r" else "anterior_deltoid_l"
        assert np.isfinite(data[key]["reduction_pct_mean"]), key


@pytest.fixture(scope="module")
def free(prepared):
    """The Free condition at each stride."""
    return {
        key: free_condition(prepared.human, _every(prepared.kinematics, stride), TrialSettings())
        for key, stride in STRIDE.items()
    }


@pytest.mark.parametrize(
    "mode", [SupportMode.IDEAL, SupportMode.PROFILE, SupportMode.MECHANISM], ids=lambda m: m.value
)
@pytest.mark.parametrize("bc_mm", [20.0, 50.0])
def test_every_frame_is_solved(prepared, free, mode, bc_mm):
    key = "ideal" if mode is SupportMode.IDEAL else "worn"
    result = compare(
        prepared.human,
        _every(prepared.kinematics, STRIDE[key]),
        prepared.name,
        TrialSettings(bc_mm=bc_mm, support_mode=mode),
        sides=prepared.sides,
        free=free[key],
    )
    _assert_every_frame_solved(result)
