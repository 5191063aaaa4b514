"""The Foxglove scene, read back with mcap's reader and decoded with the schemas it stores."""

from __future__ import annotations

import csv
import dataclasses
import json
from collections import defaultdict
from pathlib import Path

import foxglove_schemas_protobuf.SceneUpdate_pb2  # noqa: F401  (the official definitions)
import mujoco
import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, unknown_fields
from mcap.reader import make_reader

from exosim.app.cli import main
from exosim.dynamics.reaction import reaction_in_glenoid
from exosim.errors import TrialError
from exosim.mocap.opensim_files import JointAngles, read_mot, write_mot
from exosim.review import foxglove_scene
from exosim.review.foxglove_messages import rotation_from_x
from exosim.review.foxglove_scene import SERIES_SCHEMA, TOPICS, write_foxglove_scene
from exosim.review.scene_frames import FORCE_SCALE_M_PER_N, activation_colors
from tests.review.conftest import MOCAP_DIR, N_FRAMES, OCCLUDED

EVERY = 5
SHOWN = np.arange(0, N_FRAMES, EVERY)


def _write(human, trial, path, **options) -> Path:
    comparison, markers, labels = trial
    return write_foxglove_scene(
        human, comparison, path, markers_m=markers, marker_labels=labels, **options
    )


def _message_class(schema):
    """The message class built from the schema the file stores, in a pool of its own."""
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _read(path: Path):
    """(summary, topic → [(log_time, publish_time, message)]), protobuf decoded with the
    file's own schemas, JSON parsed."""
    messages = defaultdict(list)
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        classes = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                decoded = json.loads(message.data)
            else:
                if schema.id not in classes:
                    classes[schema.id] = _message_class(schema)
                decoded = classes[schema.id].FromString(message.data)
                assert not unknown_fields.UnknownFieldSet(decoded), channel.topic
                assert decoded.SerializeToString() == message.data, channel.topic
            messages[channel.topic].append((message.log_time, message.publish_time, decoded))
    return summary, messages


@pytest.fixture(scope="module")
def scene(human, trial, tmp_path_factory):
    path = _write(human, trial, tmp_path_factory.mktemp("scene") / "scene.mcap", every=EVERY)
    return path, *_read(path)


def test_every_schema_is_foxglove_s_own_and_every_topic_is_counted(trial, scene):
    path, summary, _ = scene
    official = descriptor_pool.Default()
    by_topic = {channel.topic: channel for channel in summary.channels.values()}
    assert set(by_topic) == {*TOPICS, "/series"}
    counts = summary.statistics.channel_message_counts
    for topic, message in TOPICS.items():
        channel = by_topic[topic]
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf")
        assert schema.name == message.DESCRIPTOR.full_name
        assert schema.name.startswith("foxglove.")
        for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            expected = descriptor_pb2.FileDescriptorProto()
            official.FindFileByName(file.name).CopyToProto(expected)
            assert file == expected, file.name
        assert counts[channel.id] == SHOWN.size, topic
    series = by_topic["/series"]
    assert series.message_encoding == "json"
    assert summary.schemas[series.schema_id].name == "exosim.TrialSeries"
    assert json.loads(summary.schemas[series.schema_id].data) == SERIES_SCHEMA
    assert counts[series.id] == N_FRAMES
    assert path.stat().st_size < 400_000


def test_times_are_the_trial_s_in_nanoseconds(trial, scene):
    comparison = trial[0]
    _, _, messages = scene
    times_ns = np.rint(comparison.kinematics.times_s * 1e9).astype(int)
    for topic, rows in messages.items():
        log = [r[0] for r in rows]
        assert log == [r[1] for r in rows], topic  # publish time = log time
        assert log == list(times_ns if topic == "/series" else times_ns[SHOWN]), topic
        for log_time, _, message in rows:
            stamps = _timestamps(message)
            assert stamps and all(s == log_time for s in stamps), topic


def _timestamps(message) -> list[int]:
    """Every ``timestamp`` in a message (nanoseconds), or its JSON ``time_s``."""
    if isinstance(message, dict):
        return [round(message["time_s"] * 1e9)]
    if hasattr(message, "transforms"):
        return [t.timestamp.ToNanoseconds() for t in message.transforms]
    if hasattr(message, "entities"):
        items = [*message.entities, *message.deletions]
        return [item.timestamp.ToNanoseconds() for item in items]
    return [message.timestamp.ToNanoseconds()]


