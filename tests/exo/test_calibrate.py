"""The committed calibration meets the published targets as its report says."""

import tomllib

import pytest

from exosim.exo.calibrate import TARGETS, evaluate_targets
from exosim.exo.params import DEFAULT_CALIBRATED_PATH, load_parameters


@pytest.fixture(scope="module")
def evaluated():
    results, profiles = evaluate_targets(load_parameters())
    return {r.target.name: r for r in results}, profiles


def test_report_in_calibrated_toml_is_what_the_model_gives(evaluated):
    results, _ = evaluated
    with DEFAULT_CALIBRATED_PATH.open("rb") as f:
        report = tomllib.load(f)["report"]
    assert set(report) == {t.name for t in TARGETS}
    for name, entry in report.items():
        assert results[name].value == pytest.approx(entry["got"], rel=1e-5, abs=1e-6)
        assert results[name].miss == pytest.approx(entry["miss"], rel=1e-5, abs=1e-6)


def test_support_grows_with_cable_arm_at_every_b_a(evaluated):
    _, profiles = evaluated
    for ba in (160, 200):
        peaks = [profiles[(bc, ba)].support_force_N.max() for bc in (20, 30, 40, 50)]
        assert peaks == sorted(peaks)
