"""Range checks of the UKF virtual sensor's settings (``EstimatorTuning``): a bad value is a
one-line ``ParameterError`` naming the field and what is allowed."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .estimator_sensor import ANGLE_PARAMETERS
from .estimator_tuning import PARAMETER_ROLES, UNCERTAIN_PARAMETERS
from .params import ParameterError, _check

if TYPE_CHECKING:
    from .estimator_tuning import EstimatorTuning


UPPER_BOUNDS = {
    "position_scale_m": 1e-3, "velocity_scale_m_per_s": 1.0, "clearance_prior_m": 1e-3,
    "clearance_prior_std_m": 1e-3, "clearance_walk_per_sqrt_s": 10.0,
    "accel_noise_std_m_per_s2": 1e4, "noise_floor_m_per_s2": 1e4,
    "startup_noise_inflation": 1e8, "clearance_model_std_m": 1e-3,
    "center_distance_model_std_m": 1e-3, "held_center_distance_std_m": 1e-2,
    "process_accel_std_m_per_s2": 100.0, "process_reference_rpm": 1e5,
    "initial_position_std_m": 1e-3, "initial_velocity_std_m_per_s": 10.0,
    "max_position_std_m": 1e-3, "max_velocity_std_m_per_s": 10.0,
    "nis_gate_ratio": 1e6, "nis_degraded_ratio": 1e6, "nis_recover_ratio": 1e6,
    "residual_correlation_degraded": 1.0, "recovery_gate_factor": 1e6,
    "parameter_drift_sigmas": 1e3, "recovery_inflation": 1e6, "accel_limit_m_per_s2": 1e7,
    "slow_drift_window_s": 1e4, "slow_drift_min_s": 1e4}
"""Largest value of each positive setting: far beyond any use (10-1000 times the default),
and below where the filter's arithmetic breaks (a state scale or a start std of 1e12 made
one cycle run for minutes; a clearance prior std of 1 mm overflowed the lognormal)."""


def check_tuning(tu: EstimatorTuning) -> None:
    """Raise ``ParameterError`` for the first setting out of its range."""
    for name in ("sigma_points", "startup_sigma_points", "wide_sigma_points"):
        if getattr(tu, name) not in ("simplex", "merwe"):
            raise ParameterError(f"{name} = {getattr(tu, name)!r} is out of range: "
                                 "allowed simplex, merwe")
    for name in UNCERTAIN_PARAMETERS:
        if getattr(tu, name) not in PARAMETER_ROLES:
            raise ParameterError(f"{name} = {getattr(tu, name)!r} is out of range: "
                                 f"allowed {', '.join(PARAMETER_ROLES)}")
        # a prior wider than the parameters' bound (PARAMETER_LN_BOUND, 1.5) says nothing more
        _check(tu.prior_std_field(name), tu.prior_std_of(name), 0.0,
               0.5 if name in ANGLE_PARAMETERS else 3.0, hi_open=False)
        _check(f"{name}_walk_per_sqrt_s", getattr(tu, f"{name}_walk_per_sqrt_s"), 0.0, 1.0,
               lo_open=False, hi_open=False)
    for name in ("update_every_samples", "long_cycle_factor", "nis_window_updates",
                 "max_rejections", "recovery_updates"):
        v = getattr(tu, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ParameterError(f"{name} must be a positive integer, got {v!r}")
    _check("long_cycle_min_rpm", tu.long_cycle_min_rpm, 0.0, 1e6, lo_open=False)
    v = tu.restart_after_recoveries
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ParameterError(f"restart_after_recoveries must be an integer >= 0, got {v!r}")
    _check("wide_clearance_ln_std", tu.wide_clearance_ln_std, 0.0, 1.0, lo_open=False)
    _check("narrow_clearance_ln_std", tu.narrow_clearance_ln_std, 0.0,
           tu.wide_clearance_ln_std or 1.0, lo_open=False, hi_open=False)
    _check("merwe_alpha", tu.merwe_alpha, 0.0, 1.0, hi_open=False)
    _check("merwe_beta", tu.merwe_beta, 0.0, 10.0, lo_open=False)
    _check("merwe_kappa", tu.merwe_kappa, -10.0, 10.0)
    _check("sigma_max_step_s", tu.sigma_max_step_s, 1e-8, 1e-4, hi_open=False)
    _check("accel_offset_prior_std_m_per_s2", tu.accel_offset_prior_std_m_per_s2, 0.0,
           1e4, False, False)
    _check("accel_offset_walk_m_per_s2_per_sqrt_s",
           tu.accel_offset_walk_m_per_s2_per_sqrt_s, 0.0, 1e3, False, False)
    _check("reference_max_step_s", tu.reference_max_step_s, 0.0, 1e-4, False, False)
    _check("sigma_refine_shift_m", tu.sigma_refine_shift_m, 0.0, 1e-3, lo_open=False)
    if not 1 <= tu.sigma_refine_hold_cycles <= 100000:
        raise ParameterError("sigma_refine_hold_cycles is out of range: allowed [1, 100000]")
    _check("presettle_s", tu.presettle_s, 0.0, 100.0, lo_open=False)
    _check("restart_settle_s", tu.restart_settle_s, 0.0, 100.0, lo_open=False)
    _check("startup_s", tu.startup_s, 0.0, 100.0, lo_open=False)
    _check("slow_drift_ratio", tu.slow_drift_ratio, 0.0, 1e6, False, False)
    _check("noise_adapt_rate", tu.noise_adapt_rate, 0.0, 1.0, False, False)
    _check("startup_noise_std_cap", tu.startup_noise_std_cap, 1.0, 1e6, False, False)
    _check("process_speed_exponent", tu.process_speed_exponent, 0.0, 4.0, False, False)
    for name, hi in UPPER_BOUNDS.items():
        _check(name, getattr(tu, name), 0.0, hi, hi_open=False)
    if tu.clearance_prior_std_m > 5.0 * tu.clearance_prior_m:
        raise ParameterError(f"clearance_prior_std_m = {tu.clearance_prior_std_m!r} is out of "
                             "range: at most 5 times clearance_prior_m (a std of 5 on ln c)")
    b = tu.parameter_bound_sigmas
    if b != 0.0 and not tu.parameter_drift_sigmas < b < 1e3:
        raise ParameterError(f"parameter_bound_sigmas = {b!r} is out of range: 0 (off) or "
                             f"above parameter_drift_sigmas ({tu.parameter_drift_sigmas})")
    for start in tu.restart_starts:
        if (not isinstance(start, tuple) or len(start) != 2
                or start[0] not in ("", *UNCERTAIN_PARAMETERS)
                or not -3.0 <= float(start[1]) <= 3.0):
            raise ParameterError(f"restart_starts entry {start!r} is out of range: "
                                 "(an uncertain parameter or '', sigmas within +/-3)")