def test_frames_and_bones_are_the_model_s_bodies(human, trial, scene):
    comparison = trial[0]
    _, _, messages = scene
    model = human.model
    data = mujoco.MjData(model)
    for (_, _, transforms), (_, _, skeleton), frame in zip(
        messages["/tf"], messages["/skeleton"], SHOWN, strict=True
    ):
        data.qpos[:] = comparison.kinematics.qpos[frame]
        mujoco.mj_kinematics(model, data)
        poses = {}
        for t in transforms.transforms:
            body = model.body(t.child_frame_id).id
            assert t.parent_frame_id == "world"
            translation = [t.translation.x, t.translation.y, t.translation.z]
            np.testing.assert_allclose(translation, data.xpos[body], atol=1e-12)
            xyzw = np.array([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])
            np.testing.assert_allclose(xyzw, data.xquat[body][[1, 2, 3, 0]], atol=1e-12)
            poses[t.child_frame_id] = translation
        assert {"humerus_r", "humerus_l", "ulna_l", "scapula_r", "torso"} <= set(poses)
        (bones,) = skeleton.entities
        (line,) = bones.lines
        assert line.type == line.LINE_LIST and len(line.points) == 2 * (len(poses) - 1)
        ends = np.array([[p.x, p.y, p.z] for p in line.points]).reshape(-1, 2, 3)
        for parent, child in (("scapula_r", "humerus_r"), ("humerus_l", "ulna_l")):
            bone = np.array([poses[parent], poses[child]])
            assert np.abs(ends - bone).max(axis=(1, 2)).min() < 1e-12, (parent, child)


def test_muscles_are_coloured_by_their_activation_in_each_condition(human, trial, scene):
    comparison = trial[0]
    _, _, messages = scene
    model = human.model
    data = mujoco.MjData(model)
    deltoid = model.tendon(model.actuator("DELT1_l").trnid[0]).id
    for condition in ("free", "exo"):
        result = getattr(comparison, condition)
        for (_, _, update), frame in zip(messages[f"/muscles/{condition}"], SHOWN, strict=True):
            entities = {e.id: e for e in update.entities}
            assert set(entities) == set(result.muscles)
            for name in ("DELT1", "DELT1_l", "SUPSP", "TRIlong_l"):
                activation = result.activations[frame, result.muscles.index(name)]
                entity = entities[name]
                assert entity.frame_id == "world"
                assert float(entity.metadata[0].value) == pytest.approx(activation, abs=5e-4)
                rgb = activation_colors(activation) / 255
                for line in entity.lines:
                    assert line.type == line.LINE_STRIP
                    np.testing.assert_allclose([line.color.r, line.color.g, line.color.b], rgb)
            data.qpos[:] = comparison.kinematics.qpos[frame]
            mujoco.mj_fwdPosition(model, data)
            start = data.ten_wrapadr[deltoid]
            first = entities["DELT1_l"].lines[0].points[0]
            np.testing.assert_allclose(
                [first.x, first.y, first.z], data.wrap_xpos.reshape(-1, 3)[start], atol=1e-12
            )


def test_the_arrows_are_the_glenohumeral_reaction(human, trial, scene):
    comparison = trial[0]
    _, _, messages = scene
    model = human.model
    data = mujoco.MjData(model)
    for condition in ("free", "exo"):
        result = getattr(comparison, condition)
        for (_, _, update), frame in zip(messages[f"/gh_force/{condition}"], SHOWN, strict=True):
            data.qpos[:] = comparison.kinematics.qpos[frame]
            mujoco.mj_kinematics(model, data)
            assert sorted(e.id for e in update.entities) == ["l", "r"]
            for entity in update.entities:
                side = entity.id
                (arrow,) = entity.arrows
                gh_N = result.gh_N[frame, "rl".index(side)]
                length_m = arrow.shaft_length + arrow.head_length
                assert length_m == pytest.approx(np.linalg.norm(gh_N) * FORCE_SCALE_M_PER_N)
                direction = _x_axis(arrow.pose.orientation)
                force_world = direction * length_m / FORCE_SCALE_M_PER_N
                np.testing.assert_allclose(
                    reaction_in_glenoid(model, data, side, force_world), gh_N, atol=1e-6
                )
                origin = arrow.pose.position
                site = data.site_xpos[model.site(f"glenoid_{side}").id]
                np.testing.assert_allclose([origin.x, origin.y, origin.z], site, atol=1e-12)


