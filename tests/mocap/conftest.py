"""Shared fixtures: the real recordings in ../shared/data (used by path, never copied)."""

from pathlib import Path

import numpy as np
import pytest

from exosim.mocap.trial import Trial

DATA_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The shared recordings folder; the test is skipped where it is absent."""
    if not DATA_DIR.is_dir():
        pytest.skip(f"shared recordings not found at {DATA_DIR}")
    return DATA_DIR


@pytest.fixture
def synthetic_trial() -> Trial:
    """Random float64 markers with gaps, a subject and two analog channels at 4x rate."""
    rng = np.random.default_rng(7)
    markers_m = rng.uniform(-1.5, 1.5, size=(40, 4, 3))
    markers_m[5:9, 1, :] = np.nan
    markers_m[0, 3, :] = np.nan
    analogs = rng.normal(scale=100.0, size=(160, 2))
    return Trial(
        name="synthetic",
        marker_labels=("C7", "RSHO", "RELB", "RWRA"),
        markers_m=markers_m,
        rate_hz=100.0,
        analog_labels=("FX1", "FY1"),
        analogs=analogs,
        analog_rate_hz=400.0,
        subject="Sim",
    )
