"""EMG envelopes, and how well they follow the simulated activations.

The envelope, as SENIAM and the ISEK standards for reporting EMG describe it
(Merletti 1999, J. Electromyogr. Kinesiol. 9:III–IV): a zero-lag band-pass of
20–450 Hz (4th order, capped at 90 % of the Nyquist frequency for slow analog
rates), full-wave rectification, and a zero-lag 6 Hz low-pass (4th order, as for
the markers), then normalisation to the envelope's peak over the trial (the
recordings carry no maximum voluntary contraction).

The comparison (`compare_to_activation`) resamples the envelope to the marker
frames and finds the lag, within ±200 ms, at which it best correlates with the
activation (EMG leads force by the electromechanical delay, 30–100 ms; Cavanagh &
Komi 1979, Eur. J. Appl. Physiol. 42:159–163). It reports the Pearson correlation
and the RMS difference at that lag, the correlation at zero lag beside it, and
whether the best lag is the search's limit (then the true best may lie beyond it,
and a lag that large is no electromechanical delay: the shapes differ).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exosim.errors import TrialError
from exosim.mocap.markers import lowpass

__all__ = ["EmgComparison", "compare_to_activation", "emg_envelope"]

BAND_HZ = (20.0, 450.0)
ENVELOPE_HZ = 6.0
MAX_LAG_S = 0.2


@dataclass(frozen=True)
class EmgComparison:
    """An EMG channel against a simulated activation.

    Attributes:
        correlation: Pearson's r at the best lag.
        lag_s: how far the envelope leads the activation [s].
        rms_difference: RMS of (activation − normalised envelope) at that lag.
        zero_lag_correlation: Pearson's r at zero lag (NaN where undefined).
        lag_at_search_edge: the best lag is ±`MAX_LAG_S`, the search's limit.
    """

    correlation: float
    lag_s: float
    rms_difference: float
    zero_lag_correlation: float
    lag_at_search_edge: bool


def emg_envelope(signal: np.ndarray, rate_hz: float) -> np.ndarray:
    """(n,) envelope of a raw EMG signal (n,) sampled at `rate_hz`, peak-normalised.

    Raises:
        TrialError: the rate is too low for the band, or the signal is flat.
    """
    from scipy.signal import butter, sosfiltfilt  # see `exosim.mocap.markers`

    signal = np.asarray(signal, dtype=float)
    high = min(BAND_HZ[1], 0.45 * rate_hz)
    if high <= BAND_HZ[0] or not np.all(np.isfinite(signal)):
        raise TrialError(
            f"EMG at {rate_hz:g} Hz cannot be band-passed over {BAND_HZ[0]:g}–{BAND_HZ[1]:g} Hz "
            "(or has gaps); EMG needs an analog rate of at least 100 Hz and no gaps."
        )
    sos = butter(2, (BAND_HZ[0], high), btype="bandpass", fs=rate_hz, output="sos")
    rectified = np.abs(sosfiltfilt(sos, signal - signal.mean()))
    envelope = lowpass(rectified, rate_hz=rate_hz, cutoff_hz=ENVELOPE_HZ)
    peak = envelope.max()
    if not peak > 0:
        raise TrialError("The EMG channel is flat; check that it is connected and mapped.")
    return np.clip(envelope / peak, 0.0, None)


def compare_to_activation(
    envelope: np.ndarray,
    envelope_rate_hz: float,
    activation: np.ndarray,
    frame_times_s: np.ndarray,
) -> EmgComparison:
    """Correlation and RMS difference of an envelope and an activation, lag corrected.

    Args:
        envelope: (n_samples,) normalised envelope, starting at time 0.
        envelope_rate_hz: its rate [Hz].
        activation: (n_frames,) simulated activation.
        frame_times_s: (n_frames,) the frames' times [s], evenly spaced.
    """
    envelope_times = np.arange(envelope.size) / envelope_rate_hz
    step = frame_times_s[1] - frame_times_s[0]
    limit = int(round(MAX_LAG_S / step, 9))
    best, zero_lag = None, float("nan")
    for shift in range(-limit, limit + 1):
        lag = shift * step
        sampled = np.interp(
            frame_times_s - lag, envelope_times, envelope, left=np.nan, right=np.nan
        )
        valid = np.isfinite(sampled) & np.isfinite(activation)  # FAILED frames are NaN
        if valid.sum() < 10 or np.ptp(activation[valid]) == 0 or np.ptp(sampled[valid]) == 0:
            continue
        r = float(np.corrcoef(sampled[valid], activation[valid])[0, 1])
        if shift == 0:
            zero_lag = r
        if best is None or r > best[0]:
            rms = float(np.sqrt(np.mean((activation[valid] - sampled[valid]) ** 2)))
            best = (r, lag, rms, abs(shift) == limit)
    if best is None:
        raise TrialError("The EMG and the activation do not overlap in time; check the trial.")
    return EmgComparison(
        correlation=best[0],
        lag_s=best[1],
        rms_difference=best[2],
        zero_lag_correlation=zero_lag,
        lag_at_search_edge=best[3],
    )
