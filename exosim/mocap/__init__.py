"""Motion capture: trials in and out (C3D, TRC, MCAP, MOT), marker gaps, inverse kinematics.

Everything inside is SI: marker positions in metres, joint angles in radians, NaN for
occluded markers.
"""

from exosim.mocap.calibration import register_markers, segment_scales_from_markers
from exosim.mocap.ik import IKResult, IKSettings, MarkerIK, solve_ik
from exosim.mocap.io import read_trial, write_c3d
from exosim.mocap.kinematics import (
    MotionProcessing,
    TrialKinematics,
    kinematics_from_angles,
    kinematics_from_markers,
)
from exosim.mocap.markers import fill_gaps, lowpass
from exosim.mocap.mcap_trial import read_trial_mcap, write_trial_mcap
from exosim.mocap.opensim_files import JointAngles, read_mot, read_trc, write_mot, write_trc
from exosim.mocap.trial import Trial

__all__ = [
    "IKResult",
    "IKSettings",
    "JointAngles",
    "MarkerIK",
    "MotionProcessing",
    "Trial",
    "TrialKinematics",
    "fill_gaps",
    "kinematics_from_angles",
    "kinematics_from_markers",
    "lowpass",
    "read_mot",
    "read_trc",
    "read_trial",
    "read_trial_mcap",
    "register_markers",
    "segment_scales_from_markers",
    "solve_ik",
    "write_c3d",
    "write_mot",
    "write_trc",
    "write_trial_mcap",
]
