"""The comparison figures draw a long trial's curves by the extremes of runs of frames."""

import numpy as np

from exosim.review.figure_curves import PLOTTED_BINS, _decimated, _decimated_times


def test_a_long_curve_keeps_every_extreme_and_its_time_order():
    n = 50 * PLOTTED_BINS + 17
    times = np.arange(n) / 100.0
    values = np.sin(times)
    values[12_345] = 9.0  # a one-frame spike
    values[30_000:30_100] = np.nan  # a failed stretch
    drawn, drawn_times = _decimated(values), _decimated_times(times)
    assert drawn.size == drawn_times.size == 2 * PLOTTED_BINS
    assert (
        np.all(np.diff(drawn_times) >= 0) and drawn_times[0] == 0 and drawn_times[-1] == times[-1]
    )
    assert np.nanmax(drawn) == 9.0 and np.nanmin(drawn) == np.nanmin(values)
    starts = np.linspace(0, n, PLOTTED_BINS + 1).astype(int)
    failed = (starts[:-1] >= 30_000) & (starts[1:] <= 30_100)  # runs of failed frames only
    assert failed.sum() >= 1
    np.testing.assert_array_equal(np.isnan(drawn), np.repeat(failed, 2))  # gaps, nowhere else
    for k in np.flatnonzero(~failed)[::97]:  # each drawn pair: its run's extremes
        run = values[starts[k] : starts[k + 1]]
        assert drawn[2 * k] == np.nanmin(run) and drawn[2 * k + 1] == np.nanmax(run)


def test_a_short_curve_is_drawn_whole():
    values = np.linspace(0.0, 1.0, 2 * PLOTTED_BINS)
    assert _decimated(values) is values and _decimated_times(values) is values
