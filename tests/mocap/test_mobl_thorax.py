"""MoBL-ARMS's thorax tilt r_z in a joint-angle file, as the model's pelvis_tilt."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from exosim.app import cli
from exosim.errors import TrialError
from exosim.mocap.mobl_thorax import MOBL_THORAX_DEFAULT_RAD, with_mobl_thorax
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from tests.opensim_cases import CASES_DIR

TIMES = np.array([0.0, 0.01, 0.02])


def _angles(**columns: float) -> JointAngles:
    names = tuple(columns)
    values = np.tile([columns[n] for n in names], (TIMES.size, 1))
    return JointAngles(names=names, times_s=TIMES, values=values)


def test_r_z_becomes_a_pelvis_tilt_of_the_opposite_sign():
    out = with_mobl_thorax(_angles(shoulder_elv=0.5, r_z=0.2))
    assert out.names == ("shoulder_elv", "pelvis_tilt")
    np.testing.assert_array_equal(out.values[:, 1], -0.2)
    np.testing.assert_array_equal(out.values[:, 0], 0.5)


def test_the_default_tilt_is_added_only_where_the_file_has_none():
    bare = with_mobl_thorax(_angles(shoulder_elv=0.5), default_rad=MOBL_THORAX_DEFAULT_RAD)
    assert bare.names == ("shoulder_elv", "pelvis_tilt")
    np.testing.assert_allclose(bare.values[:, 1], -math.radians(10.0), rtol=0, atol=1e-15)
    tilted = _angles(shoulder_elv=0.5, pelvis_tilt=0.1)
    assert with_mobl_thorax(tilted, default_rad=MOBL_THORAX_DEFAULT_RAD) is tilted
    plain = _angles(shoulder_elv=0.5)
    assert with_mobl_thorax(plain) is plain


def test_both_columns_are_refused():
    with pytest.raises(TrialError, match="hold both r_z"):
        with_mobl_thorax(_angles(r_z=0.2, pelvis_tilt=-0.2))


def _rewritten(source: Path, target: Path, *column: tuple[str, float]) -> Path:
    """`source` written again (so that every variant has the same digits), with the
    constant `column` (name, degrees) added when given."""
    angles = read_mot(source)
    names, values = angles.names, angles.values
    for name, value_deg in column:
        names = (*names, name)
        values = np.column_stack([values, np.full(values.shape[0], math.radians(value_deg))])
    write_mot(target, JointAngles(names, angles.times_s, values))
    return target


def _frames(trial: Path, out: Path, *options: str) -> bytes:
    args = ["trial", str(trial), "--support-mode", "ideal", "--out", str(out), "--quiet"]
    assert cli.main([*args, *options]) == 0
    return (out / "frames_free.csv").read_bytes()


def test_a_file_with_r_z_is_the_file_with_its_pelvis_tilt(tmp_path):
    rest = CASES_DIR / "rest.mot"
    with_r_z = _rewritten(rest, tmp_path / "r_z.mot", ("r_z", 10.0))
    with_tilt = _rewritten(rest, tmp_path / "tilt.mot", ("pelvis_tilt", -10.0))
    assert _frames(with_r_z, tmp_path / "a") == _frames(with_tilt, tmp_path / "b")


def test_the_mobl_body_reclines_a_bare_file_as_mobl_arms_does(tmp_path):
    rest = CASES_DIR / "rest.mot"
    bare = _rewritten(rest, tmp_path / "bare.mot")
    with_tilt = _rewritten(rest, tmp_path / "tilt.mot", ("pelvis_tilt", -10.0))
    on_mobl = _frames(bare, tmp_path / "a", "--body", "mobl-arms")
    assert on_mobl == _frames(with_tilt, tmp_path / "b", "--body", "mobl-arms")
    upright = _rewritten(rest, tmp_path / "upright.mot", ("pelvis_tilt", 0.0))
    assert on_mobl != _frames(upright, tmp_path / "c", "--body", "mobl-arms")


def test_an_opensim_4_states_table_of_mobl_arms_runs_as_its_mot(tmp_path):
    """Coordinates by path, in radians, beside speeds and a muscle state, r_z included."""
    rest = read_mot(CASES_DIR / "rest.mot")
    names = [f"/jointset/joint_{i}/{name}/value" for i, name in enumerate(rest.names)]
    speeds = [f"/jointset/joint_{i}/{name}/speed" for i, name in enumerate(rest.names)]
    columns = [*names, "/jointset/groundthorax/r_z/value", *speeds, "/forceset/DELT1/activation"]
    n = rest.times_s.size
    table = np.column_stack(
        [rest.values, np.full(n, MOBL_THORAX_DEFAULT_RAD), np.zeros((n, len(speeds) + 1))]
    )
    states = tmp_path / "rest_states.sto"
    lines = ["rest_states", "version=1", "OpenSimVersion=4.6", "inDegrees=no", "endheader"]
    lines.append("\t".join(["time", *columns]))
    rows = zip(rest.times_s, table, strict=True)
    lines += ["\t".join(f"{v:.12g}" for v in (t, *row)) for t, row in rows]
    states.write_text("\n".join(lines) + "\n")
    tilted = _rewritten(CASES_DIR / "rest.mot", tmp_path / "tilt.mot", ("pelvis_tilt", -10.0))
    for trial, out in ((states, "a"), (tilted, "b")):
        args = ["trial", str(trial), "--support-mode", "ideal", "--out", str(tmp_path / out)]
        assert cli.main([*args, "--quiet"]) == 0
    a, b = (_free_columns(tmp_path / out) for out in ("a", "b"))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def _free_columns(out: Path) -> np.ndarray:
    """The right arm's DELT1 activation and GH force magnitude in a trial's frames_free.csv."""
    with open(out / "frames_free.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r["DELT1"]), float(r["gh_magnitude_N"])] for r in rows])
