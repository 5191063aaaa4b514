"""The review recording, read back with rerun's own reader, and `exosim view`'s refusals."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from exosim.comparison.pipeline import GH_COMPONENTS
from exosim.dynamics.reaction import glenoid_rotation, reaction_in_glenoid
from exosim.errors import TrialError
from exosim.model.device_frames import DeviceFrames
from exosim.review import recording, viewer
from exosim.review.recording import write_review
from exosim.review.scene_frames import FORCE_SCALE_M_PER_N, activation_colors, glenoid_force_world
from tests.review.conftest import N_FRAMES, OCCLUDED


def _device(n_frames: int) -> DeviceFrames:
    chain = np.linspace([-0.1, 0.0, 0.9], [-0.1, 0.0, 1.4], 11)
    cuff = np.array([0.0, -0.2, 1.3])
    return DeviceFrames(
        polylines={"r/back_frame": np.repeat(chain[None], n_frames, axis=0)},
        points={"r/cuff": [cuff[None]] * n_frames},
        forces={
            "r/cuff_force": (np.tile(cuff, (n_frames, 1)), np.tile([0, 0, 50.0], (n_frames, 1)))
        },
    )


def _write(human, trial, path, **options) -> Path:
    comparison, markers, labels = trial
    return write_review(human, comparison, path, markers_m=markers, marker_labels=labels, **options)


def _chunks(path: Path) -> dict[str, list]:
    """Entity path (without the leading /) → its chunks, read back from the file."""
    chunks = defaultdict(list)
    for chunk in RrdReader(path).stream():
        chunks[chunk.entity_path.lstrip("/")].append(chunk)
    return chunks


def _time_rows(chunks: list) -> int:
    return sum(c.num_rows for c in chunks if not c.is_static and "time" in c.timeline_names)


def _static_rows(chunks: list) -> int:
    return sum(c.num_rows for c in chunks if c.is_static)


def _column(chunks: list, component: str) -> tuple[np.ndarray, list]:
    """(times [s], values per row) of a temporal component, in time order."""
    times, values = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if chunk.is_static or component not in batch.schema.names:
            continue
        nanoseconds = batch.column("time").to_numpy().astype(np.int64)  # timedelta64[ns]
        times += list(nanoseconds * 1e-9)
        values += batch.column(component).to_pylist()
    order = np.argsort(times)
    return np.asarray(times)[order], [values[i] for i in order]


def _static(chunks: list, component: str) -> list:
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if chunk.is_static and component in batch.schema.names:
            return batch.column(component).to_pylist()[0]
    raise AssertionError(f"no static {component}")


def _has(chunk, component: str) -> bool:
    return component in chunk.to_record_batch().schema.names


def _mesh_geoms(model: mujoco.MjModel) -> np.ndarray:
    return np.flatnonzero((model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_bodyid > 0))


@pytest.fixture(scope="module")
def every_frame(human, trial, tmp_path_factory):
    """A recording of every frame, with the device's geometry; read back."""
    path = tmp_path_factory.mktemp("review") / "review.rrd"
    _write(human, trial, path, every=1, device=_device(N_FRAMES))
    return path, _chunks(path)


def test_recording_holds_every_entity_once_per_frame(human, trial, every_frame):
    path, chunks = every_frame
    comparison = trial[0]
    model = human.model
    scene = ["markers/measured", "markers/model", "muscles/free", "muscles/exo"]
    scene += [f"glenoid/{c}/{s}" for c in ("free", "exo") for s in ("r", "l")]
    scene += ["device/r/back_frame", "device/r/cuff", "device/r/cuff_force"]
    bodies = {model.body(model.geom_bodyid[g]).name for g in _mesh_geoms(model)}
    assert {"humerus_r", "scapula_l", "2proxph_r"} <= bodies
    scene += [f"body/{rr.escape_entity_path_part(b)}" for b in bodies]
    assert comparison.sides == ("r", "l")
    plots = [f"plots/{q}/{s}" for q in ("shoulder_elevation", "exo_torque") for s in "rl"]
    quantities = ("delt1", *(f"gh_{g}" for g in GH_COMPONENTS))
    plots += [f"plots/{q}/{s}/{c}" for q in quantities for s in "rl" for c in ("free", "exo")]
    for entity in scene + plots:
        assert _time_rows(chunks[entity]) == N_FRAMES, entity
    times, _ = _column(chunks["plots/delt1/r/exo"], "Scalars:scalars")
    np.testing.assert_allclose(times, comparison.kinematics.times_s, atol=1e-9)
    assert len(RrdReader(path).blueprints()) == 1  # the layout travels with the file


