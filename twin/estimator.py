"""The virtual sensor: filterpy's Unscented Kalman Filter on the gear-bearing model.

State: the model's coordinates x_p, y_p, x_g, y_g, s and their rates, scaled to units of
``position_scale_m`` and ``velocity_scale_m_per_s``; theta = ln(c / c_prior) of the driving
bearing's clearance c; then ln(value / nominal) of each uncertain parameter that is not
``fixed`` (``EstimatorTuning``: the bearing's Hertz constant K_b, the driven support's
stiffness, the mesh damping, the STE amplitude, the bearing's and the support's damping).
Logarithms keep every sigma point's value positive and make a random walk relative.
``consider`` parameters are never updated (Schmidt): their prior uncertainty widens the
clearance's instead of biasing it. The rigid rotation is prescribed by the speed stream.

Cycle: about every ``update_every_samples`` samples (``long_cycle_factor`` times that once
settled above ``long_cycle_min_rpm``: ``samples_wanted``) one predict crosses them all (every
sigma point in one compiled call, ``parallel_kernels.propagate_points``, process noise added
before). The update uses *every* sample of the cycle, the stacked whitened measurement
projected on the span of the points' predicted samples (``estimator_update.project_on_span``:
exactly the stacked update for the unscented linearisation, by filterpy's update on N
values). Each channel's mean over the cycle enters as a row of its own, less the sensor
offset learnt so far and noisier by what is not known of it (``twin.estimator_offsets``). The
residual outside the span, which no state explains, estimates the sensor noise (R adapts) and
enters the innovations' log-likelihood (``log_likelihood``).

Derived virtual sensors (``twin.estimator_outputs``): the unscented transform of the model's
outputs through the posterior. Safety (``twin.estimator_safety``, ``estimator_health``):
unusable samples are skipped per sample and channel; an update whose NIS ratio exceeds a gate
is undone; a windowed NIS ratio monitors consistency; repeated rejections or a windowed ratio
far off re-inflate the covariance (``recovering``); a clearance or parameter mean that moves
further than its covariance allows reads ``recovering`` too (a martingale test,
``estimator_health.SlowStateDrift``); recoveries back to back restart the
filter from its prior (``restart_after_recoveries``); after a hole in the data it resumes with
what it knew of the bearing (``twin.estimator_lifecycle``).
"""

from __future__ import annotations

import math
import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

from .antialias import AntiAliasFilter
from .estimator_health import FilterCounters, Health
from .estimator_kernels import factor_columns, nominal_values, outputs_of_points, scaled_constants
from .estimator_lifecycle import DIM_Z, I_THETA, FilterLifecycle
from .estimator_outputs import (
    estimate_record,
    lognormal_moments,
    parameter_moments,
    weighted_moments,
)
from .estimator_safety import (
    clip_parameters,
    contract_points,
    physical,
    symmetric_positive,
    usable_samples,
)
from .estimator_sensor import ANGLE_PARAMETERS, apply_sensor_states
from .estimator_tuning import EstimatorTuning
from .estimator_ukf import BatchedUKF, CachedSimplexSigmaPoints, PropagatedPoints, robust_sqrt
from .estimator_update import (
    ProcessNoise,
    adapt_noise_variance,
    consider_update,
    cycle_bounds,
    prior_std,
    project_on_span,
    stacked_log_likelihood,
    tempering,
)
from .model import N_AUX, N_STATE, SEG_H, SEG_W0, Model, build_model
from .parallel_kernels import blas_on_one_thread, propagate_points  # the points on both cores
from .params import SystemParams
from .simulation import static_equilibrium
from .step_limit import stable_tuning
from .tracking import TrackerOutput, twin_state_from

__all__ = ["VirtualSensor", "EstimatorTuning", "FilterCounters", "Health", "BatchedUKF",
           "CachedSimplexSigmaPoints", "robust_sqrt", "I_THETA", "project_on_span"]

