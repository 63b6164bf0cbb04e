"""The loop's drive inputs: speed and torque samples buffered, interpolated, made into segments.

Speed and torque arrive as samples at their own rates (about 1 kHz); the model takes one
segment per accelerometer sample period (``twin/model.py``, the ``SEG_*`` layout), with the
speed and torques at both ends and the shaft angle at the start. :class:`DriveInputs` builds
those segments:

- speed: linear between samples (the model interpolates linearly inside a segment too), held
  before the first and beyond the last sample;
- torques: the Lagrange polynomial through the ``TORQUE_POINTS`` samples around each interval
  (they fluctuate with the rotation, Eq. 31-32), held outside, restricted to samples up to the
  one covering the block so that a block sees the same inputs live and in a replay;
- angle: the trapezoid of the linear speed, anchored at the shaft angles the speed stream
  carries (``SpeedSample.angle_rad``), else integrated from data time 0.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numba import njit

from .drives import RPM_TO_RAD_S
from .layout import make_segments
from .signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TorqueSample

TORQUE_POINTS = 6
"""Samples in the torques' interpolating polynomial. At 3500 rpm (a 100 N m fluctuation at the
shaft's 58 Hz, sampled at 1 kHz) the cubic was 0.021 N m RMS off between samples, and that
alone doubled the filter's NIS ratio (0.6 -> 1.2 with the exact torques against the cubic's,
the same plant and samples): with STE x1.25 it read 2.2, ``degraded`` on a right estimate.
The error falls as (omega h)^points: six points are about 0.001 N m off."""


@njit(cache=True)
def _lagrange(ts: np.ndarray, vs: np.ndarray, x: np.ndarray, points: int) -> np.ndarray:
    """At each x, the Lagrange polynomial through the ``points`` samples around its interval
    (shifted to one side near the ends), held outside [ts[0], ts[-1]]; vs is (n, width)."""
    n, width = vs.shape
    out = np.empty((x.size, width))
    k = 0
    for m in range(x.size):
        xc = min(max(x[m], ts[0]), ts[n - 1])
        while k < n - 2 and ts[k + 1] <= xc:
            k += 1
        while k > 0 and ts[k] > xc:
            k -= 1
        s = min(max(k - (points // 2 - 1), 0), n - points)
        for w in range(width):
            out[m, w] = 0.0
        for i in range(points):
            b = 1.0
            for j in range(points):
                if i != j:
                    b *= (xc - ts[s + j]) / (ts[s + i] - ts[s + j])
            for w in range(width):
                out[m, w] += b * vs[s + i, w]
    return out


class Stream:
    """Accepted samples of one scalar input (speed or torques), in time order.

    Kept in numpy buffers that grow by doubling, and interpolated over the few samples around
    the times asked for: a block's cost does not grow with how far ahead the input has
    arrived (a replay feeds whole seconds at once; converting every held sample each block
    was 14 % of the loop at 3500 rpm).
    """

    WINDOW_MARGIN = 4
    """Samples kept on each side of the requested span: a six-point stencil reaches three."""

    def __init__(self, width: int) -> None:
        self.width = width
        self._t = np.empty(64, dtype=np.int64)
        self._v = np.empty((64, width))
        self._lo = self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def t(self) -> np.ndarray:
        """The sample times held (ns), a view."""
        return self._t[self._lo:self._hi]

    def add(self, t_ns: int, values: tuple[float, ...]) -> None:
        if self._hi == self._t.size:
            self._make_room()
        self._t[self._hi] = t_ns
        self._v[self._hi] = values
        self._hi += 1

    def _make_room(self) -> None:
        n = len(self)
        cap = max(64, 2 * n) if n > self._t.size // 2 else self._t.size
        t, v = np.empty(cap, dtype=np.int64), np.empty((cap, self.width))
        t[:n], v[:n] = self._t[self._lo:self._hi], self._v[self._lo:self._hi]
        self._t, self._v, self._lo, self._hi = t, v, 0, n

    @property
    def last_t(self) -> int | None:
        return int(self._t[self._hi - 1]) if self._hi > self._lo else None

    def at(self, t_ns: np.ndarray, base_ns: int, *, points: int = 2,
           upto_ns: int | None = None) -> np.ndarray:
        """Values at ``t_ns``, held outside the samples: shape (len(t_ns), width).

        Linear in between (``points`` 2), or the Lagrange polynomial through the ``points``
        (even) samples around each interval (one-sided at the ends). ``upto_ns`` restricts
        the interpolant to samples at or before it, so that what a block sees does not depend
        on how far ahead the input happens to have arrived (live and replay agree).
        """
        if points < 2 or points % 2 or points > 2 * self.WINDOW_MARGIN:
            raise ValueError(f"points must be even, 2-{2 * self.WINDOW_MARGIN}, not {points}")
        t_all = self.t
        if t_all.size == 0:
            raise RuntimeError("no samples")
        n = t_all.size
        if upto_ns is not None:
            n = max(1, int(np.searchsorted(t_all, upto_ns, side="right")))
        t_req = np.asarray(t_ns, dtype=np.int64)
        # the samples around the span asked for give the same numbers as all of them: the
        # same bracketing pair (linear) or stencil at every time
        lo = max(0, int(np.searchsorted(t_all[:n], t_req.min(), side="right"))
                 - self.WINDOW_MARGIN)
        hi = min(n, int(np.searchsorted(t_all[:n], t_req.max(), side="left"))
                 + self.WINDOW_MARGIN)
        hi = max(hi, min(n, points))  # the stencil needs that many
        lo = min(lo, max(0, hi - points))
        ts = (t_all[lo:hi] - base_ns).astype(np.float64)
        x = (t_req - base_ns).astype(np.float64)
        vs = self._v[self._lo + lo:self._lo + hi]
        points = min(points, (hi - lo) // 2 * 2)  # fewer while the stream is young
        if points < 4:
            return np.stack([np.interp(x, ts, vs[:, k]) for k in range(self.width)], axis=1)
        return _lagrange(ts, np.ascontiguousarray(vs), x, points)

    def cover(self, t_ns: int) -> int | None:
        """The first sample time at or after ``t_ns`` (None if none has come yet)."""
        t_all = self.t
        k = int(np.searchsorted(t_all, t_ns, side="left"))
        return int(t_all[k]) if k < t_all.size else None

    def prune(self, t_ns: int, keep: int = 1) -> None:
        """Forget samples before the last ``keep`` at or before ``t_ns`` (still needed: the
        last for the bracket, the ones before it for a stencil)."""
        k = int(np.searchsorted(self.t, t_ns, side="right")) - keep
        if k > 0:
            self._lo += k

    def clear(self) -> None:
        self._lo = self._hi = 0


class DriveInputs:
    """The speed and torque streams of one epoch, and the shaft angle carried across blocks."""

    def __init__(self) -> None:
        self.speed = Stream(1)
        self.torque = Stream(2)
        self.phi = 0.0
        self._angles: deque[tuple[int, float]] = deque()  # (t_ns, shaft angle) anchors

    def add(self, item: SpeedSample | TorqueSample) -> None:
        if isinstance(item, SpeedSample):
            self.speed.add(item.t_ns, (item.speed_rpm * RPM_TO_RAD_S,))
            if item.angle_rad is not None:
                self._angles.append((item.t_ns, item.angle_rad))
        else:
            self.torque.add(item.t_ns, (item.input_torque_Nm, item.load_torque_Nm))

    @property
    def ready(self) -> bool:
        """At least one speed and one torque sample (the least a segment needs)."""
        return len(self.speed) > 0 and len(self.torque) > 0

    def covered(self, t_ns: int) -> bool:
        """Speed and torque samples at or after ``t_ns`` have arrived."""
        s, q = self.speed.last_t, self.torque.last_t
        return s is not None and q is not None and s >= t_ns and q >= t_ns

    def _anchor_angle(self, t_ns: int, w_at_t: float, base: int) -> None:
        """Set the nominal angle at ``t_ns`` from the latest shaft angle at or before it (or,
        before the first, from the first).

        The speed is linear between speed samples, so the angle follows exactly from the
        anchor's angle and the trapezoid of the speeds at the anchor and at ``t_ns``. Without
        angles in the speed stream, the integral of the speed from data time 0 stands.
        """
        while len(self._angles) > 1 and self._angles[1][0] <= t_ns:
            self._angles.popleft()
        if not self._angles:
            return
        # an anchor after t_ns (a first block that starts before the first speed sample, as
        # one re-stamped for a sensor delay does) holds back along the same trapezoid
        t_k, angle_k = self._angles[0]
        w_k = float(self.speed.at(np.array([t_k], dtype=np.int64), base)[0, 0])
        self.phi = angle_k + 0.5 * (w_k + w_at_t) * (t_ns - t_k) * 1e-9

    def segments(self, t_start_ns: int, times: np.ndarray) -> np.ndarray:
        """The segment table (n, NSEG) from ``t_start_ns`` through the sample times ``times``
        (segment i ends at ``times[i]``); advances the shaft angle to ``times[-1]``."""
        starts = np.concatenate([[t_start_ns], times[:-1]])
        ends = np.concatenate([[t_start_ns], times])
        base = t_start_ns
        w = self.speed.at(ends, base)[:, 0]
        # The torques fluctuate with the rotation (Eq. 31-32): at 3500 rpm a straight line
        # between 1 kHz samples misses them by up to 1.7 N m, which moves the pinion by
        # about a micrometre (see TORQUE_POINTS)
        tq = self.torque.at(ends, base, points=TORQUE_POINTS,
                            upto_ns=self.torque.cover(int(times[-1])))
        h = (times - starts) * 1e-9
        cum = np.cumsum(0.5 * (w[:-1] + w[1:]) * h)
        self._anchor_angle(t_start_ns, float(w[0]), base)
        phi0 = self.phi + np.concatenate([[0.0], cum[:-1]])
        self.phi += float(cum[-1])
        return make_segments(h, phi0, w[:-1], w[1:], tq[:-1, 0], tq[1:, 0], tq[:-1, 1],
                             tq[1:, 1])

    def prune(self, t_ns: int) -> None:
        """Forget what no block at or after ``t_ns`` needs."""
        self.speed.prune(t_ns)
        self.torque.prune(t_ns, keep=TORQUE_POINTS // 2)


MAX_GAP_ROWS = 10_000
"""Most predicted rows across one gap between blocks."""


def block_rows(block: AccelBlock, t_int_ns: int, fill_period_ns: int
               ) -> tuple[np.ndarray, np.ndarray, int]:
    """Sample times and the four accelerometer channels of a block (NaN where a channel is
    missing), preceded by predicted rows (all NaN: no measurement) across a gap since the
    model's time ``t_int_ns``, spaced by the stream's period ``fill_period_ns``. Returns
    (times, rows, number of gap rows)."""
    times = block.times_ns()
    period = int(round(1e9 / block.rate_hz))
    rows = np.full((block.n_samples, 4), np.nan)
    for j, ch in enumerate(block.channels):
        if ch in ACCEL_CHANNELS:
            rows[:, ACCEL_CHANNELS.index(ch)] = block.samples[:, j]
    gap_ns = int(times[0]) - t_int_ns
    if gap_ns <= fill_period_ns + fill_period_ns // 2:
        return times, rows, 0
    # at most MAX_GAP_ROWS rows, however fine the period: bounded work (the integrator's
    # own steps, not the rows, set the accuracy across a gap without measurements)
    fill_period_ns = max(fill_period_ns, -(-gap_ns // MAX_GAP_ROWS))
    fill = np.arange(t_int_ns + fill_period_ns, int(times[0]) - period // 2, fill_period_ns,
                     dtype=np.int64)
    return (np.concatenate([fill, times]), np.vstack([np.full((fill.size, 4), np.nan), rows]),
            int(fill.size))
