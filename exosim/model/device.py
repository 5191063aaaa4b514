"""The Skelex 360 in MJCF: back frames as hinge chains, shoulder element, arm link, cable.

One side of the device is built from models/skelex/params.toml and calibrated.toml,
the parameters of the analytic model (exosim.exo.skelex), in the device's trunk
frame D: origin at the bottom (clamped end) of the back frame, x anterior, y
superior, z = x × y (to the wearer's right on both sides; the device is planar and
both sides turn the same way about +z when the arm rises).

Bodies of a side (prefix P, e.g. ``skelex_r_``):

- ``P frame_base``: the clamped bottom of the back frame; carries the cable anchor
  (site ``P cable_anchor``, params.toml [cable], calibrated).
- ``P link0`` … ``P link{N-1}``: the back frame as N rigid links on N hinges
  (``P hinge0`` …), placed, sprung and pre-curved by the fitted hinge chain
  (exosim.exo.chain_fit.fit_hinge_chain, N = 10 by default, paper 2.2 uses ten
  beam elements). Each hinge's ``ref`` and ``springref`` are the chain's rest angle,
  so a MuJoCo hinge angle is the chain's angle φ_i (exosim.exo.chain) and qpos0 is
  the unloaded frame.
- ``P shoulder``: the V-shaped shoulder element (140° between its arms, paper 2.2)
  on hinge ``P shoulder`` at the shoulder centre O_r, carried by the top of the
  frame (calibrated offset). Its angle is 0 with the arm link hanging down; the
  shoulder angle θ of the paper is that angle plus the frame's turn at the top.
  The cable attaches at B_c from O_r (site ``P cable_point``).
- the arm link of length B_a to the cuff. Standalone, it is part of the shoulder
  element (site ``P cuff`` at B_a along its arm). On the human (exosim.model.compose)
  it is a telescopic link on a swing hinge (bodies ``P arm_swing``, ``P arm_link``,
  ``P cuff``; see add_device_side).
- tendon ``P cable``: a spatial tendon from the cable point to the anchor. In
  ``mechanism`` mode it is limited to [0, L_c]: MuJoCo's tendon limit is one-sided,
  so the cable pulls when it reaches L_c and never pushes when shorter, a rope (the
  analytic model's slack cable, exosim.exo.skelex). In ``profile`` mode the tendon
  is unlimited (a length gauge only) and the paper's five-term Gaussian torque
  T(θ) (paper 2.4) acts at the shoulder hinge instead.

Masses. The paper's device model carries no weight (its equations 1–11 have none),
so every device body has gravcomp = 1 and the statics here do not depend on the
masses, which are chosen only to give a forward simulation plausible inertia: a
CFRP leaf 400 × 35 × 4 mm weighs about 90 g, 0.2 kg per frame with its sleeve and
screws; 0.15 kg shoulder element, 0.1 kg arm link, 0.05 kg cuff.

Statics (solve_device). The standalone device holds a shoulder angle as the paper's
equations do, and its equilibrium is solved with the cable as a rigid one-sided
closure (exosim.model.statics: MuJoCo's soft tendon limit, taken at its rigid limit):
the hinge springs are the MJCF's (jnt_stiffness, qpos_spring), the cable's length
and direction its tendon's.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError, SettingError
from exosim.exo.chain import HingeChain
from exosim.exo.chain_fit import FitReport, fit_hinge_chain
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, setting_gauss5
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.model.export import check_xml_path
from exosim.model.statics import (
    ConstraintRows,
    StaticsProblem,
    StaticsStatus,
    cable_row,
    joint_springs,
    site_jacobians,
    solve_statics,
    spring_energy_J,
)

__all__ = [
    "DEVICE_MASSES_KG",
    "STANDALONE_QUAT",
    "DeviceOptions",
    "DeviceState",
    "DeviceSweep",
    "FrameGeometry",
    "SideNames",
    "StandaloneDevice",
    "SupportMode",
    "add_device_side",
    "add_gauss5_numeric",
    "build_device",
    "check_setting",
    "fitted_frame",
    "frame_geometry",
    "shoulder_angle_rad",
    "solve_device",
    "write_device_xml",
]

DEVICE_MASSES_KG = {"frame": 0.2, "shoulder": 0.15, "arm_link": 0.1, "cuff": 0.05}
"""Chosen masses of one side's parts [kg] (see the module docstring); gravcomp = 1."""

