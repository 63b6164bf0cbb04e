"""Identifiability of the model's parameters from the four accelerometer channels.

For each operating condition the compiled simulator (:func:`twin.simulation.simulate`) runs the
nominal parameter set and each parameter perturbed up and down, with the same settling; the
sensitivities J = d a / d theta of the channels a_xp, a_yp, a_xg, a_yg at every sample of a
window of whole shaft turns are central differences (forward for the mass eccentricities,
which cannot go below 0). Sensor parameters act on the output only and have exact
derivatives: a gain g_i gives d a_i / d ln g_i = a_i, a turn theta of a gear's sensor pair
gives d(a_x, a_y)/d theta = (a_y, -a_x), a delay tau gives -da/dt (central differences on a
4x finer simulation).

Coordinates theta: the logarithm of every positive parameter (so that the Fisher information
is in relative terms and well scaled), the value itself for those that can be 0 or change sign
(eccentricities, gravity direction, sensor turns, delay). With white Gaussian noise of RMS
sigma per channel and sample the Fisher information is F = J^T J / sigma^2 and the Cramer-Rao
bound of theta_i is sqrt((F^-1)_ii) (all parameters free) or 1 / sqrt(F_ii) (the others
known). A parameter is called identifiable when its bound is below its tolerance (10 % for a
log-parameter, a stated absolute value otherwise) and its sensitivity agrees with a second,
smaller step to 10 % (a chaotic response fails that test: its sensitivities grow without
bound over the window). A third, wide step (1 %, or 10x the step) shows whether the response
stays smooth on the scale of real parameter errors: a tooth impact that appears or vanishes
within it makes the local bound hold only for smaller errors.

The bias of a fit of the set S when a nuisance parameter k is fixed wrong by dk is
d theta_S = -(J_S^T J_S)^-1 J_S^T J_k dk (linearised least squares).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twin.drives import Drive
from twin.model import build_model
from twin.params import SystemParams
from twin.simulation import simulate

__all__ = ["CONDITIONS", "PARAMETERS", "Condition", "ConditionResult", "Parameter",
           "COMBINATIONS", "StudySettings", "analyse_fim", "bias_of_fixed", "run_condition"]

CHANNELS = ("a_xp", "a_yp", "a_xg", "a_yg")
MAX_INFLATION = 10.0
"""A recommended set keeps every bound within this factor of its others-known value."""


@dataclass(frozen=True)
class Parameter:
    """One parameter of the study: how it is perturbed and judged."""

    name: str
    label: str
    path: str | None
    """``SystemParams.replace`` key; None for a sensor parameter (exact derivative)."""
    log: bool
    """Coordinate ln(p) (relative) if True, p itself otherwise."""
    unit: str
    unit_per_si: float
    """Report values in ``unit``: SI value x this."""
    tolerance: float
    """Identifiable when the bound is below this (relative if log, SI otherwise)."""
    step: float = 1e-4
    """Finite-difference step in the coordinate (relative if log, SI otherwise)."""
    one_sided: bool = False
    wide_step: float = 1e-2
    """The step of the smoothness check on the scale of real errors."""


PHYSICAL = (
    Parameter("clearance", "bearing clearance", "bearing.clearance_m", True, "um", 1e6, 0.1),
    Parameter("hertz_constant", "bearing Hertz constant K_b",
              "bearing.hertz_constant_N_per_m1p5", True, "%", 100.0, 0.1),
    Parameter("support_kx", "driven support stiffness x", "driven_support.stiffness_x_N_per_m",
              True, "%", 100.0, 0.1),
    Parameter("support_ky", "driven support stiffness y", "driven_support.stiffness_y_N_per_m",
              True, "%", 100.0, 0.1),
    Parameter("mesh_damping", "mesh damping ratio", "gears.mesh_damping_ratio", True, "%",
              100.0, 0.1),
    Parameter("ste_amplitude", "STE amplitude e_a", "gears.ste_amplitude_m", True, "%", 100.0,
              0.1),
    Parameter("bearing_damping", "bearing damping c_b", "bearing.damping_Ns_per_m", True, "%",
              100.0, 0.1),
    Parameter("support_damping_x", "driven support damping x",
              "driven_support.damping_x_Ns_per_m", True, "%", 100.0, 0.1),
    Parameter("support_damping_y", "driven support damping y",
              "driven_support.damping_y_Ns_per_m", True, "%", 100.0, 0.1),
    Parameter("eccentricity_pinion", "pinion mass eccentricity",
              "gears.mass_eccentricity_pinion_m", False, "um", 1e6, 2e-6, 1e-7, True, 1e-6),
    Parameter("eccentricity_gear", "gear mass eccentricity", "gears.mass_eccentricity_gear_m",
              False, "um", 1e6, 2e-6, 1e-7, True, 1e-6),
    Parameter("gravity_direction", "gravity direction", "loads.gravity_direction_deg", False,
              "deg", 1.0, 5.0, 0.1, False, 1.0),
)
SENSOR = tuple(Parameter(f"gain_{c}", f"gain of {c}", None, True, "%", 100.0, 0.1)
               for c in CHANNELS) + (
    Parameter("turn_pinion", "pinion sensor pair turn", None, False, "deg", 180 / math.pi,
              math.radians(1.0)),
    Parameter("turn_gear", "gear sensor pair turn", None, False, "deg", 180 / math.pi,
              math.radians(1.0)),
    Parameter("delay", "sensor delay", None, False, "us", 1e6, 10e-6),
)
PARAMETERS = PHYSICAL + SENSOR
"""Everything the study judges, in the order of the Fisher matrix."""


@dataclass(frozen=True)
class Condition:
    name: str
    label: str
    speed_rpm: float
    fluctuating: bool = True
    to_speed_rpm: float | None = None
    load_step_Nm: float = 0.0
    """Added load torque from the middle of the window on."""


CONDITIONS = (
    Condition("1000_steady", "1000 rpm, steady torque", 1000.0, False),
    Condition("1000_fluct", "1000 rpm, fluctuating torque", 1000.0, True),
    Condition("3500_steady", "3500 rpm, steady torque", 3500.0, False),
    Condition("3500_fluct", "3500 rpm, fluctuating torque", 3500.0, True),
    Condition("3500_loadstep", "3500 rpm, steady, load +150 N m at mid-window", 3500.0, False,
              load_step_Nm=150.0),
    Condition("6000_steady", "6000 rpm, steady torque", 6000.0, False),
    Condition("6000_fluct", "6000 rpm, fluctuating torque", 6000.0, True),
    Condition("runup_1000_3500", "run-up 1000 -> 3500 rpm, fluctuating torque", 1000.0, True,
              3500.0),
    Condition("runup_1000_6000", "run-up 1000 -> 6000 rpm, fluctuating torque", 1000.0, True,
              6000.0),
)
COMBINATIONS = {
    "speeds_steady": ("1000_steady", "3500_steady"),
    "loads_3500": ("3500_steady", "3500_loadstep"),
    "torque_3500": ("3500_steady", "3500_fluct"),
}
"""Experiments made of several conditions (their Fisher matrices add); ``all_smooth`` (every
condition whose sensitivities pass the step check) is added by the report."""


@dataclass(frozen=True)
class StudySettings:
    window_s: float = 0.3
    """Kept data per condition, rounded to whole shaft turns (the run-up: this x 5/3)."""
    settle_s: float = 0.3
    sample_rate_hz: float = 10000.0
    noise_rms_m_per_s2: float = 0.1
    """The plant's default accelerometer noise."""
    second_step_factor: float = 0.3
    """Sensitivities are recomputed with the steps x this, as a check."""


