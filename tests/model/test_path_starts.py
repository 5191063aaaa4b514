"""The fit's extra starts: a path with one wrap's side site turned around its object."""

import numpy as np
import pytest

from exosim.model.muscle_paths import MusclePath, PathSite, PathWrap
from exosim.model.osim_paths import SIDE_DISTANCE_RADII, turned_sides

QUARTER_ABOUT_X = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)  # local y -> world z, z -> -y
CENTRE = (0.01, -0.02, 0.03)
RADIUS = 0.02


def _path(kind: str, side: tuple[float, float, float] | None) -> MusclePath:
    wrap = PathWrap(kind, "humerus_r", CENTRE, QUARTER_ABOUT_X, RADIUS, 0.05, side)
    return MusclePath(
        "DELT1",
        (PathSite("humerus_r", (0.0, -0.1, 0.0)), wrap, PathSite("scapula_r", (0.04, -0.03, 0.0))),
    )


def _offsets(paths: list[MusclePath]) -> np.ndarray:
    return np.array([np.subtract(p.elements[1].side_m, CENTRE) for p in paths]) / (
        SIDE_DISTANCE_RADII * RADIUS
    )


def test_a_sphere_side_site_is_turned_to_its_six_local_axes():
    turned = turned_sides(_path("sphere", None))
    # the rotated frame by hand: x stays, y goes to z, z to -y
    expected = [(1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1), (0, -1, 0), (0, 1, 0)]
    np.testing.assert_allclose(_offsets(turned), expected, atol=1e-12)
    for path in turned:  # only the side site moves
        assert path.elements[0] == _path("sphere", None).elements[0]
        assert path.elements[1].pos_m == CENTRE


def test_a_cylinder_side_site_turns_around_the_axis_60_degrees_apart():
    turned = turned_sides(_path("cylinder", None))
    offsets = _offsets(turned)
    assert len(turned) == 6
    np.testing.assert_allclose(offsets @ np.array([0.0, -1.0, 0.0]), 0.0, atol=1e-12)  # ⟂ axis
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 1.0)
    between = np.degrees(np.arccos(np.clip(np.sum(offsets * np.roll(offsets, -1, 0), 1), -1, 1)))
    np.testing.assert_allclose(between, 60.0, atol=1e-9)


def test_the_start_itself_is_not_repeated():
    side = tuple(np.add(CENTRE, (SIDE_DISTANCE_RADII * RADIUS, 0.0, 0.0)).tolist())
    start = _path("sphere", side)
    turned = turned_sides(start)
    assert start not in turned
    assert len(turned) == 5
    assert _offsets(turned)[:, 0] == pytest.approx([-1, 0, 0, 0, 0])
