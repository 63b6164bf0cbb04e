"""Settings of the UKF virtual sensor (twin/estimator.py), apart from the plant's parameters.

A parameter set (``twin.params.SystemParams``) describes a gearbox; this describes how the
filter watches one. It is passed where it is used, ``VirtualSensor.from_params(params,
tuning=...)``, so that recordings' ``true_parameters.json`` carries physics only.

Uncertain parameters. Besides the bearing clearance, the filter knows that a real gearbox
differs from its catalogue values. Each of them has a role:

- ``estimate``: augmented to the UKF state as ln(value / nominal), with a Gaussian prior of
  std ``*_ln_std`` and a slow random walk; the accelerometers update it.
- ``consider``: in the state with its prior, but never updated (Schmidt's consider filter):
  its mean stays nominal and its variance stays the prior's, while its cross-covariance makes
  the other states (the clearance) carry its uncertainty instead of being biased by it.
- ``fixed``: the nominal value, no uncertainty (fewer sigma points).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .estimator_sensor import ANGLE_PARAMETERS

PARAMETER_ROLES = ("estimate", "consider", "fixed")
UNCERTAIN_PARAMETERS = ("hertz_constant", "support_stiffness", "mesh_damping", "ste_amplitude",
                        "bearing_damping", "support_damping", "sensor_gain",
                        "sensor_turn_pinion", "sensor_turn_gear", "support_anisotropy")
"""The parameters the filter may carry (in state order after ln c): the driving bearing's
Hertz constant K_b (Table 2, Eq. 20), the driven support's stiffness (k_y, and k_x with
it), the mesh damping c_m (Appendix B), the amplitude e_a of the static transmission
error (Eq. 26), the driving bearing's damping c_b (Table 2, used as c_xp = c_yp), the
driven support's damping c_x = c_y (one common factor), the accelerometers' common gain and
the turn of each gear's x-y sensor pair (``twin.estimator_sensor``), and the support's
anisotropy k_x / k_y (last: added after the others, so that their states keep their order)."""


STATE_BOUND_FACTOR = 20.0
"""A filter mean beyond this many ``max_position_std_m`` / ``max_velocity_std_m_per_s`` is
refused: 1 mm and 10 m/s, seven times the static deflection (about 143 um) and five times the
fastest vibration (double-sided rattle at 6000 rpm, about 2 m/s). At 100 (5 mm) a start in
rattle at 6000 rpm let the mean wander 2.9-6.9 mm off the gear centres; at 20, 0.3-1.05 mm
(the CPU decides: chaos)."""


@dataclass(frozen=True)
class EstimatorTuning:
    """Settings of the UKF virtual sensor; the defaults are the benchmarks'."""

    sigma_points: str = "simplex"
    """Steady-state points: ``simplex`` (n + 1: the stepper's cost is per point) or
    ``merwe`` (2 n + 1)."""
    alternate_simplex: bool = True
    """Reflect the simplex points through the mean on every other prediction
    (``CachedSimplexSigmaPoints.mirrored``): the simplex's third-moment error in the predicted
    samples then alternates in sign instead of biasing the clearance. Without it, cycles of
    100 samples with a 1.0 m/s^2 sensor biased the clearance by 0.5 um (2-sigma coverage
    0.06); Merwe's symmetric points (twice as many) did not."""
    startup_sigma_points: str = "merwe"
    """Points while the uncertainty is large (for ``startup_s`` after a reset): filterpy's
    simplex puts one point sqrt(n) std out along the last direction, which at start-up led
    the first updates astray; Merwe's symmetric points do not."""
    startup_s: float = 0.3
    """Data time after a reset on ``startup_sigma_points``."""
    wide_sigma_points: str = "merwe"
    """Settled points while the clearance's posterior is wide (``wide_clearance_ln_std``).
    The simplex's n + 1 equal-weight points lie sqrt(n), about 4 std, out (rms); a
    noisier or less informative sensor widens the posterior of ln c and of the Hertz
    constant along their confounding ridge, and over 4 std its curvature biases the mean
    while the std stays small. With the plant equal to the model (truth 17 um, 4 s), on the
    simplex: 2-sigma coverage of the clearance 96-100 / 84-91 / 68-94 / 40-88 % at 3500 rpm
    with a 1.0 / 1.5 / 2.0 / 3.0 m/s^2 sensor, and 85 / 37 / 17 % at 1000 rpm with 0.3 /
    0.5 / 1.0 m/s^2, with health ``ok`` for 4-83 % of the estimates while off; on Merwe's
    points (alpha 0.5: 2 std out) 99-100 % in every one, 17.02 +- 0.35 um at 1000 rpm and
    1.0 m/s^2. They cost twice the points' propagation."""
    wide_clearance_ln_std: float = 0.0065
    """Own std of ln c (the relative std of the clearance, without its model error) above
    which the settled filter moves to ``wide_sigma_points`` (0: never). Measured on the
    simplex: 0.0027 / 0.0046 / 0.0058 at 3500 rpm and 0.1 / 0.3 / 0.5 m/s^2 and 0.0047 at
    1000 rpm and 0.1 m/s^2, all covered; 0.0077 and up in the cases above."""
    narrow_clearance_ln_std: float = 0.0055
    """Own std of ln c below which it moves back to ``sigma_points``. Merwe's points give a
    larger std than the simplex for the same data (0.0051 against 0.0047 at 1000 rpm), so
    this sits between that and ``wide_clearance_ln_std``: no switching back and forth."""
    startup_noise_inflation: float = 1e4
    """Factor on R at a reset, decaying geometrically to 1 over ``startup_s`` (a tempered
    start: the first updates, while the prior is far wider than the unscented linearisation
    holds, only move the state part of the way; without it a 10 ms cycle at 3500 rpm
    collapsed the clearance to 0.5 um within 50 ms)."""
    merwe_alpha: float = 0.5
    merwe_beta: float = 2.5
    """2.5 rather than the Gaussian 2: with alpha 0.5 the central covariance weight
    1 - 1/alpha^2 + 1 - alpha^2 + beta is then positive (0.25), so that every predicted
    covariance is positive semi-definite even where the points spread far beyond the
    linear range (start-up, tooth rattle)."""
    merwe_kappa: float = 0.0
    update_every_samples: int = 100
    """Accelerometer samples per predict/update cycle (each block is cut into cycles of about
    this many, as equal as may be; a cycle never spans two blocks); every sample of the cycle
    enters its update (stacked, projected on the sigma points' span: see
    ``twin.estimator``). One cycle per 100-sample block: 40 took 1.5x as long end to end for
    the same accuracy. (Before
    ``alternate_simplex``, 100 biased the clearance by 0.5 um with a 1.0 m/s^2 sensor.)"""
    long_cycle_factor: int = 2
    """Cycles of this many times ``update_every_samples`` once the filter has settled on its
    narrow points (not starting, recovering, drifting or in rattle) above
    ``long_cycle_min_rpm``: the loop then hands it two 100-sample blocks at once
    (``TwinLoop``, ``samples_wanted``), which halves the per-cycle work (update, outputs, the
    loop's Python) against the data; the points' propagation, the most of it, costs the
    same per sample. 1: never. A factor, so that shorter cycles asked for (1 ms ones in
    rattle, docs/known-limits.md) stay short relative to what was asked. The windows given
    in seconds (``MISMATCH_WINDOW_S``, ``slow_drift_window_s``) are counted in cycles of
    ``update_every_samples``, so on long cycles they span twice their time; the benches
    (docs/bench_mismatch.md) were measured so."""
    long_cycle_min_rpm: float = 2500.0
    """Below this speed the cycles stay short: on 20 ms cycles at 300 rpm with K_b x1.2 the
    filter read ``ok`` while more than 2 sigma off 62-78 % of the time (0 % on 10 ms cycles),
    where the weak mesh excitation leaves the clearance and K_b on a curved ridge that one
    update of twice the samples linearises worse."""
    sigma_max_step_s: float = 100e-6
    """RK4 step of the sigma points (one per 10 kHz sample, plus the contact cuts). Their
    common discretisation error is removed by the reference (``reference_max_step_s``); what
    the coarse step leaves is in the differences between points, the sensitivities. 100 us
    against 50 us (bench/bench_estimator.py --mismatch, 3500 rpm): the same clearance within
    0.05 um and the same coverage, at 0.7x the cost of the points. Halved where the
    reference's shift asks for it (``sigma_refine_shift_m``) and while starting."""
    sigma_refine_shift_m: float = 0.6e-6
    """Halve the points' step while the reference's shift over a cycle at ``sigma_max_step_s``
    exceeds this (``twin.step_control``; 0: never). At 100 us the shift stays below 0.4 um
    from 300 to 3500 rpm and is 1.0-1.4 um at 4500 rpm, where the halved step is needed."""
    sigma_refine_hold_cycles: int = 50
    """Calm cycles on the halved step before the full one is tried again (doubling, up to
    64-fold, each time the try fails at once)."""
    reference_max_step_s: float = 1e-4 / 12
    """Finer step of a reference trajectory from the prior mean (defect correction of the
    states and of every sample's accelerations); 0 disables it. Its own error is in every
    point's accelerations: with a 33 mm bore and the plant equal to the model, 12.5 us left
    a coloured residual (lag-1 autocorrelation 0.40, health ``degraded`` throughout and
    ``twin calibrate``'s check failing on a right fit); 10 us 0.09-0.16. Since the stepper
    predicts switches to second order (its error now smooth and fourth order, against a
    plant that is itself five times more exact), 10 us gives 0.22-0.25 there, 9.1 us 0.23,
    8.3 us (twelve steps a sample) 0.12 and 7.7 us 0.09
    (tests/unit/twin/test_estimator.py). 8.3 against 10 us costs 2-3 % of a cycle's
    propagation on two threads (the reference runs beside the points)."""
    position_scale_m: float = 1e-6
    velocity_scale_m_per_s: float = 1e-3
    clearance_prior_m: float = 10e-6
    clearance_prior_std_m: float = 10e-6
    """Std of the clearance prior: a relative std of 1 on ln(c)."""
    clearance_walk_per_sqrt_s: float = 0.04
    """Random walk of ln(c) (wear, and the model's own errors along a speed change)."""
    clearance_model_std_m: float = 0.15e-6
    """The twin's own model error as a clearance std, added in quadrature to the filter's:
    with the plant equal to the model, the twin's coarser steps (100 / 12.5 us against the
    plant's 5 us; measured before the 10 us reference) move the clearance estimate by up to
    about 0.3 um at 3500 rpm, a bias the noise-only posterior does not know of
    (bench/bench_estimator.py)."""
    center_distance_model_std_m: float = 0.08e-6
    """The same for the centre distance. With the plant equal to the model its error is a
    slowly varying bias, against a noise-only std of 0.03 um: 0.01-0.04 um at steady 1000,
    1500, 2000 and 3500 rpm, but -0.07 to -0.14 um at 2500, 2800 and 3000 rpm and along a
    1000-3500 rpm run-up (there 2-sigma coverage fell to 20-50 % with 0.04 um, health ok). It is
    the fine step's: a 5 us reference removes it at 2800 rpm."""
    held_center_distance_std_m: float = 120e-6
    """The centre distance's model error while the twin publishes what no data bounds (tooth
    rattle, ``RATTLE_HOLD_S``; a model that misses the plant, ``MISMATCH_WINDOW_S``): the
    twin's largest measured error in rattle, 120 um RMS at light load (3500 rpm, 20 N m,
    truth 17 um, second half of 4 s: its own centre distance uncorrelated with the plant's,
    corr 0.08, 61 um below it on average); 77-85 um at 6000 rpm (seven 4 s drives, truths
    8 and 17 um), 50 um after the load step down. At 85 um, the 6000 rpm error alone, light
    load was covered 86 % (bench/bench_estimator.py --speeds); before that it was the bound
    on the points' spread, sqrt 2 x ``max_position_std_m`` (71 um): 88 % on the drive of
    the unit test, 90-92 % in bench_mismatch."""
    hertz_constant: str = "estimate"
    hertz_constant_ln_std: float = 0.4
    """Prior std of ln(K_b / K_b nominal): about -33 / +50 %."""
    hertz_constant_walk_per_sqrt_s: float = 0.002
    support_stiffness: str = "estimate"
    support_stiffness_ln_std: float = 0.26
    """Prior std of ln(k_y / k_y nominal) of the driven support (k_x moves with it): about
    +/-30 %."""
    support_stiffness_walk_per_sqrt_s: float = 0.002
    support_anisotropy: str = "estimate"
    support_anisotropy_ln_std: float = 0.25
    """Prior std of ln of the support's k_x / k_y against the nominal ratio: about -22 /
    +28 %. A housing, its feet and its foundation are seldom as stiff across as up and down.
    With one common factor, a plant whose k_x alone was x0.6 or x1.5 (3500 rpm, 4 s) held
    the clearance on its prior for all 4 s (health ``recovering`` 94 %): the factor stayed
    near 1 and the misfit went into the noise estimate (3-6 m/s^2 against 0.1). Estimated,
    both end within 0.02 um, 100 % covered, locked within 0.2 s; k_y alone x0.6 or x1.5
    within 1.1 s."""
    support_anisotropy_walk_per_sqrt_s: float = 0.002
    mesh_damping: str = "estimate"
    mesh_damping_ln_std: float = 0.26
    """Prior std of ln(c_m / c_m nominal): about +/-30 %. The damping is strongly
    identifiable (the mesh mode's decay is in every cycle's samples), so it is estimated: as a
    consider parameter its +/-30 % spread the points' predicted samples 100-fold beyond the
    noise, past where the unscented linearisation holds."""
    mesh_damping_walk_per_sqrt_s: float = 0.002
    ste_amplitude: str = "estimate"
    ste_amplitude_ln_std: float = 0.26
    """Prior std of ln(e_a / e_a nominal), the static transmission error's amplitude (Eq. 26):
    about +/-30 %. It sets the mesh excitation that every sample shows."""
    ste_amplitude_walk_per_sqrt_s: float = 0.002
    bearing_damping: str = "estimate"
    bearing_damping_ln_std: float = 0.25
    """Prior std of ln(c_b / c_b nominal), the driving bearing's viscous damping (Table 2:
    512.64 N s/m, about 0.5 % of critical): about -22 / +28 %. A catalogue gives no damping,
    and lubricant and temperature move it by factors. It sets the bearing modes' resonant
    amplitude, so it is identifiable; fixed at the nominal, a plant with twice or half of it
    held the clearance on its prior (health ``recovering`` 97 %); estimated, c_b x0.5 and x2
    end within 0.02 um of the truth, 100 % covered (x3, 4.4 sigma out, is held on the prior,
    ``degraded``). A wider prior spreads the start-up's points past the linear range: at 0.35
    or 0.5 a plant with K_b x0.8 restarted and held its prior for 1.5 s."""
    bearing_damping_walk_per_sqrt_s: float = 0.002
    support_damping: str = "estimate"
    support_damping_ln_std: float = 0.25
    """Prior std of ln(c / c nominal) of the driven support's damping c_x = c_y (not in the
    paper: 512.64 N s/m, the bearing's): about -22 / +28 %. As with the bearing's, fixed at
    the nominal a plant with twice or half of it held the clearance on its prior."""
    support_damping_walk_per_sqrt_s: float = 0.002
    sensor_gain: str = "fixed"
    sensor_gain_ln_std: float = 0.05
    """Prior std of ln(gain) of the accelerometers after the twin's sensor corrections: +/-5 %
    for an uncalibrated sensor (a datasheet's sensitivity tolerance). Fixed by default: at
    3500 rpm the estimated gain is found to 0.1 % and the clearance stays put, but at
    1000 rpm, in the state in any role (estimate or consider, prior 2 or 5 %), it settled
    3 % off together with the damping and support (a common scale of the response) and the
    clearance went 1-2 um off with health ``ok``. ``twin calibrate`` fits it instead. Estimated
    together with the support's anisotropy, a 4 % gain with turned pairs (3500 rpm) settled
    at 1.0375 +- 0.00003 and the twin held the clearance's prior (health ``recovering``);
    with the anisotropy fixed it found 1.0400: estimate the gain only with
    ``support_anisotropy="fixed"``."""
    sensor_gain_walk_per_sqrt_s: float = 0.0
    sensor_turn_pinion: str = "estimate"
    sensor_turn_pinion_std_rad: float = 0.05
    """Prior std of the turn of the pinion's x-y sensor pair about its axis (about 3 degrees:
    a hand-mounted sensor). Angles, not logarithms: ``*_std_rad``."""
    sensor_turn_pinion_walk_per_sqrt_s: float = 0.0
    sensor_turn_gear: str = "estimate"
    sensor_turn_gear_std_rad: float = 0.05
    sensor_turn_gear_walk_per_sqrt_s: float = 0.0
    accel_noise_std_m_per_s2: float = 0.2
    """Initial measurement noise std per channel; the filter then estimates it from the part
    of each cycle's residual that no state can explain (``noise_adapt_rate``)."""
    noise_adapt_rate: float = 0.12
    """Weight of each cycle's noise estimate in its running mean (0 keeps R fixed)."""
    noise_floor_m_per_s2: float = 0.02
    """Lower bound of the estimated noise std (the model's own discretisation error)."""
    startup_noise_std_cap: float = 8.0
    """While starting (``startup_s`` after a reset; not after a restart, which keeps the
    noise it learnt) the estimated noise std rises to at most this factor times
    ``accel_noise_std_m_per_s2`` (1.6 m/s^2 by default); it adapts freely afterwards. At
    start much of the misfit is the state's: with an STE 1.25 times the nominal and the twin
    equal to the plant, learning it all as noise drove the std from 0.2 to 7.5 m/s^2 within
    0.3 s, and the filter, deaf, lost the plant (clearance coverage 83 %, three recoveries
    and a restart); capped, coverage 100 % from 0.45 s. A cap of 2-4 was too tight where the
    misfit stays (tooth rattle at 6000 rpm: the mean went 3 mm off within 0.2 s; under 1 mm
    with 8, as uncapped)."""
    process_accel_std_m_per_s2: float = 0.01
    """Unmodelled force per unit mass on each coordinate at ``process_reference_rpm``, as white
    noise over one cycle (injected at the cycle's start, so the samples see it)."""
    process_reference_rpm: float = 3500.0
    process_speed_exponent: float = 2.0
    """The unmodelled force grows as (speed / reference)^exponent above the reference speed:
    the mesh excitation grows with the square of the speed, and at 6000 rpm the teeth
    separate most of the time and the vibration does not repeat."""
    presettle_s: float = 0.3
    """Open-loop run of the start state under the first block's inputs, on the points' step
    (``sigma_max_step_s``; the fine one took 6x as long for a start 0.3 um away at 3500 rpm,
    against the prior's 20 um, 0.6 at 4500); 0 disables it."""
    initial_position_std_m: float = 2e-5
    initial_velocity_std_m_per_s: float = 0.01
    max_position_std_m: float = 50e-6
    max_velocity_std_m_per_s: float = 0.5
    """Bounds of the coordinates' stds (a gear centre's vibration at the mesh frequency
    stays within tens of micrometres): see ``VirtualSensor._contract``. They bound two more
    things (``coordinate_bound``): the reference's fine-minus-coarse shift over a cycle,
    beyond which its correction is skipped (``parallel_kernels.propagate_points``; from 300
    to 3500 rpm it stays below 1.6 um and 0.016 m/s, with single cycles of 14 um and
    0.18 m/s along a run-up where the coarse step misses a contact and the correction is
    right; in tooth rattle at 6000 rpm it is 100-260 um and 0.3-0.7 m/s a cycle, and
    corrected it threw the mean metres off), and, 100 times over (5 mm, 50 m/s), the filter's
    mean: beyond that no state of a gearbox, a prior or posterior there is refused."""
    nis_window_updates: int = 40
    """Updates in the windowed NIS ratio (NIS over its degrees of freedom: 1 when the filter is
    consistent): 0.4 s of data at 100 samples a cycle. ``max_rejections`` and
    ``recovery_updates`` are counted in updates too (0.08 s and 0.4 s), and
    ``noise_adapt_rate`` weighs one update (a time constant of about 80 ms)."""
    nis_gate_ratio: float = 4.0
    """A single update whose NIS ratio exceeds this is rejected (chi-square with ~15 dof:
    p ~ 1e-7)."""
    nis_degraded_ratio: float = 1.6
    """Health is ``degraded`` while the windowed NIS ratio exceeds this."""
    residual_correlation_degraded: float = 0.2
    """Health is ``degraded`` while the windowed lag-1 autocorrelation of the residual no
    state explains exceeds this in magnitude on any channel (``ResidualWhiteness``: white
    sensor noise gives about 0, -0.03..-0.09 before ``whiteness_span_correction``; a model
    that misses the plant 0.3 and more)."""
    whiteness_span_correction: bool = True
    """Take off the whiteness check what white noise reads once the span is out
    (``estimator_health.white_noise_lag1``); white noise then reads about 0 at any cycle
    length. Without it: -0.02 to -0.04 at 100-sample cycles; on 20-sample blocks from a
    DAQ (3500 rpm, plant equal to the model, tracked to 0.02 um) -0.13 to -0.20, health
    ``ok`` only 45 % of the time and the prior published (tests/unit/twin/test_estimator.py
    ``test_short_blocks_from_a_daq_are_white_and_ok``); at 10-sample cycles (6000 rpm)
    -0.17 to -0.22."""
    channel_offsets_free: bool = True
    """Learn an offset per accelerometer channel (a sensor bias, its thermal drift, gravity
    on a DC-coupled sensor) instead of assuming none (``twin.estimator_offsets``): each
    channel's mean over a cycle enters the update less the offset learnt, noisier by its
    uncertainty. Without it (3500 rpm, plant equal to the model, 0.5 m/s^2 on every channel)
    health read ``degraded`` 90 % of the time and the twin published its prior, unless
    ``twin calibrate`` had fitted the bias. The offsets are not learnt in rattle nor while
    recovering (the model's means are not the plant's there); in rattle the means count
    less the offsets learnt, with no variance added (dropped there, a start in rattle at
    6000 rpm published centres 4 mm off)."""
    accel_offset_prior_std_m_per_s2: float = 10.0
    """Prior std of each channel's offset: gravity on a DC-coupled sensor, or a bias."""
    accel_offset_walk_m_per_s2_per_sqrt_s: float = 1e-3
    """Random walk of the offsets (thermal drift)."""
    nis_recover_ratio: float = 4.0
    """A windowed NIS ratio above this re-inflates the covariance (``recovering``)."""
    parameter_drift_sigmas: float = 3.0
    """Health is ``degraded`` while an estimated parameter lies this many prior stds from its
    nominal value: the model no longer describes the gearbox within its priors."""
    parameter_bound_sigmas: float = 4.0
    """No update leaves an estimated parameter's mean further than this many prior stds from
    its nominal value (the mean is clipped there, its covariance kept; 0: unbounded). Early in
    a start the dampings took up a stiffness's misfit: with K_b x0.7 (3500 rpm,
    uncalibrated) the bearing's damping ran to +8.7 prior sigma and the support's to +2.8
    within 0.2 s, the filter recovered and restarted, and locked at 2.6 s; bounded at 4, at
    1.2 s without a restart, and the 800 rpm driven support x0.8 at 2.65 s instead of 3.9.
    A plant beyond it (bearing damping x4, 5.5 sigma) still reads ``degraded`` and holds its
    prior: the bound lies above ``parameter_drift_sigmas``, which it must."""
    slow_drift_ratio: float = 4.0
    """Health reads ``recovering`` while the martingale test of the slow states
    (``estimator_health.SlowStateDrift``) is above this ratio; 0: off. The start-up can leave
    a parameter far off at a posterior sigma that lets it relax only slowly. Measured,
    uncalibrated, 300 rpm: K_b x1.2 (x1.25) put the centre distance more than 2 sigma off at
    health ``ok`` 22 % (28 %) of the time after 1 s; with the test, never, ``ok`` 10 % (17 %)
    instead of 72 % (53 %) while it converges. On plants equal to the model the ratio stays
    below 1; where K_b converges after the start-up (x0.8-1.25 at 300-3500 rpm) health reads
    ``recovering`` up to 1 s longer."""
    slow_drift_window_s: float = 1.0
    """Data time the drift test looks back over (from the end of the start-up): a steady
    drift's ratio grows with the window, a consistent filter's does not."""
    slow_drift_min_s: float = 0.2
    """Least data time in the test's window before it says anything."""
    max_rejections: int = 8
    recovery_inflation: float = 100.0
    """Factor on the covariance of the coordinates, the clearance and the parameters when
    recovering (the parameters' variances capped at their priors)."""
    recovery_updates: int = 40
    recovery_gate_factor: float = 25.0
    """Factor on ``nis_gate_ratio`` while recovering: the re-inflated filter must let the data
    in to find its way back (with the usual gate a support 20 % softer than the twin's kept
    rejecting 90 % of the updates and never left ``recovering``)."""
    restart_after_recoveries: int = 3
    """Recoveries back to back (each within ``2 recovery_updates`` updates of the last) after
    which the filter restarts from its prior under the current inputs, through the start-up
    again (``recovering`` until ``startup_s`` has passed); 0: never. A re-inflation keeps the
    mean it inflates around: a filter that lost the plant at start (STE x1.25 at 3500 rpm,
    the clearance 10 um off) recovered around wrong means for 3.6 s and never came back; a
    restart at 1.6 s found 17.1 +/- 0.17 um. Recoveries spaced further apart (a filter near
    the plant but not consistent with it) keep the estimate."""
    restart_starts: tuple[tuple[str, float], ...] = (
        ("support_stiffness", -0.5), ("support_stiffness", 0.5), ("hertz_constant", -0.5),
        ("hertz_constant", 0.5), ("", 0.0), ("support_stiffness", -1.5),
        ("support_stiffness", 1.5), ("hertz_constant", -1.5), ("hertz_constant", 1.5))
    """Where the n-th restart starts the identifiable stiffnesses, in turn: (parameter, its
    prior mean plus this many prior sigmas; "", or a parameter the filter does not estimate:
    the prior mean). The likelihood need not have
    one maximum: at 800 rpm with the driven support 20 % softer than the twin's, the filter
    from the prior mean went stiffer (+0.6 sigma) with the support damping 10 sigma off and
    restarted three times the same way (4 s `recovering`); from 10 % softer it locks in
    0.17 s. A start no better than the last is the same failure again. The near starts
    first, then the far ones: at 1000 rpm with the support x1.5 (+1.6 sigma) the five near
    starts failed in turn for 12 s (10 restarts); the seventh restart, 1.5 sigma stiffer,
    locked (within 1 um from 9.8 s, 16.89 +- 0.17 um at 12 s)."""
    restart_settle_s: float = 1.0
    """Least data time after a restart during which health reads ``recovering``, and longer
    while the clearance still moves by more than 2 sigma over ``nis_window_updates``
    (``estimator_health.ClearanceSettling``): it converges from its prior again, and after the
    restart above it was 1.2 um off at a 0.2 um sigma 0.7 s later."""
    accel_limit_m_per_s2: float = 2e4

    def settled_points(self, clearance_ln_std: float, on_wide: bool) -> str:
        """The settled point set for the clearance's own std of ln c, with hysteresis
        (``on_wide``: the filter is on ``wide_sigma_points`` now)."""
        if self.wide_clearance_ln_std <= 0.0:
            return self.sigma_points
        limit = self.narrow_clearance_ln_std if on_wide else self.wide_clearance_ln_std
        return self.wide_sigma_points if clearance_ln_std > limit else self.sigma_points

    def __post_init__(self) -> None:
        from .estimator_tuning_checks import check_tuning  # it needs this module's names

        check_tuning(self)

    def coordinate_bound(self, factor: float = 1.0) -> np.ndarray:
        """``factor`` times ``max_position_std_m`` for the five positions and
        ``max_velocity_std_m_per_s`` for the five velocities, SI."""
        return factor * np.repeat([self.max_position_std_m, self.max_velocity_std_m_per_s], 5)

    def state_bound(self) -> np.ndarray:
        """The largest filter mean of each model coordinate, SI (see ``max_position_std_m``)."""
        return self.coordinate_bound(STATE_BOUND_FACTOR)

    @staticmethod
    def prior_std_field(name: str) -> str:
        """The field of an uncertain parameter's prior std: ``*_ln_std`` (a logarithm) or
        ``*_std_rad`` (an angle)."""
        return f"{name}_std_rad" if name in ANGLE_PARAMETERS else f"{name}_ln_std"

    def prior_std_of(self, name: str) -> float:
        return getattr(self, self.prior_std_field(name))

    def parameter_roles(self) -> dict[str, str]:
        """Role of each uncertain parameter, in state order."""
        return {name: getattr(self, name) for name in UNCERTAIN_PARAMETERS}