_LINK_RADIUS_M = 0.006  # drawing only: capsule radius of the frame links
_JOINT_DAMPING = 0.02  # chosen, forward simulation only [N·m·s/rad]; statics have qvel = 0


class SupportMode(enum.Enum):
    """How the device makes its support."""

    PROFILE = "profile"
    """The paper's method (2.4): the five-term Gaussian torque T(θ) at the shoulder
    hinge; the cable is not used."""
    MECHANISM = "mechanism"
    """No prescribed torque: the cable and the fitted frame make the support."""


@dataclasses.dataclass(frozen=True)
class DeviceOptions:
    """How the MJCF device is built.

    Attributes:
        n_links: hinged links per back frame (paper 2.2: ten beam elements).
        support_mode: profile (prescribed T(θ)) or mechanism (cable and frame).
    """

    n_links: int = 10
    support_mode: SupportMode = SupportMode.MECHANISM

    def __post_init__(self) -> None:
        if isinstance(self.n_links, bool) or int(self.n_links) != self.n_links or self.n_links < 1:
            raise ModelError(f"n_links must be a positive integer, got {self.n_links}.")
        if not isinstance(self.support_mode, SupportMode):
            try:
                object.__setattr__(self, "support_mode", SupportMode(self.support_mode))
            except ValueError:
                raise ModelError(
                    f"support_mode must be 'profile' or 'mechanism', got {self.support_mode!r}."
                ) from None


# -- the fitted frame and the profile ---------------------------------------------------


@functools.lru_cache(maxsize=16)
def fitted_frame(params: SkelexParameters, n_links: int) -> tuple[HingeChain, FitReport]:
    """The hinge chain fitted to the beam for these parameters (cached)."""
    return fit_hinge_chain(params, n_links=n_links)


def check_setting(setting: DeviceSetting, params: SkelexParameters) -> None:
    """Raise SettingError unless B_c and B_a are in the device's range (params.toml)."""
    SkelexChain(params).check_setting(setting)


# -- names and geometry --------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SideNames:
    """Names of one side's MJCF elements.

    Attributes:
        prefix: common prefix, e.g. "skelex_r_".
        frame_base: body at the frame's clamped bottom (the device trunk frame D).
        links: (N,) the frame's link bodies, bottom to top.
        hinges: (N,) their hinge joints.
        shoulder: the shoulder element body and its hinge joint (same name).
        cable: the cable tendon.
        cable_point: site on the shoulder element where the cable attaches.
        cable_anchor: site at the bottom of the frame where the cable is anchored.
        top: site at the top of the frame (the beam top).
        cuff: site at the cuff (the arm link's end).
        arm_swing, arm_link, cuff_body: the composed model's arm link bodies, whose
            joints are named like them plus ``_hinge``, ``_slide``, ``_ball``; None
            standalone.
    """

    prefix: str
    frame_base: str
    links: tuple[str, ...]
    hinges: tuple[str, ...]
    shoulder: str
    cable: str
    cable_point: str
    cable_anchor: str
    top: str
    cuff: str
    arm_swing: str | None = None
    arm_link: str | None = None
    cuff_body: str | None = None

    @classmethod
    def make(cls, prefix: str, n_links: int, *, with_arm: bool) -> SideNames:
        return cls(
            prefix=prefix,
            frame_base=prefix + "frame_base",
            links=tuple(f"{prefix}link{i}" for i in range(n_links)),
            hinges=tuple(f"{prefix}hinge{i}" for i in range(n_links)),
            shoulder=prefix + "shoulder",
            cable=prefix + "cable",
            cable_point=prefix + "cable_point",
            cable_anchor=prefix + "cable_anchor",
            top=prefix + "top",
            cuff=prefix + "cuff",
            arm_swing=prefix + "arm_swing" if with_arm else None,
            arm_link=prefix + "arm_link" if with_arm else None,
            cuff_body=prefix + "cuff" if with_arm else None,
        )

    @property
    def arm_joints(self) -> tuple[str, ...]:
        """The swing hinge, the telescopic slide and the cuff's ball (composed only)."""
        if self.arm_swing is None:
            return ()
        return (self.arm_swing + "_hinge", self.arm_link + "_slide", self.cuff_body + "_ball")


