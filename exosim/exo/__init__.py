"""The Skelex 360 device model: co-rotational beam, closed chain, support profile,
and the hinge chain that stands in for the beam in MuJoCo.

Pure numerics (numpy, scipy); no MuJoCo.
"""

from exosim.exo.beam import BeamSolution, CoRotationalBeam, Support
from exosim.exo.chain import ChainEquilibrium, EnergyBalance, HingeChain, energy_balance
from exosim.exo.chain_deflection import DeflectionErrorTable, deflection_error_table
from exosim.exo.chain_fit import SINGLE_REVOLUTE_ARC_M, FitReport, fit_hinge_chain
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, SupportProfile, fit_gauss5, setting_gauss5, support_profile
from exosim.exo.skelex import ChainState, DeviceSetting, SkelexChain

__all__ = [
    "SINGLE_REVOLUTE_ARC_M",
    "BeamSolution",
    "ChainEquilibrium",
    "ChainState",
    "CoRotationalBeam",
    "DeflectionErrorTable",
    "DeviceSetting",
    "EnergyBalance",
    "FitReport",
    "Gauss5",
    "HingeChain",
    "SkelexChain",
    "SkelexParameters",
    "Support",
    "SupportProfile",
    "deflection_error_table",
    "energy_balance",
    "fit_gauss5",
    "fit_hinge_chain",
    "load_parameters",
    "setting_gauss5",
    "support_profile",
]
