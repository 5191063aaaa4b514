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
- The inclined shoulder axis (params shoulder_axis_inclination_rad β > 0, the
  convention of exosim.exo.skelex): the hinge ``P shoulder`` turns about
  n = (sin β cos ψ, sin β sin ψ, cos β) in D, and the element's body frame is
  (n × u₀, −u₀, n), u₀ the hanging direction (skelex.shoulder_axis_basis), so the
  element's own geometry is the planar one turned onto n. The axis keeps its
  direction in D, as the analytic model has it: the element sits on a carrier body
  ``P axis`` on a free hinge about z at O_r, and the equality ``P axis_turn`` holds
  the fixed tendon of the same name (the sum of the frame hinges' and the carrier's
  angles, the carrier's turn in D) at its rest length. The carrier's hinge passes
  no moment about z to the frame, whose hinges so carry the in-plane forces alone;
  the equality takes the element's moment about z, as the analytic model's axis
  does. With β = 0 neither is built and the model is the planar one.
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
screws; 0.15 kg shoulder element, 0.1 kg arm link, 0.05 kg cuff, 0.01 kg the inclined
axis's carrier.

The standalone device, one side fixed to the world, and its statics are in
exosim.model.standalone_device.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from collections.abc import Sequence

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.exo.chain import HingeChain
from exosim.exo.chain_fit import FitReport, fit_hinge_chain
from exosim.exo.params import SkelexParameters
from exosim.exo.profile import Gauss5
from exosim.exo.skelex import DeviceSetting, SkelexChain, shoulder_axis_basis

__all__ = [
    "DEVICE_MASSES_KG",
    "DeviceOptions",
    "FrameGeometry",
    "SideNames",
    "SupportMode",
    "add_device_side",
    "add_gauss5_numeric",
    "axis_in_trunk",
    "check_setting",
    "fitted_frame",
    "frame_geometry",
    "shoulder_angle_rad",
]

DEVICE_MASSES_KG = {"frame": 0.2, "shoulder": 0.15, "arm_link": 0.1, "cuff": 0.05, "axis": 0.01}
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
        axis: the inclined axis's carrier body and its hinge (same name); None for
            the planar device.
        axis_turn: the fixed tendon and the equality that hold the carrier's turn;
            None for the planar device.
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
    axis: str | None = None
    axis_turn: str | None = None

    @classmethod
    def make(
        cls, prefix: str, n_links: int, *, with_arm: bool, inclined: bool = False
    ) -> SideNames:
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
            axis=prefix + "axis" if inclined else None,
            axis_turn=prefix + "axis_turn" if inclined else None,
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


def axis_in_trunk(params: SkelexParameters) -> np.ndarray:
    """(3, 3) the inclined shoulder element's body frame in D, columns n × u₀, −u₀, n
    (exosim.exo.skelex.shoulder_axis_basis): the planar element's x, y, z turned onto n."""
    n_axis, hanging, across = shoulder_axis_basis(params)
    return np.column_stack([across, -hanging, n_axis])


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


def _free_hinge(body, name: str, axis: Sequence[float]) -> None:
    """A free, lightly damped hinge of `body` about `axis` (in its frame)."""
    _free(
        body.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=list(axis),
            damping=[_JOINT_DAMPING, 0.0, 0.0],
        )
    )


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
            the frame's plane (where the glenohumeral centre lies; on the inclined
            axis, arm_lateral_m / cos β along it); it telescopes freely
            along itself (the cuff slides on it, so it carries the cuff force only
            perpendicular to the link, as the paper's eq. 4), and the cuff turns on its
            end on a ball (about the humerus long axis the paper's revolute, and the
            two tilts).

    Returns:
        The names of the side's elements.
    """
    angle = 180.0 / math.pi if spec.compiler.degree else 1.0
    inclined = params.shoulder_axis_inclination_rad != 0.0
    names = SideNames.make(
        prefix, chain.n_links, with_arm=arm_lateral_m is not None, inclined=inclined
    )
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
    in_d = _rotz_quat(-geometry.top_turn_rad)  # the last link's frame back to D's axes
    if inclined:
        carrier = body.add_body(name=names.axis, pos=[*centre, 0.0], quat=in_d)
        carrier.gravcomp = 1.0
        _free_hinge(carrier, names.axis, (0.0, 0.0, 1.0))
        _sphere(carrier, (0, 0, 0), DEVICE_MASSES_KG["axis"], 0.01, (0.6, 0.3, 0.1, 1))
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axis_in_trunk(params).reshape(-1))
        shoulder = carrier.add_body(name=names.shoulder, quat=list(quat))
    else:
        shoulder = body.add_body(name=names.shoulder, pos=[*centre, 0.0], quat=in_d)
    shoulder.gravcomp = 1.0
    _free_hinge(shoulder, names.shoulder, (0.0, 0.0, 1.0))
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
        _add_arm(shoulder, names, setting, arm_lateral_m, params.shoulder_axis_inclination_rad)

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
    if inclined:
        _hold_axis(spec, names)
    return names


def _hold_axis(spec: mujoco.MjSpec, names: SideNames) -> None:
    """The equality that keeps the inclined axis's carrier at its rest turn in D."""
    turn = spec.add_tendon(name=names.axis_turn)
    for joint in (*names.hinges, names.axis):
        turn.wrap_joint(joint, 1.0)
    spec.add_equality(
        name=names.axis_turn,
        type=mujoco.mjtEq.mjEQ_TENDON,
        objtype=mujoco.mjtObj.mjOBJ_TENDON,
        name1=names.axis_turn,
        solref=[0.005, 1.0],  # as the cable's: forward simulation only
    )


def _add_arm(
    shoulder, names: SideNames, setting: DeviceSetting, arm_lateral_m: float, inclination_rad
) -> None:
    """The composed model's arm link: swing hinge, telescopic slide, cuff on a ball; the
    swing centre on the shoulder axis, `arm_lateral_m` along z from the frame's plane."""
    mass = DEVICE_MASSES_KG["arm_link"]
    along_axis = arm_lateral_m  # the element's z is its axis n; planar: n = z
    if names.axis is not None:
        along_axis = arm_lateral_m / math.cos(inclination_rad)
    swing = shoulder.add_body(name=names.arm_swing, pos=[0.0, 0.0, along_axis])
    swing.gravcomp = 1.0
    _free_hinge(swing, names.arm_swing + "_hinge", (1.0, 0.0, 0.0))
    _sphere(swing, (0, 0, 0), mass * 0.2, 0.01, (0.6, 0.3, 0.1, 1))
    _capsule(swing, (0, 0, -along_axis), (0, 0, 0), 0.0, rgba=(0.6, 0.3, 0.1, 1), radius=0.004)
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


def shoulder_angle_rad(
    data, frame_base: int, shoulder: int, axis_frame: np.ndarray | None = None
) -> float:
    """The shoulder element's angle θ in the device trunk frame D [rad], in (−90°, 270°].

    0 with the arm link hanging down, positive forward (paper's shoulder angle).
    axis_frame: (3, 3) the inclined element's frame at θ = 0 in D (axis_in_trunk);
    None for the planar device. θ is then the turn of the element's x axis about n
    from the hanging pose (exosim.exo.skelex).
    """
    R = data.xmat[frame_base].reshape(3, 3).T @ data.xmat[shoulder].reshape(3, 3)
    if axis_frame is None:
        angle = math.atan2(R[1, 0], R[0, 0])
    else:
        x_axis = R[:, 0]
        angle = math.atan2(float(x_axis @ axis_frame[:, 1]), float(x_axis @ axis_frame[:, 0]))
    return angle + 2 * math.pi if angle <= -math.pi / 2 else angle


def add_gauss5_numeric(spec: mujoco.MjSpec, name: str, gauss5: Gauss5) -> None:
    """Store T(θ)'s 15 coefficients (a [N·m], b [deg], c [deg]) as a custom numeric."""
    numeric = spec.add_numeric(name=name)
    numeric.data = [*gauss5.a_Nm, *gauss5.b_deg, *gauss5.c_deg]
    numeric.size = 15
