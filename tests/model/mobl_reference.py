"""Where tests find the MoBL-ARMS reference folder, and the mark that skips without it."""

from pathlib import Path

import pytest

REFERENCE_DIR = Path(__file__).resolve().parents[3] / "shared" / "reference" / "mobl-arms"
needs_reference = pytest.mark.skipif(
    not REFERENCE_DIR.is_dir(), reason="MoBL-ARMS reference folder absent"
)
