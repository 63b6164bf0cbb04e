"""How the virtual sensor starts, recovers, restarts and resumes (a part of
``twin.estimator.VirtualSensor``, which holds the filter these methods act on).

- ``reset``: from the prior, all learnt forgotten (a new plant, a new epoch);
- ``_recover``: re-inflate the covariance when the filter distrusts its estimate;
- ``_restart``: from the prior after recoveries back to back, keeping the noise learnt;
- ``resume``: after a hole in the data (a gap, shed blocks) the fast coordinates start
  again, the slow clearance and parameters keep their posterior, grown by their random walks
  over the hole: the hole says nothing about the bearing, so forgetting it would throw away
  seconds of convergence and read ``recovering`` for as long.
"""

from __future__ import annotations

import math

import numpy as np

from .estimator_channels import ChannelWatch
from .estimator_health import (
    MISMATCH_WINDOW_S,
    ClearanceSettling,
    MismatchWindow,
    NisMonitor,
    RecoveryStreak,
    ResidualWhiteness,
    SlowStateDrift,
)
from .estimator_offsets import ChannelOffsets
from .estimator_safety import carried_over, reinflated
from .layout import SEG_TIN0, SEG_TL0
from .model import N_STATE
from .parallel_kernels import propagate_points
from .signals import Estimate
from .simulation import static_equilibrium
from .step_control import SigmaStepControl
from .tracking import settling_segments

DIM_Z = 4
"""Measured channels: a_xp, a_yp, a_xg, a_yg."""
I_THETA = N_STATE
"""State index of ln(c / c_prior); the uncertain parameters follow it."""
DRIFT_RELEASE = 0.5
"""A drift read above ``EstimatorTuning.slow_drift_ratio`` holds until the ratio falls
below this share of it."""


