"""The batched frames (`frame_batch.py`, `analyse_conditions`) against the frame-by-frame
reference: the same problems exactly, the same solutions to the solver's tolerances."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from exosim.dynamics.analysis import (
    ConditionLoads,
    FrameBuilder,
    IdealTorque,
    analyse_condition,
    analyse_condition_frame_by_frame,
    analyse_conditions,
)
from exosim.dynamics.frame_batch import ArmBatch, arm_batch, evaluate_frames, retarget
from exosim.dynamics.inverse import BodyWrench, dynamics_model, inverse_dynamics
from exosim.dynamics.reaction import batch_pull_directions, path_pull_directions
from exosim.dynamics.recruitment import RecruitmentSettings, SolveStatus
from exosim.dynamics.segment_steps import SegmentSteps
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import read_mot
from exosim.model.reference import REFERENCE_MUSCLES

TRUTH = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing_truth.mot"
FRAMES = slice(500, 540)  # arms rising


@pytest.fixture(scope="module")
def motion(human):
    kinematics = kinematics_from_angles(human, read_mot(TRUTH))
    return (
        kinematics.qpos[FRAMES],
        kinematics.qvel[FRAMES],
        kinematics.qacc[FRAMES],
        kinematics.times_s[FRAMES],
    )


def _wrenches(qpos: np.ndarray) -> tuple[BodyWrench, ...]:
    rng = np.random.default_rng(3)
    n = qpos.shape[0]
    return tuple(
        BodyWrench(body, rng.normal(0, 20, (n, 3)), rng.normal(0, 1, (n, 3)), qpos[:, :3] + up)
        for body, up in (("humerus_r", 0.3), ("humerus_l", 0.3), ("sacrum", 0.0))
    )


def _assert_same(batched, reference):
    """The same problems, each solved by the dual Newton method from another start (a
    run's frames share the previous run's solution): equal to its tolerances. Both meet
    the equations to 1e-6 of their target (tens of N·m), which pins the activations to
    about 1e-5 and the glenohumeral force, hundreds of N per unit activation, to 1e-2 N,
    where the muscles carry the load. That holds for the shoulder's and elbow's muscles;
    the rows of the forearm and wrist need 0.01–0.1 N·m, met to 1e-6 of the frame's
    largest target, that is to about 1e-3 of their own, and so are their muscles'
    activations (compared to 1e-2 of their value). Where reserves carry some, the cost
    is flat in the small activations and the optima are compared by cost.
    On a frame at the edge of what the dual Newton method finishes, its start decides
    whether it converges or falls back to the interior point (CONVERGED where the
    reference is FALLBACK, or the reverse; both solved, at the same optimum); no other
    status may differ."""
    solved = (SolveStatus.CONVERGED, SolveStatus.FALLBACK)
    swapped = (
        (batched.status != reference.status)
        & np.isin(batched.status, solved)
        & np.isin(reference.status, solved)
    )
    assert ((batched.status == reference.status) | swapped).all()
    np.testing.assert_array_equal(batched.flagged, reference.flagged)
    np.testing.assert_array_equal(batched.exo_torque_Nm, reference.exo_torque_Nm)
    np.testing.assert_allclose(batched.reserves_Nm, reference.reserves_Nm, rtol=0, atol=1e-6)
    assert batched.residual_Nm.max() <= 1e-4 and reference.residual_Nm.max() <= 1e-4
    upper_arm = np.array([name.removesuffix("_l") in REFERENCE_MUSCLES for name in batched.muscles])
    for side in range(2):  # the left arm's names end in _l, the right's in nothing
        muscles = np.array([name.endswith("_l") == (side == 1) for name in batched.muscles])
        np.testing.assert_allclose(
            _cost(batched, side, muscles), _cost(reference, side, muscles), rtol=1e-5
        )  # each meets its equations to 1e-6 of the target, moving its cost by λ times that
        loaded = np.abs(reference.reserves_Nm[:, side]).max(axis=1) > 0.1
        compared = ~swapped[:, side] & ~loaded
        for group, rtol in ((muscles & upper_arm, 0.0), (muscles & ~upper_arm, 1e-2)):
            np.testing.assert_allclose(
                batched.activations[np.ix_(compared, group)],
                reference.activations[np.ix_(compared, group)],
                rtol=rtol,
                atol=1e-5,
            )
        np.testing.assert_allclose(
            batched.gh_N[compared, side], reference.gh_N[compared, side], rtol=0, atol=1e-2
        )


def _cost(result, side: int, muscles: np.ndarray) -> np.ndarray:
    """(n,) each frame's Σa³ + w Σx² on one arm (reserves of 1 N·m, w = 1000)."""
    a = result.activations[:, muscles]
    return (a**3).sum(axis=1) + 1e3 * (result.reserves_Nm[:, side] ** 2).sum(axis=1)