LN_MIN, LN_MAX = -10.0, 4.0
"""Bounds of the logarithms seen by the model: no sigma point hands it 0.5 mm (c_prior e^4)."""
PUBLISHED_LN_MAX = LN_MAX + 3.0  # in the published clearance (11 mm): unphysical, finite
PARAMETER_LN_BOUND = 1.5
"""Bound of ln(value / nominal) seen by the model (a factor 0.22-4.5): a point in the tail must
not hand the stepper a bearing or support whose contact cuts take thousands of steps."""
RATTLE_HOLD_S = 0.5
"""For this long after a cycle the model could not predict (tooth rattle: the reference's
correction skipped), the twin publishes what no data bounds: the clearance's prior (10 +-
10 um, as a lognormal 16.5 +- 21.7 um) and, added to the centre distance's std as its model
error, ``EstimatorTuning.held_center_distance_std_m`` (120 um); health is ``degraded``. At
6000 rpm (plant equal to the model, truth 17 um) three cycles in four are skipped; the
filter's own 1.73 +- 0.15 um and centre distance (57 um RMS off at 1-2 um) were covered 0 %
and 18 % of the time. The calm cycles between count too (chaos is intermittently
predictable). The filter keeps learning: holding the clearance at its prior let the points'
clearances span 0.2-500 um and threw the centre distance millimetres off."""