def test_meshes_are_static_and_logged_once(human, every_frame):
    _, chunks = every_frame
    model = human.model
    meshes = [e for e, c in chunks.items() if any(_has(x, "Mesh3D:vertex_positions") for x in c)]
    assert len(meshes) == _mesh_geoms(model).size  # one per bone mesh, none of the world's
    for entity in meshes:
        assert entity.startswith("body/") and entity.count("/") == 2
        assert _static_rows(chunks[entity]) == 1 and _time_rows(chunks[entity]) == 0


def test_body_pose_puts_the_mesh_where_mujoco_has_it(human, trial, every_frame):
    """The body's logged transform applied to its static mesh gives MuJoCo's world vertices."""
    _, chunks = every_frame
    model = human.model
    frame = 30
    geom = model.geom("humerus_r").id  # the humerus body's one mesh geom
    vertices = np.array(_static(chunks["body/humerus_r/humerus_r"], "Mesh3D:vertex_positions"))
    _, translations = _column(chunks["body/humerus_r"], "Transform3D:translation")
    _, quaternions = _column(chunks["body/humerus_r"], "Transform3D:quaternion")
    x, y, z, w = quaternions[frame][0]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
    world = vertices @ rot.reshape(3, 3).T + translations[frame][0]

    data = mujoco.MjData(model)
    data.qpos[:] = trial[0].kinematics.qpos[frame]
    mujoco.mj_kinematics(model, data)
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    local = model.mesh_vert[start : start + count]
    expected = local @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]
    np.testing.assert_allclose(world, expected, atol=2e-6)  # float32 in the file


@pytest.mark.parametrize(
    ("frames", "every", "n_3d", "n_plots"),
    [(None, 2, 25, 50), (slice(10, 30), 3, 7, 20), (slice(-5, None), 1, 5, 5)],
)
def test_frames_and_every_choose_what_is_logged(
    human, trial, tmp_path, frames, every, n_3d, n_plots
):
    path = _write(human, trial, tmp_path / "part.rrd", frames=frames, every=every)
    chunks = _chunks(path)
    for entity in ("body/humerus_r", "muscles/exo", "glenoid/free/r", "markers/measured"):
        assert _time_rows(chunks[entity]) == n_3d, entity
    assert _time_rows(chunks["plots/gh_distraction/l/exo"]) == n_plots
    times, _ = _column(chunks["body/humerus_r"], "Transform3D:translation")
    selected = trial[0].kinematics.times_s[frames if frames is not None else slice(None)]
    np.testing.assert_allclose(times, selected[::every], atol=1e-9)


def test_default_every_is_25_hz(human, trial, tmp_path):
    chunks = _chunks(_write(human, trial, tmp_path / "default.rrd"))  # 100 Hz: every 4th
    assert _time_rows(chunks["muscles/free"]) == 13
    assert _time_rows(chunks["plots/shoulder_elevation/r"]) == N_FRAMES


def test_arrow_is_the_glenohumeral_reaction_in_the_world(human, trial, every_frame):
    """Read back, the arrow's vector / scale has the result's glenoid components."""
    _, chunks = every_frame
    comparison = trial[0]
    model = human.model
    data = mujoco.MjData(model)
    for frame in (0, 25, 49):
        data.qpos[:] = comparison.kinematics.qpos[frame]
        mujoco.mj_kinematics(model, data)
        for i, side in enumerate(("r", "l")):
            _, vectors = _column(chunks[f"glenoid/exo/{side}"], "Arrows3D:vectors")
            _, origins = _column(chunks[f"glenoid/exo/{side}"], "Arrows3D:origins")
            force = np.array(vectors[frame][0]) / FORCE_SCALE_M_PER_N
            components = reaction_in_glenoid(model, data, side, force)
            expected = comparison.exo.gh_N[frame, i]
            np.testing.assert_allclose(components, expected, rtol=1e-5, atol=1e-3)
            site = model.site(f"glenoid_{side}").id
            np.testing.assert_allclose(origins[frame][0], data.site_xpos[site], atol=1e-6)


def test_glenoid_force_world_inverts_the_glenoid_components(human):
    model = human.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    for side in ("r", "l"):
        for components in rng.normal(scale=300.0, size=(5, 3)):
            world = glenoid_force_world(glenoid_rotation(model, data, side), components, side)
            back = reaction_in_glenoid(model, data, side, world)
            np.testing.assert_allclose(back, components, rtol=1e-12, atol=1e-9)


