"""exosim's glenohumeral reaction against OpenSim 4.6's JointReaction, given the same forces.

On the cases of validation/opensim/, OpenSim's StaticOptimization muscle forces
(`forces.csv`, every 10th frame) are applied along exosim's paths on MoBL-ARMS's body
(`exosim trial --body mobl-arms`): the reaction is the humerus subtree's weight
and inertia (MuJoCo's `mj_rnePostConstraint`, muscles off) less the muscles' pulls on
it (`path_pull_directions`), as exosim's static optimisation forms it. What can differ
is the muscles' lines of action where the humerus leaves them (paths fitted to
MoBL-ARMS's lengths and moment arms, not to its points), the motion's derivatives
(exosim's filter against OpenSim's splines; these motions are slow) and MoBL-ARMS's
phantom bodies (1e-4 kg). A line of action a few degrees off changes a force of
200–500 N by a few per cent, so the bound is 10 % of OpenSim's magnitude in every
sampled frame but one: in `reach` at 2.0 s OpenSim's StaticOptimization leaves its
neighbours' solution for one frame (SUBSC 90 N and TRIlong 93 N, where the frames 0.1 s
either side have under 0.7 and 0.02 N) and its GH force falls to 178 N
between 417 and 407 N; there exosim's reaction with those forces is 227 N (Free) and
134 N against 114 N (Exo), the lines of action of forces that mostly cancel.
"""

import csv
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.app.trial_job import TrialJob, prepare_trial
from exosim.comparison.pipeline import SupportMode, TrialSettings
from exosim.dynamics.inverse import dynamics_model
from exosim.dynamics.reaction import REACTION_BODY, PathGeometry, path_pull_directions, subtree_mask
from tests.opensim_cases import CASES, CASES_DIR, reclined

RELATIVE_TOLERANCE = 0.10
OPENSIM_OUTLIERS = {("reach", "2")}  # (case, time_s): see above


@pytest.mark.parametrize("case", CASES)
def test_reaction_with_opensims_forces_is_opensims(case):
    with open(CASES_DIR / "forces.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["case"] == case]
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    with tempfile.TemporaryDirectory() as folder:
        job = TrialJob(reclined(case, Path(folder)), settings=settings, mobl_body=True)
        prepared = prepare_trial(job)
    kinematics, human = prepared.kinematics, prepared.human
    model = dynamics_model(human)
    data = mujoco.MjData(model)
    root = model.body(REACTION_BODY).id
    inside = subtree_mask(model, root)
    geometry = PathGeometry(model)
    muscles = [model.actuator(a).name for a in range(model.nu)]
    times = {c: [r["time_s"] for r in rows if r["condition"] == c] for c in ("free", "exo")}
    assert times["free"] and times["free"] == times["exo"]
    for row in rows:
        if (case, row["time_s"]) in OPENSIM_OUTLIERS:
            continue
        frame = round(float(row["time_s"]) * 100.0)  # the cases are at 100 Hz
        data.qpos[:] = kinematics.qpos[frame]
        data.qvel[:] = kinematics.qvel[frame]
        data.qacc[:] = kinematics.qacc[frame]
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        data.actuator_force[:] = 0.0
        mujoco.mj_rnePostConstraint(model, data)
        tension = np.array([float(row.get(f"{m}_N", 0.0)) for m in muscles])
        pulls = path_pull_directions(geometry, data, inside)
        reaction = data.cfrc_int[root][3:] - pulls.T @ tension
        opensim = float(row["gh_force_N"])
        assert np.linalg.norm(reaction) == pytest.approx(opensim, rel=RELATIVE_TOLERANCE), (
            row["condition"],
            row["time_s"],
        )