class FilterLifecycle:
    """The starts of ``VirtualSensor`` (a mixin: it acts on the sensor's filter and
    settings)."""

    def reset(self, y0: np.ndarray | None = None) -> None:
        """Start from the prior at ``y0`` (None: the start state, settled open loop under the
        first inputs), forgetting all that was learnt."""
        y = self._y0 if y0 is None else np.asarray(y0, dtype=np.float64)
        x = np.zeros(self.dim_x)
        x[:N_STATE] = y / self.scale
        self.ukf.x, self.ukf.P = x, self.initial_covariance()
        self.ukf.x_prior, self.ukf.P_prior = x.copy(), self.ukf.P.copy()
        self._y_ref, tu = y.copy(), self.tuning
        if self.antialias is not None:  # a filter at rest again, on the next first sample
            self.antialias.reset()
        self.monitor = NisMonitor(tu.nis_window_updates)
        self.whiteness = ResidualWhiteness(tu.nis_window_updates)
        self.noise_var = np.full(DIM_Z, tu.accel_noise_std_m_per_s2 ** 2)
        self.offsets = ChannelOffsets(DIM_Z, tu.accel_offset_prior_std_m_per_s2,
                                      tu.accel_offset_walk_m_per_s2_per_sqrt_s)
        self.channels = ChannelWatch(DIM_Z, on_out=self._recover)
        self._cap_noise = True  # while starting (see EstimatorTuning.startup_noise_std_cap)
        self.log_likelihood = 0.0
        self._rejected_in_a_row = self._recovering_left = 0
        self.streak = RecoveryStreak(2 * tu.recovery_updates)
        self.settling = ClearanceSettling(tu.restart_settle_s, tu.nis_window_updates)
        self._count = self._cycles = self._rattle_left = 0
        self._speed_rad_s = 0.0  # the last cycle's (samples_wanted)
        self.mismatch = MismatchWindow(round(
            MISMATCH_WINDOW_S / (tu.update_every_samples * self.sample_period_s)))
        self.steps = SigmaStepControl(  # fine while starting; needs the reference's shift
            tu.sigma_max_step_s, tu.sigma_refine_shift_m * (tu.reference_max_step_s > 0.0),
            tu.sigma_refine_hold_cycles,
            round(tu.startup_s / (tu.update_every_samples * self.sample_period_s)))
        cycle_s = tu.update_every_samples * self.sample_period_s
        self.drift = SlowStateDrift(round(tu.slow_drift_window_s / cycle_s),
                                    round(tu.slow_drift_min_s / cycle_s), self.dim_x - I_THETA)
        self._drift_ratio, self._drifting = 0.0, False
        """The slow states' drift ratio, and whether it reads a drift (``_watch_drift``)."""
        self._cold = y0 is None and tu.presettle_s > 0.0
        self.last_estimate: Estimate | None = None
        self.cycle_estimates: list[Estimate] = []
        """The estimates of every cycle of the last ``process`` call (one per state)."""

    def resume(self, gap_s: float) -> None:
        """Go on after ``gap_s`` of data not seen (a hole in the input, shed blocks): the
        coordinates start again as after ``reset`` (settled under the next inputs, with the
        start-up's fine step and tempered updates); the clearance and the parameters keep
        their posterior, grown by their walks over the gap (``carried_over``), and the noise
        learnt is kept (capped while starting only if within the cap)."""
        x_old, p_old, noise_var = self.ukf.x.copy(), self.ukf.P.copy(), self.noise_var
        keep, tu = (self.last_estimate, self.log_likelihood, self.mismatch,
                    self.offsets, self.channels), self.tuning
        self.reset()
        if not (np.isfinite(x_old).all() and np.isfinite(p_old).all()):
            return
        walk_var = np.diag(self.process_noise(max(gap_s, 0.0), 0.0))[I_THETA:]
        ukf = self.ukf
        ukf.x, ukf.P = carried_over(ukf.x, ukf.P, x_old, p_old, I_THETA, walk_var,
                                    self.prior_std()[I_THETA:] ** 2)
        ukf.x_prior, ukf.P_prior = ukf.x.copy(), ukf.P.copy()
        self.last_estimate, self.log_likelihood, self.mismatch, self.offsets, self.channels = keep
        cap = tu.startup_noise_std_cap * tu.accel_noise_std_m_per_s2
        self.noise_var, self._cap_noise = noise_var, bool(np.all(noise_var <= cap * cap))

    def _recover(self) -> None:
        """Distrust the estimate: re-inflate P, the parameters' variances capped at priors
        and the coordinates' at the largest mean allowed (``state_bound``): no std wider
        than the gearbox."""
        tu, ukf = self.tuning, self.ukf
        ukf.P = reinflated(ukf.P, tu.recovery_inflation, I_THETA,
                           self.prior_std()[I_THETA:] ** 2,
                           (self._state_bound / self.scale) ** 2)
        self._recovering_left, self._rejected_in_a_row = tu.recovery_updates, 0
        self.monitor.clear()
        self.drift.clear()
        self.counters.recoveries += 1
        self.streak.add(self.counters.updates)

    def _restart(self, seg: np.ndarray) -> None:
        """Start again from the prior, settled under ``seg``'s inputs, keeping the likelihood
        and the noise learnt (then uncapped: a misfit that outlived a start is no start's)."""
        keep = (self.last_estimate, self.log_likelihood, self.noise_var, self.mismatch,
                self.offsets)
        c = self.tuning.clearance_prior_m
        self.reset(static_equilibrium(self.model, seg[SEG_TIN0], seg[SEG_TL0], c))
        (self.last_estimate, self.log_likelihood, self.noise_var, self.mismatch,
         self.offsets) = keep
        self._cap_noise = False
        starts = self.tuning.restart_starts
        if starts:
            name, sigmas = starts[self.counters.restarts % len(starts)]
            if name in self.parameter_index:
                i = self.parameter_index[name]
                self.ukf.x[i] = sigmas * self.prior_std()[i]
        self._presettle(seg)
        self.settling.start()
        self.counters.restarts += 1

    def _watch_drift(self) -> None:
        """After an update, the slow states' martingale test (``SlowStateDrift``); health
        reads ``recovering`` while it reads a drift. A diagnostic only: the estimate is the
        filter's as before. Growing the slow states' variances by the ratio on a drift (once
        per 0.2 s) converged faster at 300 rpm with K_b x1.2, but the inflated variance the
        next updates took off then let the test pass a drift that went on: with K_b x1.25 it
        read ``ok`` 2 sigma off 28 % of the time. Not while starting, recovering or in
        rattle, where the covariance changes by other means than the updates."""
        tu, ukf = self.tuning, self.ukf
        if tu.slow_drift_ratio <= 0.0:
            return
        if self._starting or self._recovering_left or self._rattle_left:
            self.drift.clear()
            self._drift_ratio, self._drifting = 0.0, False
            return
        i = slice(I_THETA, None)
        self.drift.add(ukf.x[i], ukf.P_prior[i, i] - ukf.P[i, i])
        self._drift_ratio = r = self.drift.ratio()
        # with hysteresis: at 300 rpm with K_b x1.2 the ratio dipped to 3.1-3.9 for a cycle
        # or two between readings of 5-8 while the centre distance stayed 2.0-2.2 sigma off
        hi = tu.slow_drift_ratio
        self._drifting = r > hi or (self._drifting and r > DRIFT_RELEASE * hi)

    @property
    def band_factor(self) -> float:
        """Factor on the published sigmas: sqrt of the slow states' drift ratio where it
        exceeds 1 (``SlowStateDrift``), else 1. A ratio r says the slow states moved r
        times further than their covariance allowed: the filter is overconfident, and not
        only in them, since the fast states carry what the slow ones got wrong (at 300 rpm
        with K_b x1.2 the centre distance's sigma has no part from the slow states at all,
        yet it was 2 sigma off 22 % of the time). It widens the centre distance's model error
        too (``center_distance_model_std_m``), the larger part of its band: at 4500 rpm with a
        5 um clearance a drift ratio of 11 stood beside a centre distance 0.2 um off at a
        0.083 um sigma for 0.5 s (2-sigma coverage 87 %). The estimates themselves are
        unchanged."""
        return math.sqrt(self._drift_ratio) if self._drift_ratio > 1.0 else 1.0

    def _advance_alone(self, x: np.ndarray, segs: np.ndarray, step_s: float | None = None
                       ) -> None:
        """The filter state ``x`` (its coordinates, in place) open loop across ``segs`` at
        ``step_s`` (None: the fine step), with its own clearance and parameters."""
        tu, m = self.tuning, self.model
        step = step_s or tu.reference_max_step_s or tu.sigma_max_step_s
        ys = np.ascontiguousarray(x[None, :N_STATE] * self.scale)
        propagate_points(ys, self.constants_of(x[None, :]), self.clearances_of(x[None, I_THETA]),
                         segs, m.comp_p, m.comp_g, step, ys[0].copy(), m.P, 0.0, 0.0,
                         np.empty((1, segs.shape[0], 4)))
        x[:N_STATE] = ys[0] / self.scale

    def _presettle(self, seg: np.ndarray) -> None:
        """Run the start state open loop under ``seg``'s initial inputs, ending at its angle."""
        tu = self.tuning
        self._advance_alone(self.ukf.x, settling_segments(seg, tu.presettle_s),
                            tu.sigma_max_step_s)

    # -- the sigma points of each phase ----------------------------------------------------

    def _use_points(self, kind: str) -> None:
        """Switch to the filter of another sigma-point set, carrying the state over."""
        new, old = self._filters[kind], self.ukf
        if new is not old:
            new.x, new.P = old.x.copy(), old.P.copy()
            new.x_prior, new.P_prior = old.x_prior.copy(), old.P_prior.copy()
            self.ukf = new

    @property
    def points_kind(self) -> str:
        return next(k for k, f in self._filters.items() if f is self.ukf)

    @property
    def _starting(self) -> bool:
        return self._count * self.sample_period_s < self.tuning.startup_s

    @property
    def samples_wanted(self) -> int:
        """Samples the next cycle takes: ``update_every_samples``, times
        ``EstimatorTuning.long_cycle_factor`` once settled on the narrow points above
        ``long_cycle_min_rpm``; the loop hands over that many at once when they are ready."""
        tu = self.tuning
        settled = not (self._cold or self._starting or self._recovering_left or self._drifting
                       or self._rattle_left or self.streak.count or self.settling.active)
        fast = abs(self._speed_rad_s) * 30.0 / math.pi >= tu.long_cycle_min_rpm
        narrow = self.points_kind == tu.sigma_points
        factor = tu.long_cycle_factor if settled and fast and narrow else 1
        return factor * tu.update_every_samples

    def _points_for_cycle(self) -> str:
        """The start-up's points, then the clearance posterior's (``EstimatorTuning.
        settled_points``); in rattle, where the prior is published, the cheap set."""
        tu = self.tuning
        if self._starting:
            return tu.startup_sigma_points
        if self._rattle_left:
            return tu.sigma_points
        return tu.settled_points(math.sqrt(max(float(self.ukf.P[I_THETA, I_THETA]), 0.0)),
                                 self.ukf is self._filters[tu.wide_sigma_points])
