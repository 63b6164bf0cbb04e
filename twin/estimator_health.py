"""The virtual sensor's health: its consistency monitor and the names it publishes.

The monitor watches the NIS ratio, the normalised innovation squared of an update divided by
its degrees of freedom. For a consistent filter its expectation is 1, whatever the number of
samples a cycle stacks, so the thresholds mean the same at every speed and cycle length. The
measurement noise is estimated from the part of each cycle's residual no state can explain
(``twin.estimator``), so a noisier sensor does not read as an inconsistency, while a model
that cannot follow the gearbox does. But an adapted noise can also swallow a model error: a
plant the model cannot follow shows up as a larger noise estimate, and the NIS ratio stays
near 1. ``ResidualWhiteness`` tells the two apart: a sensor's noise is white, what the model
misses is not (it follows the mesh and the shaft). Measured (3500 rpm, lag-1
autocorrelation of the residual, per channel): -0.03..-0.09 with the plant equal to the
model at 0.1 and 1.0 m/s^2 of noise; 0.31-0.37 with accelerometers 5 % hot (the noise
estimate rose 100-fold on the y channels while health read ``ok``), 0.77 with 20 um of mass
eccentricity.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


class Health(StrEnum):
    """Filter health; the values are the wire strings of ``Estimate.health``."""

    OK = "ok"
    DEGRADED = "degraded"
    """Innovations inconsistent with the filter's own uncertainty, updates rejected, or an
    estimated parameter far outside its prior."""
    RECOVERING = "recovering"
    """The covariance was re-inflated after a divergence, or the filter is still starting
    (its first ``startup_s`` after a reset, where the tempered updates leave the mean far
    behind the shrinking uncertainty: a K_b x1.25 plant read 5.9 +- 1.1 um against 17 at
    0.05 s), or the clearance and the parameters move further than their covariance allows
    (``SlowStateDrift``: still converging, at a sigma that understates how far off they
    are); the estimate is still published, with its uncertainty."""


class NisMonitor:
    """Windowed mean of the NIS ratio, never NaN: before any update it reports the last value
    it saw (0 at the start, meaning "no evidence yet")."""

    def __init__(self, window: int) -> None:
        self._values: deque[float] = deque(maxlen=window)
        self._sum = 0.0
        self.last = 0.0

    def add(self, ratio: float) -> None:
        """One update's NIS ratio (finite; the caller caps outliers)."""
        if len(self._values) == self._values.maxlen:
            self._sum -= self._values[0]
        self._values.append(ratio)
        self._sum += ratio
        self.last = ratio

    def clear(self) -> None:
        """Forget the window (after a re-inflation); ``mean`` keeps the last value."""
        self._values.clear()
        self._sum = 0.0

    @property
    def full(self) -> bool:
        return len(self._values) == self._values.maxlen

    def mean(self) -> float:
        if not self._values:
            return self.last
        return max(self._sum, 0.0) / len(self._values)


def white_noise_lag1(basis: np.ndarray, mask: np.ndarray, shape: tuple[int, int]
                     ) -> np.ndarray:
    """Per channel, the lag-1 autocorrelation that white noise shows once the span ``basis``
    (Q, orthonormal, at the ``mask`` of the raveled ``shape`` = (k, ch)) is taken out: with
    M = I - Q Q^T the residual's covariance, sum_t M[t, t-1] / sum_t M[t, t]. Taking r of
    the m values out makes white noise read negative: about -0.03 at 20 of 400 (3500 rpm,
    100 samples), -0.2 at 12 of 40 (a 10-sample cycle), where the check then read
    ``degraded`` on a filter tracking to 0.02 um."""
    k, ch = shape
    full = np.zeros((mask.size, basis.shape[1]))
    full[mask] = basis
    q = full.reshape(k, ch, -1)
    diag = mask.reshape(k, ch) - np.einsum("tcr,tcr->tc", q, q)
    off = -np.einsum("tcr,tcr->c", q[1:], q[:-1])
    den = diag.sum(axis=0)
    return off / np.where(den > 0.0, den, 1.0)


