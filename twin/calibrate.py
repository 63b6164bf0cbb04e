"""Calibration: fit the twin's uncertain parameters to a drive recorded at a known clearance.

The commissioning workflow: at installation (or after maintenance) the bearing clearance is
known; a drive recorded then fixes the constants the catalogue gets wrong (the bearing's
Hertz constant K_b, the supports, damping, the sensors), and the calibrated twin then monitors
how the clearance grows.

Method: batch least squares over the model (``scipy.optimize.least_squares``, trust-region
reflective with bounds). The drive's own speed and torque streams and shaft angle are turned
into segments exactly as the live loop does (a :class:`~twin.loop.TwinLoop` feeding a recorder
instead of a filter), so the model runs in the plant's phase. For each trial parameter vector
the compiled model (Eq. 24-30) is started at the static equilibrium under the first torques,
pre-settled open loop under them as the virtual sensor does, then driven across the whole
record; the residual is the measured minus the modelled accelerations of the four channels
after ``skip_s`` of start-up. Sensor knobs map the model's output (gain, rotation, delay) and
need no new simulation.

Uncertainty: cov = s^2 (J^T J)^-1 at the optimum, s^2 the residual variance per degree of
freedom; values are reported with the delta method's std. This assumes white residuals; a
model that cannot represent the plant leaves coloured residuals and an optimistic std, which
the residual spectrum (against the measured one) shows.

The open-loop model must follow the plant for this to work: at 3500 rpm it does; at 6000 rpm
the plant rattles in tooth separation and does not repeat, so commission at moderate speed.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .calibration_knobs import Knob, SensorMap, apply_physical, reported_value
from .calibration_quality import (
    channel_rms,
    explained_share,
    high_band_power_ratio,
    model_follows,
)
from .integrate import run_segments
from .loop import LoopConfig, TwinLoop
from .model import (
    N_AUX,
    N_STATE,
    SEG_H,
    SEG_TIN0,
    SEG_TL0,
    SEG_W0,
    build_model,
)
from .params import SystemParams
from .signals import ACCEL_CHANNELS
from .simulation import amplitude_spectrum, static_equilibrium
from .tracking import TrackerOutput, settling_segments

MAX_CLEARANCE_UM = 1000.0
"""Above this a 'known clearance' is not a ball bearing's any more (BallBearing's bound)."""


class CalibrationError(ValueError):
    """Bad input to the calibration (a drive it cannot use): a one-line message."""


@dataclass
class DriveData:
    """A recorded drive as the loop hands it to a tracker: one segment per sample."""

    segs: np.ndarray
    """(n, NSEG) segment table (its angles chain)."""
    t_ns: np.ndarray
    """(n,) end time of each segment, ns."""
    accel: np.ndarray
    """(n, 4) measured accelerations of ACCEL_CHANNELS at those instants (NaN: missing)."""

    @property
    def sample_period_s(self) -> float:
        return float(np.median(self.segs[:, SEG_H]))

    @property
    def duration_s(self) -> float:
        return float(self.segs[:, SEG_H].sum())


class _Recorder:
    """A Tracker that only keeps what the loop gives it (segments, times, accelerations)."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.resets = 0

    def process(self, segs: np.ndarray, t_ns: np.ndarray, accel: np.ndarray) -> TrackerOutput:
        self.parts.append((np.array(segs), np.array(t_ns), np.array(accel)))
        return TrackerOutput()

    def reset(self, y0: np.ndarray | None = None) -> None:
        self.resets += 1

    def resume(self, gap_s: float) -> None:
        self.resets += 1  # a break in the drive all the same


def collect_drive(source) -> DriveData:
    """Run ``source`` (a loop Source, e.g. bridges.sources.McapSource) through the loop's
    input handling and return the segments and accelerations a tracker would see."""
    rec = _Recorder()
    TwinLoop(rec, [], LoopConfig()).run(source)
    if not rec.parts:
        raise CalibrationError("the drive holds no accelerometer data (no /sensors/accel "
                               "blocks with speed and torque to integrate them)")
    if rec.resets:
        raise CalibrationError("the drive has a gap of more than a second; record one "
                               "continuous drive")
    segs = np.concatenate([p[0] for p in rec.parts])
    accel = np.concatenate([p[2] for p in rec.parts])
    if not np.isfinite(accel).any(axis=0).all():
        missing = [c for c, ok in zip(ACCEL_CHANNELS, np.isfinite(accel).any(axis=0),
                                      strict=True) if not ok]
        raise CalibrationError(f"the drive lacks accelerometer channels {missing}")
    return DriveData(np.ascontiguousarray(segs), np.concatenate([p[1] for p in rec.parts]),
                     accel)


