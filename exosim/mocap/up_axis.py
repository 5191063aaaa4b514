"""The axis of a marker file that points up, as the user gives it (`exosim.mocap.vertical`
finds it and turns the file to z-up).

Its own module, with no imports, so that the command's parser can offer the choices
without importing MuJoCo.
"""

from __future__ import annotations

import enum

__all__ = ["UpAxis"]


class UpAxis(enum.Enum):
    """The axis of a marker file that points up."""

    AUTO = "auto"
    Z = "z"
    Y = "y"
    X = "x"
    MINUS_Z = "-z"
    MINUS_Y = "-y"
    MINUS_X = "-x"
