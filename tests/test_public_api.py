"""Every name a package exports exists, and the device model imports no MuJoCo."""

import importlib
import pkgutil
import subprocess
import sys

import pytest

import exosim.exo


@pytest.mark.parametrize("package", ["exosim", "exosim.model"])
def test_all_names_import(package):
    module = importlib.import_module(package)
    for name in module.__all__:
        assert getattr(module, name) is not None


def test_device_model_does_not_import_mujoco():
    modules = [f"exosim.exo.{m.name}" for m in pkgutil.iter_modules(exosim.exo.__path__)]
    assert "exosim.exo.profile" in modules
    code = f"import sys; import {', '.join(modules)}; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
