"""The comparison's results as OpenSim's analyses write them, to load onto MoBL-ARMS.

Each condition is written as an AnalyzeTool run named ``<trial>_<condition>``
(``free``, ``exo``) writes it, into the output folder:

- ``<trial>_<condition>_StaticOptimization_activation.sto``: every muscle's
  activation, then the reserves as CoordinateActuators ``reserve_<coordinate>`` of
  1 N·m optimal force (their control, equal to the torque in N·m);
- ``<trial>_<condition>_StaticOptimization_force.sto``: each muscle's force along
  the tendon [N] (activation times the force at full activation, plus the passive
  force when passive forces act), then the reserve torques [N·m]. Only the actuators
  are listed: that is the file OpenSim's JointReaction reads back;
- ``<trial>_<condition>_JointReaction_ReactionLoads.sto``: the glenohumeral force on
  the humerus in the scapula's frame [N], ``shoulder2_on_humerus_in_scapula_fx``,
  ``_fy``, ``_fz`` (MoBL-ARMS's joint ``shoulder2`` carries the humerus; the phantom
  bodies above it are massless). exosim computes the force only, so the moment and
  point columns JointReaction adds are not written;

and once, ``<trial>_coordinates.mot``: the joint angles analysed [deg] (pelvis
translations [m]), with MoBL-ARMS's wrist_hand_r1 and wrist_hand_r3 set from their
couplings.

The right arm's columns carry MoBL-ARMS's names (``DELT1``, ``FDSL``, ``elv_angle``,
``reserve_shoulder_elv``); MoBL-ARMS has no left arm, so the left's keep the model's
names (``DELT1_l``, ``elv_angle_l``, ``reserve_shoulder_elv_l``, and
``shoulder2_l_on_humerus_l_in_scapula_l_fx`` in the left scapula's frame). Headers are
OpenSim's: name line, version, nRows, nColumns, inDegrees, its description lines,
endheader. A FAILED frame's values are ``nan``, as OpenSim writes NaN; OpenSim's
TimeSeriesTable reads them, its older Storage class (the GUI's plotter) stops at the
first such row.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from exosim.comparison.pipeline import ComparisonResult
from exosim.dynamics.analysis import ARM_JOINTS, ConditionResult
from exosim.dynamics.hill import HillMuscles, MuscleForces
from exosim.dynamics.inverse import dynamics_model
from exosim.mocap.dependent_coordinates import MOBL_WRIST_COUPLINGS, mobl_wrist_coupling_rad
from exosim.mocap.kinematics import TrialKinematics
from exosim.mocap.opensim_files import JointAngles, write_mot
from exosim.model import HumanModel
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos
from exosim.model.mobl_arms import DIGITS
from exosim.model.muscles import load_muscle_table
from exosim.model.myoarm import SIDES, side_name

__all__ = [
    "MOBL_COORDINATES",
    "mobl_name",
    "opensim_file_names",
    "reaction_in_scapula_N",
    "tendon_forces",
    "write_opensim_results",
]

MOBL_COORDINATES = (
    "sternoclavicular_r2",
    "sternoclavicular_r3",
    "unrotscap_r3",
    "unrotscap_r2",
    "acromioclavicular_r2",
    "acromioclavicular_r3",
    "acromioclavicular_r1",
    "unrothum_r1",
    "unrothum_r3",
    "unrothum_r2",
    "elv_angle",
    "shoulder_elv",
    "shoulder1_r2",
    "shoulder_rot",
    "elbow_flexion",
    "pro_sup",
    "deviation",
    "flexion",
    "wrist_hand_r1",
    "wrist_hand_r3",
)
"""MoBL-ARMS's arm coordinates (its thorax's r_z left out: exosim's trunk is its own)."""

GH_JOINT, GH_BODY, GH_FRAME = "shoulder2", "humerus", "scapula"
CONDITIONS = ("free", "exo")

# The header lines OpenSim 4.6 writes between inDegrees and endheader, verbatim.
ACTIVATION_HEADER = ("Static Optimization", ("This file contains static optimization results.", ""))
FORCE_HEADER = (
    "ModelForces",
    (
        "",
        "This file contains the forces exerted on a model during a simulation.",
        "",
        "A force is a generalized force, meaning that it can be either a force (N) or a "
        "torque (Nm).",
        "",
        "Units are S.I. units (second, meters, Newtons, ...)",
        "If the header above contains a line with 'inDegrees', this indicates whether "
        "rotational values are in degrees (yes) or radians (no).",
        "",
    ),
)
REACTION_HEADER = (
    "Joint Reaction Loads",
    (
        "",
        "This file contains the reaction forces and moments",
        "applied to the specified body of a joint pair and expressed  in the specified "
        "reference frame.",
        "",
        "Units are S.I. units (seconds, meters, Newtons, ...)",
    ),
)
_NUMBERS = {number: letter for letter, number in DIGITS.items()}


def mobl_name(name: str) -> str:
    """MoBL-ARMS's name for one of the model's right-arm muscles or coordinates
    (``FDS5`` -> ``FDSL``, ``elv_angle_r`` -> ``elv_angle``); others unchanged."""
    if name.startswith(("FDS", "FDP", "EDC")) and name[3:] in _NUMBERS:
        return name[:3] + _NUMBERS[name[3:]]
    if name.endswith("_r") and name[:-2] in MOBL_COORDINATES:
        return name[:-2]
    return name