class VirtualSensor(FilterLifecycle):
    """UKF tracker (``twin.tracking.Tracker``): model state, bearing clearance and uncertain
    parameters from the accelerometers, with the derived meshing quantities and their
    uncertainties.

    Public results besides ``process``'s output: ``last_estimate`` and ``cycle_estimates``;
    ``parameter_estimates()`` (value and std of each uncertain parameter, SI);
    ``noise_std_m_per_s2`` (the estimated sensor noise per channel); ``log_likelihood`` (the
    sum over accepted updates of the Gaussian log-likelihood of each cycle's stacked
    innovations, for maximum-likelihood calibration); ``counters``.
    """

    def __init__(self, model: Model, y0: np.ndarray, tuning: EstimatorTuning | None = None,
                 *, sample_period_s: float = 1e-4, antialias: tuple[float, int] | None = None
                 ) -> None:
        self.model = model
        self.sample_period_s = float(sample_period_s)  # and a step the gearbox allows:
        self.tuning = tu = stable_tuning(tuning or EstimatorTuning(), model, y0, sample_period_s)
        self.antialias = None if antialias is None else AntiAliasFilter(  # (Hz, order)
            *antialias, 1.0 / self.sample_period_s)
        self.scale = np.concatenate((np.full(5, tu.position_scale_m),
                                     np.full(5, tu.velocity_scale_m_per_s)))
        self._spread_bound, self._state_bound = tu.coordinate_bound(), tu.state_bound()
        roles = tu.parameter_roles()
        self.parameter_names = [n for n, r in roles.items() if r != "fixed"]  # in state order
        self.parameter_index = {n: I_THETA + 1 + i for i, n in enumerate(self.parameter_names)}
        self._factor_columns = factor_columns(self.parameter_index)  # see scaled_constants
        self._consider = [self.parameter_index[n] for n in self.parameter_names
                          if roles[n] == "consider"]
        self.dim_x = dim_x = I_THETA + 1 + len(self.parameter_names)
        dt = tu.update_every_samples * self.sample_period_s
        self._filters = {
            "simplex": CachedSimplexSigmaPoints(dim_x, sqrt_method=robust_sqrt),
            "merwe": MerweScaledSigmaPoints(dim_x, tu.merwe_alpha, tu.merwe_beta,
                                            tu.merwe_kappa, sqrt_method=robust_sqrt),
        }
        self._filters = {k: BatchedUKF(dim_x, DIM_Z, dt, hx=None, fx=self._fx,
                                       points=PropagatedPoints(p))
                         for k, p in self._filters.items()}
        self.ukf = self._filters[tu.sigma_points]
        self._y0, self._pred_acc, self._rattle_left = np.array(y0, dtype=float), None, 0
        self._prior_clearance = lognormal_moments(
            tu.clearance_prior_m, 0.0, (tu.clearance_prior_std_m / tu.clearance_prior_m) ** 2,
            LN_MIN, PUBLISHED_LN_MAX)
        self._nominal = nominal_values(model.P, self.parameter_index)  # SI; ratios 1
        std = self.prior_std()
        # (value, std) of each uncertain parameter under its prior alone (closed forms, in
        # parameter_estimates' units): what is published while no data bounds them
        self._prior_parameters = {
            n: ((0.0, float(std[i])) if n in ANGLE_PARAMETERS else lognormal_moments(
                self._nominal[n], 0.0, float(std[i]) ** 2, -PARAMETER_LN_BOUND,
                PARAMETER_LN_BOUND)) for n, i in self.parameter_index.items()}
        self.counters = FilterCounters()
        self.process_noise = ProcessNoise(tu, dim_x, self.parameter_index, self._consider)
        self.reset()

    # -- construction ----------------------------------------------------------------------

    @classmethod
    def from_params(cls, params: SystemParams, input_torque_Nm: float, load_torque_Nm: float,
                    *, model: Model | None = None, tuning: EstimatorTuning | None = None,
                    sample_period_s: float = 1e-4, antialias: tuple[float, int] | None = None
                    ) -> VirtualSensor:
        """Start at the static equilibrium under the first torques, with the prior clearance
        and the nominal parameters of ``params``; ``tuning`` defaults to EstimatorTuning();
        ``antialias``: the accelerometers' anti-alias Butterworth (Hz, order), if any."""
        tuning = EstimatorTuning() if tuning is None else tuning
        model = build_model(params) if model is None else model
        y0 = static_equilibrium(model, input_torque_Nm, load_torque_Nm, tuning.clearance_prior_m)
        return cls(model, y0, tuning, sample_period_s=sample_period_s, antialias=antialias)

    def prior_std(self) -> np.ndarray:  # of every state (scaled coordinates, the logarithms)
        return prior_std(self.tuning, self.dim_x, self.parameter_index)

    def initial_covariance(self) -> np.ndarray:
        return np.diag(self.prior_std() ** 2)

    # -- the model through the filter's coordinates ------------------------------------------

    def clearances_of(self, theta: np.ndarray, ln_max: float = LN_MAX) -> np.ndarray:
        return self.tuning.clearance_prior_m * np.exp(np.clip(theta, LN_MIN, ln_max))

    def constants_of(self, sigmas: np.ndarray) -> np.ndarray:
        """The model's packed constants of every point (rows), with its parameter factors."""
        return scaled_constants(self.model.P, np.ascontiguousarray(sigmas),
                                self._factor_columns, PARAMETER_LN_BOUND)

    def _fx(self, sigmas: np.ndarray, dt: float, segs: np.ndarray) -> np.ndarray:
        """All sigma points across ``segs`` in one compiled call; keeps every point's
        accelerations at every sample for the update (``_pred_acc``), through the
        acquisition's low-pass if known (from the samples' moments too: ``twin.antialias``)."""
        m, tu = self.model, self.tuning
        ys = np.ascontiguousarray(sigmas[:, :N_STATE] * self.scale)
        mean = self.ukf.x[None, :]
        self._y_ref = np.ascontiguousarray(mean[0, :N_STATE] * self.scale)
        acc = np.empty((ys.shape[0], segs.shape[0], 4 if self.antialias is None else 12))
        step, shift = self.steps.step_s, np.zeros(N_STATE)
        applied = propagate_points(  # the reference from the prior mean, close to every point
            ys, self.constants_of(sigmas), self.clearances_of(sigmas[:, I_THETA]), segs,
            m.comp_p, m.comp_g, step, self._y_ref, self.constants_of(mean)[0],
            float(self.clearances_of(mean[:, I_THETA])[0]), tu.reference_max_step_s, acc,
            self._spread_bound, shift)
        if not applied and tu.reference_max_step_s > 0.0:
            self.counters.reference_skips += 1
            self._rattle_left = round(RATTLE_HOLD_S / max(float(segs[:, SEG_H].sum()), 1e-9))
        elif self._rattle_left:
            self._rattle_left -= 1
        self.counters.fine_step_cycles += step < tu.sigma_max_step_s
        self.steps.observe(shift, applied)  # and the step of the next (twin.step_control)
        if self.antialias is not None:
            acc = self.antialias.apply(acc, self.ukf.Wm)
        self._pred_acc = acc
        apply_sensor_states(acc, sigmas, self.parameter_index, PARAMETER_LN_BOUND)
        out = sigmas.copy()
        out[:, :N_STATE] = ys / self.scale
        self._contract(out)
        return out

    def _outputs(self, sigmas: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations (N, 4), derived outputs (N, N_AUX) at the end of ``seg``."""
        n = sigmas.shape[0]
        ys = np.ascontiguousarray(sigmas[:, :N_STATE] * self.scale)
        acc, aux = np.empty((n, 4)), np.empty((n, N_AUX))
        outputs_of_points(ys, self.constants_of(sigmas), self.clearances_of(sigmas[:, I_THETA]),
                          seg, self.model.comp_p, self.model.comp_g, acc, aux)
        return acc, aux

    # -- one cycle -----------------------------------------------------------------------------

    def _contract(self, points: np.ndarray) -> None:
        """Bound the propagated points' spread (``estimator_safety.contract_points``)."""
        ukf = self.ukf
        if points.shape[0] != ukf.Wm.size:
            return  # not the filter's own points (a lone state propagated)
        if contract_points(points, ukf.Wm, ukf.Wc, self._spread_bound / self.scale):
            self.counters.contractions += 1

    def _predict(self, segs: np.ndarray) -> bool:
        """The prior across ``segs``; False after a numerical failure (then re-inflated)."""
        ukf = self.ukf
        dt = float(segs[:, SEG_H].sum())
        self.offsets.predict(dt)
        x_keep, p_keep = ukf.x.copy(), ukf.P.copy()
        try:
            ukf.Q = np.zeros((self.dim_x, self.dim_x))
            ukf.process_noise_before = self.process_noise(dt, float(segs[0, SEG_W0]))
            base = ukf.points_fn.base
            if isinstance(base, CachedSimplexSigmaPoints):
                base.mirrored = self.tuning.alternate_simplex and self._cycles % 2 == 1
            ukf.predict(dt=dt, segs=segs)
            ukf.P = symmetric_positive(ukf.P)
            if not physical(ukf.x, ukf.P, self.scale, self._state_bound):
                raise FloatingPointError("non-finite or non-physical prior")
            return True
        except (np.linalg.LinAlgError, FloatingPointError, ValueError):
            # start again from the last good posterior, propagated alone, with a wide P
            self.counters.numerical_failures += 1
            ukf.points_fn.hold(None)
            self._advance_alone(x_keep, segs)
            ukf.x, ukf.P = x_keep, p_keep
            self._recover()
            ukf.x_prior, ukf.P_prior = ukf.x.copy(), ukf.P.copy()
            return False

    def _update(self, block: np.ndarray) -> None:
        """Every usable sample of the cycle, projected on the points' span (see module)."""
        ukf, tu, cnt = self.ukf, self.tuning, self.counters
        ok = self.channels.usable(block, usable_samples(block, tu.accel_limit_m_per_s2),
                                  self._pred_acc, ukf.Wm, self.noise_var)
        cnt.dead_channel_samples += int(np.sum(~ok[-1]))
        mask = ok.ravel()
        if (m := int(mask.sum())) == 0:
            return
        sig = np.sqrt(self.noise_var)
        n_pts = self._pred_acc.shape[0]
        # whitened: R = I, so the projection below keeps every sample's information
        hw = (self._pred_acc / sig).reshape(n_pts, -1)[:, mask]
        zw = (np.where(ok, block, 0.0) / sig).ravel()[mask]
        rows = None
        if tu.channel_offsets_free:  # in rattle the means as they are (see the tuning)
            hw, zw, rows = self.offsets.split(hw, zw, ok, mask, sig, bool(self._rattle_left))
        z, hz, e_perp, basis = project_on_span(hw, zw, ukf.Wm,
                                               None if rows is None else rows.basis)
        span = z.size
        r_diag = np.full(span, tempering(tu.startup_noise_inflation,
                                         self._count * self.sample_period_s, tu.startup_s))
        if rows is not None:
            # each channel's mean, less the offset's, noisier by what is not known of it
            basis = np.hstack([basis, rows.basis])  # what white noise loses (whiteness check)
            z, hz = np.append(z, rows.z), np.hstack([hz, rows.h])
            r_diag = np.append(r_diag, r_diag[0] + rows.var)
        dof = z.size
        ukf.update(z, R=np.diag(r_diag), hx=lambda _s: hz)
        nis = float(ukf.y @ ukf.SI @ ukf.y)
        ratio = nis / dof
        cnt.updates += 1
        cnt.samples_used += m
        if not self._recovering_left and tu.noise_adapt_rate > 0.0:
            # the residual outside the span is noise unless the model has lost the plant
            # at start much of the misfit is the state's, not the sensor's: capped
            capped = self._starting and self._cap_noise
            cap = tu.startup_noise_std_cap * tu.accel_noise_std_m_per_s2 if capped else np.inf
            adapt_noise_variance(self.noise_var, e_perp, ok, mask, span / m,
                                 tu.noise_adapt_rate, tu.noise_floor_m_per_s2 ** 2, cap * cap,
                                 0 if rows is None else 1)
        if not (self._recovering_left or self._starting) and dof < 0.5 * m:
            self.whiteness.add(e_perp, mask, ok.shape,
                               basis if tu.whiteness_span_correction else None)
        sane = physical(ukf.x, ukf.P, self.scale, self._state_bound)
        # while starting or recovering the state is known to be far off: a gate would keep it
        # there
        lost = self._recovering_left > 0 or self._starting
        gate = tu.nis_gate_ratio * (tu.recovery_gate_factor if lost else 1.0)
        if not sane or ratio > gate:
            # an outlier (or a filter gone astray): undo the update, keep the prior
            ukf.x, ukf.P = ukf.x_prior.copy(), ukf.P_prior.copy()
            cnt.rejected_updates += 1
            self._rejected_in_a_row += 1
            # counted at the usual gate: outliers are the gate's business, the
            # window's a filter whose updates pass while it has lost the plant
            self.monitor.add(tu.nis_gate_ratio)
            if self._rejected_in_a_row >= tu.max_rejections:
                self._recover()
        else:
            self._consider_step()
            self._rejected_in_a_row = 0
            self.monitor.add(ratio)
            if rows is not None and not (self._rattle_left or self._recovering_left):
                self.offsets.learn(rows, sig, (ukf.SI @ ukf.y)[span:], np.diag(ukf.SI)[span:])
            if (b := tu.parameter_bound_sigmas) > 0.0:
                clip_parameters(ukf.x, list(self.parameter_index.values()), self.prior_std(), b)
            ukf.P = symmetric_positive(ukf.P)
            self.log_likelihood += stacked_log_likelihood(nis, e_perp, ukf.S, self.noise_var, ok)
        if self._recovering_left > 0:
            self._recovering_left -= 1
        elif self.monitor.full and self.monitor.mean() > tu.nis_recover_ratio:
            # persistently far off although updates pass the gate: divergence
            self._recover()

    def _consider_step(self) -> None:
        if self._consider:
            ukf = self.ukf
            ukf.x, ukf.P = consider_update(ukf.x_prior, ukf.P_prior, ukf.K, ukf.S, ukf.y,
                                           self._consider)

    def _cycle(self, segs: np.ndarray, acc_block: np.ndarray, t_ns: int) -> np.ndarray:
        """Predict across ``segs``, update with all its samples; returns the posterior aux."""
        tu, cnt = self.tuning, self.counters
        if 0 < tu.restart_after_recoveries <= self.streak.count:
            self._restart(segs[0])
        self._use_points(self._points_for_cycle())
        cnt.wide_point_cycles += not self._starting and self.points_kind != tu.sigma_points
        t0 = time.perf_counter()
        predicted = self._predict(segs)
        t1 = time.perf_counter()
        cnt.predict_wall_s += t1 - t0
        if predicted:
            self._update(acc_block)
            self._watch_drift()
        cnt.update_wall_s += time.perf_counter() - t1
        return self._derived(segs[-1], t_ns)

    # -- outputs -----------------------------------------------------------------------------

    def health(self, evidence: Health | None = None) -> Health:
        """The ``evidence``'s health (None: now), ``degraded`` at least while the bands are
        held wide (``_held``), the clearance settles (``MismatchWindow``), a sensor is deaf."""
        h = self._evidence() if evidence is None else evidence
        doubt = self._held or self.mismatch.settling or self.channels.out.any()
        return Health.DEGRADED if h is Health.OK and doubt else h

    @property
    def _held(self) -> bool:  # the bands are what no data bounds (RATTLE_HOLD_S, MismatchWindow)
        return bool(self._rattle_left) or self.mismatch.lost

    def _evidence(self, of_updates: Health | None = None) -> Health:
        """What the innovations, steps, parameters and slow states' drift say of the filter
        now (``of_updates``: ``_evidence_of_updates()`` if known)."""
        if self._drifting:
            return Health.RECOVERING
        return self._evidence_of_updates() if of_updates is None else of_updates

    def _evidence_of_updates(self) -> Health:
        """``_evidence`` but for the drift test."""
        tu = self.tuning
        if self._recovering_left > 0 or self.settling.active or self._starting:
            return Health.RECOVERING
        if (self._rejected_in_a_row > 0 or self.monitor.mean() > tu.nis_degraded_ratio
                or self.whiteness.worst() > tu.residual_correlation_degraded
                or self.steps.unresolved):  # the model's prediction unsettled at any step
            return Health.DEGRADED
        i = list(self.parameter_index.values())
        drift = np.abs(self.ukf.x[i]) > tu.parameter_drift_sigmas * self.prior_std()[i]
        return Health.DEGRADED if drift.any() else Health.OK

    @property
    def noise_std_m_per_s2(self) -> np.ndarray:  # per channel (a_xp, a_yp, a_xg, a_yg)
        return np.sqrt(self.noise_var)

    def parameter_estimates(self, points: np.ndarray | None = None
                            ) -> dict[str, tuple[float, float]]:
        """(value, std) of each uncertain parameter in the state, SI (K_b in N/m^1.5, the
        support's x stiffness in N/m, c_m in N s/m, the gain as a factor, turns in rad): the
        unscented transform of exp(theta) (through ``points``, the posterior's points)."""
        ukf = self.ukf
        pts = ukf.points_fn.base.sigma_points(ukf.x, ukf.P) if points is None else points
        return parameter_moments(pts, self.parameter_index, self._nominal, ukf.Wm, ukf.Wc,
                                 PARAMETER_LN_BOUND, ANGLE_PARAMETERS)

    def _derived(self, seg: np.ndarray, t_ns: int) -> np.ndarray:
        """Unscented transform of the model's outputs (and the clearance) through (x, P)."""
        ukf, tu = self.ukf, self.tuning
        pts = ukf.points_fn.base.sigma_points(ukf.x, ukf.P)
        _, aux = self._outputs(pts, seg)
        mean, std = weighted_moments(aux, ukf.Wm, ukf.Wc)
        f = self.band_factor
        of_updates = self._evidence_of_updates()
        evidence = self._evidence(of_updates)
        # the lognormal's own moments, not the points': with ln c as wide as its prior (no
        # data can bound it in rattle) a few points' e^theta swung 12 +- 5 to 35 +- 107 um
        # from one cycle to the next; unclipped at LN_MAX (not 546 +/- 0.15 um)
        own = lognormal_moments(tu.clearance_prior_m, ukf.x[I_THETA], ukf.P[I_THETA, I_THETA],
                                LN_MIN, PUBLISHED_LN_MAX)
        own_std = math.hypot(own[1], tu.clearance_model_std_m)
        if not self._starting or self.settling.active:  # a restart's start counts
            # a drift alone is a filter still converging on the plant, not missing it
            self.mismatch.add(of_updates is not Health.OK, own[0], own_std)
        c = self._prior_clearance if self._held else (own[0], own[1] * f)
        mean, std = np.append(mean, c[0]), np.append(std * f, c[1])
        self.last_estimate = estimate_record(
            t_ns, mean, std,
            self._prior_parameters if self._held else {
                k: (v, sd * f) for k, (v, sd) in self.parameter_estimates(pts).items()},
            clearance_model_std_m=tu.clearance_model_std_m,
            center_distance_model_std_m=(tu.held_center_distance_std_m if self._held
                                         else tu.center_distance_model_std_m * f),
            nis=self.monitor.mean(), health=self.health(evidence).value,
            noise_std_m_per_s2=float(np.sqrt(self.noise_var.mean())),
            offsets=(self.offsets.mean, self.offsets.std) if tu.channel_offsets_free else None)
        self.settling.add(own[0], own_std, self._count * self.sample_period_s)
        return mean[:N_AUX]

    @property
    def state(self) -> np.ndarray:  # the mean model state, SI
        return self.ukf.x[:N_STATE] * self.scale

    @property
    def clearance_m(self) -> float:
        return float(self.clearances_of(self.ukf.x[I_THETA:I_THETA + 1])[0])

    # -- the Tracker protocol ------------------------------------------------------------------

    def process(self, segs: np.ndarray, t_ns: np.ndarray, accel: np.ndarray) -> TrackerOutput:
        segs = np.ascontiguousarray(segs, dtype=np.float64)
        accel = np.asarray(accel, dtype=np.float64)
        n, out, self.cycle_estimates = segs.shape[0], TrackerOutput(), []
        if self._cold and n > 0:
            self._presettle(segs[0])
            self._cold = False
        bounds = cycle_bounds(n, self.samples_wanted)
        with blas_on_one_thread():
            for i, j in zip(bounds[:-1], bounds[1:], strict=True):
                aux = self._cycle(segs[i:j], accel[i:j], int(t_ns[j - 1]))
                self._speed_rad_s = float(segs[j - 1, SEG_W0])
                self._count += j - i
                self._cycles += 1
                out.states.append(twin_state_from(t_ns[j - 1], aux, self.state,
                                                  self.last_estimate.bearing_clearance_m))
                self.cycle_estimates.append(self.last_estimate)
        out.estimate = self.last_estimate
        return out