def simulate_accel(params: SystemParams, drive: DriveData, clearance_m: float, *,
                   max_step_s: float, presettle_s: float) -> np.ndarray:
    """The model's gear-centre accelerations (n, 4) at the drive's sample instants."""
    model = build_model(params)
    first = drive.segs[0]
    try:
        y = static_equilibrium(model, float(first[SEG_TIN0]), float(first[SEG_TL0]),
                               clearance_m)
    except RuntimeError:  # a trial point without a static balance: a huge residual
        return np.full((drive.segs.shape[0], 4), 1e6)
    parts = [settling_segments(first, presettle_s)] if presettle_s > 0 else []
    segs = np.ascontiguousarray(np.concatenate(parts + [drive.segs]))
    n = segs.shape[0]
    aux, st, acc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
    run_segments(y, segs, model.P, model.comp_p, model.comp_g, clearance_m, max_step_s,
                 aux, st, acc)
    if not np.all(np.isfinite(acc)):
        return np.full((drive.segs.shape[0], 4), 1e6)  # diverged: a huge residual, no crash
    return acc[n - drive.segs.shape[0]:]


@dataclass
class FitSettings:
    max_step_s: float = 5e-6
    """RK4 step of the fitted model: finer than the live twin's 25 us, since the fit is
    offline and the step's own error would otherwise bias it (at 3500 rpm, 10 us put K_b
    2 std off its truth, 5 us 0.1 std)."""
    presettle_s: float = 0.3
    skip_s: float = 0.2
    """Start-up discarded from the residuals (the bearing modes decay in ~25 ms)."""
    max_nfev: int = 40
    tolerance: float = 1e-6
    """ftol and xtol of least_squares: a relative change of 1e-6 in the cost or the
    coordinates is far below the std of any fitted value (scipy's default 1e-8 spent a third
    of the model runs of a 15-knob fit on the last digits)."""
    diff_step: float = 1e-3
    """Finite-difference step of the Jacobian in fit coordinates (0.1 % in a log factor)."""
    multistart_fits: int = 2
    """Fits run from the best-screened start vectors (:func:`start_grid`); 1 fits from the
    best screened start only."""


@dataclass
class CalibrationResult:
    knobs: list[Knob]
    coords: np.ndarray
    cov: np.ndarray
    params: SystemParams
    """The base parameters with the fitted physical values and the known clearance."""
    fitted: dict[str, dict[str, float]]
    residual_rms_m_per_s2: dict[str, float]
    measured_rms_m_per_s2: dict[str, float]
    nominal_residual_rms_m_per_s2: dict[str, float]
    log_likelihood: float
    iterations: int
    evaluations: int
    wall_s: float
    status: str
    residual: np.ndarray = field(repr=False)
    """(m, 4) residuals after the start-up, for the spectrum."""
    measured: np.ndarray = field(repr=False)
    sample_rate_hz: float = 10000.0
    sensor: dict[str, float] = field(default_factory=dict)
    multistart: dict = field(default_factory=dict)
    """The starts screened and fitted, and each fit's final cost."""

    def summary(self) -> dict:
        """What ``twin calibrate --json`` prints."""
        return {"fitted": self.fitted, "residual_rms_m_per_s2": self.residual_rms_m_per_s2,
                "explained_share": explained_share(self.residual_rms_m_per_s2,
                                                   self.measured_rms_m_per_s2),
                "log_likelihood": self.log_likelihood, "iterations": self.iterations,
                "wall_s": self.wall_s}

    @property
    def follows_drive(self) -> bool:
        """Whether the fitted model explains at least ``MIN_EXPLAINED_SHARE`` of every
        channel's power; if not, its std are reported as unknown (inf)."""
        return model_follows(self.residual_rms_m_per_s2, self.measured_rms_m_per_s2)

    def high_band_power_ratio(self) -> dict[str, float]:
        """:func:`high_band_power_ratio` of the samples and the fitted model's."""
        return high_band_power_ratio(self.measured, self.measured - self.residual,
                                     self.sample_rate_hz)

    def spectrum_bands(self, n_bands: int = 40) -> dict:
        """Amplitude spectra of the measured signal and of the residual, per channel, as the
        RMS amplitude in log-spaced bands (for the parameter file; the PNG shows them whole)."""
        nyq = 0.5 * self.sample_rate_hz
        edges = np.geomspace(10.0, nyq, n_bands + 1)
        out = {"band_edges_hz": [round(float(e), 3) for e in edges]}
        for j, ch in enumerate(ACCEL_CHANNELS):
            for label, x in (("measured", self.measured), ("residual", self.residual)):
                f, a = amplitude_spectrum(x[:, j], self.sample_rate_hz)
                idx = np.digitize(f, edges) - 1
                band = [float(np.sqrt(np.mean(a[idx == b] ** 2))) if np.any(idx == b) else 0.0
                        for b in range(n_bands)]
                out[f"{ch}_{label}_m_per_s2"] = [float(f"{v:.4g}") for v in band]
        return out


