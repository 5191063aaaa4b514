"""Each `exosim` command imports only the libraries it uses.

A command runs in a fresh interpreter, which then lists the modules it holds: the
parser and ``--help`` need none of the scientific libraries, `exosim profile` no
MuJoCo, and a trial the libraries of the outputs it was asked for only.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_trial import _screwing_truth_mot

SCIENTIFIC = (
    "numpy",
    "scipy",
    "mujoco",
    "myo_sim",
    "matplotlib",
    "rerun",
    "foxglove_schemas_protobuf",
    "mcap",
    "ezc3d",
    "dask",
    "distributed",
    "tqdm",
)
"""Libraries that take from tens of milliseconds to a second each to import."""

REVIEW_ONLY = ("rerun", "foxglove_schemas_protobuf", "mcap", "dask", "distributed")
"""Libraries of options a plain trial does not take (--rerun, --mcap, exosim batch)."""

LIST_MODULES = """
import contextlib, io, sys
from exosim.app.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        status = main(sys.argv[1:])
    except SystemExit as exit:  # --help
        status = exit.code
print(status)
names = {".".join(name.split(".")[:depth]) for name in sys.modules for depth in (1, 2)}
print("\\n".join(sorted(names)))
"""


def imported_by(*args: str) -> set[str]:
    """The top-level packages a fresh interpreter holds after ``exosim ARGS``, and their
    subpackages (``scipy.signal``)."""
    run = subprocess.run(
        [sys.executable, "-c", LIST_MODULES, *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    status, *modules = run.stdout.split()
    assert status in ("0", "None"), run.stderr
    return set(modules)


@pytest.mark.parametrize(
    "args",
    [
        ["--help"],
        ["trial", "--help"],
        ["profile", "--help"],
        ["ik", "--help"],
        ["batch", "--help"],
        ["design", "setting", "--help"],
        ["device", "check", "--help"],
        ["design", "device", "--help"],
        ["design", "profile", "--help"],
        ["model", "report", "--help"],
    ],
    ids=" ".join,
)
def test_help_imports_no_scientific_library(args):
    modules = imported_by(*args)
    assert "exosim" in modules and "argparse" in modules  # the listing works
    assert not modules & set(SCIENTIFIC)


def test_profile_imports_no_mujoco(tmp_path):
    modules = imported_by(
        "profile", "--bc-mm", "35", "--ba-mm", "160", "--step-deg", "10", "--out", str(tmp_path)
    )
    assert {"numpy", "matplotlib"} <= modules  # it solves the device and draws its figures
    assert not modules & {"mujoco", "myo_sim", *REVIEW_ONLY}


@pytest.fixture(scope="module")
def short_mot(tmp_path_factory):
    return _screwing_truth_mot(tmp_path_factory.mktemp("mot"), "short", 8.0, 8.5)


def test_a_trial_imports_no_review_library(short_mot, tmp_path, human):
    args = ("trial", str(short_mot), "--support-mode", "ideal", "--quiet", "--out")
    first = imported_by(*args, str(tmp_path / "first"))  # fills the caches: T(θ)'s fit
    assert "mujoco" in first  # the comparison; its figures are drawn by a process of their own
    assert "matplotlib" not in first and (tmp_path / "first" / "gh_forces.png").is_file()
    assert not first & {*REVIEW_ONLY, "scipy.signal", "scipy.stats"}
    modules = imported_by(*args, str(tmp_path / "second"))
    assert not modules & set(REVIEW_ONLY)
    assert "scipy" not in modules  # 0.2-0.3 s: joint angles in the ideal mode need none
    assert (tmp_path / "second" / "report.html").is_file()


def test_a_marker_trial_imports_no_scipy(tmp_path, human):
    trial = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing.c3d"  # has gaps
    args = ("trial", str(trial), "--support-mode", "ideal", "--quiet", "--out")
    first = imported_by(*args, str(tmp_path / "first"))  # fills the caches: the subject's model
    assert not first & {"ezc3d", "scipy.interpolate", "scipy.signal", "scipy.stats"}
    modules = imported_by(*args, str(tmp_path / "second"))
    # the gap filling's spline, the filter and the inverse kinematics' Cholesky solve are
    # exosim's and MuJoCo's; reading a C3D needs no ezc3d
    assert not modules & {"scipy", "ezc3d", *REVIEW_ONLY}
    assert (tmp_path / "second" / "report.html").is_file()