def test_muscles_are_labelled_and_coloured_by_activation(trial, every_frame):
    _, chunks = every_frame
    comparison = trial[0]
    labels = _static(chunks["muscles/exo"], "LineStrips3D:labels")
    assert labels == list(comparison.exo.muscles)  # one strip per muscle, in actuator order
    frame, deltoid = 20, comparison.exo.muscles.index("DELT1")
    for condition in ("free", "exo"):
        _, colors = _column(chunks[f"muscles/{condition}"], "LineStrips3D:colors")
        packed = int(colors[frame][deltoid])  # rerun's Rgba32: 0xRRGGBBAA
        rgb = [(packed >> shift) & 255 for shift in (24, 16, 8)]
        activation = getattr(comparison, condition).activations[frame, deltoid]
        assert rgb == activation_colors(activation).tolist()


def test_activation_colours_run_along_viridis_and_clip():
    colors = activation_colors([-0.5, 0.0, 0.5, 1.0, 1.5])
    np.testing.assert_array_equal(
        colors, [[68, 1, 84], [68, 1, 84], [33, 145, 140], [253, 231, 37], [253, 231, 37]]
    )


def test_occluded_markers_are_left_out(trial, every_frame):
    _, chunks = every_frame
    _, labels = _column(chunks["markers/measured"], "Points3D:labels")
    _, positions = _column(chunks["markers/measured"], "Points3D:positions")
    frame, missing = OCCLUDED
    assert missing not in labels[frame] and len(positions[frame]) == len(trial[2]) - 1
    assert labels[frame + 1] == list(trial[2])


def test_refusals_name_the_problem(human, trial, tmp_path):
    comparison, markers, labels = trial
    with pytest.raises(TrialError, match=r"must end in \.rrd"):
        write_review(human, comparison, tmp_path / "review.mcap")
    with pytest.raises(TrialError, match="select none of the trial's 50"):
        write_review(human, comparison, tmp_path / "r.rrd", frames=slice(60, 70))
    with pytest.raises(TrialError, match="every = 0: give 1 or more"):
        write_review(human, comparison, tmp_path / "r.rrd", every=0)
    with pytest.raises(TrialError, match=r"measured markers are \(50, 23, 3\)"):
        write_review(
            human, comparison, tmp_path / "r.rrd", markers_m=markers, marker_labels=labels[:-1]
        )
    with pytest.raises(TrialError, match="'r/cuff' has 49 frames and the trial 50"):
        device = DeviceFrames(points={"r/cuff": [np.zeros((1, 3))] * 49})
        write_review(human, comparison, tmp_path / "r.rrd", device=device)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_no_file(human, trial, tmp_path, monkeypatch):
    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(recording, "_log_plots", fail)
    (tmp_path / "review.rrd").write_bytes(b"RRF2 an older recording")
    with pytest.raises(RuntimeError, match="disk full"):
        _write(human, trial, tmp_path / "review.rrd")
    assert [p.name for p in tmp_path.iterdir()] == ["review.rrd"]
    assert (tmp_path / "review.rrd").read_bytes() == b"RRF2 an older recording"


def test_switched_off_rerun_is_an_error(human, trial, tmp_path, monkeypatch):
    monkeypatch.setenv("RERUN", "off")
    with pytest.raises(TrialError, match="RERUN=off"):
        _write(human, trial, tmp_path / "review.rrd")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def no_spawn(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the viewer must not be started in tests")

    monkeypatch.setattr(subprocess, "Popen", refuse)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="only Linux needs DISPLAY")
def test_view_without_a_display_says_how_to_open_the_file(every_frame, monkeypatch, no_spawn):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = every_frame[0]
    message = viewer.view(path)
    assert message == (
        f"No display here; copy {path} to a machine with rerun (pip install rerun-sdk==0.41.0) "
        "and run `rerun review.rrd`, or open it at https://app.rerun.io."
    )


def test_view_without_a_viewer_says_how_to_open_the_file(every_frame, monkeypatch, no_spawn):
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(viewer, "find_viewer", lambda: None)
    assert viewer.view(every_frame[0]).startswith("No rerun viewer here; copy ")


def test_view_refuses_what_is_not_a_recording(tmp_path, no_spawn):
    with pytest.raises(TrialError, match=r"missing\.rrd does not exist; give a recording"):
        viewer.view(tmp_path / "missing.rrd")
    with pytest.raises(TrialError, match="is a folder"):
        viewer.view(tmp_path)
    (tmp_path / "frames.csv").write_text("time_s\n")
    with pytest.raises(TrialError, match=r"is not a rerun recording \(\.rrd\)"):
        viewer.view(tmp_path / "frames.csv")
    (tmp_path / "empty.rrd").write_bytes(b"")
    with pytest.raises(TrialError, match="does not start like a rerun recording"):
        viewer.view(tmp_path / "empty.rrd")
