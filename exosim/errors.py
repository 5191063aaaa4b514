"""The project's exceptions: each message says what is wrong and what to do."""

__all__ = ["ExosimError", "ModelError", "SettingError", "SolverError", "TrialError"]


class ExosimError(Exception):
    """Base of every error a user can cause; the CLI prints it without a traceback."""


class ModelError(ExosimError):
    """A model or parameter file is invalid (a non-positive stiffness, a missing value)."""


class SettingError(ExosimError):
    """A device setting or sweep is out of the range the device allows."""


class SolverError(ExosimError):
    """A solve did not converge; the message names the case."""


class TrialError(ExosimError):
    """A motion-capture trial cannot be read or used (a truncated file, no shared labels)."""
