"""The composed-model cache: a cached model is the fresh build's, a damaged entry is rebuilt."""

import dataclasses
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

import exosim.exo
from exosim.comparison.pipeline import SupportMode as TrialMode
from exosim.comparison.pipeline import TrialSettings, compare
from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot
from exosim.model import HumanOptions, Subject
from exosim.model import cache as human_cache
from exosim.model import composed_cache as cache_module
from exosim.model.compose import BeltStiffness, ComposeOptions, build_composed
from exosim.model.composed_cache import composed_key, load_composed
from exosim.model.device import DeviceOptions, SupportMode

SETTING = DeviceSetting.from_mm(35.0, 160.0)  # TrialSettings' default
OPTIONS = ComposeOptions(device=DeviceOptions(support_mode=SupportMode.PROFILE))
TRUTH = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing_truth.mot"


@pytest.fixture(scope="module")
def entry(tmp_path_factory):
    """(a fresh build_composed, the model loaded from the disk cache, the entry's path).

    The entry is written by load_composed, which starts from the human spec kept by
    the process; the fresh build makes its own.
    """
    folder = tmp_path_factory.mktemp("composed_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EXOSIM_CACHE_DIR", str(folder))
        mp.setattr(cache_module, "_memory", {})
        load_composed(SETTING, OPTIONS)  # nothing cached: builds and writes
        cache_module._memory.clear()
        cached = load_composed(SETTING, OPTIONS)
    fresh = dataclasses.replace(build_composed(SETTING, OPTIONS), spec=None)
    key = composed_key(SETTING, OPTIONS, load_parameters())
    return fresh, cached, folder / "models" / f"composed-{key}.bin"


def _model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    return {
        name: getattr(model, name)
        for name in dir(model)
        if not name.startswith("_") and isinstance(getattr(model, name), np.ndarray)
    }


def _assert_same_model(ours: mujoco.MjModel, theirs: mujoco.MjModel) -> None:
    arrays = _model_arrays(theirs)
    assert {"body_pos", "jnt_axis", "eq_data", "site_pos"} <= set(arrays)
    assert set(_model_arrays(ours)) == set(arrays)
    for name, value in arrays.items():
        np.testing.assert_array_equal(getattr(ours, name), value, err_msg=name)
    sizes = ("nq", "nv", "nu", "nbody", "njnt", "ntendon", "nwrap", "neq", "nmesh", "nmocap")
    assert [getattr(ours, n) for n in sizes] == [getattr(theirs, n) for n in sizes]


@pytest.mark.parametrize("which", ["model", "device_model", "human_model"])
def test_the_cached_models_are_the_fresh_builds_array_for_array(entry, which):
    # The composed model (read when first asked for), the device alone and the human.
    fresh, cached, _ = entry
    _assert_same_model(getattr(cached, which), getattr(fresh, which))
    assert cached.model.nq > cached.human_nq > 0
    assert cached.device_model.nq == cached.model.nq - cached.human_nq
    assert {"wrap_type", "actuator_gainprm"} <= set(_model_arrays(cached.model))


def test_the_cached_layout_is_the_fresh_builds(entry):
    fresh, cached, _ = entry
    assert cached.spec is None
    for field in dataclasses.fields(fresh):
        if field.name in ("device_model", "human_model", "spec", "load_model"):
            continue
        ours, theirs = getattr(cached, field.name), getattr(fresh, field.name)
        if isinstance(theirs, np.ndarray):
            np.testing.assert_array_equal(ours, theirs)
        elif dataclasses.is_dataclass(theirs):
            for inner in dataclasses.fields(theirs):
                np.testing.assert_array_equal(
                    getattr(ours, inner.name), getattr(theirs, inner.name), err_msg=inner.name
                )
        else:
            assert ours == theirs, field.name


def test_a_trial_gives_identical_results_on_the_cached_model(entry, human, monkeypatch):
    fresh, cached, _ = entry
    truth = read_mot(TRUTH)
    frames = (truth.times_s >= 8.0) & (truth.times_s < 8.2)
    angles = JointAngles(truth.names, truth.times_s[frames], truth.values[frames])
    kinematics = kinematics_from_angles(human, angles)
    settings = TrialSettings(support_mode=TrialMode.PROFILE)
    key = composed_key(SETTING, dataclasses.replace(OPTIONS, human=human.options), fresh.params)
    monkeypatch.setattr(cache_module, "_build", _no_build)
    results = []
    for composed in (fresh, cached):
        monkeypatch.setattr(cache_module, "_memory", {key: composed})
        results.append(compare(human, kinematics, "held", settings))
    built, loaded = results
    assert not built.device_flagged.any()
    for name in ("activations", "gh_N", "exo_torque_Nm"):
        np.testing.assert_array_equal(getattr(loaded.exo, name), getattr(built.exo, name))


def _no_build(*args, **kwargs):
    raise AssertionError("the composed model was built, not taken from the cache")


def test_a_worn_trial_reads_the_small_file_only(entry, tmp_path, monkeypatch):
    # The composed model's file is read when the composed model is asked for, not before.
    _, _, original = entry
    folder = tmp_path / "models"
    folder.mkdir()
    shutil.copyfile(original, folder / original.name)
    full = original.with_suffix(".full.bin")
    assert full.stat().st_size > 50 * original.stat().st_size
    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache_module, "_memory", {})
    monkeypatch.setattr(cache_module, "_build", _no_build)
    composed = load_composed(SETTING, OPTIONS)
    assert composed.device_model.nbody < 60
    shutil.copyfile(full, folder / full.name)
    assert composed.model.nbody > composed.device_model.nbody


