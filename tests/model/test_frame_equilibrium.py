"""The fast paths of the worn device's equilibrium (the last frame's stiffness reused,
the start extrapolated from the last frames; and that with the trial's segments solved
in step) against Newton's method from the last frame alone, frame by frame: the same
equilibria and the same flags."""

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from exosim.comparison.pipeline import TrialSettings
from exosim.exo.skelex import DeviceSetting
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import kinematics_from_markers
from exosim.model import equilibrium_steps
from exosim.model.compose import ComposeOptions, flexion_pose
from exosim.model.composed_cache import load_composed
from exosim.model.device import DeviceOptions, SupportMode
from exosim.model.equilibrium_steps import segment_bounds, solve_frames_in_step
from exosim.model.frame_equilibrium import FrameStatus, _differences, solve_frames

SCREWING = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing.c3d"
RAISE_FRAMES = slice(250, 450)  # the bundled trial: arms resting at 10°, raised to 120°


@pytest.fixture(scope="module")
def trial_poses(human):
    return kinematics_from_markers(human, read_trial(SCREWING)).qpos[RAISE_FRAMES]


@pytest.fixture(scope="module", params=["profile", "mechanism"])
def composed(request, human):
    mode = SupportMode(request.param)
    options = ComposeOptions(device=DeviceOptions(support_mode=mode), human=human.options)
    setting = DeviceSetting.from_mm(TrialSettings().bc_mm, TrialSettings().ba_mm)
    return load_composed(setting, options)


def _in_step(composed, poses):
    """In step, segments of ten frames or more: the sweeps below in four to sixteen."""
    return solve_frames_in_step(composed, poses, min_segment_frames=10)


@pytest.fixture(params=[solve_frames, _in_step], ids=["one frame at a time", "in step"])
def solver(request):
    return request.param


def _sweep(composed, elevations_deg, plane_deg=90.0):
    model, nq = composed.model, composed.human_nq
    return np.array([flexion_pose(model, a, plane_deg=plane_deg)[:nq] for a in elevations_deg])


def _assert_same_equilibria(fast, reference):
    # Both meet the solver's tolerances (force 1e-8 N or N·m, closure 1e-10 m or rad)
    # from different starts; in the device's soft directions that leaves its
    # coordinates up to 1.3e-8 apart (measured: the trial's raise, mechanism mode).
    assert [f.flag for f in fast.frames] == [f.flag for f in reference.frames]
    solved = fast.converged
    np.testing.assert_array_equal(solved, reference.converged)
    for name, atol in [("device_qpos", 1e-7), ("shoulder_angle_deg", 1e-5)]:
        np.testing.assert_allclose(
            fast.column(name)[solved], reference.column(name)[solved], rtol=0.0, atol=atol
        )
    np.testing.assert_allclose(fast.cuff_wrench[solved], reference.cuff_wrench[solved], atol=1e-6)
    np.testing.assert_allclose(fast.belt_wrench[solved], reference.belt_wrench[solved], atol=1e-6)


def _both(solver, composed, poses):
    fast = solver(composed, poses)
    reference = solve_frames(composed, poses, reuse_stiffness=False, predict=False)
    return fast, reference


def test_the_trial_s_frames_are_newton_s(solver, composed, trial_poses):
    fast, reference = _both(solver, composed, trial_poses)
    assert not reference.flagged.any()
    _assert_same_equilibria(fast, reference)


def test_the_arm_low_at_the_device_s_stop_is_newton_s(solver, composed):
    # Flexion lowered through the device's 20° stop in 0.5° steps, as a trial lowers it.
    fast, reference = _both(solver, composed, _sweep(composed, np.arange(35.0, 4.9, -0.5)))
    theta = reference.column("shoulder_angle_deg")
    assert theta.min() < 20.0 < theta.max()  # the sweep crosses the stop
    _assert_same_equilibria(fast, reference)


def test_the_arm_high_is_newton_s(solver, composed):
    fast, reference = _both(solver, composed, _sweep(composed, np.arange(160.0, 180.01, 0.5)))
    assert not reference.flagged.any()
    _assert_same_equilibria(fast, reference)


