"""The model's named coordinates, as OpenSim joint-angle files list them.

Every hinge of the model is a coordinate under its own joint name (MoBL-ARMS and
MyoArm names: ``shoulder_elv_r``, ``elbow_flexion_l``, ...), coupled ones included.
The pelvis free joint becomes six coordinates in the lab frame (MuJoCo's world:
x forward, y left, z up): ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz`` [m], the
position of the pelvis origin, and three angles [rad] of the pelvis relative to
standing upright facing +x, applied in the order rotation (about the vertical,
positive turning left), tilt (about the lateral axis, positive leaning forward),
list (about the forward axis, positive dropping the right side):
``R_world_pelvis = Rz(rotation) · Ry(tilt) · Rx(list) · R_standing``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.model.coupling import CoupledCoordinates
from exosim.model.human import PELVIS_JOINT, STANDING_QUAT
from exosim.model.muscle_paths import is_path_joint

__all__ = [
    "PELVIS_TRANSLATIONS",
    "coordinate_names",
    "coordinates_from_qpos",
    "qpos_from_coordinates",
]

PELVIS_TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
_SCALAR_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
PELVIS_ROTATIONS = ("pelvis_rotation", "pelvis_tilt", "pelvis_list")  # Z, Y, X order
_STANDING = np.array(STANDING_QUAT)


def _quat_product(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """p ⊗ q of unit quaternions (n, 4) or (4,), scalar first."""
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def _quat_from_zyx(angles: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions of Rz(a)·Ry(b)·Rx(c) for angles (n, 3) = (a, b, c) [rad]."""
    cos, sin = np.cos(angles / 2.0), np.sin(angles / 2.0)
    zero = np.zeros(angles.shape[0])
    about_z = np.stack([cos[:, 0], zero, zero, sin[:, 0]], axis=-1)
    about_y = np.stack([cos[:, 1], zero, sin[:, 1], zero], axis=-1)
    about_x = np.stack([cos[:, 2], sin[:, 2], zero, zero], axis=-1)
    return _quat_product(_quat_product(about_z, about_y), about_x)


def _zyx_from_quat(quat: np.ndarray) -> np.ndarray:
    """(n, 3) angles (a, b, c) [rad] with Rz(a)·Ry(b)·Rx(c) the rotation of unit
    quaternions (n, 4), b in [−π/2, π/2]; at b = ±π/2 (a and c then turn about one
    axis) c is 0."""
    w, x, y, z = quat.T
    r00, r10 = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    tilt = np.arcsin(np.clip(-r20, -1.0, 1.0))
    locked = np.abs(r20) > 1.0 - 1e-12
    r01, r11 = 2 * (x * y - w * z), 1 - 2 * (x * x + z * z)
    turn = np.where(locked, np.arctan2(-r01, r11), np.arctan2(r10, r00))
    roll = np.where(locked, 0.0, np.arctan2(r21, r22))
    return np.column_stack([turn, tilt, roll])


def _coordinate_joints(model: mujoco.MjModel) -> list[int]:
    """Every hinge and slide joint in model order, but those moving a muscle path's site."""
    return [
        j
        for j in range(model.njnt)
        if model.jnt_type[j] in _SCALAR_JOINTS and not is_path_joint(model.joint(j).name)
    ]


def coordinate_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The pelvis coordinates, then every hinge and slide joint in model order (the slides
    of moving muscle-path sites left out)."""
    joints = [model.joint(j).name for j in _coordinate_joints(model)]
    return (*PELVIS_TRANSLATIONS, *PELVIS_ROTATIONS, *joints)


def _free_adr(model: mujoco.MjModel) -> int:
    return int(model.jnt_qposadr[model.joint(PELVIS_JOINT).id])


def coordinates_from_qpos(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(n_frames, n_coordinates) in `coordinate_names` order [m, rad] from (n_frames, nq)."""
    qpos = np.atleast_2d(qpos)
    adr = _free_adr(model)
    quat = qpos[:, adr + 3 : adr + 7]
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    standing_inverse = _STANDING * np.array([1.0, -1.0, -1.0, -1.0])
    relative = _zyx_from_quat(_quat_product(quat, standing_inverse))
    joints = [model.jnt_qposadr[j] for j in _coordinate_joints(model)]
    return np.hstack([qpos[:, adr : adr + 3], relative, qpos[:, joints]])


def qpos_from_coordinates(
    model: mujoco.MjModel,
    coupling: CoupledCoordinates,
    names: tuple[str, ...],
    values: np.ndarray,
    *,
    default_qpos: np.ndarray,
) -> np.ndarray:
    """(n_frames, nq) from named coordinates (n_frames, len(names)) [m, rad].

    Coordinates not given keep `default_qpos`; coupled coordinates are recomputed
    from their drivers, whatever the file says.

    Raises:
        TrialError: a name that is not a coordinate of the model.
    """
    values = np.atleast_2d(np.asarray(values, dtype=float))
    known = coordinate_names(model)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise TrialError(
            f"Coordinates {unknown} are not in the model; its coordinates are MoBL-ARMS names "
            f"such as shoulder_elv_r, and pelvis_tx..pelvis_list."
        )
    column = {name: i for i, name in enumerate(names)}
    qpos = np.tile(np.asarray(default_qpos, dtype=float), (values.shape[0], 1))
    adr = _free_adr(model)
    for axis, name in enumerate(PELVIS_TRANSLATIONS):
        if name in column:
            qpos[:, adr + axis] = values[:, column[name]]
    if any(name in column for name in PELVIS_ROTATIONS):
        default = coordinates_from_qpos(model, default_qpos)[0, 3:6]
        angles = np.tile(default, (values.shape[0], 1))
        for axis, name in enumerate(PELVIS_ROTATIONS):
            if name in column:
                angles[:, axis] = values[:, column[name]]
        qpos[:, adr + 3 : adr + 7] = _quat_product(_quat_from_zyx(angles), _STANDING)
    for name, i in column.items():
        if name in PELVIS_TRANSLATIONS or name in PELVIS_ROTATIONS:
            continue
        qpos[:, model.jnt_qposadr[model.joint(name).id]] = values[:, i]
    return coupling.apply(qpos)
