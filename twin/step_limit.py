"""The coarse RK4 steps a gearbox needs: its fastest mode sets them.

The sigma points step at ``EstimatorTuning.sigma_max_step_s`` (100 us, one step per 10 kHz
sample) and the reference at ``reference_max_step_s`` (8.3 us), both tuned on ``song2025``.
Classic RK4 is stable only while h |lambda| stays within its region, up to 2 sqrt 2 = 2.83 on
the imaginary axis, and a lighter or stiffer gearbox has faster modes. ``song2025``'s fastest
is 21,320 rad/s (3.39 kHz: h |lambda| = 2.13 at 100 us); a 25/40-tooth, module 4 mm pair
with a 2.5 kg pinion has 34,280 rad/s (5.46 kHz, 3.43), and on the default steps its start
state was thrown metres off within 0.1 s: the twin published a centre distance 27 cm off and
ran at a tenth of real time. So |lambda|_max, the largest eigenvalue of the Jacobian of Eq. 28
at the start state over one mesh period (the mesh stiffness varies along it, Eq. 13), scales
the default steps down and bounds every step (``gearbox_steps``), each split evenly within a
sample.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from .layout import ZP, make_segments
from .model import AUTO_FLANK, N_AUX, N_STATE, Model, rhs

log = logging.getLogger(__name__)

STABLE_STEP_RATIO = 2.4
"""Largest h |lambda|_max of any coarse step: below RK4's 2.83, with a margin for the Hertz
contacts stiffening under dynamic load and for the sigma points' parameters."""
TUNED_FASTEST_RAD_S = 21_320.0
"""The fastest mode of ``song2025``, on which the default steps were tuned."""
TUNED_MARGIN = 1.1
"""Up to this factor above ``TUNED_FASTEST_RAD_S`` the default steps hold: they were validated
on song2025's variants (``bench/bench_mismatch.py``), whose fastest modes lie within 2.4 % of
it (K_b x0.64-1.25, support x1.4, a pinion 20 % lighter)."""
MESH_PHASES = 12
"""Phases of one mesh period at which the Jacobian is taken."""
SLOW_STEPS_FRACTION = 0.25
"""Points' steps shorter than this fraction of the default are said as a warning: the
propagation, most of a cycle's work, then costs four times as much or more."""


def fastest_mode_rad_s(model: Model, y0: np.ndarray, clearance_m: float) -> float:
    """|lambda|_max of the right-hand side's Jacobian (central differences) at ``y0``, over
    ``MESH_PHASES`` phases of one mesh period."""
    y0 = np.asarray(y0, dtype=float)
    dy_p, dy_m, aux = np.empty(N_STATE), np.empty(N_STATE), np.empty(N_AUX)
    phases = np.arange(MESH_PHASES) * (2.0 * math.pi / model.P[ZP] / MESH_PHASES)
    fastest = 0.0
    for seg in make_segments(np.full(MESH_PHASES, 1e-4), phases, 100.0, 100.0, 0.0, 0.0, 0.0,
                             0.0):
        jac = np.empty((N_STATE, N_STATE))
        for j in range(N_STATE):
            h = 1e-9 if j < 5 else 1e-6  # m (or m of s) and m/s
            y = y0.copy()
            y[j] += h
            rhs(0.0, y, seg, model.P, model.comp_p, model.comp_g, clearance_m, 0, -1, True,
                AUTO_FLANK, dy_p, aux)
            y[j] -= 2.0 * h
            rhs(0.0, y, seg, model.P, model.comp_p, model.comp_g, clearance_m, 0, -1, True,
                AUTO_FLANK, dy_m, aux)
            jac[:, j] = (dy_p - dy_m) / (2.0 * h)
        if np.all(np.isfinite(jac)):
            fastest = max(fastest, float(np.abs(np.linalg.eigvals(jac)).max()))
    return fastest


def even_step_s(step_s: float, sample_period_s: float) -> float:
    """The sample period split into the fewest equal steps no longer than ``step_s``."""
    return sample_period_s / math.ceil(sample_period_s / step_s - 1e-9)


def gearbox_steps(sigma_s: float, reference_s: float, fastest_rad_s: float,
                  sample_period_s: float, defaults: tuple[float, float]
                  ) -> tuple[float, float]:
    """(sigma points' step, reference's step) for a gearbox whose fastest mode is
    ``fastest_rad_s``. A default step faster than ``TUNED_FASTEST_RAD_S`` allows shrinks with
    f = TUNED_FASTEST_RAD_S / fastest: the reference's as f, the points' as f^2 (measured on
    a 25/40-tooth rig, f = 0.62: the points at 50 us, f, lost the clearance at 3000 rpm and
    locked at 33 us; the reference at 8.3 us left a coloured residual at 1000 rpm and locked
    at 5 us). Any step, the user's too, is cut to RK4's stability (``STABLE_STEP_RATIO``)."""
    f = TUNED_FASTEST_RAD_S / fastest_rad_s if fastest_rad_s > 0.0 else 1.0
    if f * TUNED_MARGIN >= 1.0:
        f = 1.0
    if f < 1.0:
        if sigma_s == defaults[0]:
            sigma_s = even_step_s(sigma_s * f * f, sample_period_s)
        if reference_s > 0.0:
            if reference_s == defaults[1]:
                reference_s = even_step_s(reference_s * f, sample_period_s)
            sigma_s = max(sigma_s, reference_s)  # the points never finer than the reference
    if fastest_rad_s > 0.0 and sigma_s * fastest_rad_s > STABLE_STEP_RATIO:
        sigma_s = even_step_s(STABLE_STEP_RATIO / fastest_rad_s, sample_period_s)
    return sigma_s, reference_s


def stable_tuning(tuning, model: Model, y0: np.ndarray, sample_period_s: float):
    """``tuning`` with the coarse steps this gearbox needs (``gearbox_steps``; logged)."""
    defaults = (type(tuning).sigma_max_step_s, type(tuning).reference_max_step_s)
    fastest = fastest_mode_rad_s(model, y0, tuning.clearance_prior_m)
    sigma_s, reference_s = gearbox_steps(tuning.sigma_max_step_s, tuning.reference_max_step_s,
                                         fastest, sample_period_s, defaults)
    if (sigma_s, reference_s) == (tuning.sigma_max_step_s, tuning.reference_max_step_s):
        return tuning
    slow = sigma_s < SLOW_STEPS_FRACTION * defaults[0]
    (log.warning if slow else log.info)(
        "this gearbox's fastest mode, %.0f Hz, is faster than song2025's %.0f Hz: sigma points "
        "step %.3g us (was %.3g), reference %.3g us (was %.3g)%s", fastest / (2.0 * math.pi),
        TUNED_FASTEST_RAD_S / (2.0 * math.pi), sigma_s * 1e6, tuning.sigma_max_step_s * 1e6,
        reference_s * 1e6, tuning.reference_max_step_s * 1e6,
        "; the virtual sensor will run several times slower than on song2025" if slow else "")
    return dataclasses.replace(tuning, sigma_max_step_s=sigma_s,
                               reference_max_step_s=reference_s)
