"""The worn device's statics problem: its coordinates solved, the human's held.

What `exosim.model.statics.solve_statics` evaluates at each trial configuration of a
frame (exosim.model.frame_equilibrium): the joint springs, in profile mode the support
torque T(θ) on each shoulder element, the cuff welds (3 translations, 3 rotations each),
in mechanism mode the cables, and with the inclined axis the carriers' equalities (last).

It works on the device alone (`ComposedModel.device_model`): the human's pose enters
once per frame (`WornStatics.place`), as the poses of the sacrum and the humeri that the
human model gives, on the mocap bodies that stand in for them; the device's bodies,
joints and sites are the composed model's, so its kinematics are the same. The indices
are looked up once and the rows written into arrays of their final shape, so that an
evaluation costs one `mj_kinematics` and `mj_comPos` of the device's few bodies and a few
dozen small array operations; the last evaluation is kept, so that asking again at the
same configuration (the active-set check, the frame's report) costs nothing. Many
configurations, each in an MjData of its own, are evaluated at once (`evaluate_many`:
the trial's segments in step, exosim.model.equilibrium_steps; `evaluate_around`: the
stiffness's finite differences), MuJoCo's calls one configuration at a time and the rows
as array operations over them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

from exosim.model.compose import BELT, BELT_JOINTS, STAND_INS, ComposedModel, side_parameters
from exosim.model.device import SupportMode, axis_in_trunk, shoulder_angle_rad
from exosim.model.myoarm import SIDES, side_name
from exosim.model.statics import ConstraintRows, JointSprings

__all__ = [
    "HumanPlacement",
    "HumanPose",
    "StackedRows",
    "WornSide",
    "WornStatics",
    "rotation_vector",
    "rotation_vectors",
]


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis times angle (3,) of a rotation matrix (3, 3) [rad], the angle in [0, π]."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).reshape(-1))
    w, x, y, z = quat.tolist()
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    sin_half = math.sqrt(x * x + y * y + z * z)
    if sin_half < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    angle = 2.0 * math.atan2(sin_half, w)
    return np.array([angle * x / sin_half, angle * y / sin_half, angle * z / sin_half])


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Axis times angle (..., 3) of rotation matrices (..., 3, 3) [rad], as
    `rotation_vector` gives them: for rotations under 120° (a positive trace) from the
    skew part 2·sin θ·axis and the trace 1 + 2·cos θ, as array operations;
    `rotation_vector` for the rest, where the skew part vanishes towards θ = π."""
    R = np.asarray(R, dtype=float)
    flat = R.reshape(*R.shape[:-2], 9)
    skew = flat[..., [7, 2, 3]] - flat[..., [5, 6, 1]]  # 2·sin θ·axis
    trace = flat[..., 0] + flat[..., 4] + flat[..., 8]
    norm = np.sqrt(np.sum(skew * skew, axis=-1))
    angle = np.arctan2(0.5 * norm, 0.5 * (trace - 1.0))
    tiny = norm < 1e-12  # θ/(2 sin θ) → 1/2
    out = skew * np.where(tiny, 0.5, angle / np.where(tiny, 1.0, norm))[..., None]
    if (trace <= 0.0).any():
        for index in zip(*np.nonzero(trace <= 0.0), strict=True):
            out[index] = rotation_vector(R[index])
    return out