def opensim_file_names(trial: str) -> tuple[str, ...]:
    """The files `write_opensim_results` writes for a trial named `trial`."""
    names = [
        f"{trial}_{condition}_{suffix}"
        for condition in CONDITIONS
        for suffix in (
            "StaticOptimization_activation.sto",
            "StaticOptimization_force.sto",
            "JointReaction_ReactionLoads.sto",
        )
    ]
    return (*names, f"{trial}_coordinates.mot")


def tendon_forces(human: HumanModel, kinematics: TrialKinematics) -> MuscleForces:
    """(n_frames, nu) each muscle's forces along the tendon at the motion's frames [N].

    The Hill muscles (`exosim.dynamics.hill`) at each frame's musculotendon length and
    velocity, on the model the recruitment uses (`dynamics_model`), as it computes them.
    """
    model = dynamics_model(human)
    data = mujoco.MjData(model)
    length = np.empty((kinematics.qpos.shape[0], model.nu))
    velocity = np.empty_like(length)
    for frame, (qpos, qvel) in enumerate(zip(kinematics.qpos, kinematics.qvel, strict=True)):
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        length[frame], velocity[frame] = data.actuator_length, data.actuator_velocity
    hill = HillMuscles.from_model(model, load_muscle_table(Path(human.options.muscles_path)))
    return hill.forces(length, velocity)


def reaction_in_scapula_N(human: HumanModel, condition: ConditionResult) -> np.ndarray:
    """(n, 2, 3) the glenohumeral force on each humerus in its scapula's frame [N].

    `ConditionResult.gh_N`'s glenoid components (infero-superior, antero-posterior with
    anterior +, distraction) turned back into the glenoid site's axes, then into the
    frame of the scapula that carries the site.
    """
    model = human.model
    out = np.empty_like(condition.gh_N)
    for i, side in enumerate(SIDES):
        site = model.site(side_name("glenoid_r", side))
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, site.quat)
        components = condition.gh_N[:, i]
        anterior_sign = 1.0 if side == "r" else -1.0
        in_site = np.stack(
            [anterior_sign * components[:, 1], components[:, 0], components[:, 2]], axis=-1
        )
        out[:, i] = in_site @ rotation.reshape(3, 3).T
    return out


def write_opensim_results(
    human: HumanModel, comparison: ComparisonResult, out_dir: Path
) -> list[str]:
    """Write `opensim_file_names(comparison.name)` into `out_dir`; returns their names."""
    out_dir = Path(out_dir)
    name = comparison.name
    times = comparison.kinematics.times_s
    forces = tendon_forces(human, comparison.kinematics)
    passive = comparison.settings.passive_forces
    muscles = tuple(mobl_name(m) for m in comparison.free.muscles)
    reserves = tuple(
        f"reserve_{mobl_name(side_name(j, side))}" for side in SIDES for j in ARM_JOINTS
    )
    reaction = tuple(
        f"{GH_JOINT}{s}_on_{GH_BODY}{s}_in_{GH_FRAME}{s}_f{axis}"
        for s in ("", "_l")
        for axis in "xyz"
    )
    for label, condition in zip(CONDITIONS, (comparison.free, comparison.exo), strict=True):
        reserve_Nm = condition.reserves_Nm.reshape(times.size, -1)
        force_N = condition.activations * forces.active_N
        if passive:
            force_N = force_N + forces.passive_N
        stem = f"{name}_{label}"
        tables = (
            ("StaticOptimization_activation", ACTIVATION_HEADER, condition.activations),
            ("StaticOptimization_force", FORCE_HEADER, force_N),
        )
        for suffix, (title, description), values in tables:
            _write_sto(
                out_dir / f"{stem}_{suffix}.sto",
                JointAngles((*muscles, *reserves), times, np.hstack([values, reserve_Nm])),
                title,
                description,
            )
        gh = reaction_in_scapula_N(human, condition).reshape(times.size, -1)
        title, description = REACTION_HEADER
        _write_sto(
            out_dir / f"{stem}_JointReaction_ReactionLoads.sto",
            JointAngles(reaction, times, gh),
            title,
            description,
        )
    coordinates = _mobl_coordinates(human, comparison.kinematics)
    write_mot(out_dir / f"{name}_coordinates.mot", coordinates, in_degrees=True)
    return list(opensim_file_names(name))


def _write_sto(path: Path, table: JointAngles, title: str, description: Sequence[str]) -> None:
    write_mot(path, table, in_degrees=False, title=title, description=description)


def _mobl_coordinates(human: HumanModel, kinematics: TrialKinematics) -> JointAngles:
    """The motion's coordinates under MoBL-ARMS's names, with its wrist couplings."""
    model = human.model
    names = [mobl_name(n) for n in coordinate_names(model)]
    values = [coordinates_from_qpos(model, kinematics.qpos)]
    for dependent, (driver, _, _) in MOBL_WRIST_COUPLINGS.items():
        for side in SIDES:
            driver_rad = values[0][:, names.index(mobl_name(side_name(f"{driver}_r", side)))]
            names.append(mobl_name(side_name(f"{dependent}_r", side)))
            values.append(mobl_wrist_coupling_rad(dependent, driver_rad)[:, None])
    return JointAngles(tuple(names), kinematics.times_s, np.hstack(values))
