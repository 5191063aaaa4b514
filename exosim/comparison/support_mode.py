"""How the device's support reaches the body in a comparison.

Its own module, with no imports, so that the command's parser can offer the choices
without importing the pipeline.
"""

from __future__ import annotations

import enum

__all__ = ["SupportMode"]


class SupportMode(enum.Enum):
    """How the device's support reaches the body."""

    PROFILE = "profile"
    MECHANISM = "mechanism"
    IDEAL = "ideal"
