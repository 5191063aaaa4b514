"""Which grid poses sit next to MoBL-ARMS's own path jumps (a synthetic grid)."""

import itertools

import numpy as np

from exosim.model.reference import COORDINATES, ReferencePaths
from exosim.model.reference_jumps import PathJump, away_from_jumps, load_path_jumps, next_to_jumps

MUSCLES = ("DELT1", "BIClong")


def _grid() -> ReferencePaths:
    """Planes 0/30, elevations 0/15/30/45, rotation 0, elbow 0/90, every value valid."""
    poses = np.array(
        list(itertools.product((0.0, 30.0), (0.0, 15.0, 30.0, 45.0), (0.0,), (0.0, 90.0)))
    )
    n, k = len(poses), len(MUSCLES)
    return ReferencePaths(
        MUSCLES,
        poses,
        np.full((n, k), 0.2),
        np.full((n, k, len(COORDINATES)), 0.01),
        np.ones((n, k, len(COORDINATES)), dtype=bool),
        np.ones((n, k), dtype=bool),
    )


def _flagged(reference: ReferencePaths, near: np.ndarray, muscle: str) -> set[tuple[float, ...]]:
    return {tuple(p) for p in reference.poses_deg[near[:, reference.muscle(muscle)]]}


def test_the_grid_values_either_side_of_a_jump_are_next_to_it():
    """A jump of DELT1 along elevation between 22° and 23° at plane 30°: the poses at
    elevations 15° and 30° of plane 30°, at both elbow angles (DELT1 does not cross the
    elbow); BIClong's jump at elbow 90° marks that elbow angle alone."""
    reference = _grid()
    jumps = [
        PathJump("DELT1", "shoulder_elv", (30.0, 22.0, 0.0, 0.0), 0.01),
        PathJump("BIClong", "elv_angle", (7.0, 45.0, 0.0, 90.0), 0.01),
    ]
    near = next_to_jumps(reference, jumps)
    assert _flagged(reference, near, "DELT1") == {
        (30.0, e, 0.0, elbow) for e in (15.0, 30.0) for elbow in (0.0, 90.0)
    }
    assert _flagged(reference, near, "BIClong") == {(0.0, 45.0, 0.0, 90.0), (30.0, 45.0, 0.0, 90.0)}


def test_a_jump_on_a_grid_value_brackets_the_step_after_it():
    """A jump starting at elevation 30° lies between 30° and 31°: the poses at 30° and 45°."""
    reference = _grid()
    near = next_to_jumps(
        reference, [PathJump("DELT1", "shoulder_elv", (0.0, 30.0, 0.0, 0.0), 0.01)]
    )
    assert {p[1] for p in _flagged(reference, near, "DELT1")} == {30.0, 45.0}


def test_away_from_jumps_leaves_out_lengths_and_moment_arms_there():
    reference = _grid()
    jumps = [PathJump("DELT1", "shoulder_elv", (30.0, 22.0, 0.0, 0.0), 0.01)]
    away = away_from_jumps(reference, jumps)
    near = next_to_jumps(reference, jumps)
    assert np.array_equal(away.length_valid, ~near)
    assert np.array_equal(away.valid, np.repeat(~near[..., None], len(COORDINATES), axis=2))


def test_the_listed_jumps_read_back():
    """validation/opensim/path_jumps.csv: DELT1's largest jump along the plane at rotation
    −60° is the 14.5 mm at elevation 105°."""
    jumps = [j for j in load_path_jumps() if j.muscle == "DELT1" and j.swept == "elv_angle"]
    largest = max((j for j in jumps if j.pose_deg[2] == -60.0), key=lambda j: j.length_m)
    assert largest.pose_deg == (40.0, 105.0, -60.0, 0.0)
    assert largest.length_m == 0.0144931
