"""C3D reading in all processor formats, against ezc3d, on real files; writing; bad files."""

import dataclasses
import struct

import ezc3d
import numpy as np
import pytest

from exosim.errors import TrialError
from exosim.mocap.c3d_reader import Processor, _decode_dec_float, read_c3d
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.trial import Trial

FORMATS = ("pc_int", "dec_int", "sgi_int", "pc_real", "dec_real", "sgi_real")
EZC3D_READABLE = (
    "tennis_serve_plugingait.c3d",
    "tennis_serve_plugingait_gaps.c3d",
    "wheelchair_racing_clusters.c3d",
    *(f"c3d_formats/{name}.c3d" for name in FORMATS if not name.startswith("sgi")),
)


@pytest.fixture(scope="module")
def formats(data_dir):
    return {name: read_trial(data_dir / "c3d_formats" / f"{name}.c3d") for name in FORMATS}


def test_six_processor_formats_give_the_same_trial(formats, data_dir):
    scale_m = read_c3d(data_dir / "c3d_formats" / "pc_int.c3d").parameters["POINT:SCALE"][0] / 1e3
    reference = formats["pc_real"]
    assert reference.markers_m.shape == (89, 36, 3)
    assert reference.rate_hz == 50.0
    for name, trial in formats.items():
        assert trial.marker_labels == reference.marker_labels, name
        assert trial.analog_labels == reference.analog_labels, name
        np.testing.assert_array_equal(np.isnan(trial.markers_m), np.isnan(reference.markers_m))
        np.testing.assert_array_equal(trial.analogs, reference.analogs)
    # Same number format, different processor: identical.
    np.testing.assert_array_equal(formats["dec_real"].markers_m, reference.markers_m)
    np.testing.assert_array_equal(formats["sgi_real"].markers_m, reference.markers_m)
    np.testing.assert_array_equal(formats["sgi_int"].markers_m, formats["pc_int"].markers_m)
    # Integer files: within one POINT:SCALE step (0.28 mm) of the float files. dec_int
    # rounds every value to the nearest step; pc_int and sgi_int store 59 of the 8,928
    # coordinates one step off (raw words 2043 vs 2044: the sample files differ).
    for name in ("pc_int", "dec_int", "sgi_int"):
        difference = np.abs(formats[name].markers_m - reference.markers_m)
        assert np.nanmax(difference) <= scale_m * (1 + 1e-6), name
    assert np.nanmax(np.abs(formats["dec_int"].markers_m - reference.markers_m)) < scale_m / 2
    steps = (formats["pc_int"].markers_m - formats["dec_int"].markers_m) / scale_m
    steps = steps[~np.isnan(steps)]
    off = np.abs(steps) > 0.5
    np.testing.assert_allclose(np.abs(steps[off]), 1.0, rtol=1e-6)
    assert off.sum() == 59


def test_processor_types_are_detected(data_dir):
    expected = {"pc": Processor.INTEL, "dec": Processor.DEC, "sgi": Processor.MIPS}
    for name in FORMATS:
        contents = read_c3d(data_dir / "c3d_formats" / f"{name}.c3d")
        assert contents.processor is expected[name.split("_")[0]]
        assert contents.point_units == "mm"
        assert contents.analog_rate_hz == 200.0


@pytest.mark.parametrize("relative", EZC3D_READABLE)
def test_reader_agrees_with_ezc3d_exactly(data_dir, relative):
    path = data_dir / relative
    ours = read_c3d(path)
    theirs = ezc3d.c3d(str(path))
    parameters = theirs["parameters"]
    np.testing.assert_array_equal(ours.points, theirs["data"]["points"][:3].transpose(2, 1, 0))
    np.testing.assert_array_equal(ours.analogs, theirs["data"]["analogs"][0].T)
    assert ours.point_rate_hz == parameters["POINT"]["RATE"]["value"][0]
    n_points = len(ours.point_labels)
    assert list(ours.point_labels) == parameters["POINT"]["LABELS"]["value"][:n_points]


def test_dec_floats_are_ieee_words_swapped_divided_by_four():
    values = np.random.default_rng(1).normal(scale=1e3, size=100).astype(np.float32)
    ieee = (values * np.float32(4.0)).astype("<f4").tobytes()
    words = np.frombuffer(ieee, dtype="<u2").reshape(-1, 2)[:, ::-1]
    np.testing.assert_array_equal(_decode_dec_float(words.tobytes()), values.astype(np.float64))
    assert _decode_dec_float(bytes([0x80, 0x40, 0, 0]))[0] == 1.0  # VAX 1.0 = 0.5 · 2^1
    assert _decode_dec_float(bytes(4))[0] == 0.0