def _rotz_quat(angle_rad: float) -> list[float]:
    return [math.cos(angle_rad / 2), 0.0, 0.0, math.sin(angle_rad / 2)]


def _rot2(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


@dataclasses.dataclass(frozen=True)
class FrameGeometry:
    """One side's unloaded geometry in the device trunk frame D (x anterior, y superior).

    Attributes:
        base_angle_rad: angle of the beam's base axis from D's x axis [rad]
            (90° plus the calibrated base tilt).
        hinges_m: (N, 2) hinge points of the unloaded frame [m].
        top_m: (2,) top of the frame [m].
        shoulder_centre_m: (2,) O_r of the unloaded frame [m].
        anchor_m: (2,) cable anchor [m].
        top_turn_rad: angle of the last link from D's x axis at rest [rad].
    """

    base_angle_rad: float
    hinges_m: np.ndarray
    top_m: np.ndarray
    shoulder_centre_m: np.ndarray
    anchor_m: np.ndarray
    top_turn_rad: float


def frame_geometry(chain: HingeChain, params: SkelexParameters) -> FrameGeometry:
    """The unloaded chain in the device trunk frame D."""
    beta = math.pi / 2 + params.base_tilt_rad
    R = _rot2(beta)
    points = chain.positions_m(chain.rest_angles_rad) @ R.T  # hinges, then the tip
    last = beta + float(np.sum(chain.rest_angles_rad))
    tip_frame = last + chain.tip_angle_offset_rad
    centre = points[-1] + _rot2(tip_frame) @ np.asarray(params.shoulder_centre_in_top_frame_m)
    return FrameGeometry(
        base_angle_rad=beta,
        hinges_m=points[:-1],
        top_m=points[-1],
        shoulder_centre_m=centre,
        anchor_m=R @ np.asarray(params.cable_anchor_in_base_frame_m),
        top_turn_rad=last,
    )


def _capsule(body, start, end, mass_kg: float, rgba=(0.2, 0.2, 0.25, 1.0), radius=None) -> None:
    geom = body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[*start, *end],
        size=[radius or _LINK_RADIUS_M, 0.0, 0.0],
        mass=mass_kg,
        rgba=list(rgba),
    )
    geom.contype = 0
    geom.conaffinity = 0


def _free(joint: mujoco.MjsJoint) -> None:
    """No joint limit: the device's joints move freely (its stops are not modelled)."""
    joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE


def _sphere(body, pos, mass_kg: float, radius: float, rgba) -> None:
    geom = body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=list(pos), size=[radius, 0, 0], mass=mass_kg
    )
    geom.rgba = list(rgba)
    geom.contype = 0
    geom.conaffinity = 0


