"""The recruitment criterion of static optimisation (`exosim.dynamics.recruitment`).

Its own module, with no imports, so that the command's parser can offer the choices
without importing SciPy and the solvers.
"""

from __future__ import annotations

import enum

__all__ = ["Criterion"]


class Criterion(enum.Enum):
    """The recruitment criterion."""

    POLY3 = "poly3"
    POLY2 = "poly2"
    MINMAX = "minmax"
