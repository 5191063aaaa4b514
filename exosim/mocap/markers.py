"""Marker trajectories: filling short gaps and zero-lag low-pass filtering.

Both work on arrays with time first, (n_frames, n_markers, 3) for a trial's
`markers_m`, one coordinate at a time, and leave NaN (occluded) samples alone
except where a gap is filled.

Neither imports SciPy: the gap filling's spline is solved here (`scipy.interpolate`,
with the optimisers it imports, took 0.2–0.6 s of every marker trial), and the filter
(`exosim.mocap.butterworth`) needs no `scipy.signal`, whose import (with the
`scipy.stats` it imports) took 0.5 s of every command that filters.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from exosim.errors import TrialError
from exosim.mocap.butterworth import butter_lowpass_sections, forward_backward

__all__ = [
    "DEFAULT_MAX_GAP_S",
    "SPLINE_REACH",
    "fill_gaps",
    "lowpass",
    "lowpass_gain",
    "lowpass_in_place",
    "lowpass_settling_frames",
    "not_a_knot_spline",
]

DEFAULT_MAX_GAP_S = 0.1
"""Longest gap `fill_gaps` fills [s]: about half a period at 6 Hz, the usual cut-off
of human marker motion; over longer gaps a cubic no longer follows the movement."""
SPLINE_REACH = 40
"""Visible samples on either side of a gap that its spline is solved through. A
sample's pull on an interpolating cubic spline fades by 2 − √3 ≈ 0.27 a knot (the
decay of the inverse of its tridiagonal system), so 40 knots away it is 1e-23 of the
sample: the spline through these samples is the spline through all of them."""
FILTER_BYTES = 10_000_000
"""Size of the columns `lowpass_in_place` filters at once [bytes] (chosen): a short
trial's every column, as many as fit, 3 at 360,000 frames."""