@pytest.mark.parametrize("passive_forces", [False, True])
@pytest.mark.parametrize("device", ["free", "ideal", "wrenches"])
def test_batched_frames_equal_the_frame_by_frame_reference(human, motion, device, passive_forces):
    settings = RecruitmentSettings(passive_forces=passive_forces)
    loads = {
        "free": {},
        "ideal": {"ideal": IdealTorque(torque_Nm=lambda theta: 3.0 + 0.02 * theta)},
        "wrenches": {"wrenches": _wrenches(motion[0])},
    }[device]
    reference = analyse_condition_frame_by_frame(human, *motion, settings=settings, **loads)
    _assert_same(analyse_condition(human, *motion, settings=settings, **loads), reference)
    # Three segments (14, 14 and 12 frames), each frame warm-started from its predecessor.
    load = ConditionLoads(**loads)
    (stepped,) = analyse_conditions(human, *motion, settings=settings, loads=(load,), step_frames=3)
    _assert_same(stepped, reference)


@pytest.mark.parametrize(
    ("n", "width", "firsts", "length"),
    [
        (300, 64, list(range(0, 300, 9)), 9),  # 37 segments of 8 asked: 34 of 9
        (40, 3, [0, 14, 28], 14),
        (5, 64, [0], 5),  # fewer frames than a segment holds: one segment
        (64, 64, list(range(0, 64, 8)), 8),
    ],
)
def test_segments_visit_every_frame_once_in_time_order(n, width, firsts, length):
    segments = SegmentSteps.of(n, width)
    assert segments.firsts.tolist() == firsts and segments.length == length
    visits = [segments.step(t) for t in range(segments.length)]
    frames = np.concatenate([f for _, f in visits])
    assert sorted(frames.tolist()) == list(range(n))
    for t, (live, f) in enumerate(visits):
        assert (f == segments.firsts[live] + t).all()


@pytest.mark.parametrize("passive_forces", [False, True])
@pytest.mark.parametrize("device", ["ideal", "wrenches"])
def test_batched_problems_equal_the_frame_by_frame_assembly(human, motion, device, passive_forces):
    qpos, qvel, qacc, _ = motion
    model = dynamics_model(human)
    wrenches = _wrenches(qpos) if device == "wrenches" else ()
    needed = inverse_dynamics(human, qpos, qvel, qacc, wrenches=wrenches, model=model)
    builder = FrameBuilder(human, model, wrenches, passive_forces=passive_forces)
    batch = evaluate_frames(builder, qpos, qvel, qacc, np.arange(qpos.shape[0]), (wrenches,))
    asked = batch.inverse_N - batch.device_N[0]
    if device == "ideal":
        for arm in builder.arms:
            asked[:, arm.elevation_row] -= 3.0
            needed[:, arm.elevation_row] -= 3.0
    np.testing.assert_array_equal(asked, needed)
    for i, arm in enumerate(builder.arms):
        problems = arm_batch(batch, arm, i, asked, 0)
        for f in range(qpos.shape[0]):
            state = (qpos[f], qvel[f], qacc[f])
            expected = builder.arm_frames(state, needed[f], f)[i]
            np.testing.assert_array_equal(problems.gain[f], expected.problem.gain)
            np.testing.assert_array_equal(problems.target[f], expected.problem.target)
            np.testing.assert_array_equal(problems.facets[f], expected.problem.stability[0])
            np.testing.assert_array_equal(problems.limits[f], expected.problem.stability[1])
            np.testing.assert_array_equal(problems.gh_base_N[f], expected.gh_base_N)
            np.testing.assert_array_equal(
                problems.gh_per_activation_N[f], expected.gh_per_activation_N
            )


