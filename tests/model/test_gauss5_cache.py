"""The disk cache of a setting's T(θ): equal to a fresh fit, rebuilt when damaged."""

import json

import numpy as np
import pytest

from exosim.exo.params import load_parameters
from exosim.exo.profile import setting_gauss5
from exosim.exo.skelex import DeviceSetting
from exosim.model.gauss5_cache import cached_setting_gauss5, gauss5_key


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EXOSIM_CACHE_DIR", str(tmp_path))
    cached_setting_gauss5.cache_clear()
    yield tmp_path / "models"
    cached_setting_gauss5.cache_clear()


def _equal(a, b):
    for name in ("a_Nm", "b_deg", "c_deg"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.rms_error_Nm, a.max_error_Nm) == (b.rms_error_Nm, b.max_error_Nm)


def test_cached_equals_fresh_and_damage_is_rebuilt(cache):
    setting, params = DeviceSetting.from_mm(30, 180), load_parameters()
    fresh = setting_gauss5(setting, params)
    first = cached_setting_gauss5(setting, params)
    entry = cache / f"gauss5-{gauss5_key(setting, params)}.json"
    assert entry.is_file()
    _equal(first, fresh)
    cached_setting_gauss5.cache_clear()
    _equal(cached_setting_gauss5(setting, params), fresh)  # read back from the file

    entry.write_text("{not json", encoding="utf-8")
    cached_setting_gauss5.cache_clear()
    _equal(cached_setting_gauss5(setting, params), fresh)
    assert json.loads(entry.read_text(encoding="utf-8"))["key"] == gauss5_key(setting, params)


def test_another_key_is_not_read(cache):
    setting, params = DeviceSetting.from_mm(30, 180), load_parameters()
    other = params.with_values(EI_Nm2=params.EI_Nm2 * 1.1)
    assert gauss5_key(setting, other) != gauss5_key(setting, params)
    cached_setting_gauss5(setting, params)
    entry = cache / f"gauss5-{gauss5_key(setting, params)}.json"
    # an entry of the stiffer frame stored under this key's name is not believed
    stiffer = setting_gauss5(setting, other)
    data = {"key": gauss5_key(setting, other), "terms": stiffer.terms()}
    data |= {"rms_error_Nm": stiffer.rms_error_Nm, "max_error_Nm": stiffer.max_error_Nm}
    entry.write_text(json.dumps(data), encoding="utf-8")
    cached_setting_gauss5.cache_clear()
    _equal(cached_setting_gauss5(setting, params), setting_gauss5(setting, params))
