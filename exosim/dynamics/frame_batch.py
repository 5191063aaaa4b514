"""A run of frames at once: one MuJoCo pass per frame, the rest as arrays over frames.

Per frame, MuJoCo's position and velocity stages run once (`mj_fwdPosition`,
`mj_fwdVelocity`); they give everything every condition of the frame needs:
- the inverse dynamics, ``M q̈ + c`` less the passive forces, as `mj_inverse`
  computes it from the same stages (a frame with constraint rows, a joint past its
  limit, is left to `mj_inverse` itself);
- the device's generalized forces (`mj_applyFT` at the frame's pose);
- the muscles' lengths, velocities and moment arms, the glenoid frames and the path
  points;
- the glenohumeral reaction without muscles (`mj_rnePostConstraint`), once per set of
  device loads (every set without loads takes the first such set's).

What follows is arithmetic over the whole run, (n_frames, ...) arrays: the Hill
forces, the coupling projection, the path pulls and the reaction's affine form. It
gives the same problems as `FrameBuilder.arm_frames` frame by frame (the reference,
tested against this to 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from exosim.dynamics.inverse import BodyWrench, wrench_generalized_force
from exosim.dynamics.reaction import batch_pull_directions
from exosim.model.glenoid import glenoid_components
from exosim.model.myoarm import side_name

__all__ = ["CHUNK_FRAMES", "ArmBatch", "FrameBatch", "arm_batch", "evaluate_frames", "retarget"]

# Frames a batch holds (a step's segments, `segment_steps.py`); chosen. The bundled trial's
# Free + Exo (ideal mode) in steps of 64, 128 and 256 segments, best of six interleaved in
# one process: 0.961, 0.916 and 0.913 s of CPU time (1013, 674 and 424 stack iterations of
# the dual Newton method), its first 1000 frames (one process's share) 0.513, 0.477 and
# 0.483 s: wider steps iterate fewer stacks, but more segments start from no solution.
CHUNK_FRAMES = 128


@dataclass(frozen=True)
class FrameBatch:
    """MuJoCo's per-frame quantities over a run of c frames.

    Attributes:
        inverse_N: (c, n_independent) generalized forces the motion needs [N·m, N].
        device_N: (n_sets, c, n_independent) generalized forces of each wrench set
            (zeros for a set without wrenches).
        projected: (c, n_independent, nu) each muscle's generalized force per newton of
            tension, on the independent coordinates (moment arms through the coupling).
        gain_N, bias_N: (c, nu) active force at full activation and passive force, as
            MuJoCo signs them (a pull is negative; bias zero without passive forces).
        pull: (c, n_arms, nu, 3) force on each arm's humerus subtree per newton of
            tension.
        to_glenoid: (c, n_arms, 3, 3) world force to glenoid components.
        reaction_N: (n_sets, c, n_arms, 3) the reaction without muscles, world frame.
    """

    inverse_N: np.ndarray
    device_N: np.ndarray
    projected: np.ndarray
    gain_N: np.ndarray
    bias_N: np.ndarray
    pull: np.ndarray
    to_glenoid: np.ndarray
    reaction_N: np.ndarray


@dataclass(frozen=True)
class ArmBatch:
    """One arm's problems over a run of c frames (`ArmFrame`'s fields, stacked).

    Attributes:
        gain: (c, k, m); target: (c, k); facets: (c, n_c, m); limits: (c, n_c);
        gh_base_N: (c, 3); gh_per_activation_N: (c, 3, m).
        passive_Nm: (c, k) the passive forces' share of the arm's generalized forces,
            taken from the need to give `target` [N·m] (zeros without passive forces).
    """

    gain: np.ndarray
    target: np.ndarray
    facets: np.ndarray
    limits: np.ndarray
    gh_base_N: np.ndarray
    gh_per_activation_N: np.ndarray
    passive_Nm: np.ndarray


def evaluate_frames(
    builder,
    qpos: np.ndarray,
    qvel: np.ndarray,
    qacc: np.ndarray,
    frames: np.ndarray,
    wrench_sets: tuple[tuple[BodyWrench, ...], ...],
) -> FrameBatch:
    """One MuJoCo pass over the frames `frames` of the motion.

    Args:
        builder: a `FrameBuilder` (its model, data, muscles, arms and path geometry).
        qpos, qvel, qacc: (n, nq), (n, nv), (n, nv) the whole motion.
        frames: (c,) indices of the frames to evaluate.
        wrench_sets: per condition, the device loads (an empty set: none).
    """
    model, data = builder.model, builder.data
    coupling = builder.human.coupling
    c, nv, nu = frames.size, model.nv, model.nu
    n_sets = len(wrench_sets)
    arms = builder.arms
    roots = [arm.root for arm in arms]
    sites = [model.site(side_name("glenoid_r", arm.side)).id for arm in arms]
    n_arms = len(arms)
    tendons = builder.geometry.tendons
    set_bodies = [[model.body(w.body).id for w in wrenches] for wrenches in wrench_sets]
    unloaded = [s for s, wrenches in enumerate(wrench_sets) if not wrenches]
    shared = {s: unloaded[0] for s in unloaded[1:]}  # set -> the set whose reaction it takes
    inverse = np.empty((c, nv))
    device = np.zeros((n_sets, c, nv))
    moment = np.zeros((c, nu, nv))
    length, velocity = np.empty((c, nu)), np.empty((c, nu))
    glenoid = np.empty((c, n_arms, 9))
    reaction = np.empty((n_sets, c, n_arms, 3))
    # MuJoCo's arrays copied whole, in their own types (cheaper than a gather per frame)
    wrap_obj = np.empty((c, data.wrap_obj.size), dtype=data.wrap_obj.dtype)
    wrap_xpos = np.empty((c, data.wrap_xpos.size))
    wrap_adr = np.empty((c, model.ntendon), dtype=data.ten_wrapadr.dtype)
    wrap_num = np.empty((c, model.ntendon), dtype=data.ten_wrapnum.dtype)
    for k, frame in enumerate(frames):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[frame], qvel[frame], qacc[frame]
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        if data.nefc:  # constraint rows (a joint past its limit): mj_inverse's own way
            mujoco.mj_inverse(model, data)
            inverse[k] = data.qfrc_inverse
        else:  # mj_inverse's last step on the stages already computed
            mujoco.mj_mulM(model, data, inverse[k], data.qacc)
            inverse[k] += data.qfrc_bias
            inverse[k] -= data.qfrc_passive
        length[k], velocity[k] = data.actuator_length, data.actuator_velocity
        mujoco.mju_sparse2dense(
            moment[k],
            data.actuator_moment,
            data.moment_rownnz,
            data.moment_rowadr,
            data.moment_colind,
        )
        for j, site in enumerate(sites):
            glenoid[k, j] = data.site_xmat[site]
        wrap_obj[k], wrap_xpos[k] = data.wrap_obj.reshape(-1), data.wrap_xpos.reshape(-1)
        wrap_adr[k], wrap_num[k] = data.ten_wrapadr, data.ten_wrapnum
        data.actuator_force[:] = 0.0  # the reaction without muscles; they enter as K a
        for s, (wrenches, bodies) in enumerate(zip(wrench_sets, set_bodies, strict=True)):
            if s in shared:
                reaction[s, k] = reaction[shared[s], k]
                continue
            data.xfrc_applied[:] = 0.0
            total = 0
            for wrench, body in zip(wrenches, bodies, strict=True):
                data.xfrc_applied[body] += _at_com(data, body, wrench, frame)
                total = total + wrench_generalized_force(model, data, wrench, frame)
            device[s, k] = total
            mujoco.mj_rnePostConstraint(model, data)
            reaction[s, k] = data.cfrc_int[roots, 3:]
    jacobian = coupling.jacobian(qpos[frames])  # (c, nv, n_independent)
    forces = builder.hill.forces(length, velocity)
    gain = -forces.active_N  # MuJoCo's sign: a pull is negative
    bias = -forces.passive_N if builder.passive_forces else np.zeros_like(gain)
    R = glenoid.reshape(c, n_arms, 3, 3)
    to_glenoid = np.stack(
        [glenoid_components(R[:, i], arm.side).swapaxes(-1, -2) for i, arm in enumerate(arms)],
        axis=1,
    )
    pull = batch_pull_directions(
        builder.geometry,
        wrap_obj,
        wrap_xpos.reshape(c, -1, 3),
        wrap_adr[:, tendons],
        wrap_num[:, tendons],
        [arm.inside for arm in arms],
    )
    return FrameBatch(
        inverse_N=_apply(jacobian.swapaxes(1, 2), inverse),
        device_N=_apply(jacobian.swapaxes(1, 2), device),
        projected=(moment @ jacobian).swapaxes(1, 2),
        gain_N=gain,
        bias_N=bias,
        pull=pull,
        to_glenoid=to_glenoid,
        reaction_N=reaction,
    )


def arm_batch(batch: FrameBatch, arm, i: int, needed: np.ndarray, reaction_set: int) -> ArmBatch:
    """Arm `i`'s problems over the run, needing `needed` (c, n_independent).

    Args:
        arm: the arm's `_ArmProblem` (rows, muscles, facets).
        reaction_set: which wrench set's reaction to use.
    """
    block = batch.projected[:, arm.rows][:, :, arm.muscles]  # (c, k, m)
    gain = batch.gain_N[:, arm.muscles]
    bias = batch.bias_N[:, arm.muscles]
    pull = batch.pull[:, i][:, arm.muscles]  # (c, m, 3)
    to_glenoid = batch.to_glenoid[:, i]
    reaction = batch.reaction_N[reaction_set, :, i]
    pull_t = pull.swapaxes(1, 2)  # (c, 3, m)
    base = _apply(to_glenoid, reaction + _frame_by_frame(pull, bias, transpose=True))
    per_activation = to_glenoid @ (pull_t * gain[:, None, :])
    passive = _frame_by_frame(block, bias)
    return ArmBatch(
        gain=block * gain[:, None, :],
        target=needed[:, arm.rows] - passive,
        facets=arm.facets @ per_activation,
        limits=-_apply(arm.facets, base),
        gh_base_N=base,
        gh_per_activation_N=per_activation,
        passive_Nm=passive,
    )


def retarget(problems: ArmBatch, arm, needed: np.ndarray) -> ArmBatch:
    """`problems` needing `needed` (c, n_independent) instead: `arm_batch`'s result for
    another condition with the same reaction (no device loads, or the same), computed
    from it rather than again."""
    return replace(problems, target=needed[:, arm.rows] - problems.passive_Nm)


def _apply(matrices: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(..., i) the product of each matrix (..., i, j) with its vector (..., j)."""
    return (matrices @ vectors[..., None])[..., 0]