@dataclass
class ConditionResult:
    condition: Condition
    window_s: float
    t_s: np.ndarray
    acc: np.ndarray
    """Nominal accelerations (n, 4)."""
    jacobian: np.ndarray
    """(n x 4, P) sensitivities in the study's coordinates."""
    jacobian_check: np.ndarray
    """The same with the second step size (sensor columns copied: exact)."""
    jacobian_wide: np.ndarray
    """The same with the wide steps."""

    @property
    def wide_disagreement(self) -> np.ndarray:
        """|J - J_wide| / |J| per parameter: 0 for a response linear over real errors."""
        num = np.linalg.norm(self.jacobian - self.jacobian_wide, axis=0)
        den = np.linalg.norm(self.jacobian, axis=0)
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf)

    @property
    def step_disagreement(self) -> np.ndarray:
        """|J - J_check| / |J| per parameter."""
        num = np.linalg.norm(self.jacobian - self.jacobian_check, axis=0)
        den = np.linalg.norm(self.jacobian, axis=0)
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf)

    def fim(self, noise_rms_m_per_s2: float) -> np.ndarray:
        return self.jacobian.T @ self.jacobian / noise_rms_m_per_s2**2


def _drive(params: SystemParams, cond: Condition, window_s: float, settle_s: float) -> Drive:
    changes: dict = {}
    if cond.to_speed_rpm is not None:
        changes.update(to_speed_rpm=cond.to_speed_rpm, ramp_start_s=settle_s,
                       ramp_end_s=settle_s + window_s)
    if cond.load_step_Nm:
        t_step = round((settle_s + 0.5 * window_s) * 1000.0) / 1000.0
        changes["load_steps"] = ((t_step, cond.load_step_Nm),)
    return Drive.from_params(params, cond.speed_rpm, fluctuating=cond.fluctuating, **changes)


