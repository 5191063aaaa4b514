"""Dependent coordinates in a joint-angle file, checked against the couplings.

MoBL-ARMS's motion files hold its dependent coordinates beside the independent ones:
the ten shoulder-girdle coordinates (following shoulder_elv), shoulder1_r2 (=
−elv_angle), and wrist_hand_r1 and wrist_hand_r3 (following deviation and flexion).
The model sets its dependent joints from their drivers whatever a file says
(`exosim.model.coordinates.qpos_from_coordinates`), so a file's values only need to
agree with the couplings. MyoArm couples the girdle and shoulder1_r2 as MoBL-ARMS
does; it has no wrist_hand_r1 or wrist_hand_r3 joint (its wrist is deviation and
flexion alone), so those two are checked against MoBL-ARMS's own coupling functions
and then dropped. A coordinate further from its coupling than
`COUPLING_TOLERANCE_DEG` is reported, not refused.
"""

from dataclasses import dataclass

import numpy as np

from exosim.mocap.opensim_files import JointAngles
from exosim.model import HumanModel
from exosim.model.coordinates import qpos_from_coordinates
from exosim.model.muscle_curves import simm_spline_values
from exosim.model.myoarm import SIDES, side_name

__all__ = [
    "COUPLING_TOLERANCE_DEG",
    "MOBL_WRIST_COUPLINGS",
    "CouplingMismatch",
    "check_dependent_coordinates",
    "mobl_wrist_coupling_rad",
]

# chosen: far above a file's rounding (OpenSim writes 8 significant digits) and below a
# change of posture that matters to the shoulder's muscles
COUPLING_TOLERANCE_DEG = 1.0
_CHECK_FRAMES = 10_000  # frames whose couplings are checked at once
# MoBL-ARMS's CoordinateCouplerConstraints for the coordinates MyoArm has no joint for:
# dependent -> (driver, knots x [rad], knots y [rad]) of the SimmSpline in
# MoBL_ARMS_module6_7_CMC.osim (wrist_hand_r1_con "f18", wrist_hand_r3_con "f19"; Saul et
# al. 2015); `simm_spline_values` evaluates them as OpenSim does.
MOBL_WRIST_COUPLINGS = {
    "wrist_hand_r1": ("deviation", (-0.174533, 0.0, 0.436332), (-0.261799, 0.0, 0.436332)),
    "wrist_hand_r3": ("flexion", (-1.22173, 1.22173), (-0.610865, 0.610865)),
}


@dataclass(frozen=True)
class CouplingMismatch:
    """A dependent coordinate of a file that strays from its coupling.

    Attributes:
        coordinate: the name in the file (after MoBL-ARMS names became the model's).
        driver: the model coordinate it follows.
        max_error_deg: the largest difference from the coupling [deg].
        time_s: when it occurs [s].
    """

    coordinate: str
    driver: str
    max_error_deg: float
    time_s: float

    def sentence(self) -> str:
        """The warning, one sentence."""
        return (
            f"{self.coordinate} in the file is up to {self.max_error_deg:.1f}° (at "
            f"{self.time_s:.2f} s) from the value its coupling to {self.driver} gives; the "
            f"model follows the coupling, so check that the motion was made with MoBL-ARMS's "
            "couplings."
        )


def mobl_wrist_coupling_rad(dependent: str, driver_rad: np.ndarray) -> np.ndarray:
    """MoBL-ARMS's `dependent` (``wrist_hand_r1`` or ``wrist_hand_r3``) at driver values [rad]."""
    _, x, y = MOBL_WRIST_COUPLINGS[dependent]
    return simm_spline_values(x, y, driver_rad)


def _mobl_wrist_columns(names: tuple[str, ...], human: HumanModel) -> dict[str, tuple[str, str]]:
    """File name -> (MoBL-ARMS name, model driver) of the wrist couplings the model lacks."""
    joints = {human.model.joint(j).name for j in range(human.model.njnt)}
    out = {}
    for dependent, (driver, _, _) in MOBL_WRIST_COUPLINGS.items():
        for side in SIDES:
            model_name = side_name(f"{dependent}_r", side)
            if model_name in joints:
                continue  # a model with the joint couples it itself
            for name in (dependent, model_name) if side == "r" else (model_name,):
                if name in names:
                    out[name] = (dependent, side_name(f"{driver}_r", side))
    return out


def check_dependent_coordinates(
    human: HumanModel, angles: JointAngles, *, tolerance_deg: float = COUPLING_TOLERANCE_DEG
) -> tuple[JointAngles, tuple[CouplingMismatch, ...]]:
    """`angles` without the wrist couplings the model lacks, and the mismatches found.

    Every dependent coordinate in `angles` (model names) is compared with the value its
    coupling gives from the driver in `angles` (or the driver's default when absent).
    """
    model = human.model
    wrist = _mobl_wrist_columns(angles.names, human)
    kept = [i for i, name in enumerate(angles.names) if name not in wrist]
    names = tuple(angles.names[i] for i in kept)
    out = angles
    if wrist:
        out = JointAngles(names=names, times_s=angles.times_s, values=angles.values[:, kept])
    drivers = dict(zip(human.coupling.dependent_joints, human.coupling.driver_joints, strict=True))
    checked = {name: driver for name, driver in drivers.items() if name in angles.names}
    checked |= {name: driver for name, (_, driver) in wrist.items()}
    worst = {name: (0.0, 0.0) for name in checked}  # largest error [deg] and its time [s]
    for start in range(0, angles.times_s.size, _CHECK_FRAMES):  # memory bounded by a run
        rows = slice(start, start + _CHECK_FRAMES)
        qpos = qpos_from_coordinates(
            model, human.coupling, names, out.values[rows], default_qpos=human.default_qpos()
        )
        for name, driver in checked.items():
            if name in wrist:
                driver_rad = qpos[:, model.jnt_qposadr[model.joint(driver).id]]
                value_rad = mobl_wrist_coupling_rad(wrist[name][0], driver_rad)
            else:
                value_rad = qpos[:, model.jnt_qposadr[model.joint(name).id]]
            error_deg = np.degrees(np.abs(angles.coordinate(name)[rows] - value_rad))
            at = int(np.argmax(error_deg))
            if error_deg[at] > worst[name][0]:
                worst[name] = (float(error_deg[at]), float(angles.times_s[rows][at]))
    mismatches = [
        CouplingMismatch(name, checked[name], error_deg, time_s)
        for name, (error_deg, time_s) in worst.items()
        if error_deg > tolerance_deg
    ]
    return out, tuple(mismatches)
