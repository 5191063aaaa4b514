"""Digital Butterworth low-pass filters and their zero-lag (forward-backward) application.

The design is the bilinear transform of the analogue Butterworth prototype with the
cut-off pre-warped (Oppenheim & Schafer, Discrete-Time Signal Processing, 3rd ed.,
7.1.2): N poles on the unit circle's left half, −exp(iπ(2k − N + 1)/(2N)), scaled by
2·rate·tan(π·cutoff/rate), mapped z = (2·rate + s)/(2·rate − s), N zeros at z = −1,
unit gain at 0 Hz; second-order sections pair conjugate poles (a first-order section
for odd N). The zero-lag application is Gustafsson's forward-backward scheme as it is
usually done: the signal extended at both ends by its odd reflection, each pass
started from the steady state of a constant input equal to its first sample.

Each section's recursion y[n] + a1·y[n−1] + a2·y[n−2] = b0·x[n] + b1·x[n−1] + b2·x[n−2]
is run a block of `BLOCK` samples at a time, for every signal at once: within a block
the outputs are the inputs through the section's impulse response (a lower-triangular
Toeplitz matrix) plus the response to the two outputs before the block, two matrix
products; the recursion carries only from block to block. So no Python loop runs over
samples, and neither `scipy.signal` (1.3 s to import, with the `scipy.stats` it
imports) nor SciPy at all (0.2–0.3 s) is imported for it.
"""

from __future__ import annotations

import numpy as np

BLOCK = 48  # samples per block (chosen: the products' work grows with it, the calls' fall)

__all__ = ["butter_lowpass_sections", "forward_backward"]


def butter_lowpass_sections(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """(sections, 6) rows b0, b1, b2, 1, a1, a2 of an `order`-pole Butterworth low-pass
    with its −3 dB point at `cutoff_hz` [Hz], sampled at `rate_hz` [Hz]."""
    k = np.arange(-order + 1, order, 2)
    analogue = (
        -np.exp(1j * np.pi * k / (2 * order)) * 2 * rate_hz * np.tan(np.pi * cutoff_hz / rate_hz)
    )
    poles = (2 * rate_hz + analogue) / (2 * rate_hz - analogue)
    upper = sorted(poles[poles.imag > 1e-12], key=lambda p: -abs(p))
    sections = []
    for p in upper:  # conjugate pairs
        a = np.array([1.0, -2.0 * p.real, abs(p) ** 2])
        sections.append(np.concatenate([np.array([1.0, 2.0, 1.0]) * a.sum() / 4.0, a]))
    if order % 2:
        p = float(poles[np.argmin(np.abs(poles.imag))].real)
        sections.append(np.array([(1 - p) / 2, (1 - p) / 2, 0.0, 1.0, -p, 0.0]))
    return np.array(sections)


def forward_backward(sections: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """`x` (n, m) filtered forward, then backward, along its first axis.

    Requires n > padlen. A 1-D `x` is one column.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        return forward_backward(sections, x[:, None], padlen)[:, 0]
    n = x.shape[0]
    signals = np.empty((x.shape[1], n + 2 * padlen))  # (m, time): each signal contiguous
    signals[:, padlen : padlen + n] = x.T
    signals[:, :padlen] = 2 * x[0][:, None] - x[padlen:0:-1].T
    signals[:, padlen + n :] = 2 * x[-1][:, None] - x[-2 : -padlen - 2 : -1].T
    forward = _cascade(sections, signals)
    backward = _cascade(sections, forward[:, ::-1])[:, ::-1]
    return backward[:, padlen : padlen + n].T.copy()


def _cascade(sections: np.ndarray, signals: np.ndarray) -> np.ndarray:
    """The sections applied in turn along axis 1, each from the steady state of its
    first input."""
    for b0, b1, b2, _, a1, a2 in sections:
        signals = _section(b0, b1, b2, a1, a2, signals)
    return signals


def _section(b0, b1, b2, a1, a2, x: np.ndarray) -> np.ndarray:
    """One second-order section on (m, n) signals, its past inputs and outputs those of
    x[:, 0]'s steady state (the output g·x[:, 0], g = (b0 + b1 + b2)/(1 + a1 + a2))."""
    first = x[:, 0]
    rhs = b0 * x
    rhs[:, 1:] += b1 * x[:, :-1]
    rhs[:, 2:] += b2 * x[:, :-2]
    gain = (b0 + b1 + b2) / (1 + a1 + a2)
    rhs[:, 0] += (b1 + b2 - (a1 + a2) * gain) * first
    rhs[:, 1] += (b2 - a2 * gain) * first
    return _recursion(a1, a2, rhs)


def _recursion(a1: float, a2: float, rhs: np.ndarray) -> np.ndarray:
    """y (m, n) with y[:, i] + a1·y[:, i−1] + a2·y[:, i−2] = rhs[:, i], zero before 0."""
    response = np.zeros(BLOCK + 2)  # the impulse response, after two zeros
    response[2] = 1.0
    for k in range(3, BLOCK + 2):
        response[k] = -a1 * response[k - 1] - a2 * response[k - 2]
    lags = np.arange(BLOCK)[:, None] - np.arange(BLOCK)[None, :]
    impulse = np.where(lags >= 0, response[np.clip(lags, 0, None) + 2], 0.0)  # (out, in)
    # the outputs from y[−1] = 1 and from y[−2] = 1, with no input
    from_last = -a1 * response[2 : BLOCK + 2] - a2 * response[1 : BLOCK + 1]
    from_before = -a2 * response[2 : BLOCK + 2]
    start = np.column_stack([from_last, from_before])  # (BLOCK, 2)
    m, n = rhs.shape
    y = np.empty((m, n))
    previous = np.zeros((m, 2))  # y[:, first − 1], y[:, first − 2]
    for first in range(0, n, BLOCK):
        size = min(BLOCK, n - first)
        block = rhs[:, first : first + size] @ impulse[:size, :size].T
        block += previous @ start[:size].T
        y[:, first : first + size] = block
        before_last = block[:, -2] if size > 1 else previous[:, 0]
        previous = np.column_stack([block[:, -1], before_last])
    return y