def window_of(cond: Condition, settings: StudySettings) -> float:
    """Whole shaft turns near ``window_s`` (a run-up: 5/3 of it, its ramp)."""
    if cond.to_speed_rpm is not None:
        return round(settings.window_s * 5.0 / 3.0 * 1000.0) / 1000.0
    turn_s = 60.0 / cond.speed_rpm
    return max(1, round(settings.window_s / turn_s)) * turn_s


def _accelerations(params: SystemParams, drive: Drive, window_s: float,
                   settings: StudySettings, rate_factor: int = 1) -> np.ndarray:
    model = build_model(params)
    res = simulate(model, drive, window_s, settle_s=settings.settle_s,
                   sample_rate_hz=settings.sample_rate_hz * rate_factor)
    return res.acc


def _perturbed(params: SystemParams, p: Parameter, delta: float) -> SystemParams:
    group, _, name = p.path.partition(".")
    value = getattr(getattr(params, group), name)
    new = value * math.exp(delta) if p.log else value + delta
    return params.replace(**{p.path: new})


def _physical_column(params: SystemParams, p: Parameter, step: float, drive: Drive,
                     window_s: float, settings: StudySettings, nominal: np.ndarray
                     ) -> np.ndarray:
    up = _accelerations(_perturbed(params, p, step), drive, window_s, settings)
    if p.one_sided:
        return ((up - nominal) / step).ravel()
    down = _accelerations(_perturbed(params, p, -step), drive, window_s, settings)
    return ((up - down) / (2.0 * step)).ravel()


def _sensor_columns(acc: np.ndarray, jerk: np.ndarray) -> np.ndarray:
    n = acc.shape[0]
    cols = []
    for i in range(4):  # gains: d a_i / d ln g_i = a_i
        c = np.zeros((n, 4))
        c[:, i] = acc[:, i]
        cols.append(c.ravel())
    for j in range(2):  # sensor axes turned by theta read R(-theta) a
        c = np.zeros((n, 4))
        c[:, 2 * j] = acc[:, 2 * j + 1]
        c[:, 2 * j + 1] = -acc[:, 2 * j]
        cols.append(c.ravel())
    cols.append((-jerk).ravel())  # a(t - tau)
    return np.column_stack(cols)


def run_condition(params: SystemParams, cond: Condition, settings: StudySettings,
                  progress: Callable[[float], None] | None = None) -> ConditionResult:
    """Nominal accelerations and both Jacobians of one condition."""
    window = window_of(cond, settings)
    drive = _drive(params, cond, window, settings.settle_s)
    acc = _accelerations(params, drive, window, settings)
    fine = _accelerations(params, drive, window, settings, rate_factor=4)
    h = 1.0 / (4.0 * settings.sample_rate_hz)
    jerk = np.empty_like(acc)
    jerk[:-1] = (fine[4:-1:4][:acc.shape[0] - 1] - fine[2:-2:4][:acc.shape[0] - 1]) / (2 * h)
    jerk[-1] = (fine[-1] - fine[-3]) / (2 * h)  # one-sided at the very end
    cols, check, wide = [], [], []
    for i, p in enumerate(PHYSICAL):
        cols.append(_physical_column(params, p, p.step, drive, window, settings, acc))
        check.append(_physical_column(params, p, p.step * settings.second_step_factor, drive,
                                      window, settings, acc))
        wide.append(_physical_column(params, p, p.wide_step, drive, window, settings, acc))
        if progress is not None:
            progress((i + 1) / len(PHYSICAL))
    sensor = _sensor_columns(acc, jerk)
    t = settings.settle_s + np.arange(1, acc.shape[0] + 1) / settings.sample_rate_hz
    return ConditionResult(cond, window, t, acc, np.column_stack([*cols, sensor]),
                           np.column_stack([*check, sensor]), np.column_stack([*wide, sensor]))


