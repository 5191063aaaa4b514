"""exosim: an open human–exoskeleton musculoskeletal simulator."""

from exosim.errors import ExosimError, ModelError, SettingError, SolverError

__all__ = ["ExosimError", "ModelError", "SettingError", "SolverError"]
__version__ = "0.1.0"
