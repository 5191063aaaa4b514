"""A bounded 1-D minimum search that reuses the points already evaluated.

`BracketSearch` looks for the minimum of f(x) on a bracket [lo, hi] by golden-section
steps, starting from the points it is told about (a grid's levels): at each step the
best point b so far and its evaluated neighbours a < b < c (or the bracket's ends where
there is none) bound the minimum, and the next point is taken in the longer of
[a, b] and [b, c], at 0.382 (2 − φ) of it from b. A point worse than b moves that
neighbour in; a better one becomes b. The search stops when c − a is at most the
tolerance. For a function unimodal on the bracket it converges to the minimum; otherwise
to a local one. It is deterministic: the same values give the same points.

The search asks for one point at a time (`next_point`) and is told its value (`add`),
so that several searches can run side by side, their points evaluated together.
Non-finite values (a failed evaluation) count as worse than any finite one.
"""

from __future__ import annotations

import math

__all__ = ["GOLDEN_STEP", "BracketSearch"]

GOLDEN_STEP = (3.0 - math.sqrt(5.0)) / 2.0  # 0.381966..., 2 − φ
MAX_STEPS = 60  # more than any tolerance above 1e-12 of the bracket needs


class BracketSearch:
    """Golden-section search of [lo, hi] seeded with known points.

    Args:
        lo, hi: the bracket (lo < hi), in x's units.
        known: {x: f(x)} already evaluated; those outside [lo, hi] are ignored.
        tolerance: stop once the best point's evaluated neighbours (or the bracket's
            ends) are at most this far apart.
        resolution: the points asked for are rounded to multiples of this (so that
            they have short names); a rounded point already evaluated ends the search.
    """

    def __init__(
        self,
        lo: float,
        hi: float,
        known: dict[float, float],
        *,
        tolerance: float,
        resolution: float,
    ) -> None:
        if not lo < hi:
            raise ValueError(f"the bracket [{lo}, {hi}] is empty")
        if not 0 < resolution <= tolerance:
            raise ValueError(f"need 0 < resolution ({resolution}) <= tolerance ({tolerance})")
        self.lo, self.hi = lo, hi
        self.tolerance, self.resolution = tolerance, resolution
        self.values = {
            x: f if math.isfinite(f) else math.inf for x, f in known.items() if lo <= x <= hi
        }
        self.steps = 0

    def best(self) -> tuple[float, float] | None:
        """(x, f(x)) of the best finite point so far, None if there is none (ties: the
        smaller x)."""
        finite = [(f, x) for x, f in self.values.items() if math.isfinite(f)]
        if not finite:
            return None
        f, x = min(finite)
        return x, f

    def bounds(self) -> tuple[float, float, float] | None:
        """(a, b, c): the best point b and its evaluated neighbours or the bracket's ends."""
        found = self.best()
        if found is None:
            return None
        b = found[0]
        a = max((x for x in self.values if x < b), default=self.lo)
        c = min((x for x in self.values if x > b), default=self.hi)
        return a, b, c

    def next_point(self) -> float | None:
        """The next x to evaluate, or None when the search is done."""
        bounds = self.bounds()
        if bounds is None or self.steps >= MAX_STEPS:
            return None
        a, b, c = bounds
        if c - a <= self.tolerance:
            return None
        x = b + GOLDEN_STEP * (c - b) if c - b >= b - a else b - GOLDEN_STEP * (b - a)
        x = min(max(round(x / self.resolution) * self.resolution, self.lo), self.hi)
        x = round(x, 10)  # the multiple's float noise, e.g. 33.820000000000001
        return None if x in self.values else x

    def add(self, x: float, value: float) -> None:
        """Record f(x) (NaN for a failed evaluation)."""
        self.values[x] = value if math.isfinite(value) else math.inf
        self.steps += 1