def _covariance(fim: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """F^-1, inverted in coordinates scaled by ``scale`` (the tolerances) so that the
    eigenvalues compare; directions below 1e-14 of the largest count as unobservable."""
    scaled = fim * np.outer(scale, scale)
    w, v = np.linalg.eigh(scaled)
    keep = w > 1e-14 * max(w.max(), 1e-300)
    inv_w = np.where(keep, 1.0 / np.where(keep, w, 1.0), np.inf)
    cov_scaled = (v * np.where(np.isfinite(inv_w), inv_w, 0.0)) @ v.T
    lost = (v[:, ~keep] ** 2).sum(axis=1) > 1e-12
    cov = cov_scaled * np.outer(scale, scale)
    cov[lost, :] = np.inf
    cov[:, lost] = np.inf
    return cov


def _crb(fim: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
    """sqrt(diag(F^-1)), inf where F is singular in that parameter's direction."""
    if scale is None:
        scale = np.ones(fim.shape[0])
    return np.sqrt(np.maximum(np.diag(_covariance(fim, scale)), 0.0))


def subset_crb(fim: np.ndarray, idx: list[int]) -> np.ndarray:
    """Bounds of the parameters ``idx`` when only they are free (the others known)."""
    tol = np.array([PARAMETERS[i].tolerance for i in idx]) if fim.shape[0] == len(
        PARAMETERS) else None
    return _crb(fim[np.ix_(idx, idx)], tol)


def bias_of_fixed(jac: np.ndarray, fitted: list[int], fixed: int, delta: float) -> np.ndarray:
    """Linearised bias -(J_S^T J_S)^-1 J_S^T J_k delta of the fitted set S."""
    js, jk = jac[:, fitted], jac[:, fixed]
    sol, *_ = np.linalg.lstsq(js, jk, rcond=None)
    return -sol * delta


def greedy_set(fim: np.ndarray, tol: np.ndarray, start: list[int], candidates: list[int],
               max_inflation: float = MAX_INFLATION) -> list[int]:
    """Add candidates (best conditioned first) while every bound of the set stays below its
    tolerance and no bound grows beyond ``max_inflation`` x its others-known value (a
    parameter nearly a combination of the others is fitted only at the price of the others,
    and a small model error then moves them a lot)."""
    chosen = list(start)
    order = sorted(candidates, key=lambda i: -fim[i, i] * tol[i] ** 2)
    for i in order:
        trial = chosen + [i]
        crb = _crb(fim[np.ix_(trial, trial)], tol[trial])
        alone = 1.0 / np.sqrt(np.diag(fim)[trial])
        if np.all(crb < tol[trial]) and np.all(crb < max_inflation * alone):
            chosen = trial
    return chosen


def analyse_fim(fim: np.ndarray, idx: np.ndarray | None = None) -> dict:
    """Bounds, verdict-free: full and conditional CRB, correlations, scaled eigen-analysis
    (``idx``: which of PARAMETERS the rows of ``fim`` are; default all)."""
    tol = np.array([p.tolerance for p in PARAMETERS])
    if idx is not None:
        tol = tol[idx]
    cov = _covariance(fim, tol)
    crb_all = np.sqrt(np.maximum(np.diag(cov), 0.0))
    diag = np.diag(fim)
    crb_alone = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), np.inf)
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    with np.errstate(invalid="ignore"):
        corr = np.where(np.isfinite(cov), cov / np.outer(sd, sd), np.nan)
    scaled = fim * np.outer(tol, tol)  # coordinates in units of the tolerance
    w, v = np.linalg.eigh(scaled)
    return {"crb_all": crb_all, "crb_alone": crb_alone, "correlation": corr,
            "eig_bound": 1.0 / np.sqrt(np.maximum(w, 1e-300)), "eig_vectors": v}
