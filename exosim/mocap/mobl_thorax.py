"""MoBL-ARMS's thorax tilt in a joint-angle file, as the model's trunk.

MoBL-ARMS's ``groundthorax`` joint turns the thorax by ``r_z`` about the ground's
lateral (Z) axis, locked at 10° in its model file: the trunk reclined 10° (the
reference's README, `../shared/reference/mobl-arms/`); a motion file of the model's
whole coordinate set holds it. exosim's trunk turns with its pelvis,
upright at pelvis_tilt 0 and reclined as pelvis_tilt goes negative: pelvis_tilt −10°
gives the humerus-to-elbow direction of OpenSim's MoBL-ARMS to 0.001 at the OpenSim
cases' rest and overhead poses (`validation/opensim/README.md`). So a file's r_z
becomes pelvis_tilt = −r_z.
"""

import math

import numpy as np

from exosim.errors import TrialError
from exosim.mocap.opensim_files import JointAngles

__all__ = ["MOBL_THORAX", "MOBL_THORAX_DEFAULT_RAD", "with_mobl_thorax"]

MOBL_THORAX = "r_z"
MOBL_THORAX_DEFAULT_RAD = math.radians(10.0)  # r_z's default, locked, in MoBL-ARMS's file
TRUNK_TILT = "pelvis_tilt"


def with_mobl_thorax(angles: JointAngles, *, default_rad: float | None = None) -> JointAngles:
    """`angles` with an ``r_z`` column [rad] made ``pelvis_tilt`` = −r_z; with
    `default_rad`, a file with neither column gets pelvis_tilt = −default_rad
    throughout (MoBL-ARMS's thorax as its model file locks it).

    Raises:
        TrialError: the file holds both r_z and pelvis_tilt.
    """
    names = list(angles.names)
    if MOBL_THORAX in names and TRUNK_TILT in names:
        raise TrialError(
            f"The joint angles hold both {MOBL_THORAX} (MoBL-ARMS's thorax tilt) and "
            f"{TRUNK_TILT}; keep one of them."
        )
    values = angles.values
    if MOBL_THORAX in names:
        column = names.index(MOBL_THORAX)
        names[column] = TRUNK_TILT
        values = values.copy()
        values[:, column] = -values[:, column]
    elif TRUNK_TILT not in names and default_rad is not None:
        names.append(TRUNK_TILT)
        values = np.column_stack([values, np.full(values.shape[0], -default_rad)])
    else:
        return angles
    return JointAngles(names=tuple(names), times_s=angles.times_s, values=values)