def _dot(a, b) -> float:
    """a · b of two 3-sequences of floats."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class WornSide:
    """Indices of one side in the device alone (`ComposedModel.device_model`: its dofs
    are the solved coordinates), and of the human's joint and site in the human model."""

    def __init__(self, composed: ComposedModel, side: str) -> None:
        model, names = composed.device_model, composed.names[side]

        def dof(joint: str) -> int:
            return int(model.jnt_dofadr[model.joint(joint).id])

        def qadr(joint: str) -> int:
            return int(model.jnt_qposadr[model.joint(joint).id])

        self.names = names
        self.base = model.body(names.frame_base).id
        self.shoulder = model.body(names.shoulder).id
        self.shoulder_dof = dof(names.shoulder)
        self.shoulder_q = qadr(names.shoulder)
        self.hinge_q = np.array([qadr(h) for h in names.hinges])
        swing, slide, ball = names.arm_joints
        self.swing_q, self.slide_q, self.ball_q = qadr(swing), qadr(slide), qadr(ball)
        self.swing_body = model.body(names.arm_swing).id
        self.arm_link = model.body(names.arm_link).id
        self.cuff = model.site(names.cuff).id
        self.point = model.site(names.cable_point).id
        self.anchor = model.site(names.cable_anchor).id
        weld = model.equality(f"skelex_{side}_cuff").id
        self.humerus = int(model.eq_obj1id[weld])
        self.rel_pos = model.eq_data[weld][3:6].copy()
        rel = np.zeros(9)
        mujoco.mju_quat2Mat(rel, model.eq_data[weld][6:10])
        self.rel_R = rel.reshape(3, 3)
        human = composed.human_model
        self.glenoid = human.site(f"glenoid_{side}").id
        self.elevation_joint = human.joint(side_name("shoulder_elv_r", side)).id
        inclined = names.axis is not None
        self.axis_frame = (
            axis_in_trunk(side_parameters(composed.params, side)) if inclined else None
        )
        self.axis_q = qadr(names.axis) if inclined else None
        self.axis_turn = _FixedTendon(composed, names.axis_turn) if inclined else None

    def in_element(self, v: np.ndarray) -> np.ndarray:
        """A vector (3,) in D in the shoulder element's frame at θ = 0."""
        return v if self.axis_frame is None else self.axis_frame.T @ v

    def from_element(self, v: np.ndarray) -> np.ndarray:
        """A vector (3,) in the element's frame at θ = 0 in D."""
        return v if self.axis_frame is None else self.axis_frame @ v

    def hinge_axis(self, data) -> np.ndarray:
        """The shoulder element's hinge axis (3,), world."""
        return data.xmat[self.base].reshape(3, 3) @ self.from_element(np.array([0.0, 0.0, 1.0]))

    def target(self, data) -> tuple[np.ndarray, np.ndarray]:
        """The cuff's place on the humerus: point (3,) and orientation (3, 3), world."""
        R_h = data.xmat[self.humerus].reshape(3, 3)
        return data.xpos[self.humerus] + R_h @ self.rel_pos, R_h @ self.rel_R

    def angle_rad(self, data) -> float:
        """The shoulder element's angle θ in the device's frame [rad]."""
        return shoulder_angle_rad(data, self.base, self.shoulder, self.axis_frame)


class _FixedTendon:
    """A fixed tendon of hinge and slide joints held at its rest length (an mjEQ_TENDON
    equality): its length change from qpos0 Σ coef·(q − q0) [rad or m] and its constant
    gradient (n,) on the device's dofs."""

    def __init__(self, composed: ComposedModel, name: str) -> None:
        model = composed.device_model
        tendon = model.tendon(name).id
        wraps = range(
            int(model.tendon_adr[tendon]), int(model.tendon_adr[tendon] + model.tendon_num[tendon])
        )
        joints = [int(model.wrap_objid[w]) for w in wraps]
        self.coef = np.array([float(model.wrap_prm[w]) for w in wraps])
        self.qadr = np.array([int(model.jnt_qposadr[j]) for j in joints])
        self.rest = model.qpos0[self.qadr].copy()
        self.gradient = np.zeros(model.nv)
        for joint, coef in zip(joints, self.coef, strict=True):
            self.gradient[int(model.jnt_dofadr[joint])] += coef

    def turn(self, qpos: np.ndarray) -> float:
        """Σ coef·(q − q0) at qpos (nq,) [rad or m]."""
        return float(self.coef @ (qpos[self.qadr] - self.rest))


class HumanPlacement(NamedTuple):
    """The human's bodies the device attaches to (`STAND_INS`: xpos (3, 3), xquat
    (3, 4)), and both sides' glenohumeral centres and elevation axes (2, 3), world."""

    xpos: np.ndarray
    xquat: np.ndarray
    glenoid_m: np.ndarray
    elevation_axis: np.ndarray