def test_frames_the_cuff_cannot_reach_are_flagged_alike(solver, composed):
    # Abduction raised towards 90° in 1° steps: the arm link swings out of the device's
    # plane until the cuff cannot reach the arm (or the solve fails); both paths flag
    # the same frames.
    sweep = _sweep(composed, np.arange(50.0, 90.01, 1.0), 0.0)
    fast, reference = _both(solver, composed, sweep)
    flags = {f.flag for f in reference.frames}
    assert FrameStatus.CONVERGED in flags and len(flags) > 1
    _assert_same_equilibria(fast, reference)


@pytest.mark.parametrize("count", [1, 2, 3, 6])
def test_the_start_s_weights_continue_a_polynomial_exactly(count):
    # Through `count` equally spaced values of a polynomial of degree count − 1, the
    # weights give its value one spacing on; one degree more, they miss by its leading
    # coefficient times count! (the finite difference of order count).
    rng = np.random.default_rng(count)
    exact = np.polynomial.Polynomial(rng.normal(size=count))
    assert _differences(count) @ exact(np.arange(count)) == pytest.approx(exact(count), abs=1e-9)
    higher = exact + np.polynomial.Polynomial([0.0] * count + [1.0])
    miss = higher(count) - _differences(count) @ higher(np.arange(count))
    assert miss == pytest.approx(math.factorial(count), rel=1e-9)


@pytest.mark.parametrize("n_frames", [1, 99, 100, 250, 2001, 10_000])
def test_segments_cover_every_frame_once(n_frames):
    bounds = segment_bounds(n_frames)
    assert bounds[0][0] == 0 and bounds[-1][1] == n_frames
    assert all(stop == start for (_, stop), (start, _) in itertools.pairwise(bounds))
    lengths = [stop - start for start, stop in bounds]
    assert min(lengths) >= min(100, n_frames) and max(lengths) - min(lengths) <= 1
    assert len(bounds) <= equilibrium_steps.MAX_SEGMENTS


def test_in_step_counts_every_frame_and_keeps_the_poses_order(composed, trial_poses):
    done = []
    poses = trial_poses[:60]
    trajectory = solve_frames_in_step(composed, poses, min_segment_frames=7, progress=done.append)
    assert sum(done) == len(poses) and len(trajectory.frames) == len(poses)
    reversed_ = solve_frames_in_step(composed, poses[::-1], min_segment_frames=7)
    np.testing.assert_allclose(
        reversed_.cuff_wrench[::-1], trajectory.cuff_wrench, rtol=0.0, atol=1e-6
    )


def test_a_trial_of_few_segments_is_solved_frame_by_frame(composed, trial_poses):
    poses = trial_poses[:30]  # three segments of ten frames
    in_step = solve_frames_in_step(composed, poses, min_segment_frames=10)
    alone = solve_frames(composed, poses)
    np.testing.assert_array_equal(in_step.column("device_qpos"), alone.column("device_qpos"))


def test_a_trial_the_steps_do_not_suit_goes_on_frame_by_frame(composed, monkeypatch):
    # Flexion up and down in 4° steps, faster than a trial's frames: the steps hand every
    # warm frame over (each refreshes its stiffness), so after the probe's steps the
    # first segment goes on alone through the trial, and the equilibria are Newton's.
    went_on = []
    in_order_from = equilibrium_steps._Steps.in_order_from
    monkeypatch.setattr(
        equilibrium_steps._Steps,
        "in_order_from",
        lambda steps, first: went_on.append(first) or in_order_from(steps, first),
    )
    elevations = np.concatenate([np.arange(30.0, 150.0, 4.0), np.arange(150.0, 30.0, -4.0)])
    poses = _sweep(composed, elevations)
    done = []
    fast = solve_frames_in_step(composed, poses, min_segment_frames=10, progress=done.append)
    assert went_on == [equilibrium_steps.PROBE_STEPS] and sum(done) == len(poses)
    reference = solve_frames(composed, poses, reuse_stiffness=False, predict=False)
    _assert_same_equilibria(fast, reference)
