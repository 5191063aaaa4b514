"""MCAP store and replay: exact round trips and the Foxglove channel layout."""

import base64
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from exosim.errors import TrialError
from exosim.mocap.io import read_trial
from exosim.mocap.mcap_trial import read_trial_mcap, write_trial_mcap
from exosim.mocap.opensim_files import JointAngles


@pytest.fixture
def angles(synthetic_trial):
    rng = np.random.default_rng(5)
    values = rng.uniform(-1.0, 1.0, size=(synthetic_trial.n_frames, 3))
    values[3, 1] = np.nan
    return JointAngles(
        names=("shoulder_elv", "elv_angle", "pelvis_tx"),
        times_s=synthetic_trial.times_s,
        values=values,
    )


def test_round_trip_is_exact(tmp_path, synthetic_trial, angles):
    path = tmp_path / "synthetic.mcap"
    write_trial_mcap(path, synthetic_trial, joint_angles=angles)
    trial, back = read_trial_mcap(path)
    assert trial.name == "synthetic"
    assert trial.marker_labels == synthetic_trial.marker_labels
    assert trial.rate_hz == synthetic_trial.rate_hz
    assert trial.subject == "Sim"
    expected = synthetic_trial.markers_m.astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(trial.markers_m, expected)  # NaN in the same places
    assert np.isnan(trial.markers_m).sum() == np.isnan(synthetic_trial.markers_m).sum()
    assert trial.analog_labels == synthetic_trial.analog_labels
    assert trial.analog_rate_hz == synthetic_trial.analog_rate_hz
    np.testing.assert_array_equal(trial.analogs, synthetic_trial.analogs)
    assert back is not None
    assert back.names == angles.names
    np.testing.assert_array_equal(back.times_s, angles.times_s)
    np.testing.assert_array_equal(back.values, angles.values)
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic.mcap"]


def test_channels_are_foxglove_point_clouds(tmp_path, synthetic_trial, angles):
    path = tmp_path / "synthetic.mcap"
    write_trial_mcap(path, synthetic_trial, joint_angles=angles)
    with open(path, "rb") as stream:
        messages = list(make_reader(stream).iter_messages())
    topics = [channel.topic for _, channel, _ in messages]
    assert topics.count("/markers") == synthetic_trial.n_frames
    assert topics.count("/markers/labels") == 1
    assert topics.count("/joint_angles") == angles.times_s.size
    assert topics.count("/analogs") == synthetic_trial.analogs.shape[0]
    clouds = [(s, c, m) for s, c, m in messages if c.topic == "/markers"]
    schema, channel, message = clouds[1]
    assert schema.name == "foxglove.PointCloud"
    assert schema.encoding == "jsonschema"
    assert json.loads(schema.data)["title"] == "foxglove.PointCloud"
    assert channel.message_encoding == "json"
    cloud = json.loads(message.data)
    assert cloud["frame_id"] == "world"
    assert cloud["point_stride"] == 12
    assert cloud["fields"] == [
        {"name": "x", "offset": 0, "type": 7},
        {"name": "y", "offset": 4, "type": 7},
        {"name": "z", "offset": 8, "type": 7},
    ]
    assert cloud["pose"]["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    assert cloud["timestamp"] == {"sec": 0, "nsec": 10_000_000}  # frame 1 at 100 Hz
    assert message.log_time == 10_000_000
    points = np.frombuffer(base64.b64decode(cloud["data"]), dtype="<f4").reshape(-1, 3)
    np.testing.assert_array_equal(points, synthetic_trial.markers_m[1].astype(np.float32))
    labels = json.loads(next(m for _, c, m in messages if c.topic == "/markers/labels").data)
    assert labels["labels"] == list(synthetic_trial.marker_labels)
    assert labels["units"] == "m"
    assert labels["rate_hz"] == 100.0
    assert labels["subject"] == "Sim"


def test_without_joint_angles_and_analogs(tmp_path, data_dir):
    source = read_trial(data_dir / "tennis_serve_plugingait_gaps.c3d")
    path = tmp_path / "serve.mcap"
    write_trial_mcap(path, source)
    trial, angles = read_trial_mcap(path)
    assert angles is None
    np.testing.assert_array_equal(trial.markers_m, source.markers_m)  # float32 in the C3D
    assert trial.analogs.shape == (0, 0)
    with open(path, "rb") as stream:
        topics = {channel.topic for _, channel, _ in make_reader(stream).iter_messages()}
    assert topics == {"/markers", "/markers/labels"}


def test_read_trial_dispatches_mcap(tmp_path, synthetic_trial):
    path = tmp_path / "synthetic.mcap"
    write_trial_mcap(path, synthetic_trial)
    assert read_trial(path, subject="Sim").subject == "Sim"
    with pytest.raises(TrialError, match="has no subject 'Bob'; its subject is Sim"):
        read_trial(path, subject="Bob")


def test_not_an_mcap_file(tmp_path):
    path = tmp_path / "noise.mcap"
    path.write_bytes(np.random.default_rng(0).bytes(1000))
    with pytest.raises(TrialError, match="is not a readable trial MCAP: it is truncated, corrupt"):
        read_trial_mcap(path)


@pytest.mark.parametrize("keep", [0.5, 0.01, 0.0])
def test_truncated_mcap(tmp_path, synthetic_trial, keep):
    path = tmp_path / "synthetic.mcap"
    write_trial_mcap(path, synthetic_trial)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(TrialError, match="is not a readable trial MCAP"):
        read_trial_mcap(path)


def test_mcap_without_labels(tmp_path):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        channel = writer.register_channel("/other", "json", 0)
        writer.add_message(channel, log_time=0, data=b"{}", publish_time=0)
        writer.finish()
    with pytest.raises(TrialError, match="has no /markers/labels message"):
        read_trial_mcap(path)


def test_missing_mcap(tmp_path):
    with pytest.raises(TrialError, match="does not exist"):
        read_trial_mcap(tmp_path / "absent.mcap")
