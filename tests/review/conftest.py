"""The review tests' trial: 50 frames of the bundled screwing motion, compared."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.comparison.pipeline import TrialSettings, compare
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot

MOCAP_DIR = Path(__file__).resolve().parents[2] / "mocap"
N_FRAMES = 50
OCCLUDED = (7, "RELB")  # (frame, label) made NaN in the measured markers


@pytest.fixture(scope="session")
def trial(human):
    """50 frames (8.0–8.5 s) of the screwing trial's true angles, compared; markers from
    the model's sites, one occluded."""
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    keep = np.flatnonzero(truth.times_s >= 8.0 - 1e-9)[:N_FRAMES]
    angles = JointAngles(names=truth.names, times_s=truth.times_s[keep], values=truth.values[keep])
    kinematics = kinematics_from_angles(human, angles)
    comparison = compare(human, kinematics, "screwing", TrialSettings())
    model = human.model
    data = mujoco.MjData(model)
    labels = tuple(m.label for m in human.marker_set.markers)
    sites = [model.site(f"marker_{label}").id for label in labels]
    markers = np.zeros((N_FRAMES, len(labels), 3))
    for frame, qpos in enumerate(kinematics.qpos):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        markers[frame] = data.site_xpos[sites]
    markers[OCCLUDED[0], labels.index(OCCLUDED[1])] = np.nan
    return comparison, markers, labels
