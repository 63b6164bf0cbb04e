"""filterpy's Unscented Kalman Filter, batched, through its documented extension points only.

- ``BatchedUKF.compute_process_sigmas`` (filterpy's hook for drawing and propagating the
  points) hands all sigma points to ``fx`` at once, and may add process noise *before* the
  propagation (``process_noise_before``), so that the propagated points, and every sample they
  predict during the cycle, carry its effect.
- ``BatchedUKF.update`` calls filterpy's own update with an ``hx`` that returns the rows of
  one batched evaluation, in filterpy's order.
- ``BatchedUKF.cross_variance`` (filterpy's hook) is the same sum as one product.
- ``PropagatedPoints`` is a sigma-point object: after a prediction filterpy redraws the
  points from the prior (x, P); this object hands back the propagated points themselves,
  which have exactly that mean and covariance (Q added before), so that the update can use
  measurements the propagation computed along the way.

Nothing writes filterpy's internal state (``_num_sigmas``, ``Wm``, ``Wc``); a change of the
point set is a different filter object (``twin.estimator``).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import SimplexSigmaPoints, UnscentedKalmanFilter


def robust_sqrt(a: np.ndarray) -> np.ndarray:
    """Upper square root U (U^T U = a), as filterpy's sigma points need: Cholesky, or, when
    ``a`` is not numerically positive definite, eigenvalues clipped to a small positive floor."""
    if np.isfinite(a).all():
        try:
            # numpy's factorisation: the same LAPACK routine without scipy's wrapper cost
            return np.linalg.cholesky(a).T
        except np.linalg.LinAlgError:
            pass
    sym = 0.5 * (a + a.T)
    sym = np.where(np.isfinite(sym), sym, 0.0)
    w, v = np.linalg.eigh(sym)
    floor = max(float(w.max()), 1.0) * 1e-12
    w = np.clip(w, floor, None)
    return np.sqrt(w)[:, None] * v.T


class CachedSimplexSigmaPoints(SimplexSigmaPoints):
    """filterpy's simplex points (n + 1) with the unit simplex built once, not on every call.

    filterpy forms the points as x + (U^T I)^T with U the upper square root of P and I the
    scaled unit simplex; I is the points of a zero mean and the identity covariance, so the
    points are x + I^T U: the same numbers without rebuilding I.
    """

    mirrored: bool = False
    """Draw the points reflected through the mean (x - I^T U): the same mean and covariance,
    third moments of the opposite sign. The simplex is not symmetric, so the unscented mean of
    a nonlinear map carries a third-moment error; alternating the reflection from one
    prediction to the next (a fixed-rotation case of the randomised unscented transform of
    Straka, Dunik and Simandl 2014) makes it alternate in sign instead of adding up."""

    def __init__(self, n, alpha=1, sqrt_method=None, subtract=None):
        super().__init__(n, alpha=alpha, sqrt_method=sqrt_method, subtract=subtract)
        sqrt = self.sqrt
        self.sqrt = np.array  # sqrt(I) = I: the unit points
        self._unit = super().sigma_points(np.zeros(n), np.eye(n))
        self.sqrt = sqrt

    def sigma_points(self, x, P):
        if self.n != np.size(x):
            raise ValueError(f"expected size(x) {self.n}, but size is {np.size(x)}")
        u = self.sqrt(np.atleast_2d(P))
        d = self._unit @ u
        return self.subtract(np.ravel(x)[None, :], d if self.mirrored else -d)


class PropagatedPoints:
    """A sigma-point object (filterpy's interface: ``Wm``, ``Wc``, ``num_sigmas``,
    ``sigma_points``) wrapping ``base``: the first draw after ``hold(points)`` returns those
    points, every other draw is ``base``'s."""

    def __init__(self, base) -> None:
        self.base = base
        self.n = base.n
        self.Wm, self.Wc = base.Wm, base.Wc
        self._held: np.ndarray | None = None

    def num_sigmas(self) -> int:
        return self.base.num_sigmas()

    def hold(self, points: np.ndarray | None) -> None:
        self._held = points

    def sigma_points(self, x, P) -> np.ndarray:
        pts, self._held = self._held, None
        return self.base.sigma_points(x, P) if pts is None else pts


class BatchedUKF(UnscentedKalmanFilter):
    """filterpy's UKF whose fx and hx take all sigma points (rows) at once.

    ``fx(sigmas, dt, **fx_args) -> sigmas_f`` and ``hx(sigmas, **hx_args) -> sigmas_h``; the
    filter's math (unscented transforms, gain, covariance update) is filterpy's own.
    """

    process_noise_before: np.ndarray | None = None
    """Process noise added to P before the points are drawn (then set ``Q`` to zero); None:
    filterpy's usual Q after the propagation."""

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        fx = self.fx if fx is None else fx
        pts = self.points_fn
        draw = pts.base if isinstance(pts, PropagatedPoints) else pts
        p = self.P if self.process_noise_before is None else self.P + self.process_noise_before
        sigmas = draw.sigma_points(self.x, p)
        self.sigmas_f = np.asarray(fx(sigmas, dt, **fx_args), dtype=np.float64)
        if isinstance(pts, PropagatedPoints):
            pts.hold(self.sigmas_f)

    def update(self, z, R=None, UT=None, hx=None, **hx_args):
        if z is None:
            return super().update(None, R=R, UT=UT)
        hx = self.hx if hx is None else hx
        # filterpy calls hx once per row of sigmas_f, in order: hand it the batch's rows
        rows = iter(np.asarray(hx(self.sigmas_f, **hx_args), dtype=np.float64))
        return super().update(z, R=R, UT=UT, hx=lambda _s: next(rows))

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        if self.residual_x is not np.subtract or self.residual_z is not np.subtract:
            return super().cross_variance(x, z, sigmas_f, sigmas_h)
        # the same sum of Wc_i dx_i dz_i^T, as one product
        return ((sigmas_f - x) * self.Wc[:, None]).T @ (sigmas_h - z)
