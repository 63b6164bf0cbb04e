"""The accelerometers' anti-alias low-pass in the twin's measurement model.

Every data acquisition filters its sensors before it samples them, typically with a
Butterworth near 0.4 times the sample rate. The model's gear-centre accelerations are
broadband (the mesh stiffness switching and the balls' Hertz contacts put 37 % of the sampled
power above 2.5 kHz at 3500 rpm, 87 % at 1000 rpm), so what such a filter leaves is not what
the model's samples show: what lies above Nyquist has aliased into them. A filter on the
predicted samples alone (a 32-tap FIR fitted to the Butterworth) was still 20 % off the
low-passed plant.

The states at the sample instants give more than the samples: two moments of the
acceleration over each sample interval, exactly, m0 = v(t_k) - v(t_k-1) and
m1 = T v(t_k) - (x(t_k) - x(t_k-1)) (``estimator_kernels.across_segments`` with 12 output
columns). Both are linear functionals of the continuous acceleration, so a filter over them
and the samples can be fitted to the Butterworth's response on the continuous band, above
Nyquist too (:func:`moment_filter_taps`, least squares up to ``FIT_MAX_HZ``): on the
simulated plant it reproduces the low-passed samples from the plant's own states to 1.2 %
RMS (a 4 kHz Butterworth of order 4 at 10 kHz). :class:`AntiAliasFilter` applies it to every
sigma point's features of a cycle, each point preceded by the same history, the mean's
features of the cycles before (the filter's memory, about 1 ms, reaches a few samples into a
cycle, where the points' own pasts differ from it by their spread only).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)

TAPS = 16
"""Past sample intervals the filter reads, per feature (1.6 ms at 10 kHz)."""
FIT_MAX_HZ = 20_000.0
"""Highest frequency of the fit (the response is matched from 1 Hz to here)."""
ABOVE_NYQUIST_WEIGHT = 0.3
"""Weight of the fit above Nyquist, where the model's content is smaller."""
N_FEATURES = 12
"""Columns of the kernel's output with the moments: 4 accelerations, 4 m0, 4 m1."""


def moment_filter_taps(cutoff_hz: float, order: int, sample_rate_hz: float,
                       taps: int = TAPS) -> np.ndarray:
    """(taps, 3) weights of y[k] = sum_j w[j, 0] m0[k-j] + w[j, 1] m1[k-j] + w[j, 2] a[k-j]
    fitted to the analog Butterworth of ``order`` at ``cutoff_hz`` (see the module)."""
    from scipy import signal

    nyquist = 0.5 * sample_rate_hz
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f"accel low-pass {cutoff_hz:g} Hz is not within (0, {nyquist:g}) Hz")
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 12:
        raise ValueError(f"accel low-pass order must be an integer in [1, 12], got {order!r}")
    b, a = signal.butter(order, 2.0 * np.pi * cutoff_hz, analog=True)
    f = np.linspace(1.0, max(FIT_MAX_HZ, 2.0 * sample_rate_hz), 4000)
    w = 2.0 * np.pi * f
    _, h = signal.freqs(b, a, worN=w)
    t = 1.0 / sample_rate_hz
    lag = np.exp(-1j * w * t)
    m0 = (1.0 - lag) / (1j * w)  # of a(t) = exp(i w t), over (t_k - T, t_k], per exp(i w t_k)
    m1 = t / (1j * w) - (1.0 - lag) / (1j * w) ** 2
    cols = []
    for j in range(taps):
        d = lag ** j
        cols += [d * m0, d * m1, d]
    e = np.array(cols).T
    weight = np.where(f <= nyquist, 1.0, ABOVE_NYQUIST_WEIGHT)[:, None]
    sol, *_ = np.linalg.lstsq(np.vstack([(weight * e).real, (weight * e).imag]),
                              np.concatenate([(weight[:, 0] * h).real,
                                              (weight[:, 0] * h).imag]), rcond=None)
    return np.ascontiguousarray(sol.reshape(taps, 3))


@njit(cache=True, error_model="numpy")
def _filtered(features: np.ndarray, history: np.ndarray, w: np.ndarray,
              out: np.ndarray) -> None:
    """``out`` (N, k, 4) from ``features`` (N, k, 12), each point preceded by ``history``
    (len(w) - 1, 12), the oldest first."""
    n_pts, k, _ = features.shape
    h = history.shape[0]
    for n in range(n_pts):
        for i in range(k):
            for c in range(4):
                s = 0.0
                for j in range(w.shape[0]):
                    r = i - j
                    row = features[n, r] if r >= 0 else history[h + r]
                    s += w[j, 0] * row[4 + c] + w[j, 1] * row[8 + c] + w[j, 2] * row[c]
                out[n, i, c] = s


class AntiAliasFilter:
    """The acquisition's known anti-alias Butterworth on the predicted samples."""

    def __init__(self, cutoff_hz: float, order: int, sample_rate_hz: float) -> None:
        self.cutoff_hz, self.order = float(cutoff_hz), int(order)
        self.weights = moment_filter_taps(self.cutoff_hz, self.order, sample_rate_hz)
        self.history: np.ndarray | None = None

    def reset(self) -> None:
        self.history = None

    def apply(self, features: np.ndarray, mean_weights: np.ndarray) -> np.ndarray:
        """The points' filtered samples (N, k, 4) from their features (N, k, 12); the
        features' weighted mean (``mean_weights``: the points' mean weights) becomes the
        history of the next cycle. Before any, the first mean sample at rest stands for the
        past (zero moments), as the plant's filter starts."""
        mean = np.tensordot(mean_weights, features, axes=1)  # (k, 12)
        h = self.weights.shape[0] - 1
        if self.history is None:
            self.history = np.zeros((h, N_FEATURES))
            self.history[:, :4] = mean[0, :4]
        out = np.empty(features.shape[:2] + (4,))
        _filtered(features, self.history, self.weights, out)
        self.history = np.concatenate([self.history, mean])[-h:]
        return out
