"""Which rows of the MoBL-ARMS reference the path comparison uses (synthetic rows)."""

import numpy as np

from exosim.model.reference import COORDINATES, _elevation_outliers, _reference_from_rows

POSES = ((0.0, 30.0, 0.0, 0.0), (0.0, 45.0, 0.0, 0.0), (0.0, 60.0, 0.0, 0.0))


def _row(muscle, pose, fd_m, solver_m, smooth="1", length_m=0.2):
    """A reference row: moment arm −dL/dq `fd_m` (smooth or not) and the solver's
    `solver_m` about shoulder_elv, 10 mm and smooth about every other coordinate."""
    row = {f"{c}_deg": str(v) for c, v in zip(COORDINATES, pose, strict=True)}
    row |= {"muscle": muscle, "mtu_length_m": str(length_m)}
    for c in COORDINATES:
        fd, solver, ok = (fd_m, solver_m, smooth) if c == "shoulder_elv" else (0.01, 0.01, "1")
        row |= {f"fd_coupled_{c}_m": str(fd), f"ma_{c}_m": str(solver), f"fd_smooth_{c}": ok}
    return row


def _reference(rows):
    return _reference_from_rows(rows, rows, set())


def test_a_pose_where_the_two_moment_arms_differ_beyond_5_mm_is_left_out_whole():
    rows = [
        _row("DELT1", POSES[0], 0.020, 0.020),
        _row("DELT1", POSES[1], 0.020, 0.0149),  # 5.1 mm apart: not a shortest path
        _row("DELT1", POSES[2], 0.020, 0.0151),  # 4.9 mm apart: kept
    ]
    reference = _reference(rows)
    j = reference.muscle("DELT1")
    assert reference.length_valid[:, j].tolist() == [True, False, True]
    assert not reference.valid[1, j].any()
    assert reference.valid[[0, 2], j].all()


def test_pecm_and_lat_about_elevation_are_not_tested():
    """Their solver values leave out the moving points' motion everywhere."""
    rows = [_row(m, p, 0.020, -0.010) for m in ("PECM1", "LAT2") for p in POSES]
    reference = _reference(rows)
    assert reference.length_valid.all()
    assert reference.valid.all()


def test_a_difference_where_the_derivative_is_not_smooth_does_not_count():
    """A non-smooth −dL/dq is left out on its own; the pose's other values stay."""
    rows = [_row("DELT2", p, 0.3, 0.02, smooth="0") for p in POSES]
    reference = _reference(rows)
    assert reference.length_valid.all()
    j, k = reference.muscle("DELT2"), COORDINATES.index("shoulder_elv")
    assert not reference.valid[:, j, k].any()
    assert np.delete(reference.valid[:, j], k, axis=1).all()


def test_a_length_off_its_elevation_neighbours_mean_by_over_15_mm_is_an_outlier():
    """The reference README's discontinuity test on a table of the grid's elevations: the
    middle of three elevations 15 mm and more off its neighbours' mean is flagged, the
    ends (one neighbour each) never are, and a steady slope is not."""
    lengths = {"TMAJ": (0.20, 0.2205, 0.21), "LAT2": (0.20, 0.2195, 0.21), "DELT1": (0.2, 0.3, 0.4)}
    rows = [
        _row(m, pose, 0.02, 0.02, length_m=value)
        for m, values in lengths.items()
        for pose, value in zip(POSES, values, strict=True)
    ]
    assert _elevation_outliers(rows) == {(POSES[1], "TMAJ")}
