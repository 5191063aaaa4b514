"""The design objectives against hand computations on small made-up conditions."""

import numpy as np
import pytest

from exosim.comparison.objectives import (
    combined,
    design_objectives,
    opposing_frames,
    parse_objective,
)
from exosim.comparison.pipeline import ComparisonResult, TrialSettings
from exosim.comparison.support_mode import SupportMode
from exosim.dynamics.analysis import SHOULDER_MUSCLES, ConditionResult
from exosim.errors import SettingError

MUSCLES = ("DELT1", "TRIlat", "DELT1_l", "TRIlat_l")


def _condition(activations, elevation_deg, gh, effort) -> ConditionResult:
    n = len(activations)
    return ConditionResult(
        times_s=np.arange(n) * 0.1,
        muscles=MUSCLES,
        activations=np.asarray(activations, float),
        reserves_Nm=np.zeros((n, 2, 7)),
        status=np.zeros((n, 2), int),
        residual_Nm=np.zeros((n, 2)),
        gh_N=np.asarray(gh, float),
        exo_torque_Nm=np.zeros((n, 2)),
        shoulder_elevation_deg=np.asarray(elevation_deg, float),
        flagged=np.zeros(n, bool),
        relaxation_N=np.zeros((n, 2)),
        shoulder_effort=np.asarray(effort, float),
    )


def _result() -> ComparisonResult:
    # four frames at 10 Hz; the right arm goes 60 -> 100 -> 120 -> 100 deg, the left
    # stays at 95 deg
    elevation = [[60, 95], [100, 95], [120, 95], [100, 95]]
    gh_free = np.zeros((4, 2, 3))
    gh_exo = np.zeros((4, 2, 3))
    gh_exo[:, 0, 0] = [300, 400, 500, 600]  # right: magnitude from one component
    gh_exo[:, 1, :2] = [[30, 40]] * 4  # left: 50 N
    gh_exo[2, 0] = np.nan  # the right arm's frame 2 FAILED
    free = _condition(
        [[0.3, 0, 0.3, 0]] * 4, elevation, gh_free, [[0.1, 0.1], [0.2, 0.1], [0.2, 0.1], [0.2, 0.1]]
    )
    exo = _condition(
        [[0.1, 0, 0.2, 0], [0.2, 0, 0.2, 0], [np.nan, 0, 0.2, 0], [0.4, 0, 0.2, 0]],
        elevation,
        gh_exo,
        [[0.15, 0.05], [0.1, 0.05], [np.nan, 0.05], [0.5, 0.05]],
    )
    return ComparisonResult(
        name="made-up",
        settings=TrialSettings(support_mode=SupportMode.IDEAL),
        kinematics=None,
        free=free,
        exo=exo,
        window=np.array([True, True, True, True]),
        sides=("r", "l"),
    )


def test_objectives_by_hand():
    result = _result()
    selected = np.array([[False, True], [True, True], [True, True], [True, True]])
    values = design_objectives(result, selected)
    # right arm's frames 1-3 (frame 2 FAILED, left out) and the left arm's four
    assert values["deltoid"] == pytest.approx((0.2 + 0.4 + 4 * 0.2) / 6)
    assert values["gh_mean"] == pytest.approx((400 + 600 + 4 * 50) / 6)
    assert values["gh_peak"] == pytest.approx(600)
    assert values["effort"] == pytest.approx((0.1 + 0.5 + 4 * 0.05) / 6)
    # against the task: right arm at frame 0 (below 90 deg) and frame 3 (falling at
    # 100 deg/s); the left arm never (above 90 deg, still). Added effort there:
    # 0.05 and 0.3; 0 at the other six frame-arms (frame 2, FAILED, is not against)
    assert values["opposition"] == pytest.approx((0.05 + 0.3) / 8)


def test_opposing_frames():
    against = opposing_frames(_result())
    assert against.tolist() == [[True, False], [False, False], [False, False], [True, False]]


def test_one_arm_and_window():
    result = _result()
    one = ComparisonResult(
        **{**result.__dict__, "sides": ("l",), "window": np.array([1, 1, 0, 0], bool)}
    )
    selected = np.repeat(one.window[:, None], 2, axis=1)
    values = design_objectives(one, selected)
    assert values["deltoid"] == pytest.approx(0.2)
    assert values["gh_mean"] == pytest.approx(50)
    assert values["opposition"] == 0.0


def test_parse_and_combine():
    assert parse_objective("deltoid") == {"deltoid": 1.0}
    objective = parse_objective("deltoid=2, opposition=10")
    assert objective == {"deltoid": 2.0, "opposition": 10.0}
    assert combined({"deltoid": 0.1, "opposition": 0.01}, objective) == pytest.approx(0.3)
    with pytest.raises(SettingError, match="Unknown objective 'delt'"):
        parse_objective("delt")
    with pytest.raises(SettingError, match="not a number"):
        parse_objective("deltoid=x")


def test_shoulder_muscles_are_the_references():
    assert {"DELT1", "SUPSP", "PECM1", "LAT3", "TRIlong", "BIClong", "BICshort"} <= SHOULDER_MUSCLES
    assert not {"TRIlat", "TRImed", "BRA", "BRD"} & SHOULDER_MUSCLES
    assert len(SHOULDER_MUSCLES) == 18


def test_effort_is_shoulder_activations_cubed(human):
    from pathlib import Path

    from exosim.comparison.pipeline import compare
    from exosim.mocap.kinematics import kinematics_from_angles
    from exosim.mocap.opensim_files import read_mot

    motion = read_mot(Path(__file__).parents[1] / "mocap" / "overhead_screwing_truth.mot")
    kinematics = kinematics_from_angles(human, motion).frames(0, 40)
    result = compare(human, kinematics, "x", TrialSettings(support_mode=SupportMode.IDEAL))
    for i, suffix in enumerate(("", "_l")):
        columns = [result.exo.muscles.index(m + suffix) for m in sorted(SHOULDER_MUSCLES)]
        expected = (result.exo.activations[:, columns] ** 3).sum(axis=1)
        np.testing.assert_allclose(result.exo.shoulder_effort[:, i], expected, rtol=1e-12)
