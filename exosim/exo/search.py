"""How the calibration searches (`exosim.exo.calibrate`).

Its own module, with no imports, so that the command's parser can offer the choices
without importing SciPy's optimisers.
"""

from __future__ import annotations

import enum

__all__ = ["Search"]


class Search(enum.Enum):
    """How calibrate() searches."""

    LOCAL = "local"
    """Nelder–Mead from `exosim.exo.calibrate.INITIAL_GUESS` (minutes)."""
    GLOBAL = "global"
    """Seeded differential evolution over the bounds, then Nelder–Mead (tens of minutes)."""
