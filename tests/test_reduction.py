"""The study's reduction measure on numbers worked by hand, and its published values."""

from pathlib import Path

import numpy as np
import pytest

from exosim.comparison.reduction import reduction, task_phase
from exosim.comparison.study import STUDY_REDUCTIONS_PCT

PAPER = Path(__file__).resolve().parents[2] / "shared" / "paper" / "skelex360-model-paper.txt"


def test_the_per_frame_ratio_leaves_out_frames_below_the_floor_and_the_means_keep_them():
    free = np.array([0.4, 0.2, 0.001, np.nan])
    exo = np.array([0.2, 0.15, 0.004, 0.1])
    row = reduction(free, exo, floor=0.01)
    # Frame 3 failed (NaN): out of everything. Frame 2 is below the floor: per-frame
    # ratios over frames 0 and 1 only, 50 % and 25 %.
    assert row["frames"] == 3 and row["below_floor"] == 1
    assert row["reduction_pct_mean"] == pytest.approx(37.5)
    assert row["reduction_pct_sd"] == pytest.approx(np.std([50.0, 25.0], ddof=1))
    assert row["free_mean"] == pytest.approx(0.601 / 3)
    assert row["exo_mean"] == pytest.approx(0.354 / 3)
    # Of means: 100 (0.601 − 0.354) / 0.601, frame 2 included.
    assert row["reduction_pct_of_means"] == pytest.approx(100 * 0.247 / 0.601)


def test_components_are_compared_by_magnitude():
    # A reaction component that changes sign: |−30| → |15| is a 50 % reduction.
    row = reduction(np.array([-30.0, 40.0]), np.array([15.0, -20.0]), floor=10.0)
    assert row["reduction_pct_mean"] == pytest.approx(50.0)
    assert row["reduction_pct_of_means"] == pytest.approx(50.0)
    assert row["free_mean"] == pytest.approx(5.0) and row["exo_mean"] == pytest.approx(-2.5)


def test_a_near_zero_denominator_no_longer_dominates():
    # Nine frames halved, one at 0.02 N Free going to 2 N: −9900 % in the per-frame mean
    # without a floor.
    free = np.array([100.0] * 9 + [0.02])
    exo = np.array([50.0] * 9 + [2.0])
    row = reduction(free, exo, floor=10.0)
    assert row["reduction_pct_mean"] == pytest.approx(50.0)
    assert row["below_floor"] == 1
    assert row["reduction_pct_of_means"] == pytest.approx(100 * (900.02 - 452.0) / 900.02)


def test_no_frame_gives_nan_not_an_error():
    row = reduction(np.array([]), np.array([]), floor=0.01)
    assert row["frames"] == 0 and row["below_floor"] == 0
    assert all(np.isnan(row[k]) for k in ("free_mean", "reduction_pct_mean", "reduction_pct_sd"))
    assert np.isnan(row["reduction_pct_of_means"])


def test_the_task_phase_is_the_elevation_inside_the_range_edges_included():
    elevation = np.array([[10.0, 20.0], [19.99, 120.0], [200.0, 200.01]])
    np.testing.assert_array_equal(
        task_phase(elevation, (20.0, 200.0)), [[False, True], [False, True], [True, False]]
    )


def test_the_study_values_are_the_papers():
    """Each published reduction stands in the paper's text as "36.01% (SD 10.73%)"."""
    if not PAPER.exists():
        pytest.skip(f"{PAPER} not available")
    paper = PAPER.read_text(encoding="utf-8")
    assert len(STUDY_REDUCTIONS_PCT) == 4
    for key, study in STUDY_REDUCTIONS_PCT.items():
        assert f"{study.mean_pct:.2f}% (SD {study.sd_pct:.2f}%)" in paper, key