def test_tennis_serve(data_dir):
    trial = read_trial(data_dir / "tennis_serve_plugingait.c3d")
    assert trial.name == "tennis_serve_plugingait"
    assert trial.subject == "Derrick"
    assert len(trial.marker_labels) == 39
    assert {"C7", "CLAV", "RSHO", "LSHO", "RWRA", "T10"} <= set(trial.marker_labels)
    assert not any(":" in label for label in trial.marker_labels)
    assert trial.markers_m.shape == (1092, 39, 3)
    assert trial.markers_m.dtype == np.float64
    assert trial.rate_hz == 50.0
    assert trial.times_s[0] == 0.0
    assert trial.times_s[-1] == pytest.approx(1091 / 50.0)
    assert not np.isnan(trial.markers_m).any()
    height_m = np.ptp(trial.markers_m[:, :, 2])
    assert 1.0 < height_m < 3.0  # metres, not millimetres
    assert trial.analogs.shape == (0, 0)


def test_gaps_file_is_the_serve_with_samples_removed(data_dir):
    full = read_trial(data_dir / "tennis_serve_plugingait.c3d")
    gaps = read_trial(data_dir / "tennis_serve_plugingait_gaps.c3d")
    assert gaps.marker_labels == full.marker_labels
    missing = np.isnan(gaps.markers_m)
    assert 0.002 < missing.mean() < 0.005
    np.testing.assert_array_equal(gaps.markers_m[~missing], full.markers_m[~missing])
    np.testing.assert_array_equal(missing.any(axis=2), missing.all(axis=2))


def test_wheelchair_clusters(data_dir):
    trial = read_trial(data_dir / "wheelchair_racing_clusters.c3d")
    assert trial.subject is None
    assert trial.markers_m.shape == (700, 46, 3)
    assert trial.rate_hz == pytest.approx(70.0, abs=0.01)
    assert 0.15 < np.isnan(trial.markers_m).mean() < 0.25
    assert {"AcromionR", "ScapulaR1", "ArmR1", "ForearmR3", "Sternum"} <= set(trial.marker_labels)
    assert trial.marker("AcromionR").shape == (700, 3)


def test_marker_lookup_names_the_available_labels(data_dir):
    trial = read_trial(data_dir / "tennis_serve_plugingait.c3d")
    with pytest.raises(TrialError, match=r"no marker 'RACR'.*C7, CLAV"):
        trial.marker("RACR")


def test_write_c3d_round_trip_in_metres(tmp_path, synthetic_trial):
    path = tmp_path / "trial.c3d"
    write_c3d(path, synthetic_trial)
    back = read_trial(path)
    assert back.marker_labels == synthetic_trial.marker_labels
    assert back.subject == "Sim"
    assert back.rate_hz == synthetic_trial.rate_hz
    assert back.analog_labels == synthetic_trial.analog_labels
    assert back.analog_rate_hz == 400.0
    expected = synthetic_trial.markers_m.astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(back.markers_m, expected)  # NaN in the same places
    np.testing.assert_array_equal(back.analogs, synthetic_trial.analogs.astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trial.c3d"]


def test_write_c3d_in_millimetres(tmp_path, synthetic_trial):
    path = tmp_path / "trial_mm.c3d"
    write_c3d(path, synthetic_trial, units="mm")
    assert read_c3d(path).point_units == "mm"
    back = read_trial(path)
    np.testing.assert_array_equal(np.isnan(back.markers_m), np.isnan(synthetic_trial.markers_m))
    np.testing.assert_allclose(back.markers_m, synthetic_trial.markers_m, rtol=2**-23, atol=0)


def test_write_c3d_refuses_an_analog_rate_that_is_not_a_multiple(tmp_path, synthetic_trial):
    trial = dataclasses.replace(synthetic_trial, analog_rate_hz=250.0)
    with pytest.raises(TrialError, match="not a whole multiple of its marker rate"):
        write_c3d(tmp_path / "bad.c3d", trial)
    assert list(tmp_path.iterdir()) == []


def _subject_trial(labels):
    """Two frames of markers whose coordinates are exact in float32."""
    markers = np.arange(2 * len(labels) * 3, dtype=float).reshape(2, len(labels), 3) / 8 + 1
    return Trial(name="pair", marker_labels=labels, markers_m=markers, rate_hz=100.0)


def test_two_subjects_need_a_choice(tmp_path):
    path = tmp_path / "pair.c3d"
    original = _subject_trial(("Ann:C7", "Ann:RSHO", "Bob:C7", "Bob:RSHO", "*3"))
    write_c3d(path, original)
    with pytest.raises(TrialError, match=r"several subjects \(Ann, Bob\); pass --subject NAME"):
        read_trial(path)
    bob = read_trial(path, subject="Bob")
    assert bob.subject == "Bob"
    assert bob.marker_labels == ("C7", "RSHO")  # the unlabelled *3 is dropped
    np.testing.assert_array_equal(bob.markers_m, original.markers_m[:, [2, 3], :])
    assert read_trial(path, subject="Bob:").marker_labels == ("C7", "RSHO")
    with pytest.raises(TrialError, match=r"no subject 'Cid'; its subjects are: Ann, Bob"):
        read_trial(path, subject="Cid")


def test_subject_names_come_from_the_subjects_group(tmp_path):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["S1_C7", "S1_CLAV"]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = np.ones((4, 2, 3))
    c3d.add_parameter("SUBJECTS", "USED", 1)
    c3d.add_parameter("SUBJECTS", "NAMES", ["Alice"])
    c3d.add_parameter("SUBJECTS", "LABEL_PREFIXES", ["S1_"])
    path = tmp_path / "alice.c3d"
    c3d.write(str(path))
    trial = read_trial(path)
    assert trial.subject == "Alice"
    assert trial.marker_labels == ("C7", "CLAV")
    assert read_trial(path, subject="Alice").marker_labels == ("C7", "CLAV")


def test_subject_given_without_prefixes(data_dir):
    with pytest.raises(TrialError, match=r"no subject prefixes.*leave out --subject"):
        read_trial(data_dir / "wheelchair_racing_clusters.c3d", subject="Derrick")


def test_duplicate_labels_are_named(tmp_path):
    path = tmp_path / "dup.c3d"
    write_c3d(path, _subject_trial(("C7AA", "C7BB", "RSHO")))
    path.write_bytes(path.read_bytes().replace(b"C7BB", b"C7AA"))
    with pytest.raises(TrialError, match="duplicate marker labels: C7AA"):
        read_trial(path)


def test_zero_coordinates_are_missing(tmp_path):
    trial = _subject_trial(("C7", "RSHO"))
    markers = trial.markers_m.copy()
    markers[1, 0] = 0.0
    write_c3d(tmp_path / "zeros.c3d", dataclasses.replace(trial, markers_m=markers))
    back = read_trial(tmp_path / "zeros.c3d")
    assert np.isnan(back.markers_m[1, 0]).all()
    assert not np.isnan(back.markers_m[0]).any()


def _header_words(data: bytes) -> tuple[int, ...]:
    return struct.unpack("<12H", data[:24])


def test_truncated_file(tmp_path, data_dir):
    data = (data_dir / "tennis_serve_plugingait.c3d").read_bytes()
    path = tmp_path / "short.c3d"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TrialError, match=r"is truncated: its header says 1092 frames but the file"):
        read_trial(path)
    path.write_bytes(data[:700])
    with pytest.raises(
        TrialError, match=r"short\.c3d is truncated or corrupt: its parameter section"
    ):
        read_trial(path)