def add_device_side(
    spec: mujoco.MjSpec,
    parent: mujoco.MjsBody,
    *,
    prefix: str,
    setting: DeviceSetting,
    params: SkelexParameters,
    chain: HingeChain,
    mode: SupportMode,
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    arm_lateral_m: float | None = None,
) -> SideNames:
    """Add one side of the device to `spec` under `parent`.

    Args:
        spec: the spec to add to; angles are written in its compiler's unit.
        parent: body carrying the frame base.
        prefix: name prefix of every element.
        setting: B_c (cable point) and B_a (cuff).
        params: device parameters.
        chain: the fitted hinge chain of the frame (fitted_frame).
        mode: profile leaves the cable tendon unlimited; mechanism limits it to L_c.
        pos: (3,) frame base (the clamped bottom of the back frame) in `parent` [m].
        quat: (4,) orientation of the device trunk frame D in `parent`.
        arm_lateral_m: None for the standalone arm link (cuff site on the shoulder
            element, B_a along its arm). Otherwise the human's arm: the arm link turns
            on a swing hinge whose axis, the shoulder element's in-plane normal, passes
            through the point of the shoulder hinge axis `arm_lateral_m` along +z from
            the frame's plane (where the glenohumeral centre lies); it telescopes freely
            along itself (the cuff slides on it, so it carries the cuff force only
            perpendicular to the link, as the paper's eq. 4), and the cuff turns on its
            end on a ball (about the humerus long axis the paper's revolute, and the
            two tilts).

    Returns:
        The names of the side's elements.
    """
    angle = 180.0 / math.pi if spec.compiler.degree else 1.0
    names = SideNames.make(prefix, chain.n_links, with_arm=arm_lateral_m is not None)
    geometry = frame_geometry(chain, params)
    frame_mass = DEVICE_MASSES_KG["frame"]
    total_length = chain.length_m
    base = parent.add_body(name=names.frame_base, pos=list(pos), quat=list(quat))
    base.gravcomp = 1.0
    hinge0 = [*geometry.hinges_m[0], 0.0]
    base_length = float(np.linalg.norm(geometry.hinges_m[0]))
    _capsule(base, (0.0, 0.0, 0.0), hinge0, frame_mass * base_length / total_length)
    base.add_site(name=names.cable_anchor, pos=[*geometry.anchor_m, 0.0], size=[0.005, 0, 0])

    body, previous_length = base, None
    for i, (name, joint_name) in enumerate(zip(names.links, names.hinges, strict=True)):
        rest = float(chain.rest_angles_rad[i])
        if i == 0:
            link_pos, turn = hinge0, geometry.base_angle_rad + rest
        else:
            link_pos, turn = [previous_length, 0.0, 0.0], rest
        body = body.add_body(name=name, pos=link_pos, quat=_rotz_quat(turn))
        body.gravcomp = 1.0
        joint = body.add_joint(
            name=joint_name,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            ref=rest * angle,
            springref=rest * angle,
            stiffness=[float(chain.stiffness_Nm_per_rad[i]), 0.0, 0.0],
            damping=[_JOINT_DAMPING, 0.0, 0.0],
        )
        _free(joint)
        length = float(chain.link_lengths_m[i])
        _capsule(body, (0.0, 0.0, 0.0), (length, 0.0, 0.0), frame_mass * length / total_length)
        previous_length = length

    # the top of the frame and the shoulder centre, in the last link's frame
    tip_frame = chain.tip_angle_offset_rad
    top_quat = _rotz_quat(tip_frame)
    body.add_site(name=names.top, pos=[previous_length, 0.0, 0.0], quat=top_quat, size=[0.004])
    centre = np.array([previous_length, 0.0]) + _rot2(tip_frame) @ np.asarray(
        params.shoulder_centre_in_top_frame_m
    )
    _capsule(body, (previous_length, 0.0, 0.0), (*centre, 0.0), 0.0, radius=0.004)
    shoulder = body.add_body(
        name=names.shoulder, pos=[*centre, 0.0], quat=_rotz_quat(-geometry.top_turn_rad)
    )
    shoulder.gravcomp = 1.0
    _free(
        shoulder.add_joint(
            name=names.shoulder,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, 1.0],
            damping=[_JOINT_DAMPING, 0.0, 0.0],
        )
    )
    cable_dir = params.v_angle_rad - math.pi / 2  # the cable arm, 140° from the arm link
    cable_point = setting.bc_m * np.array([math.cos(cable_dir), math.sin(cable_dir), 0.0])
    shoulder.add_site(name=names.cable_point, pos=list(cable_point), size=[0.004])
    element_mass = DEVICE_MASSES_KG["shoulder"]
    _capsule(shoulder, (0, 0, 0), cable_point, element_mass / 2, rgba=(0.6, 0.3, 0.1, 1))
    _capsule(shoulder, (0, 0, 0), (0, -0.05, 0), element_mass / 2, rgba=(0.6, 0.3, 0.1, 1))
    if arm_lateral_m is None:
        _capsule(shoulder, (0, -0.05, 0), (0, -setting.ba_m, 0), DEVICE_MASSES_KG["arm_link"])
        shoulder.add_site(name=names.cuff, pos=[0.0, -setting.ba_m, 0.0], size=[0.008])
    else:
        _add_arm(shoulder, names, setting, arm_lateral_m)

    tendon = spec.add_tendon(name=names.cable)
    tendon.wrap_site(names.cable_point)
    tendon.wrap_site(names.cable_anchor)
    tendon.width = 0.002
    tendon.rgba = [0.9, 0.1, 0.1, 1.0]
    if mode is SupportMode.MECHANISM:
        tendon.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        tendon.range = [0.0, params.cable_length_m]
        # forward simulation only (the statics enforce the cable rigidly): a 5 ms time
        # constant, chosen as the stiffest MuJoCo accepts (2.5 timesteps of 2 ms)
        tendon.solref_limit = [0.005, 1.0]
    else:
        tendon.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    return names