class HumanPose:
    """Where the human model puts the bodies the device attaches to, and the glenohumeral
    centres and elevation axes the device's report reads, at a pose."""

    def __init__(self, composed: ComposedModel, sides: list[WornSide]) -> None:
        self.model = composed.human_model
        self.data = mujoco.MjData(self.model)
        self.bodies = [self.model.body(name).id for name in STAND_INS]
        self.glenoid_sites = [side.glenoid for side in sides]
        self.elevation_joints = [side.elevation_joint for side in sides]

    def place(self, human_qpos: np.ndarray) -> HumanPlacement:
        """Where they are at human_qpos (human_nq,)."""
        return HumanPlacement(*(field[0] for field in self.place_all(np.asarray(human_qpos)[None])))

    def place_all(self, human_qpos: np.ndarray) -> HumanPlacement:
        """Where they are at each of the poses human_qpos (n, human_nq): each field with a
        leading (n,)."""
        n, data = len(human_qpos), self.data
        xpos, xquat = np.empty((n, len(self.bodies), 3)), np.empty((n, len(self.bodies), 4))
        glenoid, axis = np.empty((n, 2, 3)), np.empty((n, 2, 3))
        qpos, body_xpos, body_xquat = data.qpos, data.xpos, data.xquat
        site_xpos, joint_axis = data.site_xpos, data.xaxis
        for f, pose in enumerate(human_qpos):
            qpos[:] = pose
            mujoco.mj_kinematics(self.model, data)
            xpos[f], xquat[f] = body_xpos[self.bodies], body_xquat[self.bodies]
            glenoid[f], axis[f] = site_xpos[self.glenoid_sites], joint_axis[self.elevation_joints]
        return HumanPlacement(xpos, xquat, glenoid, axis)


class StackedRows(NamedTuple):
    """The problem evaluated at k configurations at once (`WornStatics.evaluate_many`):
    `ConstraintRows`' fields with a leading (k,), and what the frame's report reads.

    Attributes:
        force, value, gradient, force_jacobian: (k, n), (k, m), (k, m, n), (k, m, n).
        angles_rad: (k, 2) the shoulder elements' angles θ [rad].
        cuff_point_m, shoulder_centre_m: (k, 2, 3) the cuff sites and the shoulder
            elements' origins, world [m].
        belt_point_m: (k, 3) the belt's origin, world [m].
        hinge_axis: (k, 2, 3) the shoulder elements' hinge axes, world.
    """

    force: np.ndarray
    value: np.ndarray
    gradient: np.ndarray
    force_jacobian: np.ndarray
    angles_rad: np.ndarray
    cuff_point_m: np.ndarray
    shoulder_centre_m: np.ndarray
    belt_point_m: np.ndarray
    hinge_axis: np.ndarray


