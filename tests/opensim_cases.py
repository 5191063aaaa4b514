"""The OpenSim cases of validation/opensim/, as the tests run them."""

import importlib.util
from pathlib import Path

CASES_DIR = Path(__file__).resolve().parents[1] / "validation" / "opensim"
CASES = ("overhead", "rest", "flexion", "abduction", "rotation", "reach", "across")


def reclined(case: str, folder: Path) -> Path:
    """`case`'s .mot with the trunk reclined as MoBL-ARMS's is, written into `folder`
    (`run_exosim.reclined_copy`)."""
    spec = importlib.util.spec_from_file_location("run_exosim", CASES_DIR / "run_exosim.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.reclined_copy(CASES_DIR / f"{case}.mot", folder)