def _add_arm(shoulder, names: SideNames, setting: DeviceSetting, arm_lateral_m: float) -> None:
    """The composed model's arm link: swing hinge, telescopic slide, cuff on a ball."""
    mass = DEVICE_MASSES_KG["arm_link"]
    swing = shoulder.add_body(name=names.arm_swing, pos=[0.0, 0.0, arm_lateral_m])
    swing.gravcomp = 1.0
    _free(
        swing.add_joint(
            name=names.arm_swing + "_hinge",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[1.0, 0.0, 0.0],
            damping=[_JOINT_DAMPING, 0.0, 0.0],
        )
    )
    _sphere(swing, (0, 0, 0), mass * 0.2, 0.01, (0.6, 0.3, 0.1, 1))
    _capsule(swing, (0, 0, -arm_lateral_m), (0, 0, 0), 0.0, rgba=(0.6, 0.3, 0.1, 1), radius=0.004)
    link = swing.add_body(name=names.arm_link)
    link.gravcomp = 1.0
    _free(
        link.add_joint(
            name=names.arm_link + "_slide",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, -1.0, 0.0],
            damping=[1.0, 0.0, 0.0],  # chosen, simulation only [N·s/m]
        )
    )
    _capsule(link, (0, 0, 0), (0, -setting.ba_m, 0), mass * 0.8)
    cuff = link.add_body(name=names.cuff_body, pos=[0.0, -setting.ba_m, 0.0])
    cuff.gravcomp = 1.0
    _free(cuff.add_joint(name=names.cuff_body + "_ball", type=mujoco.mjtJoint.mjJNT_BALL))
    _sphere(cuff, (0, 0, 0), DEVICE_MASSES_KG["cuff"], 0.02, (0.2, 0.5, 0.8, 0.6))
    cuff.add_site(name=names.cuff, size=[0.008])


def shoulder_angle_rad(data, frame_base: int, shoulder: int) -> float:
    """The shoulder element's angle θ in the device trunk frame D [rad], in (−90°, 270°].

    0 with the arm link hanging down, positive forward (paper's shoulder angle).
    """
    R = data.xmat[frame_base].reshape(3, 3).T @ data.xmat[shoulder].reshape(3, 3)
    angle = math.atan2(R[1, 0], R[0, 0])
    return angle + 2 * math.pi if angle <= -math.pi / 2 else angle


# -- the standalone device --------------------------------------------------------------

STANDALONE_QUAT = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
"""D in the standalone world: x anterior, y superior → world z, the hinge axis (D's z,
the wearer's right) → world −y; the human model stands the same way (STANDING_QUAT)."""


@dataclasses.dataclass(frozen=True, eq=False)
class StandaloneDevice:
    """One side of the device, its frame base fixed to the world, in its sagittal plane.

    Attributes:
        model: the compiled MJCF (nv = n_links + 1: the frame hinges and the shoulder).
        spec: the spec it was compiled from (spec.to_xml() writes the MJCF).
        setting: B_c and B_a.
        options: links and support mode.
        params: device parameters.
        chain: the fitted hinge chain the frame is built from.
        names: element names (prefix ``skelex_``).
        gauss5: T(θ) the profile mode applies (also stored in the MJCF as the custom
            numeric ``skelex_support_gauss5``: a (5), b (5), c (5), θ in degrees).
    """

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    setting: DeviceSetting
    options: DeviceOptions
    params: SkelexParameters
    chain: HingeChain
    names: SideNames
    gauss5: Gauss5


