"""EMG envelopes and their comparison with activations, on signals of known shape."""

import numpy as np
import pytest

from exosim.errors import TrialError
from exosim.mocap.emg import MAX_LAG_S, compare_to_activation, emg_envelope


def synthetic_emg(activation_of_t, *, rate_hz=1000.0, duration_s=6.0, delay_s=0.08, seed=3):
    """Gaussian noise (the interference pattern) whose amplitude follows an activation
    `delay_s` later: EMG leads the activation, as the electromechanical delay makes it."""
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    rng = np.random.default_rng(seed)
    return t, rng.standard_normal(t.size) * activation_of_t(t + delay_s)


def activation_of_t(t):
    return 0.2 + 0.5 * (0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t))


def test_envelope_follows_the_amplitude():
    t, emg = synthetic_emg(activation_of_t, delay_s=0.0)
    envelope = emg_envelope(emg, 1000.0)
    inner = slice(500, -500)
    amplitude = activation_of_t(t) / activation_of_t(t).max()
    assert envelope.max() == pytest.approx(1.0)
    assert np.corrcoef(envelope[inner], amplitude[inner])[0, 1] > 0.97


def test_comparison_recovers_the_delay_and_a_high_correlation():
    _, emg = synthetic_emg(activation_of_t, delay_s=0.08)
    envelope = emg_envelope(emg, 1000.0)
    frames = np.arange(100, 500) / 100.0  # 1–5 s at 100 Hz
    result = compare_to_activation(envelope, 1000.0, activation_of_t(frames), frames)
    assert result.lag_s == pytest.approx(0.08, abs=0.02)
    assert result.correlation > 0.95


def test_unrelated_emg_correlates_poorly():
    _, emg = synthetic_emg(lambda x: 0.5 + 0.4 * np.sin(2 * np.pi * 1.7 * x + 1.0))
    envelope = emg_envelope(emg, 1000.0)
    frames = np.arange(100, 500) / 100.0
    result = compare_to_activation(envelope, 1000.0, activation_of_t(frames), frames)
    assert abs(result.correlation) < 0.5


def test_emg_too_slow_or_flat_is_refused():
    with pytest.raises(TrialError, match="cannot be band-passed"):
        emg_envelope(np.ones(100), 40.0)
    with pytest.raises(TrialError, match="flat"):
        emg_envelope(np.zeros(2000), 1000.0)


def test_a_lag_beyond_the_search_is_reported_at_its_edge():
    _, emg = synthetic_emg(activation_of_t, delay_s=0.35)
    envelope = emg_envelope(emg, 1000.0)
    frames = np.arange(100, 500) / 100.0
    result = compare_to_activation(envelope, 1000.0, activation_of_t(frames), frames)
    assert result.lag_s == pytest.approx(MAX_LAG_S)
    assert result.lag_at_search_edge


def test_the_zero_lag_correlation_is_given_beside_the_best_one():
    _, emg = synthetic_emg(activation_of_t, delay_s=0.08)
    envelope = emg_envelope(emg, 1000.0)
    frames = np.arange(100, 500) / 100.0
    activation = activation_of_t(frames)
    result = compare_to_activation(envelope, 1000.0, activation, frames)
    assert not result.lag_at_search_edge
    at_zero = np.interp(frames, np.arange(envelope.size) / 1000.0, envelope)
    assert result.zero_lag_correlation == pytest.approx(np.corrcoef(at_zero, activation)[0, 1])
    assert result.zero_lag_correlation < result.correlation