def test_zero_frames(tmp_path, data_dir):
    data = bytearray((data_dir / "c3d_formats" / "pc_real.c3d").read_bytes())
    first = _header_words(bytes(data))[3]
    data[8:10] = struct.pack("<H", first - 1)  # last frame before the first
    path = tmp_path / "empty.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(TrialError, match="holds no frames"):
        read_trial(path)


@pytest.mark.parametrize(
    "content",
    [np.random.default_rng(3).bytes(4096), b"", b"\x02\x51" + bytes(2000)],
    ids=["random", "empty", "wrong-key"],
)
def test_not_a_c3d_file(tmp_path, content):
    path = tmp_path / "noise.c3d"
    path.write_bytes(content)
    with pytest.raises(TrialError, match="is not a C3D file"):
        read_trial(path)


def test_unknown_processor_byte(tmp_path, data_dir):
    data = bytearray((data_dir / "c3d_formats" / "pc_real.c3d").read_bytes())
    data[(data[0] - 1) * 512 + 3] = 99
    path = tmp_path / "odd.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(TrialError, match="processor type byte is 99"):
        read_trial(path)


def test_unsupported_units(tmp_path):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["C7"]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["in"]
    c3d["data"]["points"] = np.ones((4, 1, 3))
    path = tmp_path / "inches.c3d"
    c3d.write(str(path))
    with pytest.raises(TrialError, match="marker units 'in' are not supported; use mm or m"):
        read_trial(path)


def test_missing_file_and_unknown_extension(tmp_path):
    with pytest.raises(TrialError, match="does not exist"):
        read_trial(tmp_path / "absent.c3d")
    (tmp_path / "trial.csv").write_text("x\n")
    with pytest.raises(TrialError, match=r"unknown extension '.csv'; supported are .c3d, .trc"):
        read_trial(tmp_path / "trial.csv")


def test_a_trial_longer_than_a_c3d_header_counts_is_written_and_read_whole(tmp_path):
    """Regression: past 65,535 frames the header's count wrapped and the file read short."""
    n_frames = 70_000
    markers = np.random.default_rng(3).uniform(-1.0, 1.0, (n_frames, 1, 3))
    markers[66_000] = np.nan
    path = tmp_path / "long.c3d"
    write_c3d(path, Trial("long", ("M",), markers, 100.0))
    back = read_trial(path)
    assert back.n_frames == n_frames
    np.testing.assert_array_equal(back.markers_m, markers.astype(np.float32).astype(np.float64))
