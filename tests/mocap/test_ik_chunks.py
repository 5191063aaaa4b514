"""Inverse kinematics in chunks on several processes: the one-process fits, every frame once."""

import dataclasses
import itertools
import weakref
from pathlib import Path

import numpy as np
import pytest

from exosim.mocap import calibration
from exosim.mocap.ik import IKSettings, MarkerIK
from exosim.mocap.ik_chunks import (
    BLOCK_FRAMES,
    MAX_CHUNK_FRAMES,
    MIN_CHUNK_FRAMES,
    MIN_STARTED_CHUNK_FRAMES,
    chunk_bounds,
)
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import clean_markers
from exosim.model.coordinates import coordinates_from_qpos

TRIAL = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing.c3d"


@pytest.mark.parametrize(
    ("n_frames", "workers"), [(10, 4), (3999, 2), (4000, 2), (60001, 3), (360_000, 2)]
)
def test_chunks_cover_every_frame_once_in_order(n_frames, workers):
    bounds = chunk_bounds(n_frames, workers)
    assert bounds[0][0] == 0 and bounds[-1][1] == n_frames
    assert all(end == first for (_, end), (first, _) in itertools.pairwise(bounds))
    lengths = [end - first for first, end in bounds]
    if len(bounds) > 1:
        assert MIN_CHUNK_FRAMES <= min(lengths) and max(lengths) <= MAX_CHUNK_FRAMES
    assert len(bounds) <= max(1, 4 * workers, -(-n_frames // MAX_CHUNK_FRAMES))


def test_frames_with_their_own_starts_are_cut_into_shorter_chunks():
    assert chunk_bounds(400, 2) == [(0, 400)]
    assert chunk_bounds(400, 2, MIN_STARTED_CHUNK_FRAMES) == [(0, 200), (200, 400)]


@pytest.fixture(scope="module")
def screwing():
    """The bundled trial played forward and back: 4000 frames, two chunks."""
    trial = clean_markers(read_trial(TRIAL))
    markers = np.concatenate([trial.markers_m, trial.markers_m[::-1]])
    return dataclasses.replace(trial, markers_m=markers)


def test_two_processes_give_one_process_fits_within_the_step_tolerance(human, screwing):
    one = MarkerIK(human, screwing.marker_labels).solve(screwing.markers_m)
    reports: list[int] = []
    settings = IKSettings(workers=2)
    two = MarkerIK(human, screwing.marker_labels, settings=settings).solve(
        screwing.markers_m, progress=reports.append
    )
    assert len(chunk_bounds(screwing.n_frames, 2)) > 1  # the trial is cut
    assert sum(reports) == screwing.n_frames
    model = human.model
    difference = coordinates_from_qpos(model, two.qpos) - coordinates_from_qpos(model, one.qpos)
    assert np.abs(difference).max() < settings.step_tolerance
    np.testing.assert_allclose(two.rms_m, one.rms_m, atol=1e-7)


def test_the_marker_errors_are_the_distances_of_the_fitted_model_markers(human, screwing):
    solver = MarkerIK(human, screwing.marker_labels)
    result = solver.solve(screwing.markers_m[:120])
    for frame in (0, 49, 50, 119):  # either side of a block's edge
        target = screwing.markers_m[frame, solver.columns]
        distance = np.linalg.norm(solver.marker_positions(result.qpos[frame]) - target, axis=1)
        np.testing.assert_allclose(result.marker_error_m[frame], distance, rtol=1e-12)
        assert result.rms_m[frame] == pytest.approx(np.sqrt(np.nanmean(distance**2)), rel=1e-12)
        assert result.max_m[frame] == pytest.approx(np.nanmax(distance), rel=1e-12)


def test_frames_with_their_own_starts_are_fitted_alike_on_any_number_of_processes(human, screwing):
    solver = MarkerIK(human, screwing.marker_labels)
    starts = solver.solve(screwing.markers_m).qpos
    markers = screwing.markers_m + 0.002  # each frame one more fit from its start
    one = solver.solve(markers, qpos_start=starts)
    two = MarkerIK(human, screwing.marker_labels, settings=IKSettings(workers=2)).solve(
        markers, qpos_start=starts
    )
    np.testing.assert_array_equal(two.qpos, one.qpos)


def test_a_trial_solved_block_by_block_keeps_each_frame_s_fit_bit_for_bit(human, screwing):
    solver = MarkerIK(human, screwing.marker_labels)
    result = solver.solve(screwing.markers_m[:120])  # blocks of 50 frames: 50, 50, 20
    targets = screwing.markers_m[:120, solver.columns]
    fits = list(solver.fit_frames(zip(targets, np.isfinite(targets).all(axis=2), strict=True)))
    expected = np.array([fit.qpos for fit in fits])
    np.testing.assert_array_equal(result.qpos, expected)  # the positions the kept entries make
    np.testing.assert_array_equal(
        result.qpos_at(np.array([0, 49, 50, 119])), expected[[0, 49, 50, 119]]
    )
    assert result.independent_qpos.shape == (120, human.coupling.independent_qpos.size)
    np.testing.assert_array_equal(result.iterations, [fit.iterations for fit in fits])


def test_a_solve_holds_at_most_a_block_of_frame_fits_at_once(human, screwing):
    solver = MarkerIK(human, screwing.marker_labels)
    fit_frames = solver.fit_frames
    made: list[weakref.ref] = []  # each fit's own marker positions, alive while it is

    def watched(frames, **kwargs):
        for fit in fit_frames(frames, **kwargs):
            made.append(weakref.ref(fit.markers_m))
            yield fit

    solver.fit_frames = watched
    alive: list[int] = []
    solver.solve(
        screwing.markers_m[:300],
        progress=lambda _: alive.append(sum(r() is not None for r in made)),
    )
    assert len(made) == 300 and len(alive) == 300 // BLOCK_FRAMES
    assert max(alive) <= BLOCK_FRAMES + 1  # the block reduced, and the generator's last


def test_frames_solved_apart_are_the_sequence_s_fits_within_the_step_tolerance(human, screwing):
    one = MarkerIK(human, screwing.marker_labels).solve(screwing.markers_m)
    frames = np.array([0, 5, 1234, 2500, 3999])  # the first without a warm-up
    settings = IKSettings(workers=2)
    reports: list[int] = []
    apart = MarkerIK(human, screwing.marker_labels, settings=settings).solve_apart(
        screwing.markers_m, frames, progress=reports.append
    )
    assert sum(reports) == frames.size
    model = human.model
    difference = coordinates_from_qpos(model, apart.qpos) - coordinates_from_qpos(
        model, one.qpos[frames]
    )
    assert np.abs(difference).max() < settings.step_tolerance
    np.testing.assert_allclose(apart.rms_m, one.rms_m[frames], atol=1e-7)


def test_a_registration_from_starts_solved_apart_is_the_sequence_s(human, monkeypatch):
    """A long trial's registration starts its passes from its spread frames solved apart;
    on the bundled trial, which is short enough to be solved whole, the two agree."""
    trial = clean_markers(read_trial(TRIAL))
    whole = calibration.register_markers(human, trial)
    monkeypatch.setattr(calibration, "APART_FROM", 0)
    reports: list[int] = []
    apart = calibration.register_markers(
        human, trial, settings=IKSettings(workers=2), progress=reports.append
    )
    assert sum(reports) == calibration.registration_frames(trial.n_frames) < trial.n_frames * 2
    np.testing.assert_allclose(
        apart.human.model.site_pos, whole.human.model.site_pos, rtol=0, atol=1e-8
    )
    assert apart.rms_after_mm == pytest.approx(whole.rms_after_mm, abs=1e-6)
