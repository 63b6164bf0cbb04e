"""The driving gear's ball bearing with clearance (Eq. 19-23) and the driven gear's linear support.

The bearing's inner ring is grounded and its outer ring moves with the pinion centre (Section 3,
Eq. 20). Ball k sits at theta_k = 2 pi (k - 1) / N_b + omega_c t with the cage speed of Eq. 22,
omega_c = omega_p r_i / (r_i + r_o), taken as printed with omega_p the shaft speed. For a speed
that varies, omega_c t is replaced by the cage angle r_i / (r_i + r_o) * phi_p.
"""

from __future__ import annotations

import math

from numba import njit
from scipy.optimize import brentq

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)
from .params import BallBearing


@njit(cache=True, inline="always", error_model="numpy")
def ball_bearing_force(x: float, y: float, clearance: float, hertz_constant: float,
                       n_balls: int, cage_angle: float) -> tuple[float, float]:
    """Restoring force (F_x, F_y) on the moving ring, Eq. 20 and 23 (minus sign: it restores).

    delta_k = x cos(theta_k) + y sin(theta_k) - delta_0; only balls with delta_k > 0 carry load
    (the Heaviside H of Eq. 23), each with the Hertz law K_b delta_k^(3/2).
    """
    step = 2.0 * math.pi / n_balls
    return ball_bearing_force_cs(x, y, clearance, hertz_constant, n_balls, cage_angle,
                                 math.cos(step), math.sin(step))


@njit(cache=True, inline="always", error_model="numpy")
def ball_bearing_force_cs(x: float, y: float, clearance: float, hertz_constant: float,
                          n_balls: int, cage_angle: float, cos_pitch: float,
                          sin_pitch: float) -> tuple[float, float]:
    """``ball_bearing_force`` with the ball pitch's cos and sin given (the hot path)."""
    fx = 0.0
    fy = 0.0
    # ball directions by repeated rotation: two trig calls per evaluation instead of 2 N_b
    c = math.cos(cage_angle)
    s = math.sin(cage_angle)
    cs = cos_pitch
    ss = sin_pitch
    for _ in range(n_balls):
        d = x * c + y * s - clearance
        if d > 0.0:
            f = hertz_constant * d * math.sqrt(d)
            fx -= f * c
            fy -= f * s
        c, s = c * cs - s * ss, s * cs + c * ss
    return fx, fy


@njit(cache=True, inline="always", error_model="numpy")
def ball_bearing_energy(x: float, y: float, clearance: float, hertz_constant: float,
                        n_balls: int, cage_angle: float) -> float:
    """Elastic energy sum of (2/5) K_b delta_k^(5/2): the potential of Eq. 23's force."""
    e = 0.0
    step = 2.0 * math.pi / n_balls
    for k in range(n_balls):
        th = k * step + cage_angle
        d = x * math.cos(th) + y * math.sin(th) - clearance
        if d > 0.0:
            e += 0.4 * hertz_constant * d * d * math.sqrt(d)
    return e


def static_deflection_m(bearing: BallBearing, load_N: float, direction_rad: float,
                        cage_angle: float = 0.0) -> float:
    """Ring displacement along ``direction_rad`` that balances a radial load (1-D solve).

    The cross-component is neglected (it is zero by symmetry when a ball sits on the load line).
    """
    if load_N <= 0.0:
        return 0.0
    c, s = math.cos(direction_rad), math.sin(direction_rad)

    def residual(d: float) -> float:
        fx, fy = ball_bearing_force(d * c, d * s, bearing.clearance_m,
                                    bearing.hertz_constant_N_per_m1p5, bearing.n_balls,
                                    cage_angle)
        return -(fx * c + fy * s) - load_N

    hi = bearing.clearance_m + 1e-6
    while residual(hi) < 0.0:
        hi *= 2.0
        if hi > 0.1:
            raise ValueError("the ball bearing cannot carry this load within 0.1 m of deflection")
    return brentq(residual, 0.0, hi, xtol=1e-15, rtol=1e-14)
