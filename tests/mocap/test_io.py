"""The Trial record, subject selection and atomic writes."""

import numpy as np
import pytest

from exosim.errors import TrialError
from exosim.files import atomic_path
from exosim.mocap.trial import Trial, select_subject


def _trial(**changes):
    fields = {
        "name": "t",
        "marker_labels": ("C7", "CLAV"),
        "markers_m": np.zeros((5, 2, 3)),
        "rate_hz": 50.0,
    }
    return Trial(**(fields | changes))


def test_times_start_at_zero():
    np.testing.assert_array_equal(_trial().times_s, np.arange(5) / 50.0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"markers_m": np.zeros((5, 2))},
            r"must be \(n_frames, n_markers, 3\), got shape \(5, 2\)",
        ),
        ({"markers_m": np.zeros((0, 2, 3))}, "has no frames"),
        ({"marker_labels": ("C7",)}, "1 marker labels for 2 markers"),
        ({"marker_labels": ("C7", "C7")}, "duplicate marker labels: C7"),
        ({"rate_hz": 0.0}, "rate_hz must be > 0, got 0.0"),
        ({"rate_hz": float("nan")}, "rate_hz must be > 0"),
        ({"analog_labels": ("FX",)}, r"analogs must be \(n_analog_frames, 1\)"),
        (
            {"analog_labels": ("FX",), "analogs": np.zeros((20, 1))},
            "analog_rate_hz must be > 0 with analog channels",
        ),
    ],
)
def test_trial_validation(changes, message):
    with pytest.raises(TrialError, match=message):
        _trial(**changes)


def test_select_subject_rules():
    trial = _trial(
        marker_labels=("Ann:C7", "Ann:CLAV", "*1", "Bob:C7"), markers_m=np.zeros((5, 4, 3))
    )
    with pytest.raises(TrialError, match=r"several subjects \(Ann, Bob\)"):
        select_subject(trial, None)
    ann = select_subject(trial, "Ann")
    assert (ann.subject, ann.marker_labels) == ("Ann", ("C7", "CLAV"))
    plain = _trial()
    assert select_subject(plain, None) is plain  # no prefixes: kept as is
    # Vicon's single subject with an empty prefix, named in SUBJECTS:NAMES.
    named = select_subject(plain, None, prefixes=("",), names=("Derrick",))
    assert (named.subject, named.marker_labels) == ("Derrick", ("C7", "CLAV"))


def test_atomic_path_replaces_only_on_success(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as temporary:
        temporary.write_text("half")
        raise RuntimeError("writer failed")
    assert target.read_text() == "old"
    with atomic_path(target) as temporary:
        assert temporary.parent == tmp_path and temporary.suffix == ".txt"
        temporary.write_text("new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_a_trial_without_its_markers_keeps_everything_else():
    trial = _trial(
        analog_labels=("EMG1",), analogs=np.ones((10, 1)), analog_rate_hz=100.0, notes=("n",)
    )
    bare = trial.without_markers()
    assert bare.marker_labels == () and bare.markers_m.shape == (5, 0, 3)
    assert (bare.name, bare.rate_hz, bare.n_frames, bare.notes) == ("t", 50.0, 5, ("n",))
    np.testing.assert_array_equal(bare.analogs, trial.analogs)
    np.testing.assert_array_equal(bare.times_s, trial.times_s)