class WornStatics:
    """The device's coordinates with the human's held (an exosim.model.statics
    StaticsProblem): springs, profile torques, cuff welds, cables, carriers' equalities.

    Attributes:
        model, data: the device alone (`ComposedModel.device_model`) and the data
            every evaluation leaves at its configuration (nothing else may move it: the
            last evaluation is kept), its human stand-ins where `place` put them.
        dofs: (n,) the device's dofs: every dof of `model`.
        one_sided: (m,) the cables' rows (mechanism mode).
        sides: (right, left) the sides' indices.
        cuff_sites, shoulder_bodies: (2,) both sides' cuff sites and shoulder element
            bodies, ids in `model`.
        glenoid_m, elevation_axis: (2, 3) both sides' glenohumeral centres and shoulder
            elevation axes, world, at the pose `place` put the human in [m].
        human: where the human model puts the stand-ins at a pose (`HumanPose`).
        stand_ins: the stand-ins' mocap indices, in `STAND_INS`' order.
    """

    def __init__(self, composed: ComposedModel) -> None:
        model = composed.device_model
        self.model = model
        self.data = mujoco.MjData(model)
        self.dofs = np.arange(model.nv)
        self.mechanism = composed.mode is SupportMode.MECHANISM
        self.sides = [WornSide(composed, side) for side in SIDES]
        self.inclined = self.sides[0].axis_turn is not None
        self.one_sided = np.array(
            [False] * 12 + [True] * (2 * self.mechanism) + [False] * (2 * self.inclined)
        )
        self.springs = JointSprings(model, self.dofs)
        belt_joints = [model.joint(f"{BELT}_{j}").id for j in BELT_JOINTS]
        self.belt = model.body(BELT).id
        self.belt_columns = np.array([int(model.jnt_dofadr[j]) for j in belt_joints])
        self.belt_q = np.array([int(model.jnt_qposadr[j]) for j in belt_joints])
        sprung = belt_joints + [model.joint(h).id for s in self.sides for h in s.names.hinges]
        self.sprung_q = np.array([int(model.jnt_qposadr[j]) for j in sprung])
        self.sprung_stiffness = np.array([float(model.jnt_stiffness[j]) for j in sprung])
        self._sprung_rest = model.qpos_spring[self.sprung_q].copy()
        self.shoulder_dofs = np.array([s.shoulder_dof for s in self.sides])
        self.gauss5 = composed.gauss5
        self.cable_length = composed.params.cable_length_m
        # both sides at once: (2,) body and site ids, (2, ...) their constant parts
        self.cuff_sites = np.array([s.cuff for s in self.sides])
        self.human = HumanPose(composed, self.sides)
        self.stand_ins = [model.body(name).mocapid[0] for name in STAND_INS]
        self._hinge_in_base = np.array([s.from_element(np.eye(3)[2]) for s in self.sides])
        self._bases = [s.base for s in self.sides]
        self._shoulders = [s.shoulder for s in self.sides]
        self.shoulder_bodies = np.array(self._shoulders)
        self._humeri = np.array([s.humerus for s in self.sides])
        self._rel_pos = np.array([s.rel_pos for s in self.sides])[..., None]
        self._rel_R = np.array([s.rel_R for s in self.sides])
        self._element_xy = [s.from_element(np.eye(3))[:, :2].T.tolist() for s in self.sides]
        self._element_axes = np.array(self._element_xy).swapaxes(1, 2)  # side, xyz, (x, y)
        self._cable_points = np.array([s.point for s in self.sides])
        self._cable_anchors = np.array([s.anchor for s in self.sides])
        g5 = composed.gauss5
        self._gauss5 = list(
            zip(g5.a_Nm.tolist(), g5.b_deg.tolist(), g5.c_deg.tolist(), strict=True)
        )
        self._cuff_jac = np.zeros((2, 2, 3, model.nv))  # side, (translation, rotation)
        self._jacp, self._anchor_jacp = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._last: tuple[bytes, ConstraintRows] | None = None
        self._around: list[mujoco.MjData] = []  # evaluate_around's
        self._around_placed = 0  # how many of them hold the stand-ins where `put` put them

    def place(self, human_qpos: np.ndarray) -> None:
        """Pose the human's stand-ins (sacrum, humeri) as the human model puts them at
        human_qpos (human_nq,), couplings applied; the next evaluation starts afresh."""
        self.put(self.human.place(human_qpos))

    def put(self, pose: HumanPlacement) -> None:
        """Pose the human's stand-ins as `HumanPose.place` gave them; the next evaluation
        starts afresh."""
        self.data.mocap_pos[self.stand_ins] = pose.xpos
        self.data.mocap_quat[self.stand_ins] = pose.xquat
        self.glenoid_m, self.elevation_axis = pose.glenoid_m, pose.elevation_axis
        self._last = None
        self._around_placed = 0

    def angles_rad(self, data) -> list[float]:
        """(2,) the shoulder elements' angles θ, as WornSide.angle_rad [rad], in floats
        (numpy's calls cost more than the arithmetic on 3-vectors)."""
        angles = []
        for base, shoulder, (x_el, y_el) in zip(
            self._bases, self._shoulders, self._element_xy, strict=True
        ):
            B, S = data.xmat[base].tolist(), data.xmat[shoulder].tolist()
            x_el_world = (_dot(B[0:3], x_el), _dot(B[3:6], x_el), _dot(B[6:9], x_el))
            y_el_world = (_dot(B[0:3], y_el), _dot(B[3:6], y_el), _dot(B[6:9], y_el))
            x_shoulder = (S[0], S[3], S[6])  # the element's x axis, world
            angle = math.atan2(_dot(x_shoulder, y_el_world), _dot(x_shoulder, x_el_world))
            angles.append(angle + 2 * math.pi if angle <= -math.pi / 2 else angle)
        return angles

    def hinge_axes(self, data) -> np.ndarray:
        """(2, 3) the shoulder elements' hinge axes, world (as WornSide.hinge_axis)."""
        R_base = data.xmat[self._bases].reshape(2, 3, 3)
        return (R_base @ self._hinge_in_base[..., None])[..., 0]

    def support_torques_Nm(self, angles_rad: list[float]) -> list[float]:
        """T(θ) at each angle [N·m], as Gauss5.torque_Nm, in floats."""
        torques = []
        for angle in angles_rad:
            degrees, torque = math.degrees(angle), 0.0
            for a, b, c in self._gauss5:
                z = (degrees - b) / c
                torque += a * math.exp(-z * z)
            torques.append(torque)
        return torques

    def evaluate(self, qpos: np.ndarray) -> ConstraintRows:
        """The forces and closures at configuration qpos (nq,); self.data left there."""
        qpos = np.asarray(qpos, dtype=float)
        key = qpos.tobytes()  # the same configuration, bit for bit
        if self._last is not None and key == self._last[0]:
            return self._last[1]
        model, data = self.model, self.data
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        force = self.springs(qpos)
        if not self.mechanism:
            force[self.shoulder_dofs] += self.support_torques_Nm(self.angles_rad(data))
        m = self.one_sided.size
        value, gradient = np.empty(m), np.empty((m, self.dofs.size))
        R_humerus = data.xmat[self._humeri].reshape(2, 3, 3)
        point = data.xpos[self._humeri] + (R_humerus @ self._rel_pos)[..., 0]
        R_target = R_humerus @ self._rel_R
        R_cuff = data.site_xmat[self.cuff_sites].reshape(2, 3, 3)
        turn = np.array([rotation_vector(R) for R in R_target.transpose(0, 2, 1) @ R_cuff])
        closure = value[:12].reshape(2, 2, 3)  # side, (translation, rotation), xyz
        closure[:, 0] = data.site_xpos[self.cuff_sites] - point
        closure[:, 1] = (R_target @ turn[..., None])[..., 0]
        for k, side in enumerate(self.sides):
            mujoco.mj_jacSite(model, data, self._cuff_jac[k, 0], self._cuff_jac[k, 1], side.cuff)
        gradient[:12] = self._cuff_jac.reshape(12, model.nv)
        if self.inclined:
            for k, side in enumerate(self.sides):
                value[m - 2 + k] = side.axis_turn.turn(qpos)
                gradient[m - 2 + k] = side.axis_turn.gradient
        force_jacobian = gradient
        if self.mechanism:
            for k, side in enumerate(self.sides):
                length, row = self._cable(side)
                value[12 + k] = length - self.cable_length
                gradient[12 + k] = row
            force_jacobian = gradient.copy()
            force_jacobian[12:14] *= -1.0  # a tension pulls against the cable's lengthening
        rows = ConstraintRows(force, value, gradient, force_jacobian)
        self._last = (key, rows)
        return rows

    def evaluate_around(self, qpos: np.ndarray) -> StackedRows:
        """The rows at configurations qpos (k, nq) at the pose `place` put the human in,
        at once (`evaluate_many`), each in an MjData of its own: `data` and the last
        evaluation stay as they were."""
        k = len(qpos)
        while len(self._around) < k:
            self._around.append(mujoco.MjData(self.model))
        for data in self._around[self._around_placed : k]:  # the stand-ins once a placement
            data.mocap_pos[:], data.mocap_quat[:] = self.data.mocap_pos, self.data.mocap_quat
        self._around_placed = max(self._around_placed, k)
        return self.evaluate_many(self._around[:k], qpos)

    def evaluate_many(self, datas: list, qpos: np.ndarray) -> StackedRows:
        """The forces and closures at configurations qpos (k, nq), the i-th in datas[i]
        (an MjData of `model` each, its stand-ins placed; left at its configuration):
        `evaluate`'s rows, MuJoCo's calls one configuration at a time, the rest array
        operations over the k."""
        model, k, m, n = self.model, len(datas), self.one_sided.size, self.dofs.size
        value, gradient = np.empty((k, m)), np.empty((k, m, n))
        xpos, xmat = np.empty((k, model.nbody, 3)), np.empty((k, model.nbody, 9))
        site_xpos, site_xmat = np.empty((k, model.nsite, 3)), np.empty((k, model.nsite, 9))
        cable_jac = np.empty((k, 2, 2, 3, n))  # side, (point, anchor)
        for i, data in enumerate(datas):
            data.qpos[:] = qpos[i]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            for side, cuff in enumerate(self.cuff_sites.tolist()):
                jac = gradient[i, 6 * side : 6 * side + 6]
                mujoco.mj_jacSite(model, data, jac[:3], jac[3:], cuff)
            if self.mechanism:
                for side, worn in enumerate(self.sides):
                    mujoco.mj_jacSite(model, data, cable_jac[i, side, 0], None, worn.point)
                    mujoco.mj_jacSite(model, data, cable_jac[i, side, 1], None, worn.anchor)
            xpos[i], xmat[i] = data.xpos, data.xmat
            site_xpos[i], site_xmat[i] = data.site_xpos, data.site_xmat
        R_base = xmat[:, self._bases].reshape(k, 2, 3, 3)
        x_shoulder = xmat[:, self._shoulders].reshape(k, 2, 3, 3)[..., 0]
        in_plane = np.einsum("ksi,ksia->ksa", x_shoulder, R_base @ self._element_axes)
        angles = np.arctan2(in_plane[..., 1], in_plane[..., 0])
        angles += np.where(angles <= -math.pi / 2, 2 * math.pi, 0.0)
        force = self.springs(qpos)
        if not self.mechanism:
            force[:, self.shoulder_dofs] += self.gauss5.torque_Nm(np.degrees(angles))
        R_humerus = xmat[:, self._humeri].reshape(k, 2, 3, 3)
        point = xpos[:, self._humeri] + (R_humerus @ self._rel_pos)[..., 0]
        R_target = R_humerus @ self._rel_R
        R_cuff = site_xmat[:, self.cuff_sites].reshape(k, 2, 3, 3)
        turn = rotation_vectors(R_target.swapaxes(-1, -2) @ R_cuff)
        cuff_point = site_xpos[:, self.cuff_sites]
        closure = value[:, :12].reshape(k, 2, 2, 3)  # side, (translation, rotation), xyz
        closure[:, :, 0] = cuff_point - point
        closure[:, :, 1] = (R_target @ turn[..., None])[..., 0]
        if self.inclined:
            for side, worn in enumerate(self.sides):
                turned = qpos[:, worn.axis_turn.qadr] - worn.axis_turn.rest
                value[:, m - 2 + side] = turned @ worn.axis_turn.coef
                gradient[:, m - 2 + side] = worn.axis_turn.gradient
        force_jacobian = gradient
        if self.mechanism:
            span = site_xpos[:, self._cable_points] - site_xpos[:, self._cable_anchors]
            length = np.sqrt(np.sum(span * span, axis=-1))
            value[:, 12:14] = length - self.cable_length
            along = span / length[..., None]
            between = cable_jac[:, :, 0] - cable_jac[:, :, 1]
            gradient[:, 12:14] = np.einsum("ksi,ksin->ksn", along, between)
            force_jacobian = gradient.copy()
            force_jacobian[:, 12:14] *= -1.0  # a tension pulls against the cable's lengthening
        return StackedRows(
            force=force,
            value=value,
            gradient=gradient,
            force_jacobian=force_jacobian,
            angles_rad=angles,
            cuff_point_m=cuff_point,
            shoulder_centre_m=xpos[:, self.shoulder_bodies],
            belt_point_m=xpos[:, self.belt],
            hinge_axis=(R_base @ self._hinge_in_base[..., None])[..., 0],
        )

    def _cable(self, side: WornSide) -> tuple[float, np.ndarray]:
        """Length [m] of the straight cable between its two sites and its gradient (n,)."""
        model, data = self.model, self.data
        mujoco.mj_jacSite(model, data, self._jacp, None, side.point)
        mujoco.mj_jacSite(model, data, self._anchor_jacp, None, side.anchor)
        span = data.site_xpos[side.point] - data.site_xpos[side.anchor]
        length = float(np.linalg.norm(span))
        return length, (span / length) @ (self._jacp - self._anchor_jacp)

    def elastic_energy_J(self, qpos: np.ndarray) -> np.ndarray:
        """½Σk(q − q_spring)² over the belt's joints and the frame hinges [J] at
        configurations qpos (..., nq), (...)."""
        strain = qpos[..., self.sprung_q] - self._sprung_rest
        return 0.5 * (strain * strain) @ self.sprung_stiffness
