"""The Skelex 360 device model: co-rotational beam, closed chain, support profile.

Pure numerics (numpy, scipy); no MuJoCo.
"""

from exosim.exo.beam import BeamSolution, CoRotationalBeam, Support
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, SupportProfile, fit_gauss5, support_profile
from exosim.exo.skelex import ChainState, DeviceSetting, SkelexChain

__all__ = [
    "BeamSolution",
    "ChainState",
    "CoRotationalBeam",
    "DeviceSetting",
    "Gauss5",
    "SkelexChain",
    "SkelexParameters",
    "Support",
    "SupportProfile",
    "fit_gauss5",
    "load_parameters",
    "support_profile",
]