@pytest.mark.parametrize("passive_forces", [False, True])
def test_a_condition_s_problems_retargeted_equal_its_own_assembly(human, motion, passive_forces):
    qpos, qvel, qacc, _ = motion
    builder = FrameBuilder(human, dynamics_model(human), passive_forces=passive_forces)
    batch = evaluate_frames(builder, qpos, qvel, qacc, np.arange(qpos.shape[0]), ((), ()))
    helped = batch.inverse_N.copy()
    helped[:, [arm.elevation_row for arm in builder.arms]] -= 4.0
    for i, arm in enumerate(builder.arms):
        free = arm_batch(batch, arm, i, batch.inverse_N, 0)
        assert np.abs(free.passive_Nm).max() > 0.0 if passive_forces else not free.passive_Nm.any()
        retargeted, assembled = retarget(free, arm, helped), arm_batch(batch, arm, i, helped, 1)
        for name in ArmBatch.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(retargeted, name), getattr(assembled, name))
        assert not np.array_equal(retargeted.target, free.target)


def test_conditions_sharing_the_frames_equal_each_alone(human, motion):
    settings = RecruitmentSettings()
    ideal = ConditionLoads(ideal=IdealTorque(torque_Nm=lambda theta: 0.05 * theta))
    worn = ConditionLoads(wrenches=_wrenches(motion[0]))
    together = analyse_conditions(
        human, *motion, settings=settings, loads=(ConditionLoads(), ideal, worn), step_frames=16
    )
    for result, load in zip(together, (ConditionLoads(), ideal, worn), strict=True):
        alone = analyse_condition(
            human, *motion, settings=settings, wrenches=load.wrenches, ideal=load.ideal
        )
        _assert_same(result, alone)


def test_the_inverse_dynamics_of_a_batch_is_mj_inverse_even_past_a_joint_limit(human, motion):
    qpos, qvel, qacc, _ = (np.array(a) for a in motion)
    model = dynamics_model(human)
    elbow = model.joint("elbow_flexion_r")
    qpos[3, model.jnt_qposadr[elbow.id]] = model.jnt_range[elbow.id][1] + 0.2
    builder = FrameBuilder(human, model)
    wrenches = _wrenches(qpos)
    batch = evaluate_frames(builder, qpos, qvel, qacc, np.arange(qpos.shape[0]), ((), wrenches))
    expected = inverse_dynamics(human, qpos, qvel, qacc, model=model)
    np.testing.assert_array_equal(batch.inverse_N, expected)
    np.testing.assert_array_equal(batch.device_N[0], 0.0)
    helped = inverse_dynamics(human, qpos, qvel, qacc, wrenches=wrenches, model=model)
    np.testing.assert_array_equal(batch.inverse_N - batch.device_N[1], helped)


def test_every_set_without_loads_has_the_reaction_without_loads(human, motion):
    qpos, qvel, qacc, _ = motion
    builder = FrameBuilder(human, dynamics_model(human))
    frames = np.arange(qpos.shape[0])
    alone = evaluate_frames(builder, qpos, qvel, qacc, frames, ((),)).reaction_N[0]
    loaded_first = (_wrenches(qpos), (), ())
    reaction = evaluate_frames(builder, qpos, qvel, qacc, frames, loaded_first).reaction_N
    np.testing.assert_array_equal(reaction[1], alone)
    np.testing.assert_array_equal(reaction[2], alone)
    assert not np.allclose(reaction[0], alone)


def test_batched_path_pulls_equal_each_frame_s(human, motion):
    qpos = motion[0]
    model = dynamics_model(human)
    builder = FrameBuilder(human, model)
    data = builder.data
    buffers = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_fwdPosition(model, data)
        tendons = builder.geometry.tendons
        buffers.append(
            (
                data.wrap_obj.reshape(-1).copy(),
                data.wrap_xpos.reshape(-1, 3).copy(),
                data.ten_wrapadr[tendons].copy(),
                data.ten_wrapnum[tendons].copy(),
                [path_pull_directions(builder.geometry, data, arm.inside) for arm in builder.arms],
            )
        )
    obj, xpos, adr, num, expected = (list(column) for column in zip(*buffers, strict=True))
    insides = [arm.inside for arm in builder.arms]
    pulls = batch_pull_directions(
        builder.geometry, np.array(obj), np.array(xpos), np.array(adr), np.array(num), insides
    )
    np.testing.assert_array_equal(pulls, np.array(expected))


def test_the_coupling_jacobian_of_many_poses_stacks_each_pose_s(human, motion):
    qpos = motion[0]
    stacked = human.coupling.jacobian(qpos)
    np.testing.assert_array_equal(stacked, [human.coupling.jacobian(q) for q in qpos])
