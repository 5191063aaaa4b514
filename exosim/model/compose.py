"""The Skelex 360 worn by the human model: one MJCF (placement, belt, frames, arm links, cuffs).

Attachment (paper 2.4: belt on the sacrum frame, cuffs on the upper arms):

- Belt. Body ``skelex_belt``, a child of ``sacrum`` with six joints about and along
  the sacrum's axes (x anterior, y superior, z to the right): rotation about the
  vertical nearly free (the paper's free rotation about y, with a weak spring that
  keeps the statics determinate, see BeltStiffness), rotation about the forward axis
  soft (the paper's soft rotational constraint), and, as the paper made every other
  direction soft, the three translations and the rotation about the lateral axis on
  stiff springs (BeltStiffness; chosen values). The springs are joint springs, not
  soft MuJoCo constraints: a constraint's stiffness is per unit of effective mass
  (solref is a time constant), so on a light belt it would depend on chosen masses.
- Frames. Each side's frame base (the clamped bottom of the back frame) is fixed to
  the belt at ±frame_lateral_m from the midline. The base is placed so that the
  device's shoulder centre O_r lies on the glenohumeral centre, in the sagittal plane,
  as well as one placement can over pure flexion 30°–180°: the mean of GH(θ) − O_r(θ)
  over that range, GH from the human model (the scapulohumeral rhythm moves it back and
  up by about 5 cm), O_r from the standalone MJCF device in the same support mode at
  the reference setting (B_c 35 mm, the paper's recorded subject, 3.3; B_a 180 mm).
  The paper's equations turn the arm about O_r, so this is where the device works as
  designed. What remains, the frame's deflection against the scapula's motion, is
  taken up by the arm link's telescopic travel: in pure flexion 20°–180°, measured
  −23 to −3 mm in mechanism mode at the corner settings (the cable bends the frame so
  that O_r follows the glenohumeral centre), −26 to +51 mm in profile mode (the frame,
  not bent by a cable, stays put). With the calibrated geometry the base lands 21 cm
  behind and 16 cm above the sacrum origin, over the lower back (17 and 11 cm in
  profile mode), and the top of the frame some 19 cm behind O_r: the calibrated offset
  of the shoulder centre from the frame's top is 189 mm across it (calibrated.toml).
- Arm links and cuffs. The shoulder element's hinge axis is the sacrum's lateral axis
  through O_r; the arm link's swing hinge crosses it at the mean lateral position of
  the glenohumeral centre, so the device's shoulder is a spherical mechanism centred
  on the glenohumeral centre (exosim.model.device.add_device_side). The cuff sits on
  the humerus long axis (glenohumeral centre to elbow centre) at B_a from the
  glenohumeral centre, where the paper's arm link reaches the arm. It turns on the
  arm link's end on a ball: about the humerus long axis this is the paper's revolute;
  the two tilts, which the paper made soft, are free, so the cuff carries a force
  and no moment. The weld ``skelex_{r,l}_cuff`` between the cuff and the humerus
  closes the loop (solref 5 ms for forward simulation; the statics enforce it rigidly).
- The inclined shoulder axis (exosim.exo.skelex; params shoulder_axis_inclination_rad
  β > 0). The right side's axis is the analytic model's n; the left side's is its mirror
  image across the sagittal plane, which in the left frame's D (z to the wearer's right,
  medial there) is the direction ψ + 180° (side_parameters): the two support alike. The
  swing centre is the point of n at the glenohumeral centre's lateral offset, which lies
  (offset)·tan β along the axis's in-plane direction from O_r on both sides; the frames
  are placed so that this point, not O_r, follows the glenohumeral centre.

The device's equilibrium per frame: `exosim.model.frame_equilibrium`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.exo.chain import HingeChain
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, setting_gauss5
from exosim.exo.skelex import DeviceSetting
from exosim.model.coupling import CoupledCoordinates
from exosim.model.device import (
    DeviceOptions,
    SideNames,
    SupportMode,
    add_device_side,
    add_gauss5_numeric,
    axis_in_trunk,
    check_setting,
    fitted_frame,
)
from exosim.model.export import check_xml_path, write_spec_xml
from exosim.model.human import HumanOptions, build_human_spec
from exosim.model.myoarm import SIDES, quiet_mujoco, side_name
from exosim.model.standalone_device import build_device, solve_device

__all__ = [
    "REFERENCE_SETTING",
    "STAND_INS",
    "BeltStiffness",
    "ComposeOptions",
    "ComposedModel",
    "build_composed",
    "export_composed",
    "flexion_pose",
    "side_parameters",
]

REFERENCE_SETTING = DeviceSetting.from_mm(35.0, 180.0)
"""The setting the frames are placed for: B_c 35 mm (the paper's subject, 3.3), B_a
the middle of its range (params.toml)."""

PLACEMENT_ANGLES_DEG = np.arange(30.0, 181.0, 5.0)
"""Pure flexion over which O_r is placed on the glenohumeral centre [deg]."""

BELT = "skelex_belt"
BELT_JOINTS = ("x", "y", "z", "yaw", "roll", "pitch")
"""Belt joints (``skelex_belt_x`` …): slides along the sacrum's x (anterior), y
(superior), z (right), hinges about y (yaw), x (roll), z (pitch)."""

CUFF_SOLREF = (0.005, 1.0)
"""Cuff weld time constant and damping ratio for forward simulation (chosen: the
stiffest MuJoCo allows at its 2 ms step, 2.5 steps); the statics weld rigidly."""

STAND_INS = ("sacrum", "humerus_r", "humerus_l")
"""The human's bodies the device attaches to: in the device alone
(`ComposedModel.device_model`), mocap bodies posed as the human's each frame."""

_REQUIRED_BODIES = ("sacrum", "humerus_r", "humerus_l", "ulna_r", "ulna_l")
_REQUIRED_SITES = ("glenoid_r", "glenoid_l")
_REQUIRED_JOINTS = (
    "elv_angle_r",
    "shoulder_elv_r",
    "elv_angle_l",
    "shoulder_elv_l",
    "elbow_flexion_r",
    "elbow_flexion_l",
)


@dataclasses.dataclass(frozen=True)
class BeltStiffness:
    """The belt's springs on the sacrum (all chosen; the paper gives none).

    Attributes:
        translation_N_per_m: each translation. A hip belt cinched over clothing and
            soft tissue: 20 kN/m moves it 2 mm under the 40 N the device can put on it.
        pitch_Nm_per_rad: rotation about the lateral axis. The frames and the belt's
            back plate rest on the lower back, which takes the device's pitching moment
            (up to about 15 N·m with both arms supported): 2000 N·m/rad keeps it below
            half a degree.
        roll_Nm_per_rad: rotation about the forward axis, soft as in the paper: 200
            N·m/rad, a few degrees under an asymmetric load. (The paper's "rotational
            constraint around the z-axis defined as soft" may mean AnyBody's lateral z;
            exosim makes the forward axis the soft one and keeps the lateral one stiff,
            because the belt's back plate bears on the lower back.)
        yaw_Nm_per_rad: rotation about the vertical, free in the paper. Nearly free
            here, 20 N·m/rad (a belt cinched on the waist turns on it against friction
            and tissue): with the device's many passive joints, a free yaw leaves the
            statics a direction no spring fixes, and in the bundled overhead-screwing
            trial the belt then turned 46° and the arm links flipped to another branch
            (267 of 400 frames flagged). Measured there: 5 N·m/rad still flags 89
            frames; 20 flags none and keeps the yaw within 3°. 0 is allowed.
    """

    translation_N_per_m: float = 2.0e4
    pitch_Nm_per_rad: float = 2.0e3
    roll_Nm_per_rad: float = 2.0e2
    yaw_Nm_per_rad: float = 20.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not math.isfinite(value) or value < 0.0:
                raise ModelError(f"belt stiffness {field.name} must be >= 0, got {value}.")


@dataclasses.dataclass(frozen=True)
class ComposeOptions:
    """How the device is put on the human.

    Attributes:
        device: links per frame and support mode.
        human: the human model's options.
        belt: the belt's springs.
        frame_lateral_m: each frame's distance from the midline [m]. Chosen: the
            frames run over the medial edges of the shoulder blades.
        base_in_sacrum_m: (x anterior, y superior) of the frame bases in the sacrum
            frame [m]; None places them by the rule in the module docstring.
        max_link_travel_m: the arm link's telescopic travel either way [m]. The travel
            stands in for the cuff's sliding on the arm and the device's misalignment
            (the real arm link only adjusts B_a over 40 mm, params.toml). Chosen: the
            most the placement needs in pure flexion and the bundled trials, 54 mm
            (profile mode), with a margin; a frame that needs more is flagged as one
            where the cuff cannot reach the arm.
        max_swing_deg: largest swing of the arm link out of the device's plane [deg];
            chosen: beyond 75° the support force grows as 1/cos(swing) and the device
            cannot hold the arm.
    """

    device: DeviceOptions = dataclasses.field(default_factory=DeviceOptions)
    human: HumanOptions = dataclasses.field(default_factory=HumanOptions)
    belt: BeltStiffness = dataclasses.field(default_factory=BeltStiffness)
    frame_lateral_m: float = 0.08
    base_in_sacrum_m: tuple[float, float] | None = None
    max_link_travel_m: float = 0.06
    max_swing_deg: float = 75.0

    def __post_init__(self) -> None:
        for name in ("frame_lateral_m", "max_link_travel_m", "max_swing_deg"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ModelError(f"{name} must be positive, got {value}.")


# -- the composed model -----------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class ComposedModel:
    """The human with the device attached, and the indices the statics use.

    The human's joints keep their qpos and dof addresses (the device's bodies come
    after the human's in the kinematic tree), so a human qpos is the first
    human_nq entries of the composed model's.

    Attributes:
        device_model: the device alone, what its statics solve: the same bodies,
            joints, sites, tendons and welds, under mocap bodies that stand in for the
            human's sacrum and humeri (`STAND_INS`); its qpos is the composed model's
            after the human's.
        human_model: the human alone, compiled from the spec the device was added to.
        spec: the spec it was compiled from; None from the model cache
            (`exosim.model.composed_cache.load_composed`).
        setting: B_c and B_a.
        options: how the device was put on.
        params: device parameters.
        chain: the fitted hinge chain of the frames.
        gauss5: T(θ) of the profile mode (custom numeric ``skelex_support_gauss5``).
        names: side ("r", "l") → the side's element names (prefix ``skelex_r_``, ...).
        human_nq: the human's qpos size.
        human_nv: the human's dof count.
        device_dofs: (n,) the device's dofs, indices into qvel (all after human_nv).
        coupling: the human's coupled coordinates.
        base_in_sacrum_m: (2,) the frame bases in the sacrum frame (x, y) [m].
        arm_lateral_m: side → the swing centre's lateral offset from its frame [m].
        load_model: makes the compiled composed model (`model`), when first asked.
    """

    device_model: mujoco.MjModel
    human_model: mujoco.MjModel
    spec: mujoco.MjSpec | None
    setting: DeviceSetting
    options: ComposeOptions
    params: SkelexParameters
    chain: HingeChain
    gauss5: Gauss5
    names: dict[str, SideNames]
    human_nq: int
    human_nv: int
    device_dofs: np.ndarray
    coupling: CoupledCoordinates
    base_in_sacrum_m: np.ndarray
    arm_lateral_m: dict[str, float]
    load_model: Callable[[], mujoco.MjModel] = dataclasses.field(repr=False)

    @functools.cached_property
    def model(self) -> mujoco.MjModel:
        """The compiled composed model: the human wearing the device (76 MB with the
        human's meshes; from the disk cache, read when first asked)."""
        return self.load_model()

    @property
    def mode(self) -> SupportMode:
        """How the support is made."""
        return self.options.device.support_mode


def flexion_pose(
    model: mujoco.MjModel,
    elevation_deg: float,
    *,
    plane_deg: float = 90.0,
    sides: tuple[str, ...] = SIDES,
    qpos: np.ndarray | None = None,
) -> np.ndarray:
    """A human qpos with the arms elevated, couplings applied.

    Args:
        model: the human (or composed) model.
        elevation_deg: shoulder elevation, ``shoulder_elv`` [deg].
        plane_deg: plane of elevation, ``elv_angle`` [deg]: 90 is flexion in the
            sagittal plane, 0 abduction in the frontal plane, about 60 the scapular
            plane (MoBL-ARMS convention).
        sides: the arms to move.
        qpos: (nq,) the rest of the pose; model.qpos0 by default.
    """
    out = np.array(model.qpos0 if qpos is None else qpos, dtype=float)
    for side in sides:
        out[model.jnt_qposadr[model.joint(side_name("elv_angle_r", side)).id]] = math.radians(
            plane_deg
        )
        out[model.jnt_qposadr[model.joint(side_name("shoulder_elv_r", side)).id]] = math.radians(
            elevation_deg
        )
    return CoupledCoordinates.from_model(model).apply(out)


def side_parameters(params: SkelexParameters, side: str) -> SkelexParameters:
    """The device parameters one side is built from: the left side's inclined axis
    leans the mirror way (ψ + 180°, see the module docstring); else `params`."""
    if side == "r" or params.shoulder_axis_inclination_rad == 0.0:
        return params
    return params.with_values(
        shoulder_axis_direction_rad=params.shoulder_axis_direction_rad + math.pi
    )


def swing_centre_shift_m(params: SkelexParameters, lateral_m: float) -> np.ndarray:
    """(2,) in-plane offset (x, y in D) of the point of the shoulder axis `lateral_m`
    along z from the frame's plane, from O_r [m]; zero for the planar device."""
    n_axis = axis_in_trunk(params)[:, 2]
    return lateral_m / n_axis[2] * n_axis[:2]


def _check_human(spec: mujoco.MjSpec) -> None:
    missing = [
        *(f"body {b}" for b in _REQUIRED_BODIES if spec.body(b) is None),
        *(f"site {s}" for s in _REQUIRED_SITES if spec.site(s) is None),
        *(f"joint {j}" for j in _REQUIRED_JOINTS if spec.joint(j) is None),
    ]
    if missing:
        raise ModelError(
            f"the human model lacks the device's attachments ({', '.join(missing)}); build "
            f"it with exosim.model.human.build_human_spec, which adds the glenoid sites."
        )
    if spec.body(BELT) is not None:
        raise ModelError("the human model already wears a device (body skelex_belt exists).")


def _sacrum_points(model: mujoco.MjModel, qpos: np.ndarray, site: str) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    sacrum = model.body("sacrum").id
    R = data.xmat[sacrum].reshape(3, 3)
    return R.T @ (data.site_xpos[model.site(site).id] - data.xpos[sacrum])


def _placement(
    human: mujoco.MjModel,
    params: SkelexParameters,
    device: DeviceOptions,
    frame_lateral_m: float,
) -> tuple[np.ndarray, dict[str, float]]:
    """Frame base (x, y) in the sacrum frame and each side's swing centre offset [m].

    O_r(θ) comes from the standalone MJCF device in the same mode at the reference
    setting, so that the frame is placed for the way it moves in that mode: bent by
    the cable in mechanism mode, nearly unloaded in profile mode, where the cable
    does not act.
    """
    standalone = build_device(REFERENCE_SETTING, options=device, params=params)
    centre = solve_device(standalone, PLACEMENT_ANGLES_DEG).column("shoulder_centre_m")
    offsets, lateral = [], {}
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        gh = np.array(
            [
                _sacrum_points(human, flexion_pose(human, a, sides=(side,)), f"glenoid_{side}")
                for a in PLACEMENT_ANGLES_DEG
            ]
        )
        lateral[side] = float(np.mean(gh[:, 2])) - sign * frame_lateral_m
        shift = swing_centre_shift_m(side_parameters(params, side), lateral[side])
        offsets.append(gh[:, :2] - (centre + shift))
    return np.mean(np.concatenate(offsets), axis=0), lateral


def _cuff_in_humerus(human: mujoco.MjModel, side: str, ba_m: float) -> np.ndarray:
    """The cuff point in the humerus frame: B_a from the GH centre towards the elbow."""
    ulna = human.body(side_name("ulna_r", side)).id
    elbow = human.joint(side_name("elbow_flexion_r", side)).id
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, human.body_quat[ulna])
    elbow_centre = human.body_pos[ulna] + R.reshape(3, 3) @ human.jnt_pos[elbow]
    return ba_m * elbow_centre / np.linalg.norm(elbow_centre)


def _add_belt(spec: mujoco.MjSpec, pos: np.ndarray, belt: BeltStiffness) -> mujoco.MjsBody:
    body = spec.body("sacrum").add_body(name=BELT, pos=[float(pos[0]), float(pos[1]), 0.0])
    body.gravcomp = 1.0
    axes = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}
    stiffness = {
        "yaw": belt.yaw_Nm_per_rad,
        "roll": belt.roll_Nm_per_rad,
        "pitch": belt.pitch_Nm_per_rad,
    }
    rotation_axis = {"yaw": "y", "roll": "x", "pitch": "z"}
    for name in BELT_JOINTS:
        slide = name in axes
        joint = body.add_joint(
            name=f"{BELT}_{name}",
            type=mujoco.mjtJoint.mjJNT_SLIDE if slide else mujoco.mjtJoint.mjJNT_HINGE,
            axis=list(axes[name if slide else rotation_axis[name]]),
            stiffness=[belt.translation_N_per_m if slide else stiffness[name], 0.0, 0.0],
            damping=[50.0 if slide else 5.0, 0.0, 0.0],  # chosen, simulation only
        )
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    geom = body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.015, 0.04, 0.12], mass=0.5, rgba=[0.2, 0.2, 0.2, 1]
    )  # chosen: a 0.5 kg back plate; gravcomp = 1 as for the whole device
    geom.contype = 0
    geom.conaffinity = 0
    return body