def build_device(
    setting: DeviceSetting,
    *,
    options: DeviceOptions | None = None,
    params: SkelexParameters | None = None,
) -> StandaloneDevice:
    """The standalone MJCF device for one setting.

    Raises:
        SettingError: B_c or B_a outside the device's range.
    """
    options = options or DeviceOptions()
    params = params if params is not None else load_parameters()
    check_setting(setting, params)
    chain, _ = fitted_frame(params, options.n_links)
    gauss5 = setting_gauss5(setting, params)
    spec = mujoco.MjSpec()
    spec.modelname = "skelex360_side"
    spec.compiler.degree = False
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    names = add_device_side(
        spec,
        spec.worldbody,
        prefix="skelex_",
        setting=setting,
        params=params,
        chain=chain,
        mode=options.support_mode,
        quat=STANDALONE_QUAT,
    )
    add_gauss5_numeric(spec, "skelex_support_gauss5", gauss5)
    return StandaloneDevice(
        model=spec.compile(),
        spec=spec,
        setting=setting,
        options=options,
        params=params,
        chain=chain,
        names=names,
        gauss5=gauss5,
    )


def write_device_xml(out_xml: Path | str, device: StandaloneDevice) -> mujoco.MjModel:
    """Write the standalone device's MJCF (primitive geoms only, no assets).

    Returns the model compiled from the written file.

    Raises:
        ModelError: the name does not end in .xml or its folder does not exist.
    """
    out_xml = check_xml_path(out_xml)
    out_xml.write_text(device.spec.to_xml())
    return mujoco.MjModel.from_xml_path(str(out_xml))


def add_gauss5_numeric(spec: mujoco.MjSpec, name: str, gauss5: Gauss5) -> None:
    """Store T(θ)'s 15 coefficients (a [N·m], b [deg], c [deg]) as a custom numeric."""
    numeric = spec.add_numeric(name=name)
    numeric.data = [*gauss5.a_Nm, *gauss5.b_deg, *gauss5.c_deg]
    numeric.size = 15


@dataclasses.dataclass(frozen=True)
class DeviceState:
    """Static equilibrium of the standalone device at one shoulder angle.

    Positions in the device trunk frame D (x anterior, y superior) [m].

    Attributes:
        angle_deg: shoulder angle θ held by the arm [deg].
        support_force_N: F_a, the arm cuff's push on the arm, perpendicular to the arm
            link [N].
        support_torque_Nm: F_a·B_a about O_r [N·m].
        cable_force_N: cable tension [N], 0 when slack.
        cable_slack: the cable is shorter than L_c and carries nothing.
        hinge_angles_rad: (N,) frame hinge angles φ [rad].
        points_m: (N+1, 2) hinge points, then the top of the frame.
        shoulder_centre_m: (2,) O_r.
        cuff_m: (2,) the cuff.
        elastic_energy_J: ½Σk(φ − θ0)² of the frame [J].
        qpos: (nq,) the model's configuration (warm start of the next angle).
        multipliers: (m,) arm force F_a [N] (and cable tension [N] in mechanism mode).
        status: the static solve's status.
    """

    angle_deg: float
    support_force_N: float
    support_torque_Nm: float
    cable_force_N: float
    cable_slack: bool
    hinge_angles_rad: np.ndarray
    points_m: np.ndarray
    shoulder_centre_m: np.ndarray
    cuff_m: np.ndarray
    elastic_energy_J: float
    qpos: np.ndarray
    multipliers: np.ndarray
    status: StaticsStatus


