"""The virtual sensor's published record (pure functions, for ``twin.estimator``): the
unscented moments of the model's derived outputs through the posterior (centre distance
Eq. 1, pressure angle Eq. 3, contact ratio Eq. 11, half backlash Eq. 27, mesh force, and the
clearance) and the ``Estimate`` built from them."""

from __future__ import annotations

import math

import numpy as np

from .layout import A_ALPHA, A_B, A_EPS, A_F, A_L, N_AUX
from .signals import ACCEL_CHANNELS, Estimate


def weighted_moments(values: np.ndarray, wm: np.ndarray, wc: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std of each column of ``values`` (one row per sigma point)."""
    mean = wm @ values
    return mean, np.sqrt(np.maximum(wc @ (values - mean) ** 2, 0.0))


def lognormal_moments(scale: float, mu: float, var: float, mu_min: float, mu_max: float
                      ) -> tuple[float, float]:
    """Mean and std of ``scale * exp(theta)`` for a Gaussian theta (mean ``mu`` clipped to
    [``mu_min``, ``mu_max``], variance ``var``): scale e^(mu + var/2) and that times
    sqrt(e^var - 1)."""
    mu = min(max(float(mu), mu_min), mu_max)
    var = max(float(var), 0.0)
    mean = scale * math.exp(mu + 0.5 * var)
    return mean, mean * math.sqrt(math.expm1(var))


def estimate_record(t_ns: int, mean: np.ndarray, std: np.ndarray,
                    parameters: dict[str, tuple[float, float]], *, clearance_model_std_m: float,
                    center_distance_model_std_m: float, nis: float, health: str,
                    noise_std_m_per_s2: float,
                    offsets: tuple[np.ndarray, np.ndarray] | None = None) -> Estimate:
    """The ``Estimate`` of the model's outputs ``mean``/``std`` (``N_AUX`` columns, then the
    clearance); the twin's own model error is added in quadrature to the clearance's and
    the centre distance's std. ``offsets``: each channel's offset and its std (None: not
    estimated)."""
    n = N_AUX
    c_std = math.hypot(std[n], clearance_model_std_m)
    l_std = math.hypot(std[A_L], center_distance_model_std_m)
    kb = parameters.get("hertz_constant", (None, None))
    ks = parameters.get("support_stiffness", (None, None))
    return Estimate(
        t_ns=int(t_ns),
        center_distance_m=float(mean[A_L]), center_distance_std_m=float(l_std),
        bearing_clearance_m=float(mean[n]), bearing_clearance_std_m=float(c_std),
        pressure_angle_rad=float(mean[A_ALPHA]), pressure_angle_std_rad=float(std[A_ALPHA]),
        contact_ratio=float(mean[A_EPS]), contact_ratio_std=float(std[A_EPS]),
        half_backlash_m=float(mean[A_B]), half_backlash_std_m=float(std[A_B]),
        mesh_force_N=float(mean[A_F]), mesh_force_std_N=float(std[A_F]),
        nis=float(nis), health=health,
        hertz_constant_N_per_m1p5=kb[0], hertz_constant_std_N_per_m1p5=kb[1],
        support_stiffness_N_per_m=ks[0], support_stiffness_std_N_per_m=ks[1],
        accel_noise_std_m_per_s2=float(noise_std_m_per_s2),
        **({} if offsets is None else {
            f"accel_offset_{ch}{part}_m_per_s2": float(v[j])
            for part, v in (("", offsets[0]), ("_std", offsets[1]))
            for j, ch in enumerate(ACCEL_CHANNELS)}),
    )


def parameter_moments(points: np.ndarray, index: dict[str, int], nominal: dict[str, float],
                      wm: np.ndarray, wc: np.ndarray, ln_bound: float,
                      angles: tuple[str, ...] = ()) -> dict[str, tuple[float, float]]:
    """(mean, std) of each parameter ``nominal[name] * exp(theta)`` (theta in column
    ``index[name]`` of the sigma ``points``, clipped at +/-``ln_bound`` as the model sees it),
    or of theta itself for the ``angles``: the unscented transform with weights ``wm``,
    ``wc``."""
    out = {}
    for name, i in index.items():
        v = (points[:, i] if name in angles
             else nominal[name] * np.exp(np.clip(points[:, i], -ln_bound, ln_bound)))
        mean, std = weighted_moments(v[:, None], wm, wc)
        out[name] = (float(mean[0]), float(std[0]))
    return out
