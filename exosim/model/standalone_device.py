"""The standalone MJCF device: one side of it, its frame base fixed to the world.

build_device builds the side (exosim.model.device.add_device_side) on its own, with
D placed by STANDALONE_QUAT; write_device_xml writes its MJCF.

Statics (solve_device). The standalone device holds a shoulder angle as the paper's
equations do, and its equilibrium is solved with the cable as a rigid one-sided
closure (exosim.model.statics: MuJoCo's soft tendon limit, taken at its rigid limit):
the hinge springs are the MJCF's (jnt_stiffness, qpos_spring), the cable's length
and direction its tendon's. With the inclined shoulder axis, the carrier's equality
(exosim.model.device) is one more rigid closure, and each state reports the
out-of-plane force and the moment about z that the axis holds, as the analytic
model does.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.errors import SettingError
from exosim.exo.chain import HingeChain
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, setting_gauss5
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.model.device import (
    DeviceOptions,
    SideNames,
    SupportMode,
    add_device_side,
    add_gauss5_numeric,
    axis_in_trunk,
    check_setting,
    fitted_frame,
    shoulder_angle_rad,
)
from exosim.model.export import check_xml_path
from exosim.model.statics import (
    ConstraintRows,
    JointSprings,
    StaticsProblem,
    StaticsStatus,
    cable_row,
    fixed_tendon_row,
    site_jacobians,
    solve_statics,
    spring_energy_J,
)

__all__ = [
    "STANDALONE_QUAT",
    "DeviceState",
    "DeviceSweep",
    "StandaloneDevice",
    "build_device",
    "solve_device",
    "write_device_xml",
]


STANDALONE_QUAT = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
"""D in the standalone world: x anterior, y superior → world z, the hinge axis (D's z,
the wearer's right) → world −y; the human model stands the same way (STANDING_QUAT)."""


@dataclasses.dataclass(frozen=True, eq=False)
class StandaloneDevice:
    """One side of the device, its frame base fixed to the world, in its sagittal plane.

    Attributes:
        model: the compiled MJCF (nv = n_links + 1: the frame hinges and the shoulder;
            + 1, the axis's carrier, when the shoulder axis is inclined).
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
        cuff_m: (3,) the cuff (z out of the frame's plane).
        support_direction: (3,) the unit direction ŵ of the support force on the arm.
        out_of_plane_force_N: z component of the force the shoulder element puts on
            the top of the frame, F_c·ĉ − F_a·ŵ, from the MJCF's sites (carried by the
            frame hinges; analytic: ChainState.out_of_plane_force_N) [N].
        axis_moment_Nm: the z component of the cable's and the arm's moment about O_r
            on the element, which the inclined axis's equality holds (its multiplier,
            sign reversed; analytic: ChainState.hinge_moment_Nm[2]); 0 for the planar
            device [N·m].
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
    support_direction: np.ndarray
    out_of_plane_force_N: float
    axis_moment_Nm: float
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

        Work: ∫ f·dc, f = −F_a·ŵ the arm's force on the cuff, c the cuff, by the
        trapezoidal rule. With an inextensible cable and a free shoulder hinge the
        two agree up to the rule's O(h²) error.
        """
        force = -self.column("support_force_N")[:, None] * self.column("support_direction")
        power = (force[1:] + force[:-1]) / 2 * np.diff(self.column("cuff_m"), axis=0)
        work = float(np.sum(power[:, :2])) + float(np.sum(power[:, 2]))  # in, out of plane
        energy = self.column("elastic_energy_J")
        return work, float(energy[-1] - energy[0])


class _StandaloneProblem(StaticsProblem):
    """The standalone device holding shoulder angle θ: the paper's boundary condition.

    The arm turns about the device's own shoulder centre (the paper's equations put
    the wearer's shoulder at O_r) and holds the shoulder element at θ by a force at
    the cuff perpendicular to the arm link (eq. 4). That is not a MuJoCo constraint
    (the arm's pivot would have to move with O_r), so it is this problem's first
    row: value θ(q) − θ, force direction −ŵ at the cuff, multiplier F_a.
    The second row (mechanism mode) is the cable: length − L_c ≤ 0, tension ≥ 0. The
    last (inclined axis) is the carrier's equality: its turn in D stays 0.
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
        self.springs = JointSprings(model, self.dofs)
        self.target_rad = 0.0
        self.inclined = names.axis is not None
        if self.inclined:
            self.one_sided = np.append(self.one_sided, False)
        self.axis_frame = axis_in_trunk(device.params) if self.inclined else None
        self.axis_turn = model.tendon(names.axis_turn).id if self.inclined else None

    def support_direction(self, data, theta: float) -> np.ndarray:
        """ŵ (3,), world: the support arm's normal in the element's plane (n × u_arm)."""
        R_D = data.xmat[self.base].reshape(3, 3)
        if self.inclined:
            return data.xmat[self.shoulder].reshape(3, 3)[:, 0].copy()
        return R_D[:, :2] @ [math.cos(theta), math.sin(theta)]

    def evaluate(self, qpos: np.ndarray) -> ConstraintRows:
        model, data, dofs = self.model, self.data, self.dofs
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        force = self.springs(qpos)
        theta = shoulder_angle_rad(data, self.base, self.shoulder, self.axis_frame)
        if not self.mechanism:
            force[self.shoulder_dof] += float(self.gauss5.torque_Nm(math.degrees(theta)))
        R_D = data.xmat[self.base].reshape(3, 3)
        axis = R_D[:, 2] if self.axis_frame is None else R_D @ self.axis_frame[:, 2]
        jacr = np.zeros((3, model.nv))
        mujoco.mj_jacBody(model, data, None, jacr, self.shoulder)
        jp, _ = site_jacobians(model, data, self.cuff, dofs)
        support = self.support_direction(data, theta)
        values = [math.remainder(theta - self.target_rad, 2 * math.pi)]
        gradients, forces = [axis @ jacr[:, dofs]], [-(support @ jp)]
        if self.mechanism:
            length, gradient = cable_row(model, data, self.point, self.anchor, dofs)
            values.append(length - self.cable_length)
            gradients.append(gradient)
            forces.append(-gradient)
        if self.inclined:
            turn, gradient = fixed_tendon_row(model, qpos, self.axis_turn, dofs)
            values.append(turn)
            gradients.append(gradient)
            forces.append(gradient)
        return ConstraintRows(force, np.array(values), np.array(gradients), np.array(forces))


def _analytic_guess(device: StandaloneDevice, angle_rad: float):
    """Configuration, multipliers and active set from the analytic device at θ."""
    model, chain, names = device.model, device.chain, device.names
    inclined = names.axis is not None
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
    frame_turn = float(np.sum(angles - chain.rest_angles_rad))
    if inclined:  # the carrier turns the frame's turn back; θ is the element's own hinge
        qpos[model.jnt_qposadr[model.joint(names.axis).id]] = -frame_turn
        qpos[shoulder] = angle_rad
        return qpos, np.append(multipliers, 0.0), np.append(active, True)
    qpos[shoulder] = angle_rad - frame_turn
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
    last_active = None  # the previous angle's active set
    for angle in angles:
        problem.target_rad = math.radians(angle)
        guesses = [_analytic_guess(device, problem.target_rad)]
        if states and states[-1].status.converged:
            last = states[-1]
            guesses.insert(0, (last.qpos, last.multipliers, last_active))
        for qpos, multipliers, active in guesses:
            solution = solve_statics(problem, qpos, multipliers, active)
            if solution.status.converged:
                break
        problem.evaluate(solution.qpos)
        data = problem.data
        R = data.xmat[problem.base].reshape(3, 3)
        origin = data.xpos[problem.base]

        def in_d(point: np.ndarray) -> np.ndarray:
            return R.T @ (point - origin)  # noqa: B023 - used at once

        mechanism = problem.mechanism
        taut = bool(mechanism and solution.active[1])
        force = float(solution.multipliers[0])
        tension = float(solution.multipliers[1]) if taut else 0.0
        points = np.array(
            [in_d(data.xpos[b])[:2] for b in bodies] + [in_d(data.site_xpos[top])[:2]]
        )
        if problem.inclined:
            theta = shoulder_angle_rad(data, problem.base, problem.shoulder, problem.axis_frame)
            support = R.T @ problem.support_direction(data, theta)
        else:  # the held angle's in-plane normal
            support = np.array([math.cos(problem.target_rad), math.sin(problem.target_rad), 0.0])
        to_anchor = in_d(data.site_xpos[problem.anchor]) - in_d(data.site_xpos[problem.point])
        on_frame = tension * to_anchor / np.linalg.norm(to_anchor) - force * support
        last_active = solution.active.copy()
        states.append(
            DeviceState(
                angle_deg=float(angle),
                support_force_N=force,
                support_torque_Nm=force * device.setting.ba_m,
                cable_force_N=tension,
                cable_slack=mechanism and not taut,
                hinge_angles_rad=solution.qpos[hinges].copy(),
                points_m=points,
                shoulder_centre_m=in_d(data.xpos[problem.shoulder])[:2],
                cuff_m=in_d(data.site_xpos[problem.cuff]),
                support_direction=support,
                out_of_plane_force_N=float(on_frame[2]),
                axis_moment_Nm=-float(solution.multipliers[-1]) if problem.inclined else 0.0,
                elastic_energy_J=spring_energy_J(model, solution.qpos, names.hinges),
                qpos=solution.qpos,
                multipliers=solution.multipliers,
                status=solution.status,
            )
        )
    return DeviceSweep(device.setting, device.options.support_mode, tuple(states))