class _Objective:
    """Residuals of a coordinate vector; simulations cached on the physical coordinates."""

    def __init__(self, base: SystemParams, drive: DriveData, clearance_m: float,
                 knobs: list[Knob], settings: FitSettings) -> None:
        self.base, self.drive, self.c, self.knobs, self.cfg = (base, drive, clearance_m, knobs,
                                                               settings)
        self.physical = np.array([k.kind != "sensor" for k in knobs])
        skip = int(round(settings.skip_s / drive.sample_period_s))
        if drive.segs.shape[0] - skip < 1000:
            raise CalibrationError(
                f"the drive is too short: {drive.duration_s:.2f} s; calibration needs at least "
                f"{settings.skip_s + 0.1:.1f} s of accelerometer data")
        self.keep = slice(skip, None)
        meas = drive.accel[self.keep]
        self.mask = np.isfinite(meas)
        self.measured = np.where(self.mask, meas, 0.0)
        self._cache: dict[tuple[float, ...], np.ndarray] = {}
        self.evaluations = 0

    def model_accel(self, x: np.ndarray) -> np.ndarray:
        key = tuple(float(v) for v in x[self.physical])
        acc = self._cache.get(key)
        if acc is None:
            if len(self._cache) > 16:
                self._cache.clear()
            params = apply_physical(self.base, self.knobs, x)
            acc = simulate_accel(params, self.drive, self.c, max_step_s=self.cfg.max_step_s,
                                 presettle_s=self.cfg.presettle_s)
            self._cache[key] = acc
            self.evaluations += 1
        return SensorMap(self.knobs, x)(acc)[self.keep]

    def residual_matrix(self, x: np.ndarray) -> np.ndarray:
        return np.where(self.mask, self.measured - self.model_accel(x), 0.0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.residual_matrix(x).ravel()


def _hac_lags(drive: DriveData, keep: slice) -> int:
    """Bandwidth of the long-run covariance: one shaft revolution of samples (the forced
    response repeats with it), within [20, 2000]."""
    w = float(np.median(drive.segs[keep, SEG_W0]))
    rev = 2.0 * math.pi / max(w, 1e-3) / drive.sample_period_s
    return int(min(2000, max(20, round(rev))))


def _long_run_score_covariance(jac: np.ndarray, res: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West estimate of cov(J^T e) for residuals correlated in time over ``lags``.

    ``jac`` (n_t * 4, p) in the residual's time-major order, ``res`` (n_t, 4)."""
    n_t, p = res.shape[0], jac.shape[1]
    g = np.einsum("tcp,tc->tp", jac.reshape(n_t, res.shape[1], p), res)
    s = g.T @ g
    for lag in range(1, min(lags, n_t - 1) + 1):
        c = g[lag:].T @ g[:-lag]
        s += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    return s


SIGNIFICANT_SIGMAS = 2.0
"""A fitted sensor knob closer than this many of its stds to its nominal is no correction:
the twin's input is left as it is there. A correction is applied to every sample, so a
poorly determined one is worse than none: an STE x1.25 commissioning fit (every physical
constant within 0.02 %) put the gear's x gain at 1.0175 +- 0.017 and its pair's turn at
-0.36 +- 0.34 deg, and the twin monitoring with those read ``degraded`` 84 % of the time."""


def sensor_corrections(knobs: list[Knob], coords: np.ndarray, sample_period_s: float,
                       coord_std: np.ndarray | None = None) -> dict[str, float]:
    """The sensor knobs' values as the parameter file's ``sensor_corrections`` (gain, bias in
    m/s^2, rotation in deg, delay in s), which :class:`twin.sensor_correction.SensorCorrection`
    undoes on the twin's input; with ``coord_std`` (the fit's std of each coordinate), those
    within ``SIGNIFICANT_SIGMAS`` of their nominal are nominal."""
    out: dict[str, float] = {}
    for i, (k, x) in enumerate(zip(knobs, coords, strict=True)):
        if k.kind != "sensor":
            continue
        if coord_std is not None and abs(x - k.start) <= SIGNIFICANT_SIGMAS * coord_std[i]:
            x = k.start
        v, _ = reported_value(SystemParams(), k, float(x), 0.0)
        out[k.name] = v * sample_period_s if k.name == "sensor.delay" else v
    return out


def start_grid(knobs: list[Knob], max_points: int = 128) -> np.ndarray:
    """Start vectors (rows) of the multi-start: every combination of the knobs' start
    coordinates (:attr:`Knob.start_coordinates`), the default start first; beyond
    ``max_points`` each knob's starts are varied alone, the others at their defaults."""
    lists = [k.start_coordinates for k in knobs]
    if math.prod(len(c) for c in lists) <= max_points:
        return np.array(list(itertools.product(*lists)), dtype=np.float64)
    x0 = [c[0] for c in lists]
    rows = [x0] + [x0[:i] + [v] + x0[i + 1:] for i, c in enumerate(lists) for v in c[1:]]
    return np.array(rows, dtype=np.float64)


def _multistart_fit(obj: _Objective, knobs: list[Knob], cfg: FitSettings):
    """least_squares from the best ``cfg.multistart_fits`` start vectors of :func:`start_grid`
    by their cost (one model run each), keeping the lowest final cost. Screening first keeps
    the cost near that of one fit while a start in the right basin (gravity a quarter turn
    off, K_b or the STE amplitude 25 % off) is still found."""
    grid = start_grid(knobs)
    costs = np.array([0.5 * float(np.sum(obj(x) ** 2)) for x in grid]) if len(grid) > 1 \
        else np.zeros(1)
    order = np.argsort(costs, kind="stable")[:max(1, cfg.multistart_fits)]
    lo = np.array([k.lower for k in knobs])
    hi = np.array([k.upper for k in knobs])
    best = None
    finals = []
    for i in order:
        sol = least_squares(obj, grid[i], bounds=(lo, hi), method="trf", x_scale="jac",
                            diff_step=cfg.diff_step, max_nfev=cfg.max_nfev,
                            ftol=cfg.tolerance, xtol=cfg.tolerance)
        finals.append(float(sol.cost))
        if best is None or sol.cost < best.cost:
            best, best_start = sol, grid[i]
    record = {"screened": len(grid), "fitted_from": [grid[i].tolist() for i in order],
              "final_costs": finals, "best_start": best_start.tolist()}
    return best, record


def check_clearance_um(clearance_um: float) -> float:
    """The known clearance in m, or CalibrationError if it is out of range."""
    if not (math.isfinite(clearance_um) and 0.0 <= clearance_um < MAX_CLEARANCE_UM):
        raise CalibrationError(f"--known-clearance-um {clearance_um:g} is out of range: "
                               f"allowed [0, {MAX_CLEARANCE_UM:g})")
    return clearance_um / 1e6


def calibrate(drive: DriveData, base: SystemParams, clearance_m: float, knobs: list[Knob],
              settings: FitSettings | None = None) -> CalibrationResult:
    """Fit ``knobs`` to ``drive`` with the bearing clearance held at ``clearance_m``."""
    cfg = settings or FitSettings()
    wall0 = time.perf_counter()
    base = base.replace(**{"bearing.clearance_m": clearance_m})
    obj = _Objective(base, drive, clearance_m, knobs, cfg)
    x0 = np.array([k.start for k in knobs], dtype=np.float64)
    nominal = obj.residual_matrix(x0)
    sol, multistart = _multistart_fit(obj, knobs, cfg)
    res = obj.residual_matrix(sol.x)
    m = int(obj.mask.sum())
    dof = max(1, m - len(knobs))
    s2 = float(np.sum(res**2)) / dof
    jac = np.asarray(sol.jac)
    a_inv = np.linalg.pinv(jac.T @ jac)
    cov_white = s2 * a_inv
    lags = _hac_lags(drive, obj.keep)
    cov_hac = a_inv @ _long_run_score_covariance(jac, res, lags) @ a_inv
    # the larger of the two: the classical one if the residual is white noise, the sandwich
    # when the model leaves structure (lines, colour) in the residual
    cov = cov_hac if np.trace(cov_hac) > np.trace(cov_white) else cov_white
    std = np.sqrt(np.maximum(np.diag(cov_white), np.diag(cov_hac)))
    residual_rms = channel_rms(np.where(obj.mask, res, np.nan))
    measured = np.where(obj.mask, obj.measured, np.nan)
    measured_rms = channel_rms(measured - np.nanmean(measured, axis=0))
    if not model_follows(residual_rms, measured_rms):
        std = np.full_like(std, np.inf)  # not known (null in JSON): see MIN_EXPLAINED_SHARE
    fitted: dict[str, dict[str, float]] = {}
    for k, x, sx in zip(knobs, sol.x, std, strict=True):
        v, sv = reported_value(base, k, float(x), float(sx))
        if k.name == "sensor.delay":
            v, sv = v * drive.sample_period_s, sv * drive.sample_period_s
        fitted[k.name] = {"value": v, "std": sv, "unit": k.unit}
    sensor = sensor_corrections(knobs, sol.x, drive.sample_period_s, std)
    params = apply_physical(base, knobs, sol.x)
    params = params.replace(name=f"{base.name}-calibrated")
    # Gaussian log-likelihood with each channel's residual variance at its ML value
    ll = 0.0
    for j in range(4):
        nj = int(obj.mask[:, j].sum())
        vj = float(np.sum(res[:, j] ** 2)) / max(1, nj)
        ll += -0.5 * nj * (math.log(2.0 * math.pi * max(vj, 1e-300)) + 1.0)
    return CalibrationResult(
        knobs=knobs, coords=sol.x, cov=cov, params=params, fitted=fitted,
        residual_rms_m_per_s2=residual_rms, measured_rms_m_per_s2=measured_rms,
        nominal_residual_rms_m_per_s2=channel_rms(np.where(obj.mask, nominal, np.nan)),
        log_likelihood=ll, iterations=int(sol.njev or sol.nfev), evaluations=obj.evaluations,
        wall_s=time.perf_counter() - wall0, status=str(sol.message), residual=res,
        measured=obj.measured, sample_rate_hz=1.0 / drive.sample_period_s, sensor=sensor,
        multistart=multistart)


def calibration_record(result: CalibrationResult, drive_path: str, clearance_m: float,
                       fit_names: Iterable[str]) -> dict:
    """What the fit found and how well, for the file beside the parameter file (the parameter
    file itself is ``result.params.to_json()``: ``SystemParams.from_dict`` rejects unknown
    groups, so the calibration's record cannot ride inside it)."""
    return {
        "drive": drive_path,
        "known_clearance_m": clearance_m,
        "method": "batch least squares over the model (scipy.optimize.least_squares, trf)",
        "requested": list(fit_names),
        **result.summary(),
        "covariance_fit_coordinates": result.cov.tolist(),
        "covariance_note": "the larger of s^2 (J^T J)^-1 and its Newey-West sandwich over "
                           "one shaft revolution of lags (residuals correlated in time)",
        "fit_coordinates": {k.name: float(x) for k, x in zip(result.knobs, result.coords,
                                                               strict=True)},
        "nominal_residual_rms_m_per_s2": result.nominal_residual_rms_m_per_s2,
        "measured_rms_m_per_s2": result.measured_rms_m_per_s2,
        "model_evaluations": result.evaluations,
        "optimizer_status": result.status,
        "sensor_corrections": result.sensor,
        "multistart": result.multistart,
        "residual_spectrum": result.spectrum_bands(),
        "high_band_power_ratio": result.high_band_power_ratio(),
    }