@dataclasses.dataclass(frozen=True, eq=False)
class DeviceSweep:
    """Equilibria of the standalone device along a sequence of shoulder angles.

    Attributes:
        setting: B_c and B_a.
        mode: how the support was made.
        states: (K,) one equilibrium per angle, in path order.
    """

    setting: DeviceSetting
    mode: SupportMode
    states: tuple[DeviceState, ...]

    def column(self, name: str) -> np.ndarray:
        """One DeviceState field over the path, (K, ...)."""
        return np.array([getattr(state, name) for state in self.states])

    @property
    def angles_deg(self) -> np.ndarray:
        """(K,) shoulder angles [deg]."""
        return self.column("angle_deg")

    @property
    def support_torque_Nm(self) -> np.ndarray:
        """(K,) support torque [N·m]."""
        return self.column("support_torque_Nm")

    @property
    def converged(self) -> np.ndarray:
        """(K,) each angle's solve converged."""
        return np.array([state.status.converged for state in self.states])

    def energy_balance(self) -> tuple[float, float]:
        """Work of the arm on the device along the path and the frame's energy change [J].

        Work: ∫ f·dc, f = −F_a·û_support the arm's force on the cuff, c the cuff, by
        the trapezoidal rule. With an inextensible cable and a free shoulder hinge the
        two agree up to the rule's O(h²) error.
        """
        angles = np.radians(self.angles_deg)
        force = -self.column("support_force_N")[:, None] * np.stack(
            [np.cos(angles), np.sin(angles)], axis=-1
        )
        cuff = self.column("cuff_m")
        work = float(np.sum((force[1:] + force[:-1]) / 2 * np.diff(cuff, axis=0)))
        energy = self.column("elastic_energy_J")
        return work, float(energy[-1] - energy[0])


class _StandaloneProblem(StaticsProblem):
    """The standalone device holding shoulder angle θ: the paper's boundary condition.

    The arm turns about the device's own shoulder centre (the paper's equations put
    the wearer's shoulder at O_r) and holds the shoulder element at θ by a force at
    the cuff perpendicular to the arm link (eq. 4). That is not a MuJoCo constraint
    (the arm's pivot would have to move with O_r), so it is this problem's first
    row: value θ(q) − θ, force direction −û_support at the cuff, multiplier F_a.
    The second row (mechanism mode) is the cable: length − L_c ≤ 0, tension ≥ 0.
    """

    def __init__(self, device: StandaloneDevice) -> None:
        model = device.model
        self.model, self.data = model, mujoco.MjData(model)
        self.dofs = np.arange(model.nv)
        self.mechanism = device.options.support_mode is SupportMode.MECHANISM
        self.one_sided = np.array([False, True][: 1 + self.mechanism])
        names = device.names
        self.base = model.body(names.frame_base).id
        self.shoulder = model.body(names.shoulder).id
        self.shoulder_dof = int(model.jnt_dofadr[model.joint(names.shoulder).id])
        self.cuff = model.site(names.cuff).id
        self.point = model.site(names.cable_point).id
        self.anchor = model.site(names.cable_anchor).id
        self.cable_length = device.params.cable_length_m
        self.gauss5 = device.gauss5
        self.springs = joint_springs(model, self.dofs)
        self.target_rad = 0.0

    def evaluate(self, qpos: np.ndarray) -> ConstraintRows:
        model, data, dofs = self.model, self.data, self.dofs
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        force = self.springs(qpos)
        theta = shoulder_angle_rad(data, self.base, self.shoulder)
        if not self.mechanism:
            force[self.shoulder_dof] += float(self.gauss5.torque_Nm(math.degrees(theta)))
        axis = data.xmat[self.base].reshape(3, 3)[:, 2]
        jacr = np.zeros((3, model.nv))
        mujoco.mj_jacBody(model, data, None, jacr, self.shoulder)
        jp, _ = site_jacobians(model, data, self.cuff, dofs)
        support = data.xmat[self.base].reshape(3, 3)[:, :2] @ [math.cos(theta), math.sin(theta)]
        values = [math.remainder(theta - self.target_rad, 2 * math.pi)]
        gradients, forces = [axis @ jacr[:, dofs]], [-(support @ jp)]
        if self.mechanism:
            length, gradient = cable_row(model, data, self.point, self.anchor, dofs)
            values.append(length - self.cable_length)
            gradients.append(gradient)
            forces.append(-gradient)
        return ConstraintRows(force, np.array(values), np.array(gradients), np.array(forces))


