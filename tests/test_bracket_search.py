"""The refine step's 1-D search: known minima, the bracket's edge, failed points, determinism."""

import math

import pytest
from scipy.optimize import minimize_scalar

from exosim.app.design.bracket_search import GOLDEN_STEP, BracketSearch

LEVELS = (20.0, 30.0, 40.0, 50.0)


def _search(f, lo, hi, known_x, *, tolerance=1.0, resolution=0.01):
    """Run a search of f to its end; (the search, the points it asked for, in order)."""
    search = BracketSearch(
        lo, hi, {x: f(x) for x in known_x}, tolerance=tolerance, resolution=resolution
    )
    asked = []
    while (x := search.next_point()) is not None:
        asked.append(x)
        search.add(x, f(x))
    return search, asked


@pytest.mark.parametrize("minimum", [21.7, 33.3, 38.05, 44.9])
def test_finds_a_parabola_s_minimum_between_grid_neighbours(minimum):
    def f(x):
        return (x - minimum) ** 2

    best_level = min(LEVELS, key=f)
    i = LEVELS.index(best_level)
    lo, hi = LEVELS[max(i - 1, 0)], LEVELS[min(i + 1, len(LEVELS) - 1)]
    search, asked = _search(f, lo, hi, LEVELS)
    x, _ = search.best()
    a, _, c = search.bounds()
    assert c - a <= 1.0 and a <= minimum <= c
    assert abs(x - minimum) <= 1.0
    assert all(lo < p < hi for p in asked)
    assert len(asked) <= 10  # golden section: 0.618 a step from a 20 mm bracket
    reference = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    assert abs(x - reference.x) <= 1.0


def test_a_minimum_at_the_bracket_s_end_is_approached_from_inside():
    def f(x):
        return -x  # best at the upper end, 50

    search, asked = _search(f, 40.0, 50.0, (40.0, 50.0))
    assert search.best() == (50.0, -50.0)
    a, b, c = search.bounds()
    assert b == c == 50.0 and 50.0 - a <= 1.0
    assert asked[0] == pytest.approx(50.0 - GOLDEN_STEP * 10.0, abs=0.005)
    assert all(40.0 < p < 50.0 for p in asked)


def test_an_unevaluated_end_is_searched_too():
    """A grid with no level above the best: the range's end bounds the search."""

    def f(x):
        return (x - 47.0) ** 2

    search, asked = _search(f, 30.0, 50.0, (30.0, 40.0))
    assert abs(search.best()[0] - 47.0) <= 1.0
    assert max(asked) > 45.0


def test_failed_points_count_as_worse_than_any_number():
    def f(x):
        return math.nan if x > 35.0 else (x - 33.3) ** 2

    search, asked = _search(f, 30.0, 40.0, (30.0, 40.0))
    assert any(x > 35.0 for x in asked)
    assert all(search.values[x] == math.inf for x in asked if x > 35.0)
    assert abs(search.best()[0] - 33.3) <= 1.0


def test_nothing_to_search_without_a_finite_point():
    search = BracketSearch(
        20.0, 30.0, {20.0: math.nan, 30.0: math.nan}, tolerance=1.0, resolution=0.01
    )
    assert search.best() is None and search.next_point() is None


def test_points_are_rounded_and_the_search_is_deterministic():
    def f(x):
        return abs(x - 27.123)

    first = _search(f, 20.0, 40.0, (20.0, 30.0, 40.0))[1]
    second = _search(f, 20.0, 40.0, (20.0, 30.0, 40.0))[1]
    assert first == second
    assert all(round(p, 2) == p for p in first)


def test_a_bad_bracket_or_tolerance_is_refused():
    with pytest.raises(ValueError, match="empty"):
        BracketSearch(30.0, 30.0, {}, tolerance=1.0, resolution=0.01)
    with pytest.raises(ValueError, match="resolution"):
        BracketSearch(20.0, 30.0, {}, tolerance=0.01, resolution=1.0)