def _x_axis(q) -> np.ndarray:
    """The unit quaternion's image of +x (it must be of unit length)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    assert np.isclose(x * x + y * y + z * z + w * w, 1.0)
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def test_the_markers_are_the_visible_ones_in_float32(trial, scene):
    _, markers, _ = trial
    _, _, messages = scene
    for (_, _, cloud), frame in zip(messages["/markers"], SHOWN, strict=True):
        assert cloud.frame_id == "world" and cloud.point_stride == 12
        assert [(f.name, f.offset, f.type) for f in cloud.fields] == [
            (axis, 4 * k, cloud.fields[0].FLOAT32) for k, axis in enumerate("xyz")
        ]
        points = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)
        visible = markers[frame][np.isfinite(markers[frame]).all(axis=1)]
        np.testing.assert_array_equal(points, visible.astype(np.float32))
    assert all(len(c.data) == 12 * markers.shape[1] for _, _, c in messages["/markers/model"])


def test_an_occluded_marker_is_left_out_of_its_frame(human, trial, tmp_path):
    frame, label = OCCLUDED
    path = _write(human, trial, tmp_path / "one.mcap", frames=slice(frame, frame + 1))
    ((_, _, cloud),) = _read(path)[1]["/markers"]
    labels = list(trial[2])
    points = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)
    kept = [k for k in range(len(labels)) if labels[k] != label]
    np.testing.assert_array_equal(points, trial[1][frame, kept].astype(np.float32))


def test_the_device_is_drawn_where_its_equilibrium_puts_it(human, trial, scene):
    comparison = trial[0]
    device = comparison.device
    _, _, messages = scene
    links = None
    for (_, _, update), frame in zip(messages["/device"], SHOWN, strict=True):
        entities = {e.id: e for e in update.entities}
        assert set(entities) == {
            *(f"{s}/{part}" for s in "rl" for part in ("back_frame", "shoulder_element")),
            *(f"{s}/{part}" for s in "rl" for part in ("arm_link", "cuff", "cuff_force")),
            "belt",
        }  # profile mode: no cable
        frame_line = entities["r/back_frame"].lines[0]
        points = np.array([[p.x, p.y, p.z] for p in frame_line.points])
        assert len(points) == len(device.polylines["r/back_frame"][frame])
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        links = lengths if links is None else links
        np.testing.assert_allclose(lengths, links, atol=1e-9)  # rigid links, moving hinges
        sphere = entities["r/cuff"].spheres[0].pose.position
        cuff = device.points["r/cuff"][frame][0]
        np.testing.assert_allclose([sphere.x, sphere.y, sphere.z], cuff, atol=1e-12)
        (arrow,) = entities["l/cuff_force"].arrows
        force = device.forces["l/cuff_force"][1][frame]
        assert arrow.shaft_length + arrow.head_length == pytest.approx(
            np.linalg.norm(force) * FORCE_SCALE_M_PER_N
        )


def test_the_series_hold_every_frame_of_both_conditions(trial, scene):
    comparison = trial[0]
    _, _, messages = scene
    free, exo = comparison.free, comparison.exo
    properties = SERIES_SCHEMA["properties"]
    for frame, (_, _, series) in enumerate(messages["/series"]):
        assert set(series) == set(properties)
        assert series["time_s"] == comparison.kinematics.times_s[frame]
        for i, side in enumerate("rl"):
            assert series["shoulder_flexion_deg"][side] == free.shoulder_elevation_deg[frame, i]
            assert series["exo_torque_Nm"][side] == exo.exo_torque_Nm[frame, i]
            for name, result in (("free", free), ("exo", exo)):
                delt1 = result.activations[frame, result.muscles.index(f"DELT1{'_l' * i}")]
                assert series["delt1"][name][side] == delt1
                magnitude = series["gh_force_N"][name][side]
                assert magnitude == pytest.approx(np.linalg.norm(result.gh_N[frame, i]))


def test_a_failed_frame_deletes_its_arrow_and_plots_null(human, trial, tmp_path):
    comparison = trial[0]
    gh_N = comparison.exo.gh_N.copy()
    gh_N[SHOWN[1], 0] = np.nan
    activations = comparison.exo.activations.copy()
    activations[SHOWN[1], comparison.exo.muscles.index("DELT1")] = np.nan
    exo = dataclasses.replace(comparison.exo, gh_N=gh_N, activations=activations)
    failed = dataclasses.replace(comparison, exo=exo)
    path = write_foxglove_scene(human, failed, tmp_path / "failed.mcap", every=EVERY)
    _, messages = _read(path)
    update = messages["/gh_force/exo"][1][2]
    assert [e.id for e in update.entities] == ["l"]
    assert [(d.id, d.type) for d in update.deletions] == [("r", update.deletions[0].MATCHING_ID)]
    series = messages["/series"][SHOWN[1]][2]
    assert series["gh_force_N"]["exo"]["r"] is None and series["delt1"]["exo"]["r"] is None


def test_refusals_and_a_failure_leave_nothing_written(human, trial, tmp_path, monkeypatch):
    comparison, markers, labels = trial
    with pytest.raises(TrialError, match=r"must end in \.mcap"):
        write_foxglove_scene(human, comparison, tmp_path / "scene.rrd")
    with pytest.raises(TrialError, match=r"measured markers are \(50, 2, 3\)"):
        write_foxglove_scene(
            human, comparison, tmp_path / "s.mcap", markers_m=markers[:, :2], marker_labels=labels
        )
    times_s = comparison.kinematics.times_s - 9.0
    early = dataclasses.replace(
        comparison, kinematics=dataclasses.replace(comparison.kinematics, times_s=times_s)
    )
    with pytest.raises(TrialError, match="starts at -1 s; MCAP's times cannot be negative"):
        write_foxglove_scene(human, early, tmp_path / "s.mcap")

    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(foxglove_scene, "_device_update", fail)
    (tmp_path / "scene.mcap").write_bytes(b"an older scene")
    with pytest.raises(RuntimeError, match="disk full"):
        _write(human, trial, tmp_path / "scene.mcap")
    assert (tmp_path / "scene.mcap").read_bytes() == b"an older scene"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.mcap"]


def test_the_trial_command_writes_the_scene_beside_its_tables(tmp_path, capsys):
    truth = read_mot(MOCAP_DIR / "overhead_screwing_truth.mot")
    keep = (truth.times_s >= 8.0 - 1e-9) & (truth.times_s < 8.3)
    mot = tmp_path / "held.mot"
    write_mot(
        mot, JointAngles(names=truth.names, times_s=truth.times_s[keep], values=truth.values[keep])
    )
    out, path = tmp_path / "out", tmp_path / "scenes" / "held.mcap"
    args = ["trial", mot, "--support-mode", "ideal", "--out", out, "--mcap", path]
    assert main([str(a) for a in [*args, "--mcap-every", "10", "--quiet"]]) == 0
    assert (
        "wrote 8 files" in capsys.readouterr().out
    )  # 7 in the folder (report.html among them), the scene
    summary, messages = _read(path)
    assert "/device" not in {c.topic for c in summary.channels.values()}  # ideal: no device
    assert "/markers" not in messages  # a .mot has no measured markers
    assert len(messages["/muscles/exo"]) == 3 and len(messages["/series"]) == 30
    for condition in ("free", "exo"):
        with (out / f"frames_{condition}.csv").open() as stream:
            rows = list(csv.DictReader(stream))
        for row, (_, _, series) in zip(rows, messages["/series"], strict=True):
            assert series["time_s"] == pytest.approx(float(row["time_s"]), abs=1e-4)
            assert series["delt1"][condition]["l"] == pytest.approx(float(row["DELT1_l"]), abs=1e-6)
            gh = series["gh_force_N"][condition]
            assert gh["r"] == pytest.approx(float(row["gh_magnitude_N"]), abs=1e-3)
            assert gh["l"] == pytest.approx(float(row["gh_l_magnitude_N"]), abs=1e-3)
            flexion = series["shoulder_flexion_deg"]["r"]
            assert flexion == pytest.approx(float(row["shoulder_flexion_deg"]), abs=1e-4)
            if condition == "exo":
                torque = series["exo_torque_Nm"]["l"]
                assert torque == pytest.approx(float(row["exo_torque_l_Nm"]), abs=1e-4)


def test_an_arrow_turns_x_onto_any_direction():
    rng = np.random.default_rng(7)
    vectors = [*rng.normal(size=(20, 3)), np.array([-2.0, 0.0, 0.0]), np.array([0.0, 0.0, 3.0])]
    for vector in vectors:
        quaternion = rotation_from_x(vector)
        q = type("Quaternion", (), dict(zip("xyzw", quaternion, strict=True)))
        np.testing.assert_allclose(_x_axis(q), vector / np.linalg.norm(vector), atol=1e-12)
    np.testing.assert_array_equal(rotation_from_x(np.zeros(3)), [0.0, 0.0, 0.0, 1.0])
