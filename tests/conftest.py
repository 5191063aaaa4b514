"""Fixtures shared by every test: a private model cache and the default human model."""

import os

import pytest

from exosim.model import load_human


@pytest.fixture(scope="session", autouse=True)
def _private_model_cache(tmp_path_factory):
    """Compiled models go to a folder of this test run, not the user's cache.

    The test processes of one run (pytest-xdist's workers) share the folder, so that a
    model one of them built the others load; the cache writes each file under a
    temporary name and renames it into place, so that two builds of one model do not
    clash.
    """
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the run's folder, above each worker's own
    folder = base / "model-cache"
    folder.mkdir(exist_ok=True)
    mp = pytest.MonkeyPatch()
    mp.setenv("EXOSIM_CACHE_DIR", str(folder))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def human():
    """The default human model, built once per test session."""
    return load_human()
