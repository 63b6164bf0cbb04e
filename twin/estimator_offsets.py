"""The accelerometers' offsets as the UKF learns them: one constant per channel, slowly drifting.

A real accelerometer reads z = a + b + noise with an offset b per channel: a bias, its thermal
drift over weeks, or gravity on a DC-coupled (MEMS) sensor. b does not act on the dynamics,
and it enters the measurement linearly, only through each channel's mean over a cycle. So it
is kept out of the sigma points: a Gaussian per channel (mean, variance), independent of the
state, with a random walk, and the update treats it exactly for that linear part
(``twin.estimator_update.split_channel_offsets``):

- each channel's samples split into their mean over the cycle (its "DC" row, the projection on
  that channel's unit constant vector) and the rest;
- the DC row enters the update with the offset's mean taken off and its variance added to the
  row's noise: while b is unknown (the prior, 10 m/s^2) the row says nothing and the rest of
  the samples carry the update, once it is learnt the row counts as any other;
- after the update the offset gets its own posterior from the same innovations (the joint
  Gaussian update of state and offset, the cross-covariance after it neglected).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .estimator_update import split_channel_offsets

__all__ = ["ChannelOffsets", "OffsetRows"]


@dataclass(frozen=True)
class OffsetRows:
    """One cycle's channel means as the update takes them (``ChannelOffsets.split``)."""

    basis: np.ndarray
    """D (m, c): the used channels' unit constant vectors."""
    used: np.ndarray
    counts: np.ndarray
    z: np.ndarray
    """The measured DC rows less the offsets' means (c,)."""
    h: np.ndarray
    """Every point's predicted DC rows (N, c)."""
    var: np.ndarray
    """The offsets' variances in the rows' units (c,), 0 where taken as known."""


class ChannelOffsets:
    """Mean and variance of each channel's offset b (m/s^2); see the module."""

    def __init__(self, channels: int, prior_std_m_per_s2: float,
                 walk_m_per_s2_per_sqrt_s: float) -> None:
        self.mean = np.zeros(channels)
        self.var = np.full(channels, float(prior_std_m_per_s2) ** 2)
        self.walk_var_per_s = float(walk_m_per_s2_per_sqrt_s) ** 2

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var)

    def predict(self, dt_s: float) -> None:
        """The random walk over ``dt_s``."""
        self.var += self.walk_var_per_s * max(dt_s, 0.0)

    @staticmethod
    def _scale(counts: np.ndarray, noise_std: np.ndarray) -> np.ndarray:
        # a channel's DC row is sum(z_t / sigma) / sqrt(n): b enters it times sqrt(n) / sigma
        return np.sqrt(counts) / noise_std

    def whitened(self, used: np.ndarray, counts: np.ndarray, noise_std: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(mean, variance) of the ``used`` channels' offsets in their DC rows' units, with
        ``counts`` samples of noise std ``noise_std`` each this cycle."""
        s = self._scale(counts, noise_std)
        return self.mean[used] * s, self.var[used] * s * s

    def split(self, hw: np.ndarray, zw: np.ndarray, ok: np.ndarray, mask: np.ndarray,
              noise_std: np.ndarray, known: bool = False
              ) -> tuple[np.ndarray, np.ndarray, OffsetRows]:
        """The whitened measurement ``zw`` and predictions ``hw`` of the ``mask`` of the
        cycle's samples ``ok`` (k, channels) without their channel means, and those means as
        rows (``known``: the offsets taken as their means, no variance)."""
        n_ch = self.mean.size
        channel = np.broadcast_to(np.arange(n_ch), ok.shape).ravel()[mask]
        hw, zw, d, z_dc, h_dc, used, counts = split_channel_offsets(hw, zw, channel, n_ch)
        b_w, pb_w = self.whitened(used, counts, noise_std[used])
        return hw, zw, OffsetRows(d, used, counts, z_dc - b_w, h_dc,
                                  np.zeros_like(pb_w) if known else pb_w)

    def learn(self, rows: OffsetRows, noise_std: np.ndarray, gain_times_innovation: np.ndarray,
              si_diagonal: np.ndarray) -> None:
        """The joint update's posterior of the offsets of ``rows``: with P_b their whitened
        variance, S^-1 the innovations' inverse covariance and y the innovations at the DC
        rows, b += P_b (S^-1 y), P_b -= P_b^2 diag(S^-1)."""
        used, counts = rows.used, rows.counts
        noise_std = noise_std[used]
        s = self._scale(counts, noise_std)
        pb = self.var[used] * s * s
        self.mean[used] += pb * gain_times_innovation / s
        self.var[used] = np.maximum(pb - pb * pb * si_diagonal, 0.0) / (s * s)
