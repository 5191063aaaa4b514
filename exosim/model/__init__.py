"""Building the MuJoCo models: the human (MyoArm-based) model, its scaling and markers."""

from exosim.model.cache import load_human, release_human
from exosim.model.coupling import CoupledCoordinates
from exosim.model.glenoid import glenoid_components
from exosim.model.human import HumanModel, HumanOptions, build_human
from exosim.model.markerset import Marker, MarkerSet
from exosim.model.scaling import Subject

__all__ = [
    "CoupledCoordinates",
    "HumanModel",
    "HumanOptions",
    "Marker",
    "MarkerSet",
    "Subject",
    "build_human",
    "glenoid_components",
    "load_human",
    "release_human",
]
