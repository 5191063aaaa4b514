import pytest

from exosim.model import load_human


@pytest.fixture(scope="session")
def human(tmp_path_factory):
    """The default human model, built once per test session into a private cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("EXOSIM_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
    yield load_human()
    mp.undo()