def build_composed(
    setting: DeviceSetting,
    options: ComposeOptions | None = None,
    *,
    params: SkelexParameters | None = None,
    human_spec: mujoco.MjSpec | None = None,
) -> ComposedModel:
    """The human model wearing the device, compiled.

    Args:
        setting: B_c and B_a.
        options: how the device is put on.
        params: device parameters; the project's calibrated Skelex 360 by default.
        human_spec: the human's uncompiled spec, changed in place (pass spec.copy()
            to keep it); build_human_spec(options.human) by default (about 5 s).

    Raises:
        SettingError: B_c or B_a outside the device's range.
        ModelError: the human model lacks the bodies, sites or joints the device
            attaches to, or the device would move the human's coordinates.
    """
    options = options or ComposeOptions()
    params = params if params is not None else load_parameters()
    check_setting(setting, params)
    spec = human_spec if human_spec is not None else build_human_spec(options.human)[0]
    _check_human(spec)
    with quiet_mujoco():
        human = spec.compile()
    base, lateral = _placement(human, params, options.device, options.frame_lateral_m)
    if options.base_in_sacrum_m is not None:
        base = np.asarray(options.base_in_sacrum_m, dtype=float)
    chain, _ = fitted_frame(params, options.device.n_links)
    gauss5 = setting_gauss5(setting, params)
    device = _DeviceParts(setting, options, params, chain, gauss5, base, lateral)
    names = device.add_to(spec, human)
    alone = _stand_in_spec(spec)
    device.add_to(alone, human)
    with quiet_mujoco():
        model = spec.compile()
        device_model = alone.compile()
    _check_layout(human, model)
    _check_device_layout(human, model, device_model)
    return ComposedModel(
        device_model=device_model,
        human_model=human,
        spec=spec,
        setting=setting,
        options=options,
        params=params,
        chain=chain,
        gauss5=gauss5,
        names=names,
        human_nq=human.nq,
        human_nv=human.nv,
        device_dofs=np.arange(human.nv, model.nv),
        coupling=CoupledCoordinates.from_model(human),
        base_in_sacrum_m=base,
        arm_lateral_m=lateral,
        load_model=lambda: model,
    )


