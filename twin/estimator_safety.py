"""Keeping the UKF's numbers physical (pure functions, for ``twin.estimator``): usable
samples, a positive definite covariance, a bounded spread of the propagated points, and the
re-inflation of a filter that has lost the plant."""

from __future__ import annotations

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)


@njit(cache=True, error_model="numpy")
def usable_samples(block: np.ndarray, limit: float) -> np.ndarray:
    """Per sample and channel: finite, below ``limit`` in magnitude, and the channel not
    stuck (a live, noisy sensor never repeats itself bit for bit across a cycle)."""
    n, m = block.shape
    ok = np.empty((n, m), dtype=np.bool_)
    for c in range(m):
        stuck = n >= 2
        last = block[n - 1, c]
        for r in range(n):
            v = block[r, c]
            ok[r, c] = np.isfinite(v) and abs(v) < limit
            if stuck and not v == last:  # NaN is never equal: never stuck
                stuck = False
        if stuck:
            for r in range(n):
                ok[r, c] = False
    return ok


@njit(cache=True, error_model="numpy")
def physical(x: np.ndarray, p: np.ndarray, scale: np.ndarray, bound: np.ndarray) -> bool:
    """Whether the filter state ``x`` and covariance ``p`` are finite and the model
    coordinates of ``x`` (scaled by ``scale``) within ``bound`` (SI): a mean beyond it is no
    state of the gearbox, and the stepper would crawl through it."""
    for v in x:
        if not np.isfinite(v):
            return False
    for i in range(p.shape[0]):
        for j in range(p.shape[1]):
            if not np.isfinite(p[i, j]):
                return False
    for i in range(scale.size):
        if not abs(x[i] * scale[i]) <= bound[i]:
            return False
    return True


def symmetric_positive(p: np.ndarray) -> np.ndarray:
    """``p`` made symmetric and, where the unscented transform left it indefinite (points
    spread far beyond the linear range), positive definite: its negative eigenvalues raised
    to a small floor."""
    p = 0.5 * (p + p.T)
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        if np.all(np.isfinite(p)):
            w, v = np.linalg.eigh(p)
            w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-12))
            p = (v * w) @ v.T
    return p


def contract_points(points: np.ndarray, wm: np.ndarray, wc: np.ndarray,
                    max_std: np.ndarray) -> bool:
    """Bound the weighted std of the first ``max_std.size`` columns of ``points`` at
    ``max_std``, shrinking each column's deviations about its mean (in place); True when
    any column was shrunk.

    Where the vibration is chaotic (tooth rattle) a prior that no update narrows would grow
    without bound and its points would leave the physical range; done on the points, so
    that filterpy's prior covariance and cross-covariances stay consistent.
    """
    n = max_std.size
    mean = wm @ points[:, :n]
    dev = points[:, :n] - mean
    std = np.sqrt(np.maximum(wc @ (dev * dev), 1e-300))
    f = np.minimum(1.0, max_std / std)
    if np.all(f >= 1.0):
        return False
    points[:, :n] = mean + dev * f
    return True


def clip_parameters(x: np.ndarray, states: list[int], prior_std: np.ndarray,
                    sigmas: float) -> None:
    """Clip the mean ``x`` in place at ``states`` to +/- ``sigmas`` of their ``prior_std``
    (the state's whole prior std vector; logarithms, or angles, about their nominal 0)."""
    bound = sigmas * prior_std[states]
    x[states] = np.clip(x[states], -bound, bound)


def reinflated(p: np.ndarray, factor: float, first_capped: int,
               prior_var: np.ndarray, coordinate_var_cap: np.ndarray | None = None
               ) -> np.ndarray:
    """``p`` with every variance times ``factor``, correlations kept; from index
    ``first_capped`` on (the logarithms) capped at the larger of ``prior_var`` and the
    current variance; before it (the coordinates) at ``coordinate_var_cap`` if given.

    Without the coordinates' cap, recoveries back to back (a numerical failure restores the
    re-inflated P, which the next recovery inflates again) compounded: in tooth rattle at
    6000 rpm the positions' std went 0.05, 0.5, 5, 50 mm in three cycles, and the centre
    distance published from points drawn there read 224.7 +- 87 mm."""
    var = np.diag(p).copy()
    new = var * factor
    new[first_capped:] = np.minimum(new[first_capped:],
                                    np.maximum(prior_var, var[first_capped:]))
    if coordinate_var_cap is not None:
        new[:first_capped] = np.minimum(new[:first_capped], coordinate_var_cap)
    return with_variances(p, new)


def with_variances(p: np.ndarray, var: np.ndarray) -> np.ndarray:
    """``p`` rescaled to the variances ``var``, its correlations kept."""
    f = np.sqrt(var / np.maximum(np.diag(p), 1e-300))
    return p * np.outer(f, f)


def carried_over(x_new: np.ndarray, p_new: np.ndarray, x_old: np.ndarray, p_old: np.ndarray,
                 first: int, walk_var: np.ndarray, prior_var: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A fresh state (``x_new``, ``p_new``: the prior) that keeps the old posterior's slow
    states from index ``first`` on (the clearance and the parameters), their covariance grown
    by ``walk_var`` (the random walks over the time not seen) and each variance capped at the
    larger of ``prior_var`` and its old value, correlations among them kept. The fast states
    start from the prior, uncorrelated with the slow ones: what tied them is stale."""
    x, p = x_new.copy(), p_new.copy()
    x[first:] = x_old[first:]
    block = p_old[first:, first:] + np.diag(walk_var)
    cap = np.maximum(prior_var, np.diag(p_old)[first:])
    p[first:, first:] = with_variances(block, np.minimum(np.diag(block), cap))
    p[:first, first:] = p[first:, :first] = 0.0
    return x, p
