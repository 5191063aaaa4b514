"""Gap filling and the zero-lag low-pass, against known signals and the closed-form gain."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from exosim.errors import TrialError
from exosim.mocap import markers
from exosim.mocap.io import read_trial
from exosim.mocap.markers import (
    DEFAULT_MAX_GAP_S,
    fill_gaps,
    lowpass,
    lowpass_gain,
    lowpass_in_place,
    lowpass_settling_frames,
    not_a_knot_spline,
)

RATE_HZ = 100.0


def _smooth(n_frames=300):
    """(n_frames, 1, 3) sum of sines below 5 Hz, amplitude about 0.4 m, 100 Hz."""
    t = np.arange(n_frames) / RATE_HZ
    x = 0.3 * np.sin(2 * np.pi * t) + 0.1 * np.sin(5 * np.pi * t + 0.4)
    x += 0.02 * np.sin(10 * np.pi * t + 1.0)
    return np.stack([x, 0.5 * x, -x], axis=1)[:, np.newaxis, :]


def test_short_gap_is_restored():
    truth = _smooth()
    gappy = truth.copy()
    gappy[100:105] = np.nan  # 5 frames, 0.05 s
    filled, missing = fill_gaps(gappy, rate_hz=RATE_HZ)
    assert not missing.any()
    assert np.max(np.abs(filled - truth)) < 1e-3  # measured 0.65 mm
    np.testing.assert_array_equal(filled[:100], truth[:100])  # visible samples untouched
    assert np.isnan(gappy[100:105]).all()  # the input is not modified


@pytest.mark.parametrize("n_knots", [2, 3, 4, 5, 60])
def test_the_spline_is_scipys_not_a_knot_spline(n_knots):
    rng = np.random.default_rng(n_knots)
    x = np.cumsum(rng.uniform(0.2, 2.0, n_knots))  # uneven spacing
    y = rng.normal(size=n_knots)
    at = np.linspace(x[0], x[-1], 97)
    np.testing.assert_allclose(
        not_a_knot_spline(x, y, at), CubicSpline(x, y)(at), rtol=0, atol=1e-12
    )


def test_the_fill_is_the_spline_through_every_visible_sample():
    """Each gap's spline is solved through its neighbourhood only: the spline through
    the whole column, which SciPy solves, gives the same samples."""
    rng = np.random.default_rng(4)
    gappy = _smooth(1000) + rng.normal(scale=1e-3, size=(1000, 1, 3))  # noisy: every knot pulls
    for start, length in ((5, 3), (200, 10), (230, 40), (262, 1), (700, 7), (996, 2)):
        gappy[start : start + length, 0, start % 3] = np.nan
    filled, missing = fill_gaps(gappy, rate_hz=RATE_HZ)
    for axis in range(3):
        column = gappy[:, 0, axis]
        visible = np.isfinite(column)
        spline = CubicSpline(np.flatnonzero(visible), column[visible])
        filled_here = visible != ~missing[:, 0, axis]
        assert filled_here.any()
        np.testing.assert_allclose(
            filled[filled_here, 0, axis],
            spline(np.flatnonzero(filled_here)),
            rtol=0,
            atol=1e-15,
        )


def test_long_and_edge_gaps_stay_missing():
    gappy = _smooth()
    gappy[:3] = np.nan  # start
    gappy[50:55] = np.nan  # short: filled
    gappy[120:141] = np.nan  # 21 frames, 0.21 s: too long
    gappy[-2:] = np.nan  # end
    filled, missing = fill_gaps(gappy, rate_hz=RATE_HZ)
    expected = np.zeros(gappy.shape, dtype=bool)
    expected[:3] = expected[120:141] = expected[-2:] = True
    np.testing.assert_array_equal(missing, expected)
    np.testing.assert_array_equal(np.isnan(filled), expected)


def test_default_max_gap_is_inclusive():
    limit = round(DEFAULT_MAX_GAP_S * RATE_HZ)  # 10 frames
    gappy = _smooth()
    gappy[50 : 50 + limit] = np.nan
    gappy[150 : 151 + limit] = np.nan
    _, missing = fill_gaps(gappy, rate_hz=RATE_HZ)
    assert not missing[50 : 50 + limit].any()
    assert missing[150 : 151 + limit].all()


def test_coordinates_are_filled_separately():
    gappy = _smooth()
    gappy[60:63, 0, 1] = np.nan  # only y missing
    filled, missing = fill_gaps(gappy, rate_hz=RATE_HZ, max_gap_s=0.0)
    assert missing.sum() == 3  # max gap 0: nothing filled
    filled, missing = fill_gaps(gappy, rate_hz=RATE_HZ)
    assert not missing.any()
    np.testing.assert_array_equal(filled[:, :, [0, 2]], gappy[:, :, [0, 2]])


def test_fill_restores_a_real_occlusion(data_dir):
    full = read_trial(data_dir / "tennis_serve_plugingait.c3d")
    gaps = read_trial(data_dir / "tennis_serve_plugingait_gaps.c3d")
    filled, missing = fill_gaps(gaps.markers_m, rate_hz=gaps.rate_hz)
    restored = np.isnan(gaps.markers_m) & ~missing
    assert restored.sum() == 12  # RSHO, frames 192-195 (0.08 s); the other gaps are longer
    # RSHO moves at about 2.7 m/s here; the spline lands within 6 mm (measured 5.1 mm).
    assert np.max(np.abs(filled[restored] - full.markers_m[restored])) < 6e-3


def _gain_and_phase(frequency_hz, *, rate_hz=RATE_HZ, cutoff_hz=6.0):
    """Gain and phase [rad] of lowpass on a long sine, fitted away from the edges."""
    t = np.arange(2000) / rate_hz
    out = lowpass(
        np.sin(2 * np.pi * frequency_hz * t)[:, np.newaxis], rate_hz=rate_hz, cutoff_hz=cutoff_hz
    )[:, 0]
    middle = slice(500, 1500)
    phase = 2 * np.pi * frequency_hz * t[middle]
    basis = np.column_stack([np.sin(phase), np.cos(phase)])
    (sine, cosine), *_ = np.linalg.lstsq(basis, out[middle], rcond=None)
    return np.hypot(sine, cosine), np.arctan2(cosine, sine)


@pytest.mark.parametrize("rate_hz", [50.0, 100.0, 1000.0])
def test_minus_3db_at_the_cutoff(rate_hz):
    gain, phase = _gain_and_phase(6.0, rate_hz=rate_hz)
    assert gain == pytest.approx(1 / np.sqrt(2), rel=0.02)  # measured: exact to 1e-9
    assert abs(phase) < 1e-6  # zero lag


def test_passband_and_stopband():
    gain_1, phase_1 = _gain_and_phase(1.0)
    assert gain_1 == pytest.approx(1.0, rel=0.01)
    assert abs(phase_1) < 1e-9
    gain_20, _ = _gain_and_phase(20.0)
    assert gain_20 < 0.02  # measured 0.0113


@pytest.mark.parametrize("frequency_hz", [0.5, 3.0, 6.0, 9.0, 15.0, 25.0])
def test_gain_matches_the_closed_form(frequency_hz):
    gain, _ = _gain_and_phase(frequency_hz)
    expected = lowpass_gain(frequency_hz, rate_hz=RATE_HZ, cutoff_hz=6.0)
    assert gain == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert lowpass_gain(6.0, rate_hz=RATE_HZ) == pytest.approx(1 / np.sqrt(2), rel=1e-12)


def test_segments_are_filtered_separately():
    rng = np.random.default_rng(2)
    signal = rng.normal(size=(120, 2, 3))
    signal[40:45, 0] = np.nan  # marker 0: runs 0-39 and 45-119
    signal[100:, 1, 2] = np.nan
    out = lowpass(signal, rate_hz=RATE_HZ)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(signal))
    np.testing.assert_allclose(out[:40, 0], lowpass(signal[:40, 0], rate_hz=RATE_HZ))
    np.testing.assert_allclose(out[45:, 0], lowpass(signal[45:, 0], rate_hz=RATE_HZ))
    np.testing.assert_allclose(out[:100, 1, 2], lowpass(signal[:100, 1, 2], rate_hz=RATE_HZ))


def test_runs_shorter_than_the_padding_are_left_alone():
    signal = np.random.default_rng(4).normal(size=(40, 1))
    signal[9] = np.nan  # a 9-sample run (too short for order 4) and a 30-sample one
    out = lowpass(signal, rate_hz=RATE_HZ)
    np.testing.assert_array_equal(out[:9], signal[:9])
    assert not np.allclose(out[10:], signal[10:])


def test_lowpass_filters_a_non_contiguous_array():
    """Regression: a non-contiguous copy made reshape copy, and the result was unfiltered."""
    signal = np.random.default_rng(6).normal(size=(200, 3, 3))
    shuffled = signal[:, [2, 0, 1], :]
    out = lowpass(shuffled, rate_hz=RATE_HZ)
    np.testing.assert_allclose(out, lowpass(np.ascontiguousarray(shuffled), rate_hz=RATE_HZ))
    assert np.std(out) < 0.5 * np.std(shuffled)


def test_the_filter_takes_as_many_complete_columns_at_once_as_its_working_size_holds(
    monkeypatch,
):
    signal = np.random.default_rng(8).normal(size=(300, 4, 3))  # 12 columns
    signal[50:60, 2, 1] = np.nan  # filtered alone, a run at a time
    shapes = []
    passes = markers.forward_backward

    def forward_backward(sections, x, padlen):
        shapes.append(np.shape(x))
        return passes(sections, x, padlen)

    monkeypatch.setattr(markers, "forward_backward", forward_backward)
    whole = signal.copy()
    lowpass_in_place(whole, rate_hz=RATE_HZ)
    assert shapes == [(300, 11), (50,), (240,)]  # every complete column at once
    shapes.clear()
    monkeypatch.setattr(markers, "FILTER_BYTES", 4 * 8 * 300)  # 4 columns of 300 frames
    few = signal.copy()
    lowpass_in_place(few, rate_hz=RATE_HZ)
    assert shapes == [(300, 4), (300, 4), (300, 3), (50,), (240,)]
    np.testing.assert_allclose(few, whole, rtol=0.0, atol=1e-14)  # the products' last bits
    np.testing.assert_array_equal(np.isnan(few), np.isnan(signal))


def test_in_place_filtering_refuses_an_array_it_would_copy():
    with pytest.raises(ValueError, match="C-contiguous float64"):
        lowpass_in_place(np.zeros((50, 3, 3))[:, ::2], rate_hz=RATE_HZ)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        fill_gaps(np.zeros((50, 3, 3), np.float32), rate_hz=RATE_HZ, in_place=True)


def test_gaps_filled_in_place_are_those_filled_in_a_copy():
    signal = _smooth()
    signal[100:104, 0, 1] = np.nan
    copied, missing = fill_gaps(signal, rate_hz=RATE_HZ)
    filled, missing_in_place = fill_gaps(signal, rate_hz=RATE_HZ, in_place=True)
    assert filled is signal
    np.testing.assert_array_equal(filled, copied)
    np.testing.assert_array_equal(missing_in_place, missing)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cutoff_hz": 50.0}, r"cutoff_hz must be between 0 and half the rate \(50.0 Hz\)"),
        ({"cutoff_hz": 0.0}, "cutoff_hz must be between 0"),
        ({"order": 0}, "order must be a positive even number"),
        ({"order": 3}, "order must be a positive even number"),
        ({"rate_hz": 0.0}, "rate_hz must be > 0"),
    ],
)
def test_lowpass_rejects_bad_settings(kwargs, message):
    settings = {"rate_hz": RATE_HZ} | kwargs
    with pytest.raises(TrialError, match=message):
        lowpass(np.zeros((50, 1, 3)), **settings)


def test_fill_gaps_rejects_bad_settings():
    with pytest.raises(TrialError, match="max_gap_s must be >= 0"):
        fill_gaps(np.zeros((5, 1, 3)), rate_hz=RATE_HZ, max_gap_s=-1.0)
    with pytest.raises(TrialError, match="rate_hz must be > 0"):
        fill_gaps(np.zeros((5, 1, 3)), rate_hz=0.0)


@pytest.mark.parametrize("cutoff_hz", [6.0, 0.5])
def test_a_run_filtered_with_the_settling_margin_equals_the_whole_signal_filtered(cutoff_hz):
    rng = np.random.default_rng(7)
    walk = np.cumsum(rng.normal(size=(6000, 3)), axis=0)  # every frequency, drifting
    whole = lowpass(walk, rate_hz=RATE_HZ, cutoff_hz=cutoff_hz)
    margin = lowpass_settling_frames(rate_hz=RATE_HZ, cutoff_hz=cutoff_hz)
    start, stop = 2500, 3500
    run = lowpass(walk[start - margin : stop + margin], rate_hz=RATE_HZ, cutoff_hz=cutoff_hz)
    scale = np.abs(whole).max()
    np.testing.assert_allclose(run[margin:-margin], whole[start:stop], rtol=0, atol=1e-12 * scale)
    short = margin // 8  # a margin the transient has not died out in
    run = lowpass(walk[start - short : stop + short], rate_hz=RATE_HZ, cutoff_hz=cutoff_hz)
    assert np.abs(run[short:-short] - whole[start:stop]).max() > 1e-6 * scale
