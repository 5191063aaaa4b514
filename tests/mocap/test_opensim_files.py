"""TRC and MOT/STO: round trips, the file layout OpenSim expects, and bad files."""

import pathlib

import numpy as np
import pytest

from exosim.errors import TrialError
from exosim.mocap.io import read_trial
from exosim.mocap.opensim_files import (
    JointAngles,
    is_rotational,
    read_mot,
    read_trc,
    write_mot,
    write_trc,
)

TRC_HEADER = (
    "PathFileType\t4\t(X/Y/Z)\thand.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "60\t60\t{n_frames}\t2\t{units}\t60\t1\t{n_frames}\n"
    "Frame#\tTime\tC7\t\t\tRSHO\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
)


def _trc(tmp_path, rows, *, units="mm", n_frames=None):
    path = tmp_path / "hand.trc"
    header = TRC_HEADER.format(n_frames=len(rows) if n_frames is None else n_frames, units=units)
    path.write_text(header + "".join(row + "\n" for row in rows))
    return path


@pytest.mark.parametrize("units", ["mm", "m"])
def test_trc_round_trip(tmp_path, synthetic_trial, units):
    path = tmp_path / "trial.trc"
    write_trc(path, synthetic_trial, units=units)
    back = read_trc(path)
    assert back.name == "trial"
    assert back.marker_labels == synthetic_trial.marker_labels
    assert back.rate_hz == synthetic_trial.rate_hz
    np.testing.assert_array_equal(np.isnan(back.markers_m), np.isnan(synthetic_trial.markers_m))
    # 1 nm resolution: 6 decimals in mm, 9 in m.
    np.testing.assert_allclose(back.markers_m, synthetic_trial.markers_m, rtol=0, atol=0.6e-9)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.trc"]


def test_trc_layout(tmp_path, synthetic_trial):
    path = tmp_path / "trial.trc"
    write_trc(path, synthetic_trial)
    lines = path.read_text().splitlines()
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\ttrial.trc"
    header = dict(zip(lines[1].split("\t"), lines[2].split("\t"), strict=True))
    assert header == {
        "DataRate": "100.0",
        "CameraRate": "100.0",
        "NumFrames": "40",
        "NumMarkers": "4",
        "Units": "mm",
        "OrigDataRate": "100.0",
        "OrigDataStartFrame": "1",
        "OrigNumFrames": "40",
    }
    labels = lines[3].split("\t")
    assert labels[:2] == ["Frame#", "Time"]
    assert labels[2::3] == ["C7", "RSHO", "RELB", "RWRA"]
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"]
    first = lines[6].split("\t")
    assert first[:2] == ["1", "0.000000000"]
    assert float(first[2]) == pytest.approx(synthetic_trial.markers_m[0, 0, 0] * 1e3, abs=1e-6)
    assert first[-3:] == ["", "", ""]  # RWRA occluded in frame 1


def test_trc_empty_and_missing_fields_are_nan(tmp_path):
    path = _trc(tmp_path, ["1\t0\t1000\t2000\t3000\t\t\t", "2\t0.0167\t1001\t2001\t3001"])
    trial = read_trc(path)
    assert trial.rate_hz == 60.0
    expected_m = [[1.0, 2.0, 3.0], [1.001, 2.001, 3.001]]
    np.testing.assert_allclose(trial.marker("C7"), expected_m, rtol=1e-15)
    assert np.isnan(trial.marker("RSHO")).all()


def test_read_trial_reads_trc_with_subject_prefixes(tmp_path):
    path = tmp_path / "two.trc"
    text = TRC_HEADER.format(n_frames=1, units="m").replace("C7\t\t\tRSHO", "Ann:C7\t\t\tBob:C7")
    path.write_text(text + "1\t0\t1\t2\t3\t4\t5\t6\n")
    with pytest.raises(TrialError, match=r"several subjects \(Ann, Bob\)"):
        read_trial(path)
    bob = read_trial(path, subject="Bob")
    assert bob.marker_labels == ("C7",)
    np.testing.assert_array_equal(bob.marker("C7"), [[4.0, 5.0, 6.0]])


@pytest.mark.parametrize(
    ("rows", "kwargs", "message"),
    [
        (["1\t0\t1\t2\tthree\t4\t5\t6"], {}, r"hand\.trc, line 7: 'three' is not a number"),
        (["1\t0\t1\t2\t3\t4\t5\t6\t7"], {}, r"line 7: 9 columns, more than the 8"),
        (["1\t0\t1\t2\t3\t4\t5\t6"], {"n_frames": 3}, "header says 3 frames but .* 1 rows"),
        (["1\t0\t1\t2\t3\t4\t5\t6"], {"units": "cm"}, "marker units 'cm' are not supported"),
        ([], {}, "holds no frames"),
    ],
)
def test_bad_trc(tmp_path, rows, kwargs, message):
    with pytest.raises(TrialError, match=message):
        read_trc(_trc(tmp_path, rows, **kwargs))