def _flip_model_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[-1000] ^= 0x01
    path.write_bytes(bytes(data))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:-1000])


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _header_only(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:20])


@pytest.mark.parametrize("damage", [_flip_model_byte, _truncate, _empty, _header_only])
@pytest.mark.parametrize("damaged", ["entry", "composed model"])
def test_a_damaged_entry_is_rebuilt_and_replaced(entry, tmp_path, monkeypatch, damage, damaged):
    fresh, _, original = entry
    path = tmp_path / "models" / original.name
    full = path.with_suffix(".full.bin")
    path.parent.mkdir()
    shutil.copyfile(original, path)
    shutil.copyfile(original.with_suffix(".full.bin"), full)
    damage(path if damaged == "entry" else full)
    builds = []

    def build(setting, options, params):
        builds.append(setting)
        return dataclasses.replace(fresh, spec=mujoco.MjSpec())

    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache_module, "_memory", {})
    monkeypatch.setattr(cache_module, "_build", build)
    assert load_composed(SETTING, OPTIONS).model is fresh.model
    assert builds == [SETTING]
    key = original.stem.removeprefix("composed-")
    cached = cache_module._read_entry(path, key)
    assert cached is not None  # replaced by a whole entry
    monkeypatch.setattr(cache_module, "_build", _no_build)
    _assert_same_model(cached.model, fresh.model)
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name, full.name]  # no temporary


def test_an_entry_for_another_key_is_not_used(entry, tmp_path, monkeypatch):
    _, _, original = entry
    other = composed_key(DeviceSetting.from_mm(50.0, 160.0), OPTIONS, load_parameters())
    path = tmp_path / "models" / f"composed-{other}.bin"
    path.parent.mkdir()
    shutil.copyfile(original, path)
    assert cache_module._read_entry(path, other) is None
    assert cache_module._read_entry(original, original.stem.removeprefix("composed-")) is not None


def test_the_key_follows_every_input(tmp_path, monkeypatch):
    params = load_parameters()
    base = composed_key(SETTING, OPTIONS, params)
    assert (
        composed_key(
            DeviceSetting.from_mm(35.0, 160.0),
            ComposeOptions(device=DeviceOptions(support_mode="profile")),
            load_parameters(),
        )
        == base
    )
    variants = [
        (DeviceSetting.from_mm(35.0, 170.0), OPTIONS, params),
        (SETTING, dataclasses.replace(OPTIONS, device=DeviceOptions()), params),
        (SETTING, dataclasses.replace(OPTIONS, belt=BeltStiffness(yaw_Nm_per_rad=5.0)), params),
        (SETTING, dataclasses.replace(OPTIONS, frame_lateral_m=0.09), params),
        (
            SETTING,
            dataclasses.replace(OPTIONS, human=HumanOptions(subject=Subject(height_m=1.8))),
            params,
        ),
        (SETTING, OPTIONS, dataclasses.replace(params, EI_Nm2=params.EI_Nm2 * (1 + 1e-12))),
    ]
    keys = {composed_key(*variant) for variant in variants}
    assert base not in keys and len(keys) == len(variants)
    exo = tmp_path / "exo"
    shutil.copytree(Path(exosim.exo.__file__).parent, exo)
    monkeypatch.setattr(exosim.exo, "__file__", str(exo / "__init__.py"))
    assert composed_key(SETTING, OPTIONS, params) == base
    with open(exo / "profile.py", "a") as source:
        source.write("\n# changed\n")
    assert composed_key(SETTING, OPTIONS, params) != base


def test_the_human_spec_is_built_once_and_handed_out_as_copies(monkeypatch):
    builds = []

    def build(options):
        builds.append(options)
        spec = mujoco.MjSpec()
        spec.worldbody.add_body(name="pelvis_of_" + str(options.subject.height_m))
        return spec, None

    monkeypatch.setattr(human_cache, "build_human_spec", build)
    monkeypatch.setattr(human_cache, "_last_spec", {})
    first = human_cache.human_spec(HumanOptions())
    first.worldbody.add_body(name="device")  # composing changes the copy only
    second = human_cache.human_spec(HumanOptions())
    assert builds == [HumanOptions()]
    assert [b.name for b in second.bodies] == ["world", "pelvis_of_1.75"]
    tall = HumanOptions(subject=Subject(height_m=1.9))
    human_cache.human_spec(tall)
    human_cache.human_spec(HumanOptions())
    assert builds == [HumanOptions(), tall, HumanOptions()]  # only the last one is kept


def test_memory_keeps_the_two_models_used_last(entry, tmp_path, monkeypatch):
    fresh, _, _ = entry
    builds = []

    def build(setting, options, params):
        builds.append(setting.ba_m)
        return fresh

    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache_module, "_memory", {})
    monkeypatch.setattr(cache_module, "_build", build)
    monkeypatch.setattr(cache_module, "_read_entry", lambda path, key: None)
    monkeypatch.setattr(cache_module, "_write_entry", lambda path, key, composed: None)
    a, b, c = (DeviceSetting.from_mm(35.0, ba) for ba in (160.0, 170.0, 180.0))
    for setting in (a, b, a, c, a, b):
        load_composed(setting, OPTIONS)
    assert builds == [0.16, 0.17, 0.18, 0.17]  # b was the least recently used when c came
    assert len(cache_module._memory) == 2
