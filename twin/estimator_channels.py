"""Accelerometer channels that have stopped measuring the gearbox, for the virtual sensor.

A sensor whose cable is pulled, whose amplifier has died or that has come off its mount still
sends samples: its own noise, not the vibration. ``usable_samples`` catches a channel stuck on
one value; this catches a live but deaf one. Left in, one such channel made the filter hold
the clearance's prior (health ``recovering``) although three channels still measured. A
channel is left out of the update while, cycle after cycle, its measured power (about its
mean) stays far below what the model predicts there, and it comes back once its power does.
Health reads ``degraded`` while a channel is out, and the change is logged.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)
from .signals import ACCEL_CHANNELS

log = logging.getLogger("twin.estimator")

DEAF_POWER_SHARE = 0.01
"""A channel measuring less than this share of the power the model predicts on it (a tenth of
its RMS) is deaf. Measured per cycle (3500 rpm, 2 s): a sensor 20 % weak reads 0.42-0.48 at
least, 0.94-0.99 in the median; K_b 40 % off 0.67-0.70 at least; in tooth rattle (6000 rpm at
8 and 17 um, 20 N m at 3500 rpm) single cycles read down to 0.002, never two in a row."""
MIN_PREDICTED_SNR = 10.0
"""Judged only where the predicted vibration's RMS is this many noise stds: at standstill, or
where the model predicts little, a quiet channel says nothing."""
DEAF_AFTER_CYCLES = 5
"""Cycles in a row deaf before the channel is left out (50-100 ms)."""
BACK_AFTER_CYCLES = 5
"""Cycles in a row measuring again before it is taken back."""
MIN_SAMPLES = 8
"""Usable samples a channel needs in a cycle to be judged."""


class ChannelWatch:
    """Which accelerometer channels are left out as deaf (``out``), from each cycle's samples
    and the points' predictions."""

    def __init__(self, n_channels: int, on_out: Callable[[], None] | None = None) -> None:
        """``on_out``: called when a channel is left out (the estimate it misled is not to
        be trusted: the virtual sensor re-inflates its covariance)."""
        self.on_out = on_out
        self.out = np.zeros(n_channels, dtype=bool)
        self._deaf = np.zeros(n_channels, dtype=np.int64)
        self._heard = np.zeros(n_channels, dtype=np.int64)

    def usable(self, block: np.ndarray, ok: np.ndarray, predicted: np.ndarray,
               wm: np.ndarray, noise_var: np.ndarray) -> np.ndarray:
        """``ok`` (k, channels) less the channels left out, after judging this cycle's
        ``block`` (k, channels, m/s^2) against the points' ``predicted`` samples (N, k,
        channels) averaged with the mean weights ``wm``."""
        measured_var, predicted_var, n_ok = channel_powers(block, ok, predicted, wm)
        judged = (n_ok >= MIN_SAMPLES) & (predicted_var > MIN_PREDICTED_SNR ** 2 * noise_var)
        deaf = judged & (measured_var < DEAF_POWER_SHARE * predicted_var)
        if not (deaf.any() or self.out.any()):  # the usual cycle: every channel hears
            self._deaf[:] = 0
            return ok
        # only when others hear: all deaf at once is the model missing the plant, not sensors
        if int(np.sum(judged & ~deaf)) >= 2:
            self._deaf = np.where(deaf, self._deaf + 1, 0)
        self._heard = np.where(judged & ~deaf, self._heard + 1, 0)
        for c in range(self.out.size):
            if not self.out[c] and self._deaf[c] >= DEAF_AFTER_CYCLES:
                self.out[c] = True
                log.warning("accelerometer %s measures a hundredth of the vibration the model "
                            "predicts there: left out of the update (sensor or cable?)",
                            ACCEL_CHANNELS[c])
                if self.on_out is not None:
                    self.on_out()
            elif self.out[c] and self._heard[c] >= BACK_AFTER_CYCLES:
                self.out[c] = False
                self._deaf[c] = 0
                log.warning("accelerometer %s measures again: taken back", ACCEL_CHANNELS[c])
        if not self.out.any():
            return ok
        kept = ok.copy()
        kept[:, self.out] = False
        return kept



@njit(cache=True, error_model="numpy")
def channel_powers(block: np.ndarray, ok: np.ndarray, predicted: np.ndarray, wm: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per channel, over its ``ok`` samples: the variance of ``block`` (k, c), that of the
    points' ``predicted`` samples (N, k, c) averaged with the weights ``wm``, and how many
    samples there were (variances 0 without any). One pass: it runs in every update."""
    k, n_ch = block.shape
    mean_pred = np.zeros((k, n_ch))
    for p in range(predicted.shape[0]):
        for i in range(k):
            for c in range(n_ch):
                mean_pred[i, c] += wm[p] * predicted[p, i, c]
    measured_var, predicted_var = np.zeros(n_ch), np.zeros(n_ch)
    n_ok = np.zeros(n_ch, dtype=np.int64)
    for c in range(n_ch):
        s_m = s_p = 0.0
        for i in range(k):
            if ok[i, c]:
                n_ok[c] += 1
                s_m += block[i, c]
                s_p += mean_pred[i, c]
        if n_ok[c] == 0:
            continue
        m_m, m_p = s_m / n_ok[c], s_p / n_ok[c]
        for i in range(k):
            if ok[i, c]:
                measured_var[c] += (block[i, c] - m_m) ** 2
                predicted_var[c] += (mean_pred[i, c] - m_p) ** 2
        measured_var[c] /= n_ok[c]
        predicted_var[c] /= n_ok[c]
    return measured_var, predicted_var, n_ok