def test_not_a_trc(tmp_path):
    path = tmp_path / "x.trc"
    path.write_text("hello\n" * 6)
    with pytest.raises(TrialError, match="not a TRC file: it does not start with a PathFileType"):
        read_trc(path)


@pytest.fixture
def angles():
    rng = np.random.default_rng(11)
    names = ("pelvis_tilt", "pelvis_tx", "pelvis_ty", "shoulder_elv", "elbow_flexion")
    values = rng.uniform(-2.0, 2.0, size=(30, len(names)))
    values[4, 3] = np.nan
    return JointAngles(names=names, times_s=np.arange(30) / 60.0, values=values)


@pytest.mark.parametrize("in_degrees", [True, False])
def test_mot_round_trip(tmp_path, angles, in_degrees):
    path = tmp_path / "ik.mot"
    write_mot(path, angles, in_degrees=in_degrees)
    back = read_mot(path)
    assert back.names == angles.names
    np.testing.assert_allclose(back.times_s, angles.times_s, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(np.isnan(back.values), np.isnan(angles.values))
    # 10 decimals: half a unit of the last place, 5e-11 rad (less in degrees).
    np.testing.assert_allclose(back.values, angles.values, rtol=0, atol=0.51e-10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ik.mot"]


@pytest.mark.parametrize("n_rows", ["given", "absent"])
def test_a_long_mot_reads_the_same_with_or_without_its_row_count(tmp_path, n_rows):
    rng = np.random.default_rng(5)
    frames = 9000  # more than two blocks of parsed rows
    long = JointAngles(
        names=("shoulder_elv", "pelvis_tx"),
        times_s=np.arange(frames) / 100.0,
        values=rng.uniform(-2.0, 2.0, size=(frames, 2)),
    )
    path = tmp_path / "long.mot"
    write_mot(path, long)
    if n_rows == "absent":
        lines = path.read_text().splitlines()
        path.write_text("\n".join(line for line in lines if not line.startswith("nRows")) + "\n")
    back = read_mot(path)
    np.testing.assert_allclose(back.times_s, long.times_s, rtol=0, atol=1e-10)
    np.testing.assert_allclose(back.values, long.values, rtol=0, atol=0.51e-10)


def test_mot_header_and_translations_stay_in_metres(tmp_path, angles):
    path = tmp_path / "ik.mot"
    write_mot(path, angles)
    lines = path.read_text().splitlines()
    assert lines[:7] == [
        "ik",
        "version=1",
        "nRows=30",
        "nColumns=6",
        "inDegrees=yes",
        "endheader",
        "time\tpelvis_tilt\tpelvis_tx\tpelvis_ty\tshoulder_elv\telbow_flexion",
    ]
    first = [float(v) for v in lines[7].split("\t")]
    assert first[1] == pytest.approx(np.degrees(angles.values[0, 0]), abs=1e-9)
    assert first[2] == pytest.approx(angles.values[0, 1], abs=1e-9)  # pelvis_tx: metres
    assert first[4] == pytest.approx(np.degrees(angles.values[0, 3]), abs=1e-9)


def test_rotational_as_a_set_of_names(tmp_path, angles):
    path = tmp_path / "ik.mot"
    write_mot(path, angles, rotational={"elbow_flexion"})
    raw = read_mot(path, rotational=set())  # nothing converted: the file's numbers
    np.testing.assert_allclose(raw.coordinate("elbow_flexion"), np.degrees(angles.values[:, 4]))
    np.testing.assert_allclose(raw.coordinate("pelvis_tilt"), angles.values[:, 0], atol=1e-10)
    back = read_mot(path, rotational=lambda name: name == "elbow_flexion")
    np.testing.assert_allclose(back.values, angles.values, atol=1e-11)


def test_is_rotational():
    assert is_rotational("shoulder_elv")
    assert not is_rotational("pelvis_tx")
    assert not is_rotational("pelvis_tz")


def test_sto_without_nrows_and_with_extra_header_lines(tmp_path):
    path = tmp_path / "states.sto"
    path.write_text(
        "states\nversion=1\nOpenSimVersion=4.5\nDataType=double\ninDegrees=no\nendheader\n"
        "time\tknee_angle_r\tpelvis_ty\n0.0\t0.5\t0.9\n0.01\t0.6\t0.91\n"
    )
    states = read_mot(path)
    assert states.names == ("knee_angle_r", "pelvis_ty")
    np.testing.assert_array_equal(states.times_s, [0.0, 0.01])
    np.testing.assert_array_equal(states.values, [[0.5, 0.9], [0.6, 0.91]])


def _states_table(tmp_path, columns: list[str], rows: list[list[float]]):
    """An OpenSim 4 states table (radians) of `columns` after time."""
    path = tmp_path / "states.sto"
    lines = ["states", "version=1", "OpenSimVersion=4.6", "inDegrees=no", "endheader"]
    lines += ["\t".join(["time", *columns]), *("\t".join(map(str, row)) for row in rows)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_an_opensim_4_states_table_gives_its_coordinate_values(tmp_path):
    columns = [
        "/jointset/shoulder0/elv_angle/value",
        "/jointset/shoulder0/elv_angle/speed",
        "/forceset/DELT1/activation",
        "/jointset/groundthorax/r_z/value",
    ]
    rows = [[0.0, 0.5, 1.0, 0.02, 0.1745], [0.01, 0.51, 1.0, 0.03, 0.1745]]
    states = read_mot(_states_table(tmp_path, columns, rows))
    assert states.names == ("elv_angle", "r_z")
    np.testing.assert_array_equal(states.values, [[0.5, 0.1745], [0.51, 0.1745]])


def test_a_states_table_without_coordinate_values_is_refused(tmp_path):
    path = _states_table(tmp_path, ["/forceset/DELT1/activation"], [[0.0, 0.02], [0.01, 0.03]])
    with pytest.raises(TrialError, match="holds no coordinate values"):
        read_mot(path)


def _mot(tmp_path, header, rows):
    path = tmp_path / "bad.mot"
    path.write_text(header + "time\ta\tb\n" + "".join(row + "\n" for row in rows))
    return path


GOOD_HEADER = "bad\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\n"


@pytest.mark.parametrize(
    ("header", "rows", "message"),
    [
        ("bad\nversion=1\ninDegrees=yes\n", ["0\t1\t2"], "has no 'endheader' line"),
        (GOOD_HEADER, ["0\t1\t2", "0.1\t1"], r"bad\.mot, line 9: 2 values for 3 columns"),
        (GOOD_HEADER, ["0\t1\t2", "0.1\t1\tx"], r"line 9: 'x' is not a number"),
        (GOOD_HEADER, ["0\t1\t2"], "nRows=2 but the table has 1 rows"),
        (GOOD_HEADER.replace("nColumns=3", "nColumns=4"), ["0\t1\t2", "1\t1\t2"], "nColumns=4"),
        ("bad\nversion=1\nendheader\n", ["0\t1\t2"], "must say inDegrees=yes or inDegrees=no"),
        (GOOD_HEADER, ["0\t1\t2", "0\t1\t2"], "strictly increasing"),
    ],
)
def test_bad_mot(tmp_path, header, rows, message):
    with pytest.raises(TrialError, match=message):
        read_mot(_mot(tmp_path, header, rows))


def test_joint_angles_validation():
    with pytest.raises(TrialError, match=r"values must be \(n_times, n_coords\) = \(3, 2\)"):
        JointAngles(names=("a", "b"), times_s=np.arange(3.0), values=np.zeros((3, 3)))
    with pytest.raises(TrialError, match="duplicate coordinate names: a"):
        JointAngles(names=("a", "a"), times_s=np.arange(3.0), values=np.zeros((3, 2)))
    angles = JointAngles(names=("a",), times_s=np.arange(3.0), values=np.zeros((3, 1)))
    with pytest.raises(TrialError, match="no coordinate 'b'; the coordinates are: a"):
        angles.coordinate("b")


def test_failed_write_leaves_the_old_file(tmp_path, synthetic_trial, monkeypatch):
    path = tmp_path / "trial.trc"
    path.write_text("old contents\n")

    def write_half_then_fail(self, text, **kwargs):
        with open(self, "w") as stream:
            stream.write(text[: len(text) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(pathlib.Path, "write_text", write_half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        write_trc(path, synthetic_trial)
    monkeypatch.undo()
    assert path.read_text() == "old contents\n"
    assert [p.name for p in tmp_path.iterdir()] == ["trial.trc"]


def test_write_into_a_missing_folder(tmp_path, angles):
    with pytest.raises(TrialError, match=r"the folder .* does not exist"):
        write_mot(tmp_path / "absent" / "ik.mot", angles)