class ResidualWhiteness:
    """Lag-1 autocorrelation of each channel's residual outside the span (what no state
    explains), an exponential mean over about ``window`` updates; ``worst`` is the largest
    magnitude over the channels, 0 until a quarter window has come in (10 updates of 100
    samples already pin a lag-1 autocorrelation to about 0.03). Given the span's basis,
    what white noise would read (``white_noise_lag1``) is taken off each update's value."""

    def __init__(self, window: int, channels: int = 4) -> None:
        self.rate = 1.0 / window
        self.window = window
        self.value = np.zeros(channels)
        self.count = 0

    def add(self, e_perp: np.ndarray, mask: np.ndarray, shape: tuple[int, int],
            basis: np.ndarray | None = None) -> None:
        """One update's residual ``e_perp`` at the ``mask`` (raveled ``shape`` = (k, ch));
        ``basis``: the span it is outside of (None: no correction)."""
        full = np.zeros(mask.size)
        full[mask] = e_perp
        x = full.reshape(shape)
        den = np.sum(x * x, axis=0)
        r = np.sum(x[1:] * x[:-1], axis=0) / np.where(den > 0.0, den, 1.0)
        if basis is not None:
            r = r - white_noise_lag1(basis, mask, shape)
        self.count += 1
        w = max(self.rate, 1.0 / self.count)  # a plain mean until the window is full
        self.value += w * (r - self.value)

    def worst(self) -> float:
        return (float(np.max(np.abs(self.value))) if self.count >= max(1, self.window // 4)
                else 0.0)

    def clear(self) -> None:
        self.value[:] = 0.0
        self.count = 0


@dataclass
class FilterCounters:
    """What the filter did since the last reset (for status and benchmarks)."""

    updates: int = 0
    rejected_updates: int = 0
    dead_channel_samples: int = 0
    samples_used: int = 0
    recoveries: int = 0
    restarts: int = 0
    """Restarts from the prior after recoveries back to back (``restart_after_recoveries``)."""
    numerical_failures: int = 0
    contractions: int = 0
    """Predictions whose points' spread was bounded (``VirtualSensor._contract``)."""
    reference_skips: int = 0
    """Predictions without the reference's correction (its shift out of bounds)."""
    fine_step_cycles: int = 0
    """Predictions on the halved sigma-point step (``twin.step_control``)."""
    wide_point_cycles: int = 0
    """Settled predictions on ``EstimatorTuning.wide_sigma_points`` (a wide posterior)."""
    predict_wall_s: float = 0.0
    update_wall_s: float = 0.0


class RecoveryStreak:
    """Recoveries back to back: each within ``window`` updates of the one before."""

    def __init__(self, window: int) -> None:
        self.window, self.count, self._last = window, 0, None

    def add(self, update: int) -> None:
        back_to_back = self._last is not None and update - self._last <= self.window
        self.count = self.count + 1 if back_to_back else 1
        self._last = update


class ClearanceSettling:
    """After a start (:meth:`start`: a restart, or the end of a ``MismatchWindow`` hold),
    settling until ``settle_s`` of data has passed and the clearance has stopped moving: its
    value ``window`` estimates ago within 2 sigma of the newest (a NaN clearance: settled
    once the window is full). After the restart of
    ``EstimatorTuning.restart_after_recoveries``, 1 s alone left the clearance 1.2 um off at
    a 0.2 um sigma, still climbing; once settled, it stays so until the next start."""

    def __init__(self, settle_s: float, window: int) -> None:
        self.settle_s, self.active = settle_s, False
        self._c: deque[float] = deque(maxlen=window)

    def start(self) -> None:
        self.active = True
        self._c.clear()

    def add(self, clearance_m: float, clearance_std_m: float, data_s: float = 0.0) -> None:
        """The filter's newest clearance and its std, ``data_s`` of data after the start."""
        if not self.active:
            return
        self._c.append(clearance_m)
        moving = len(self._c) < self._c.maxlen or abs(
            self._c[-1] - self._c[0]) > 2.0 * clearance_std_m
        self.active = data_s < self.settle_s or moving


MISMATCH_WINDOW_S = 0.5
"""The bands of tooth rattle (``twin.estimator.RATTLE_HOLD_S``: the priors, and the points'
spread bound on the centre distance) while the filter's evidence has read not ``ok`` for half
of this window's cycles, until it reads so for at most a tenth (``MismatchWindow``): a model
that misses a force of the plant biases the clearance beyond any sigma it computes, and the
twin, which cannot tell by how much, publishes what it knows without the data. 3500 rpm,
truth 17 um, uncalibrated: accelerometers 5 % hot 46.2 +- 0.7 um, covered 32 %; one sample
late 7.8 +- 0.9 um, 0 %; gravity along +x 13.0 +- 0.3 um, 12 %; STE x1.25 20.8 +- 0.7 um,
8 %."""


class MismatchWindow:
    """Whether the filter's own evidence says, persistently, that its model misses the plant:
    of the last ``window`` cycles (start-ups not counted) at least ``enter_share`` read not
    ``ok``; once lost, until at most ``leave_share`` do. A model without a force the plant has
    (a mass eccentricity, a gravity in the wrong direction, a 5 % hot accelerometer, a sample
    of delay) biases the clearance by 4-30 um at a sigma of 0.2-0.9 um; health reads
    ``degraded`` or ``recovering`` 63-100 % of the time there, but no sigma the filter
    computes knows how far off its mean is.

    Once it leaves, ``settling`` until the clearance has stopped moving: its value a window
    ago within 2 sigma of the newest. The evidence reads ``ok`` again before the clearance
    has come back: measured on the load-step drive (3500 rpm, truth 17 um), the hold ended
    while the filter's clearance still relaxed from 18.7 to 17.4 um at a 0.15 um sigma, and
    health read ``ok`` 2.4 sigma off."""

    def __init__(self, window: int, enter_share: float = 0.5, leave_share: float = 0.1) -> None:
        self._flags: deque[bool] = deque(maxlen=max(1, window))
        self._enter = enter_share * self._flags.maxlen
        self._leave = leave_share * self._flags.maxlen
        self._bad = 0
        self.lost = False
        self._settle = ClearanceSettling(0.0, self._flags.maxlen)

    @property
    def settling(self) -> bool:
        return self._settle.active

    def add(self, mismatch: bool, clearance_m: float = math.nan,
            clearance_std_m: float = 0.0) -> None:
        """One cycle's verdict, with the filter's own clearance and its std then."""
        if len(self._flags) == self._flags.maxlen:
            self._bad -= self._flags[0]
        self._flags.append(bool(mismatch))
        self._bad += bool(mismatch)
        if self._bad >= self._enter:
            self.lost, self._settle.active = True, False
        elif self._bad <= self._leave and len(self._flags) == self._flags.maxlen and self.lost:
            self.lost = False
            self._settle.start()
        self._settle.add(clearance_m, clearance_std_m)


class SlowStateDrift:
    """Whether the slow states (ln c and the parameters in the state) move more than their
    covariance allows: a martingale test. In a consistent filter each update moves the mean
    by K y, whose covariance is what the update takes off P, so from update a to update k
    the mean moves by d with covariance V = sum (P_prior - P_post) over the updates between
    (a random walk adds to P_prior without moving the mean). ``ratio`` is d^T V^+ d per
    degree of freedom (V's rank): about 1 or below when consistent, growing with the window
    when a state drifts steadily toward a value its own sigma said it could not reach.

    Measured (1 s window, from the end of the start-up): 0.03-0.84 at most on plants equal
    to the model at 300 and 3500 rpm; 8.5 (median) to 33 at 300 rpm with K_b x1.2, where the
    start-up had left the STE amplitude 0.12 prior sigma off at a posterior sigma of 0.004,
    relaxing by about one of those per 0.1 s, and the centre distance 2 sigma off for
    seconds while every innovation test read ``ok``."""

    def __init__(self, window: int, min_updates: int, n: int) -> None:
        self.window, self.min_updates = max(int(window), 1), max(int(min_updates), 1)
        self._x = np.zeros((self.window + 1, n))
        self._removed = np.zeros((self.window + 1, n, n))
        self.count = 0

    def add(self, x: np.ndarray, removed: np.ndarray) -> None:
        """One update's posterior slow states ``x`` and what it took off their covariance."""
        i = self.count % (self.window + 1)
        self._x[i], self._removed[i] = x, removed
        self.count += 1

    def clear(self) -> None:
        self.count = 0

    def ratio(self) -> float:
        """d^T V^+ d / rank(V) over the window (0 until ``min_updates`` updates are in)."""
        k = min(self.count, self.window + 1)
        if k - 1 < self.min_updates:
            return 0.0
        newest = (self.count - 1) % (self.window + 1)
        oldest = (self.count - k) % (self.window + 1)
        d = self._x[newest] - self._x[oldest]
        # the ring fills from row 0, so its first k rows are the window's
        v = self._removed[:k].sum(axis=0) - self._removed[oldest]  # the oldest's step: not in d
        w, u = np.linalg.eigh(0.5 * (v + v.T))
        keep = w > 1e-6 * max(float(w[-1]), 0.0)
        if not keep.any():
            return 0.0
        y = u[:, keep].T @ d
        return float(np.sum(y * y / w[keep]) / keep.sum())
