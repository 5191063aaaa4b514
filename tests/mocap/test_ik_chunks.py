"""Inverse kinematics in chunks on several processes: the one-process fits, every frame once."""

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from exosim.mocap.ik import IKSettings, MarkerIK
from exosim.mocap.ik_chunks import MIN_CHUNK_FRAMES, chunk_bounds
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import clean_markers
from exosim.model.coordinates import coordinates_from_qpos

TRIAL = Path(__file__).resolve().parents[2] / "mocap" / "overhead_screwing.c3d"


@pytest.mark.parametrize(("n_frames", "workers"), [(10, 4), (3999, 2), (4000, 2), (60001, 3)])
def test_chunks_cover_every_frame_once_in_order(n_frames, workers):
    bounds = chunk_bounds(n_frames, workers)
    assert bounds[0][0] == 0 and bounds[-1][1] == n_frames
    assert all(end == first for (_, end), (first, _) in itertools.pairwise(bounds))
    if len(bounds) > 1:
        assert min(end - first for first, end in bounds) >= MIN_CHUNK_FRAMES
    assert len(bounds) <= max(1, 4 * workers)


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


def test_frames_with_their_own_starts_are_fitted_alike_on_any_number_of_processes(human, screwing):
    solver = MarkerIK(human, screwing.marker_labels)
    starts = solver.solve(screwing.markers_m).qpos
    markers = screwing.markers_m + 0.002  # each frame one more fit from its start
    one = solver.solve(markers, qpos_start=starts)
    two = MarkerIK(human, screwing.marker_labels, settings=IKSettings(workers=2)).solve(
        markers, qpos_start=starts
    )
    np.testing.assert_array_equal(two.qpos, one.qpos)
