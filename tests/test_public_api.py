"""Every name a package exports exists, and the device model imports no MuJoCo."""

import importlib
import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    "package", ["exosim", "exosim.exo", "exosim.mocap", "exosim.model", "exosim.review"]
)
def test_all_names_import(package):
    module = importlib.import_module(package)
    for name in module.__all__:
        assert getattr(module, name) is not None


def test_device_model_does_not_import_mujoco():
    code = "import sys, exosim.exo; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
