"""Fixtures shared by every test: a private model cache and the default human model."""

import pytest

from exosim.model import load_human


@pytest.fixture(scope="session", autouse=True)
def _private_model_cache(tmp_path_factory):
    """Compiled models go to a folder of this session, not the user's cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("EXOSIM_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def human():
    """The default human model, built once per test session."""
    return load_human()
