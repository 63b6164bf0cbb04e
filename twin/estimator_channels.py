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
        mean = np.tensordot(wm, predicted, axes=1)
        deaf = np.zeros(self.out.size, dtype=bool)
        judged = np.zeros(self.out.size, dtype=bool)
        for c in range(self.out.size):
            use = ok[:, c]
            if int(use.sum()) < MIN_SAMPLES:
                continue
            predicted_var = float(np.var(mean[use, c]))
            if predicted_var <= MIN_PREDICTED_SNR ** 2 * float(noise_var[c]):
                continue
            judged[c] = True
            deaf[c] = float(np.var(block[use, c])) < DEAF_POWER_SHARE * predicted_var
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
