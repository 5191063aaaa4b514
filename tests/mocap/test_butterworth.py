"""The Butterworth design and its forward-backward application, against SciPy's
`signal.butter` / `signal.sosfiltfilt` and the closed-form gain."""

import numpy as np
import pytest
from scipy import signal

from exosim.mocap.butterworth import butter_lowpass_sections, forward_backward


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize(("cutoff_hz", "rate_hz"), [(6.0, 100.0), (10.0, 250.0), (40.0, 100.0)])
def test_design_and_filter_equal_scipys(order, cutoff_hz, rate_hz):
    sections = butter_lowpass_sections(order, cutoff_hz, rate_hz)
    reference = signal.butter(order, cutoff_hz, fs=rate_hz, output="sos")
    _, ours = signal.sosfreqz(sections, 256, fs=rate_hz)
    _, theirs = signal.sosfreqz(reference, 256, fs=rate_hz)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-13)

    x = np.cumsum(np.random.default_rng(order).normal(size=(1200, 5)), axis=0)
    padlen = 3 * (2 * len(sections) + 1)
    expected = signal.sosfiltfilt(reference, x, axis=0, padlen=padlen)
    filtered = forward_backward(sections, x, padlen)
    np.testing.assert_allclose(filtered, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(forward_backward(sections, x[:, 2], padlen), filtered[:, 2])


@pytest.mark.parametrize("order", [1, 2, 4])
def test_gain_in_closed_form(order):
    """|H| = 1/sqrt(1 + (tan(pi f/rate)/tan(pi fc/rate))^(2N)) for the bilinear Butterworth."""
    rate, cutoff = 100.0, 6.0
    sections = butter_lowpass_sections(order, cutoff, rate)
    f = np.array([0.0, 2.0, 6.0, 15.0, 30.0])
    z = np.exp(2j * np.pi * f / rate)
    h = np.prod(
        [(s[0] + s[1] / z + s[2] / z**2) / (1 + s[4] / z + s[5] / z**2) for s in sections], axis=0
    )
    ratio = np.tan(np.pi * f / rate) / np.tan(np.pi * cutoff / rate)
    np.testing.assert_allclose(np.abs(h), 1 / np.sqrt(1 + ratio ** (2 * order)), atol=1e-13)


def test_a_constant_passes_unchanged():
    sections = butter_lowpass_sections(2, 6.0, 100.0)
    x = np.full((50, 3), 2.5)
    np.testing.assert_allclose(forward_backward(sections, x, 15), x, rtol=1e-14)