@dataclasses.dataclass(frozen=True)
class _DeviceParts:
    """What the device is made of at a setting, to add to a spec (the human's, or the
    stand-ins' of `_stand_in_spec`)."""

    setting: DeviceSetting
    options: ComposeOptions
    params: SkelexParameters
    chain: HingeChain
    gauss5: Gauss5
    base: np.ndarray
    lateral: dict[str, float]

    def add_to(self, spec: mujoco.MjSpec, human: mujoco.MjModel) -> dict[str, SideNames]:
        """The belt on ``sacrum``, both sides, the cuff welds to the humeri and T(θ)."""
        belt = _add_belt(spec, self.base, self.options.belt)
        names = {}
        for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
            names[side] = add_device_side(
                spec,
                belt,
                prefix=f"skelex_{side}_",
                setting=self.setting,
                params=side_parameters(self.params, side),
                chain=self.chain,
                mode=self.options.device.support_mode,
                pos=(0.0, 0.0, sign * self.options.frame_lateral_m),
                arm_lateral_m=self.lateral[side],
            )
            cuff = _cuff_in_humerus(human, side, self.setting.ba_m)
            spec.add_equality(
                name=f"skelex_{side}_cuff",
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1=side_name("humerus_r", side),
                name2=names[side].cuff_body,
                data=[0.0, 0.0, 0.0, *cuff, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                solref=list(CUFF_SOLREF),
            )
        add_gauss5_numeric(spec, "skelex_support_gauss5", self.gauss5)
        return names


def _stand_in_spec(human_spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """An empty spec with the human's compiler settings and, for the bodies the device
    attaches to (`STAND_INS`), mocap bodies of the same names."""
    spec = mujoco.MjSpec()
    for setting in ("degree", "autolimits", "eulerseq"):
        setattr(spec.compiler, setting, getattr(human_spec.compiler, setting))
    for name in STAND_INS:
        spec.worldbody.add_body(name=name, mocap=True)
    return spec


def _check_device_layout(
    human: mujoco.MjModel, model: mujoco.MjModel, device_model: mujoco.MjModel
) -> None:
    """Raise ModelError unless the device alone has the worn device's coordinates, in
    the same order (its qpos is the composed model's after the human's)."""
    same = (
        device_model.nq == model.nq - human.nq
        and device_model.nv == model.nv - human.nv
        and np.array_equal(device_model.qpos0, model.qpos0[human.nq :])
        and np.array_equal(device_model.jnt_stiffness, model.jnt_stiffness[human.njnt :])
    )
    if not same:
        raise ModelError(
            "the device alone does not have the worn device's coordinates; the device "
            "must attach only to the human's sacrum and humeri."
        )


def _check_layout(human: mujoco.MjModel, model: mujoco.MjModel) -> None:
    """Raise ModelError unless every human joint keeps its qpos and dof address."""
    for j in range(human.njnt):
        name = human.joint(j).name
        k = model.joint(name).id
        same = (
            model.jnt_qposadr[k] == human.jnt_qposadr[j]
            and model.jnt_dofadr[k] == human.jnt_dofadr[j]
        )
        if not same:
            raise ModelError(
                f"attaching the device moved the human joint {name!r} in qpos; the device "
                f"must come after the human in the kinematic tree."
            )
    first = human.nv
    device_bodies = {model.jnt_bodyid[j] for j in range(model.njnt) if model.jnt_dofadr[j] >= first}
    belt = model.body(BELT).id
    for body in device_bodies:
        while body not in (0, belt):
            body = model.body_parentid[body]
        if body != belt:
            raise ModelError("a dof after the human's does not belong to the device.")


def export_composed(
    out_xml: Path | str,
    options: ComposeOptions | None = None,
    setting: DeviceSetting = REFERENCE_SETTING,
    *,
    params: SkelexParameters | None = None,
    human_spec: mujoco.MjSpec | None = None,
) -> mujoco.MjModel:
    """Write the human wearing the device as one MJCF, its meshes beside it.

    As exosim.model.export.export_human: full-precision inertials, assets in
    ``NAME_assets``, everything written to temporary names and renamed at the end.
    Returns the model compiled from the written file. human_spec as in build_composed.

    Raises:
        ModelError: the name does not end in .xml, the folder does not exist, or the
            written file does not compile.
        SettingError: B_c or B_a outside the device's range.
    """
    out_xml = check_xml_path(out_xml)
    composed = build_composed(setting, options, params=params, human_spec=human_spec)
    return write_spec_xml(out_xml, composed.spec, composed.model)