def fill_gaps(
    markers_m: npt.ArrayLike,
    *,
    rate_hz: float,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    in_place: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Fill short interior gaps by a cubic spline through the visible samples.

    For each coordinate of each marker, a not-a-knot cubic spline through all its
    visible samples gives the missing ones, in gaps of at most `max_gap_s`, as Vicon
    Nexus' spline fill does (the spline SciPy's `CubicSpline` makes by default; each
    gap's is solved through `SPLINE_REACH` visible samples on either side, which is the
    whole spline to rounding). Longer gaps, and gaps at the start or end of the trial,
    stay NaN: nothing is extrapolated.

    Args:
        markers_m: (n_frames, n_markers, 3) positions [m] (any shape with time first),
            NaN where missing.
        rate_hz: frame rate [Hz].
        max_gap_s: longest gap to fill [s]; a gap of k missing frames lasts k/rate_hz.
        in_place: fill `markers_m` itself (a C-contiguous float64 array) instead of a
            copy.

    Returns:
        The filled copy (or `markers_m`), same shape, and the mask of samples still
        missing.

    Raises:
        TrialError: rate_hz not > 0 or max_gap_s < 0.
    """
    data = _writable(markers_m) if in_place else _time_first(markers_m)
    if not rate_hz > 0.0:
        raise TrialError(f"fill_gaps: rate_hz must be > 0, got {rate_hz}.")
    if not max_gap_s >= 0.0:
        raise TrialError(f"fill_gaps: max_gap_s must be >= 0, got {max_gap_s}.")
    max_gap_frames = math.floor(max_gap_s * rate_hz + 1e-9)
    columns = data.reshape(data.shape[0], -1)
    for column in columns.T:
        missing = ~np.isfinite(column)
        visible = np.flatnonzero(~missing)
        for start, stop in _runs(missing):
            if start > 0 and stop < missing.size and stop - start <= max_gap_frames:
                after = np.searchsorted(visible, stop)  # the first visible sample after
                knots = visible[max(0, after - SPLINE_REACH) : after + SPLINE_REACH]
                gap = np.arange(start, stop)
                column[gap] = not_a_knot_spline(knots, column[knots], gap)
    return data, ~np.isfinite(data)


def not_a_knot_spline(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The not-a-knot cubic spline through (x, y), x increasing, at `at` (inside x's
    span): its third derivative continuous at the second and the last but one knot.
    Two knots give the line, three the parabola through them (as SciPy's
    `CubicSpline`). The knots' slopes solve the tridiagonal system of C. de Boor, A
    Practical Guide to Splines, Springer, 2001, ch. IV (a few dozen knots: solved
    dense)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    h = np.diff(x)
    secant = np.diff(y) / h
    n = x.size
    if n == 2:
        slopes = np.array([secant[0], secant[0]])
    elif n == 3:  # the parabola's slopes at the knots
        curvature = (secant[1] - secant[0]) / (x[2] - x[0])
        middle = secant[0] + curvature * h[0]
        slopes = np.array([secant[0] - curvature * h[0], middle, secant[1] + curvature * h[1]])
    else:
        system = np.zeros((n, n))
        rhs = np.empty(n)
        rows = np.arange(1, n - 1)
        system[rows, rows - 1] = h[1:]
        system[rows, rows] = 2.0 * (h[:-1] + h[1:])
        system[rows, rows + 1] = h[:-1]
        rhs[1:-1] = 3.0 * (h[1:] * secant[:-1] + h[:-1] * secant[1:])
        span = x[2] - x[0]
        system[0, :2] = h[1], span
        rhs[0] = ((h[0] + 2.0 * span) * h[1] * secant[0] + h[0] ** 2 * secant[1]) / span
        span = x[-1] - x[-3]
        system[-1, -2:] = span, h[-2]
        rhs[-1] = (h[-1] ** 2 * secant[-2] + (2.0 * span + h[-1]) * h[-2] * secant[-1]) / span
        slopes = np.linalg.solve(system, rhs)
    piece = np.clip(np.searchsorted(x, at, side="right") - 1, 0, n - 2)
    width = h[piece]
    t = (at - x[piece]) / width
    # the cubic Hermite form of each piece, from its ends' values and slopes
    return (
        y[piece] * (1 - t) ** 2 * (1 + 2 * t)
        + y[piece + 1] * t**2 * (3 - 2 * t)
        + (slopes[piece] * (1 - t) ** 2 * t - slopes[piece + 1] * t**2 * (1 - t)) * width
    )


def lowpass(
    markers_m: npt.ArrayLike, *, rate_hz: float, cutoff_hz: float = 6.0, order: int = 4
) -> np.ndarray:
    """Zero-lag Butterworth low-pass, as in Winter's biomechanics practice.

    A Butterworth of order `order`/2 runs forward and backward
    (`exosim.mocap.butterworth.forward_backward`), which cancels its phase lag and
    squares its gain: the result is an `order`-th order zero-lag response. Two passes
    would move the −3 dB point below the design cut-off, so the design cut-off is raised
    by Winter's correction C = (2^(1/2) − 1)^(1/order) (0.802 for order 4), applied to
    the pre-warped frequency: tan(π·f_design/rate) = tan(π·cutoff/rate)/C. The −3 dB
    point of the result is then exactly `cutoff_hz` (see `lowpass_gain`). Source: D. A.
    Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley, 2009,
    §3.4.

    Each contiguous run of visible samples is filtered on its own (odd padding at
    its ends); NaN samples stay NaN. Runs no longer than the edge padding,
    3·(2·n_sections + 1) samples (9 for order 4), are returned
    unfiltered.

    Args:
        markers_m: (n_frames, n_markers, 3) positions [m] (any shape with time first).
        rate_hz: frame rate [Hz].
        cutoff_hz: −3 dB frequency of the zero-lag response [Hz], below rate_hz/2.
        order: order of the zero-lag response, even (twice the designed order).

    Returns:
        The filtered copy, same shape.

    Raises:
        TrialError: rate_hz not > 0, cutoff_hz not in (0, rate_hz/2), or order not a
            positive even number.
    """
    data = _time_first(markers_m)
    lowpass_in_place(data, rate_hz=rate_hz, cutoff_hz=cutoff_hz, order=order)
    return data


def lowpass_in_place(
    data: np.ndarray, *, rate_hz: float, cutoff_hz: float = 6.0, order: int = 4
) -> None:
    """`lowpass` of a C-contiguous float64 array `data` (time first), into `data` itself.

    The complete columns are filtered as many at a time as `FILTER_BYTES` holds, so
    that the passes' working arrays stay that size whatever the trial's length and
    width; a column's result differs with the columns filtered beside it only in its
    last bits (the passes' matrix products).
    """
    _writable(data)
    sos = _design(rate_hz=rate_hz, cutoff_hz=cutoff_hz, order=order)
    padlen = 3 * (2 * sos.shape[0] + 1)
    columns = data.reshape(data.shape[0], -1)
    complete = np.all(np.isfinite(columns), axis=0)
    if columns.shape[0] > padlen:
        indices = np.flatnonzero(complete)
        at_once = max(1, FILTER_BYTES // (8 * columns.shape[0]))
        for start in range(0, indices.size, at_once):
            chosen = indices[start : start + at_once]
            columns[:, chosen] = forward_backward(sos, columns[:, chosen], padlen)
    for index in np.flatnonzero(~complete):
        column = columns[:, index]
        for start, stop in _runs(np.isfinite(column)):
            if stop - start > padlen:
                column[start:stop] = forward_backward(sos, column[start:stop], padlen)


def lowpass_gain(
    frequency_hz: npt.ArrayLike, *, rate_hz: float, cutoff_hz: float = 6.0, order: int = 4
) -> np.ndarray:
    """Closed-form amplitude gain of `lowpass` at the given frequencies.

    |H(f)| = 1 / (1 + (√2 − 1)·(tan(πf/rate)/tan(π·cutoff/rate))^order): the square
    of the bilinear Butterworth gain at the corrected design cut-off; 1/√2 at cutoff.
    """
    _design(rate_hz=rate_hz, cutoff_hz=cutoff_hz, order=order)
    ratio = np.tan(np.pi * np.asarray(frequency_hz, dtype=float) / rate_hz) / np.tan(
        np.pi * cutoff_hz / rate_hz
    )
    return 1.0 / (1.0 + (math.sqrt(2.0) - 1.0) * ratio**order)


def lowpass_settling_frames(
    *, rate_hz: float, cutoff_hz: float = 6.0, order: int = 4, decay: float = 1e-13
) -> int:
    """Frames after which a start-up transient of `lowpass` has decayed below `decay`.

    The transient of each pass decays as r^k after k frames, r the largest pole
    magnitude of the designed filter; both passes are covered by twice that count.
    Filtering a run of frames with this many frames of the signal on either side
    gives the run's frames as filtering the whole signal does, to `decay` relative.
    """
    sos = _design(rate_hz=rate_hz, cutoff_hz=cutoff_hz, order=order)
    radius = max(float(np.abs(np.roots(section[3:])).max()) for section in sos)
    return 2 * math.ceil(math.log(decay) / math.log(radius)) + 3 * (2 * sos.shape[0] + 1)


def _design(*, rate_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Second-order sections of the one-pass filter, with Winter's correction."""
    if not rate_hz > 0.0:
        raise TrialError(f"lowpass: rate_hz must be > 0, got {rate_hz}.")
    if not 0.0 < cutoff_hz < rate_hz / 2.0:
        raise TrialError(
            f"lowpass: cutoff_hz must be between 0 and half the rate ({rate_hz / 2.0} Hz), "
            f"got {cutoff_hz}."
        )
    if order < 1 or order % 2:
        raise TrialError(
            f"lowpass: order must be a positive even number (the zero-lag order, twice the "
            f"designed order), got {order}."
        )
    correction = (math.sqrt(2.0) - 1.0) ** (1.0 / order)
    warped = math.tan(math.pi * cutoff_hz / rate_hz) / correction
    design_hz = rate_hz / math.pi * math.atan(warped)
    return butter_lowpass_sections(order // 2, design_hz, rate_hz)


def _time_first(markers_m: npt.ArrayLike) -> np.ndarray:
    data = np.array(markers_m, dtype=np.float64, order="C")  # reshape below must be a view
    if data.ndim == 0 or data.shape[0] == 0:
        raise TrialError(f"marker data must have frames along its first axis, got {data.shape}.")
    return data


def _writable(data: np.ndarray) -> np.ndarray:
    """`data` itself, refused unless its columns can be changed in place."""
    if data.dtype != np.float64 or not data.flags.c_contiguous or not data.flags.writeable:
        raise ValueError("Markers are changed in place only in a C-contiguous float64 array.")
    return data


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D mask, stop exclusive."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1).tolist()
    stops = np.flatnonzero(edges == -1).tolist()
    return list(zip(starts, stops, strict=True))