def _analytic_guess(device: StandaloneDevice, angle_rad: float):
    """Configuration, multipliers and active set from the analytic device at θ."""
    model, chain, names = device.model, device.chain, device.names
    qpos = model.qpos0.copy()
    hinges = [model.jnt_qposadr[model.joint(name).id] for name in names.hinges]
    shoulder = model.jnt_qposadr[model.joint(names.shoulder).id]
    if device.options.support_mode is SupportMode.MECHANISM:
        state = SkelexChain(device.params).solve(device.setting, angle_rad)
        n = device.params.n_elements
        load = state.unknowns[n : n + 2]
        offset = device.params.shoulder_centre_in_top_frame_m
        angles = chain.equilibrium(load, load_offset_m=offset).angles_rad
        multipliers = np.array([state.support_force_N, state.cable_force_N])
        active = np.array([True, not state.cable_slack])
    else:
        angles = chain.rest_angles_rad.copy()
        torque = float(device.gauss5.torque_Nm(math.degrees(angle_rad)))
        multipliers, active = np.array([torque / device.setting.ba_m]), np.array([True])
    qpos[hinges] = angles
    qpos[shoulder] = angle_rad - float(np.sum(angles - chain.rest_angles_rad))
    return qpos, multipliers, active


def solve_device(device: StandaloneDevice, angles_deg: npt.ArrayLike) -> DeviceSweep:
    """Static equilibria of the standalone device along shoulder angles, in order.

    Each angle starts from the previous equilibrium, or from the analytic device's
    (exosim.exo.skelex) if that fails; an angle that does not converge keeps its
    status (converged False) and the sweep goes on.

    Args:
        device: the standalone device.
        angles_deg: (K,) shoulder angles θ [deg], within the device's range.

    Raises:
        SettingError: an angle outside the device's range (params.toml [range]).
    """
    angles = np.asarray(angles_deg, dtype=float).reshape(-1)
    if angles.size == 0:
        raise SettingError("the angle sweep is empty; give at least one shoulder angle.")
    SkelexChain(device.params).check_angles(np.radians(angles))
    problem = _StandaloneProblem(device)
    model, names = device.model, device.names
    hinges = [model.jnt_qposadr[model.joint(name).id] for name in names.hinges]
    bodies = [model.body(name).id for name in names.links]
    top = model.site(names.top).id
    states: list[DeviceState] = []
    for angle in angles:
        problem.target_rad = math.radians(angle)
        guesses = [_analytic_guess(device, problem.target_rad)]
        if states and states[-1].status.converged:
            last = states[-1]
            guesses.insert(0, (last.qpos, last.multipliers, np.array([True, not last.cable_slack])))
        for qpos, multipliers, active in guesses:
            solution = solve_statics(problem, qpos, multipliers, active[: problem.one_sided.size])
            if solution.status.converged:
                break
        problem.evaluate(solution.qpos)
        data = problem.data
        R = data.xmat[problem.base].reshape(3, 3)
        origin = data.xpos[problem.base]

        def in_d(point: np.ndarray) -> np.ndarray:
            return (R.T @ (point - origin))[:2]  # noqa: B023 - used at once

        mechanism = problem.mechanism
        taut = bool(mechanism and solution.active[1])
        force = float(solution.multipliers[0])
        points = np.array([in_d(data.xpos[b]) for b in bodies] + [in_d(data.site_xpos[top])])
        states.append(
            DeviceState(
                angle_deg=float(angle),
                support_force_N=force,
                support_torque_Nm=force * device.setting.ba_m,
                cable_force_N=float(solution.multipliers[1]) if taut else 0.0,
                cable_slack=mechanism and not taut,
                hinge_angles_rad=solution.qpos[hinges].copy(),
                points_m=points,
                shoulder_centre_m=in_d(data.xpos[problem.shoulder]),
                cuff_m=in_d(data.site_xpos[problem.cuff]),
                elastic_energy_J=spring_energy_J(model, solution.qpos, names.hinges),
                qpos=solution.qpos,
                multipliers=solution.multipliers,
                status=solution.status,
            )
        )
    return DeviceSweep(device.setting, device.options.support_mode, tuple(states))
