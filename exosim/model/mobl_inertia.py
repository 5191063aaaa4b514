"""MoBL-ARMS's segment inertia on the exosim model, and the gravity torques it gives.

exosim weighs the arm by de Leva (1996) for the subject (`exosim.model.scaling`). To
check the multibody model against OpenSim's MoBL-ARMS, the model is built at
MoBL-ARMS's size (`mobl_size_options`: every segment factor 1, MyoArm's geometry being
MoBL-ARMS's) and its arm and shoulder-girdle bodies take MoBL-ARMS's masses, centres of
mass and inertias (`with_mobl_inertia`, from ``models/human/mobl_arms_segments.toml``).
`gravity_torques_Nm` gives the torques that hold a pose against gravity on the
independent coordinates, with the thorax reclined as OpenSim's ``groundthorax`` r_z
does.
"""

import copy
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model.human import HumanModel, HumanOptions
from exosim.model.myoarm import SIDES, side_name
from exosim.model.scaling import Subject
from exosim.model.segments import segment_roots

MOBL_SEGMENTS_PATH = (
    Path(__file__).resolve().parents[2] / "models" / "human" / "mobl_arms_segments.toml"
)
MOBL_GRAVITY_M_S2 = 9.80665  # the <gravity> of MoBL-ARMS's OpenSim file
# MyoArm's arm root: OpenSim's thorax frame (x anterior, y up, z right) moved to the
# sternoclavicular joint.
THORAX_FRAMES = {"r": "myoarm_r_root", "l": "myoarm_l_root"}
HAND_ROOT = "lunate_r"  # bodies from here down make MoBL-ARMS's proximal row and hand
_MIRROR = np.diag([1.0, 1.0, -1.0])  # myo-sim's left arm mirrors the right across z


@dataclass(frozen=True)
class MoblSegment:
    """One MoBL-ARMS body's inertia, in its (and MyoArm's) right-arm body frame.

    Attributes:
        name: the MoBL-ARMS body (``humerus``).
        body: the MyoArm body with the same frame (``humerus_r``).
        mass_kg: mass [kg].
        com_m: (3,) centre of mass [m].
        inertia_kgm2: (3, 3) inertia about the centre of mass [kg·m²].
    """

    name: str
    body: str
    mass_kg: float
    com_m: np.ndarray
    inertia_kgm2: np.ndarray


def load_mobl_segments(path: Path = MOBL_SEGMENTS_PATH) -> tuple[MoblSegment, ...]:
    """The MoBL-ARMS bodies of the arm and shoulder girdle, proximal to distal."""
    out = []
    for name, row in tomllib.loads(Path(path).read_text()).items():
        ixx, iyy, izz, ixy, ixz, iyz = row["inertia_kgm2"]
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out.append(MoblSegment(name, row["body"], row["mass_kg"], np.array(row["com_m"]), inertia))
    return tuple(out)


def mobl_size_options(sex: str = "male") -> HumanOptions:
    """Build options for the model at MoBL-ARMS's size: every segment factor 1."""
    scales = tuple((segment, 1.0) for segment in sorted(segment_roots()))
    return HumanOptions(subject=Subject(sex=sex, segment_scales=scales))


def mobl_body_options(sex: str = "male") -> HumanOptions:
    """Build options for MoBL-ARMS's body: its size, with its inertia (`with_mobl_inertia`)."""
    return replace(mobl_size_options(sex), mobl_inertia=True)


def mobl_human(sex: str = "male") -> HumanModel:
    """The human model of `mobl_body_options`: the body OpenSim's MoBL-ARMS has, for
    comparisons with it."""
    from exosim.model.cache import load_human  # the cache builds models with this module

    return load_human(mobl_body_options(sex))


def _hand_bodies(model: mujoco.MjModel, side: str) -> list[int]:
    """Ids of the hand root of `side` and every body below it."""
    root = model.body(side_name(HAND_ROOT, side)).id
    out = []
    for body in range(model.nbody):
        ancestor = body
        while ancestor > 0 and ancestor != root:
            ancestor = model.body_parentid[ancestor]
        if ancestor == root:
            out.append(body)
    return out


def _set_inertia(
    model: mujoco.MjModel, body: int, mass_kg: float, com_m: np.ndarray, inertia: np.ndarray
) -> None:
    """Mass, centre of mass and full inertia (3, 3) of `body`, as MuJoCo's principal axes."""
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.flatten())
    model.body_mass[body] = mass_kg
    model.body_ipos[body] = com_m
    model.body_iquat[body] = quat
    model.body_inertia[body] = moments


def with_mobl_inertia(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of `model` with MoBL-ARMS's inertia on both arms and shoulder girdles.

    The hand bodies other than the two MoBL-ARMS carries (proximal row, hand) weigh
    nothing; the left arm takes the mirror image of the right.

    Raises:
        ModelError: the hand has joints below the wrist (fingers not locked).
    """
    out = copy.copy(model)
    segments = load_mobl_segments()
    for side in SIDES:
        hand = _hand_bodies(out, side)
        if out.body_jntnum[hand[1:]].any():
            raise ModelError(
                "MoBL-ARMS's hand is one rigid body; build the model with lock_fingers=True."
            )
        for body in hand:
            _set_inertia(out, body, 0.0, np.zeros(3), np.zeros((3, 3)))
        mirror = np.eye(3) if side == "r" else _MIRROR
        for segment in segments:
            body = out.body(side_name(segment.body, side)).id
            inertia = mirror @ segment.inertia_kgm2 @ mirror
            _set_inertia(out, body, segment.mass_kg, mirror @ segment.com_m, inertia)
    mujoco.mj_setConst(out, mujoco.MjData(out))
    return out


def thorax_gravity_m_s2(
    model: mujoco.MjModel, data: mujoco.MjData, *, thorax_tilt_rad: float, side: str = "r"
) -> np.ndarray:
    """(3,) world gravity [m/s²] that reclines the thorax by `thorax_tilt_rad` (OpenSim's r_z).

    OpenSim turns the thorax by r_z about its z axis in a y-up world; here gravity
    turns the other way in the thorax frame of data's pose (kinematics computed).
    """
    frame = model.body(THORAX_FRAMES[side]).id
    g_thorax = MOBL_GRAVITY_M_S2 * np.array(
        [-np.sin(thorax_tilt_rad), -np.cos(thorax_tilt_rad), 0.0]
    )
    return data.xmat[frame].reshape(3, 3) @ g_thorax


def gravity_torques_Nm(
    human: HumanModel,
    qpos: np.ndarray,
    *,
    thorax_tilt_rad: float = 0.0,
    model: mujoco.MjModel | None = None,
) -> np.ndarray:
    """(n_frames, n_independent) generalized forces that hold poses (n_frames, nq) still [N·m].

    Gᵀ·qfrc_bias at zero velocity, gravity from `thorax_gravity_m_s2`; positive where
    the coordinate's positive direction must be pushed (+dV/dq). `model` (default
    human's) is a model with human's joints, e.g. `with_mobl_inertia(human.model)`.
    """
    model = copy.copy(model or human.model)
    data = mujoco.MjData(model)
    qpos = np.atleast_2d(qpos)
    out = np.empty((qpos.shape[0], human.coupling.independent_dofs.size))
    for frame, q in enumerate(qpos):
        data.qpos[:] = q
        data.qvel[:] = 0.0
        mujoco.mj_kinematics(model, data)
        model.opt.gravity[:] = thorax_gravity_m_s2(model, data, thorax_tilt_rad=thorax_tilt_rad)
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        out[frame] = human.coupling.jacobian(q).T @ data.qfrc_bias
    return out
