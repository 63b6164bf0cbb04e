"""The update's arithmetic: the stacked measurement on the points' span, the sensor noise
from what no state explains, and Schmidt's consider update (pure functions, for
``twin.estimator``)."""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_discrete_white_noise

from .estimator_tuning import EstimatorTuning

NOISE_RATIO_CAP = 9.0
"""Largest per-cycle noise-variance ratio the R estimate takes in: a burst of outliers must
not blind the filter for seconds."""


def project_on_span(hw: np.ndarray, zw: np.ndarray, wm: np.ndarray,
                    outside: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A whitened stacked measurement (R = I) reduced to the span of the sigma points'
    predictions, without losing information about the state.

    ``hw`` (N, m): every point's predicted measurement; ``zw`` (m,): the measurement; ``wm``:
    the mean weights. With Q (m, r) an orthonormal basis of the deviations hw - mean (r = N, or
    m when m <= N), the UKF update on (Q^T z, rows hw Q, R = I_r) gives the same gain, mean
    and covariance as the update on all m values: S^-1 = (I - QQ^T) + Q (A + I)^-1 Q^T, and
    the cross-covariance has no part outside Q. Returns (Q^T z, hw Q, the residual outside
    the span, Q); the residual's squared norm is the rest of the stacked NIS, with m - r
    degrees of freedom. ``outside`` (m, d): an orthonormal basis already taken out of ``hw``
    and ``zw`` (``split_channel_offsets``); Q is then made orthogonal to it (the deviations'
    weighted sum is zero, so Q's last column is any direction orthogonal to the others), and
    on a cycle with m <= N + d it is the whole rest (m - d columns).
    """
    m = zw.size
    zbar = wm @ hw
    if outside is not None and m > outside.shape[1]:
        basis, _ = np.linalg.qr(np.hstack([outside, (hw - zbar).T]))
        basis = basis[:, outside.shape[1]:]
    elif m > hw.shape[0]:
        basis, _ = np.linalg.qr((hw - zbar).T)
    else:
        basis = np.eye(m)
    e = zw - zbar
    e_par = e @ basis
    return zw @ basis, hw @ basis, e - basis @ e_par, basis


def split_channel_offsets(hw: np.ndarray, zw: np.ndarray, channel: np.ndarray, n_ch: int
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray, np.ndarray, np.ndarray]:
    """The whitened stacked measurement split into each channel's mean over the cycle (its
    DC row) and the rest, for a per-channel offset that enters only the means
    (``twin.estimator_offsets``).

    ``hw`` (N, m): every point's predicted measurement; ``zw`` (m,): the measurement;
    ``channel`` (m,): each value's channel. With D the channels' unit constant vectors
    (columns 1/sqrt(n_c) on channel c's samples), returns (hw and zw with their channel
    means off, D, D^T zw, hw D, the channels with samples, their sample counts). An offset
    b_c adds b_c sqrt(n_c) to channel c's DC row and nothing to the rest: with a flat prior
    on it, dropping the DC rows is the exact marginal likelihood.
    """
    onehot = (channel[:, None] == np.arange(n_ch)[None, :]).astype(np.float64)
    counts = onehot.sum(axis=0)
    used = counts > 0
    onehot, counts = onehot[:, used], counts[used]
    z_mean, h_mean = (zw @ onehot) / counts, (hw @ onehot) / counts
    root = np.sqrt(counts)
    return (hw - (h_mean @ onehot.T), zw - onehot @ z_mean, onehot / root, z_mean * root,
            h_mean * root, np.flatnonzero(used), counts)


def adapt_noise_variance(noise_var: np.ndarray, e_perp: np.ndarray, ok: np.ndarray,
                         mask: np.ndarray, span_share: float, rate: float,
                         floor_var: float, ceiling_var: float = np.inf,
                         removed_per_channel: int = 0) -> None:
    """Update the per-channel noise variances in place from the whitened residual outside the
    span (``project_on_span``): its mean square per degree of freedom is 1 when R is right.

    ``ok`` (k, channels) says which samples were used, ``mask`` is its ravel, ``span_share``
    r / m the share of the degrees of freedom the span took. Each channel's ratio is capped at
    ``NOISE_RATIO_CAP`` and enters an exponential mean with weight ``rate``; the variances
    stay within ``floor_var`` and ``ceiling_var``. ``removed_per_channel``: degrees of
    freedom each channel lost before the span (``split_channel_offsets``: 1).
    """
    if span_share >= 0.5:
        return  # too few samples outside the span to say anything
    n_ch = noise_var.size
    ch = np.broadcast_to(np.arange(n_ch), ok.shape).ravel()[mask]
    sq = np.bincount(ch, weights=e_perp * e_perp, minlength=n_ch)
    n = np.bincount(ch, minlength=n_ch) * (1.0 - span_share) - removed_per_channel
    has = n >= 4
    ratio = np.minimum(sq[has] / n[has], NOISE_RATIO_CAP)
    noise_var[has] *= (1.0 - rate) + rate * ratio
    np.clip(noise_var, floor_var, max(floor_var, ceiling_var), out=noise_var)


def consider_update(x_prior: np.ndarray, p_prior: np.ndarray, k: np.ndarray, s: np.ndarray,
                    y: np.ndarray, consider: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Schmidt's consider update from an optimal update's gain ``k``, innovation covariance
    ``s`` and innovation ``y``: the rows of the consider states in the gain are zero (their
    mean and variance stay the prior's), the others keep the optimal gain, and the covariance
    is that of this suboptimal gain G: P - G S K^T - K S G^T + G S G^T."""
    g = k.copy()
    g[consider] = 0.0
    gsk = g @ s @ k.T
    return x_prior + g @ y, p_prior - gsk - gsk.T + g @ s @ g.T


def process_noise(tu: EstimatorTuning, dim_x: int, walks: dict[int, float], dt: float,
                  speed_rad_s: float) -> np.ndarray:
    """Q over one cycle of ``dt``: white unmodelled force per unit mass on each coordinate
    (scaled state units; growing as (speed / reference)^exponent above the reference speed),
    the random walk of ln c, and ``walks`` {state index: walk per sqrt(s)} of the
    parameters."""
    rpm = abs(speed_rad_s) * 30.0 / math.pi
    f = max(1.0, rpm / tu.process_reference_rpm) ** tu.process_speed_exponent
    q = np.zeros((dim_x, dim_x))
    block = Q_discrete_white_noise(2, dt=dt, var=(tu.process_accel_std_m_per_s2 * f) ** 2)
    sp, sv = tu.position_scale_m, tu.velocity_scale_m_per_s
    block = block / np.array([[sp * sp, sp * sv], [sp * sv, sv * sv]])
    for i in range(5):
        q[i, i], q[i, i + 5] = block[0, 0], block[0, 1]
        q[i + 5, i], q[i + 5, i + 5] = block[1, 0], block[1, 1]
    q[10, 10] = tu.clearance_walk_per_sqrt_s ** 2 * dt
    for i, walk in walks.items():
        q[i, i] = walk ** 2 * dt
    return q


class ProcessNoise:
    """:func:`process_noise` as a callable ``(dt, speed_rad_s)``, kept for the cycle lengths
    and speed factors seen last (below the reference speed it never changes). The parameters
    of ``parameter_index`` {name: state index} walk, but for those in ``consider``."""

    def __init__(self, tu: EstimatorTuning, dim_x: int, parameter_index: dict[str, int],
                 consider: list[int]) -> None:
        self.tu, self.dim_x = tu, dim_x
        self.walks = {i: 0.0 if i in consider else getattr(tu, f"{name}_walk_per_sqrt_s")
                      for name, i in parameter_index.items()}
        self._cache: dict[tuple[float, float], np.ndarray] = {}

    def __call__(self, dt: float, speed_rad_s: float) -> np.ndarray:
        f = max(1.0, abs(speed_rad_s) * 30.0 / math.pi / self.tu.process_reference_rpm)
        key = (dt, f)
        if key not in self._cache:
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = process_noise(self.tu, self.dim_x, self.walks, dt, speed_rad_s)
        return self._cache[key].copy()


def stacked_log_likelihood(nis: float, e_perp: np.ndarray, s: np.ndarray,
                           noise_var: np.ndarray, ok: np.ndarray) -> float:
    """Gaussian log-likelihood of one cycle's stacked innovations: the NIS on the span
    (innovation covariance ``s``) plus the whitened residual outside it, with the
    determinant of the per-channel noise variances of the ``ok`` samples."""
    _, logdet = np.linalg.slogdet(s)
    entries = float(np.log(np.broadcast_to(noise_var, ok.shape)[ok]).sum())
    m = int(ok.sum())
    return -0.5 * (nis + float(e_perp @ e_perp) + logdet + entries + m * math.log(2.0 * math.pi))


def prior_std(tu: EstimatorTuning, dim_x: int, parameter_index: dict[str, int]) -> np.ndarray:
    """Prior std of every state of the filter: scaled coordinates, ln c, then the uncertain
    parameters at ``parameter_index`` (logarithms, or angles for the sensor turns)."""
    d = np.empty(dim_x)
    d[:5] = tu.initial_position_std_m / tu.position_scale_m
    d[5:10] = tu.initial_velocity_std_m_per_s / tu.velocity_scale_m_per_s
    d[10] = tu.clearance_prior_std_m / tu.clearance_prior_m
    for name, i in parameter_index.items():
        d[i] = tu.prior_std_of(name)
    return d


def tempering(inflation: float, elapsed_s: float, startup_s: float) -> float:
    """Factor on R ``elapsed_s`` after a reset: decays geometrically from ``inflation`` to 1
    over ``startup_s`` (a progressive update, while the prior is far wider than the
    unscented linearisation holds)."""
    left = 1.0 - elapsed_s / startup_s if startup_s > 0.0 else 0.0
    return inflation ** left if left > 0.0 else 1.0


def cycle_bounds(n: int, k: int) -> list[int]:
    """Row bounds of the cycles of a block of ``n`` samples: round(n / k) cycles (at least
    one), as equal as may be. A cycle never spans two blocks (its estimate is due when the
    block is), and a block one sample short or long of k is one cycle, not one of k and one
    of a single sample (a sensor delay re-stamps every block by a fraction of one)."""
    if n <= 0:
        return [0]
    m = max(1, round(n / k))
    return [round(n * c / m) for c in range(m + 1)]