def _frame_by_frame(
    matrices: np.ndarray, vectors: np.ndarray, *, transpose: bool = False
) -> np.ndarray:
    """`_apply` (of the transposes) one frame at a time on fresh C-ordered copies, the
    passive forces' terms as
    `FrameBuilder.arm_frames` computes them: BLAS's matrix-vector product depends in its
    last bits on its operands' alignment in memory, and the optimisation can turn such
    a bit into a different active set. Zero without passive forces."""
    out = np.zeros((vectors.shape[0], matrices.shape[-1 if transpose else -2]))
    if vectors.any():
        for f in range(vectors.shape[0]):
            matrix = matrices[f].copy()
            out[f] = (matrix.T if transpose else matrix) @ vectors[f].copy()
    return out


def _at_com(data: mujoco.MjData, body: int, wrench: BodyWrench, frame: int) -> np.ndarray:
    """The wrench as MuJoCo's xfrc_applied wants it: force, and torque about the body's COM."""
    a0, a1, a2 = (wrench.point_m[frame] - data.xipos[body]).tolist()
    f0, f1, f2 = wrench.force_N[frame].tolist()
    t0, t1, t2 = wrench.torque_Nm[frame].tolist()  # arm × force in floats: np.cross costs 20 µs
    return np.array(
        [f0, f1, f2, t0 + a1 * f2 - a2 * f1, t1 + a2 * f0 - a0 * f2, t2 + a0 * f1 - a1 * f0]
    )
