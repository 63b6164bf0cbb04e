"""The compiled fixed-step stepper used by the real-time loop, the estimator and the studies.

Classic fourth-order Runge-Kutta on the sample clock: each input segment (one sample period)
is crossed in steps no longer than ``max_step_s``. The mesh stiffness jumps whenever a tooth
pair enters or leaves contact, thousands of times a second, and the mesh force changes its
law whenever the teeth separate into the backlash or touch again; a plain fixed step loses its
order there (the error then grows linearly with the step). So the stepper predicts, from the
contact phases, the flank penetrations, their rates (reported by the first stage) and their
accelerations (``rhs_kernels.contact_accelerations``), the instant the contact changes, cuts
the step there, and holds the pairs and the flank fixed inside each step (evaluated at the
step's midpoint): the right-hand side is smooth within every step and RK4 keeps its order.

The prediction is second order: in a settled mesh vibration the phases accelerate at
1e3-1e4 rad/s^2, and a linear prediction missed each switch by half that times the step
squared. Integrating the wrong stiffness over every miss left the whole stepper second
order (sampled accelerations at 4500 rpm: 0.17 m/s^2 RMS off at 10 us, 0.054 at 5 us; now
0.025 and 0.0037, tests/unit/twin/test_integrate.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)
from .layout import (
    A_FLANK,
    A_JLO,
    A_NPAIRS,
    A_PB,
    A_PBR,
    A_PD,
    A_PDR,
    A_RIN,
    A_ROUT,
    A_VIN,
    A_VOUT,
    FLANK_BACK,
    FLANK_DRIVE,
    FLANK_NONE,
    N_AUX,
    N_STATE,
    NSEG,
    SEG_H,
    SEG_PHI0,
    SEG_TIN0,
    SEG_TIN1,
    SEG_TL0,
    SEG_TL1,
    SEG_W0,
    SEG_W1,
    ZP,
)
from .model import rhs
from .rhs_kernels import AUTO_FLANK, contact_accelerations, contact_set, segment_inputs

MAX_CUTS_PER_STEP = 16
"""Most steps per ``max_step`` of a segment that event cutting may take (a tooth-pair switch
and a separation per step need 3; physical states stay far below this)."""


WORK_ROWS = 4
"""Rows of an RK4 step's work space: the stages k2, k3, k4 and the stage state."""


@njit(cache=True, inline="always", error_model="numpy")
def _time_to_crossing(v: float, rate: float, pitch: float, min_dt: float) -> float:
    """Time until v crosses the next multiple of ``pitch`` in the direction of ``rate``."""
    if rate > 0.0:
        target = pitch * (math.floor(v / pitch) + 1.0)
        dt = (target - v) / rate
        if dt < min_dt:
            dt = (target + pitch - v) / rate
        return dt
    if rate < 0.0:
        target = pitch * (math.ceil(v / pitch) - 1.0)
        dt = (target - v) / rate
        if dt < min_dt:
            dt = (target - pitch - v) / rate
        return dt
    return 1e300


@njit(cache=True, inline="always", error_model="numpy")
def _time_to_zero(p: float, rate: float, min_dt: float) -> float:
    """Time until a penetration p, moving at ``rate``, crosses zero (linear prediction)."""
    if p * rate < 0.0:
        dt = -p / rate
        if dt >= min_dt:
            return dt
    return 1e300


@njit(cache=True, inline="always", error_model="numpy")
def _second_order(dt: float, rate: float, accel: float, h: float) -> float:
    """A linear prediction ``dt`` of a crossing corrected for the rate's own rate ``accel``
    (one Newton step on v + rate t + accel t^2 / 2: an error of order dt^3 instead of
    dt^2). Left linear where it is beyond the step anyway, or where the rate turns before
    it (then the crossing may not come at all, and the linear cut is the cautious one)."""
    if dt > 2.0 * h:
        return dt
    d = rate + accel * dt
    if d * rate <= 0.0:
        return dt
    dt2 = dt - 0.5 * accel * dt * dt / d
    return dt2 if dt2 > 0.0 else dt


@njit(cache=True, inline="always", error_model="numpy")
def _flank_at(p_drive: float, p_back: float) -> int:
    """The flank in contact for the drive and back penetrations."""
    if p_drive > 0.0:
        return FLANK_DRIVE
    if p_back > 0.0:
        return FLANK_BACK
    return FLANK_NONE


@njit(cache=True, error_model="numpy")
def advance_segment(y: np.ndarray, seg: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
                    comp_g: np.ndarray, clearance: float, max_step: float) -> int:
    """Advance ``y`` in place across one input segment; returns the number of RK4 steps."""
    return _advance(y, seg, P, comp_p, comp_g, clearance, max_step, np.empty(N_STATE),
                    np.empty(N_AUX), False, np.empty((WORK_ROWS, N_STATE)))


@njit(cache=True, error_model="numpy")
def advance_segment_in(y: np.ndarray, seg: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
                       comp_g: np.ndarray, clearance: float, max_step: float,
                       dy0: np.ndarray, aux0: np.ndarray, first_given: bool,
                       work: np.ndarray) -> int:
    """:func:`advance_segment` in the caller's work space: ``work`` (``WORK_ROWS``, N_STATE)
    for the stages, so that a caller crossing many segments allocates them once, and
    ``dy0``, ``aux0`` for the first stage (overwritten). With ``first_given`` they already
    hold the right-hand side and the derived outputs at the segment's start (``rhs`` with
    ``AUTO_FLANK`` and aux), e.g. those a caller has just computed at the end of the previous
    segment where the inputs join continuously (:func:`inputs_join`)."""
    return _advance(y, seg, P, comp_p, comp_g, clearance, max_step, dy0, aux0, first_given,
                    work)


@njit(cache=True, inline="always", error_model="numpy")
def inputs_join(prev: np.ndarray, nxt: np.ndarray) -> bool:
    """Whether the inputs at the end of segment ``prev`` are those at the start of ``nxt``:
    the same speed, speed rate, torques and angle (the rate and the angle to rounding: a
    piecewise-linear speed has a rate that jumps at the knots of its samples, and there the
    right-hand side does too)."""
    h = prev[SEG_H]
    if h <= 0.0 or nxt[SEG_H] <= 0.0:
        return False
    if (prev[SEG_W1] != nxt[SEG_W0] or prev[SEG_TIN1] != nxt[SEG_TIN0]
            or prev[SEG_TL1] != nxt[SEG_TL0]):
        return False
    wdot_prev = (prev[SEG_W1] - prev[SEG_W0]) / h
    wdot_next = (nxt[SEG_W1] - nxt[SEG_W0]) / nxt[SEG_H]
    if abs(wdot_next - wdot_prev) > 1e-9 * max(abs(wdot_prev), abs(wdot_next)):
        return False
    phi_end = prev[SEG_PHI0] + prev[SEG_W0] * h + 0.5 * wdot_prev * h * h
    return abs(nxt[SEG_PHI0] - phi_end) <= 1e-12 * (1.0 + abs(phi_end))


@njit(cache=True, inline="always", error_model="numpy")
def _advance(y: np.ndarray, seg: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
             comp_g: np.ndarray, clearance: float, max_step: float, k1: np.ndarray,
             aux: np.ndarray, first_given: bool, work: np.ndarray) -> int:
    h_total = seg[SEG_H]
    pitch = 2.0 * math.pi / P[ZP]
    k2, k3, k4, tmp = work[0], work[1], work[2], work[3]
    tau = 0.0
    n_steps = 0
    min_dt = 1e-3 * max_step
    # A state far off the physical range (a sigma point thrown out by a bad update, tooth
    # rattle chattering at contact) can ask for ever shorter cuts; past this many steps the
    # segment is finished with plain steps, so that one call can never hang the loop.
    max_cut_steps = MAX_CUTS_PER_STEP * (int(h_total / max_step) + 1) + 64
    no_aux = work[0, :0]  # no derived outputs wanted
    while tau < h_total:
        h = min(max_step, h_total - tau)
        if h_total - tau - h < min_dt:
            h = h_total - tau
        # first stage with the contact that holds now; it also reports the contact phases and
        # the penetrations of both flanks with their rates
        if not (first_given and n_steps == 0):
            rhs(tau, y, seg, P, comp_p, comp_g, clearance, 0, -1, True, AUTO_FLANK, k1, aux)
        v_in, v_out, r_in, r_out = aux[A_VIN], aux[A_VOUT], aux[A_RIN], aux[A_ROUT]
        p_d, r_d, p_b, r_b = aux[A_PD], aux[A_PDR], aux[A_PB], aux[A_PBR]
        q_in = q_out = q_d = q_b = 0.0
        if n_steps < max_cut_steps:
            dt_in = _time_to_crossing(v_in, r_in, pitch, min_dt)
            dt_out = _time_to_crossing(v_out, r_out, pitch, min_dt)
            dt_d = _time_to_zero(p_d, r_d, min_dt)
            dt_b = _time_to_zero(p_b, r_b, min_dt)
            if min(dt_in, dt_out, dt_d, dt_b) <= 2.0 * h:
                # a switch near: its instant to second order (most steps have none)
                phi, w, wdot, _, _ = segment_inputs(tau, seg)
                q_in, q_out, q_d, q_b = contact_accelerations(y, k1, phi, w, wdot, P)
                h = min(h, _second_order(dt_in, r_in, q_in, h),
                        _second_order(dt_out, r_out, q_out, h),
                        _second_order(dt_d, r_d, q_d, h), _second_order(dt_b, r_b, q_b, h))
            h = max(h, min(min_dt, h_total - tau))  # never a step that makes no progress
        # the tooth pairs and the flank that hold over this step, from its midpoint
        hm = 0.5 * h
        j_lo, j_hi = contact_set(v_in + hm * (r_in + 0.5 * hm * q_in),
                                 v_out + hm * (r_out + 0.5 * hm * q_out), P[ZP])
        flank = _flank_at(p_d + hm * (r_d + 0.5 * hm * q_d), p_b + hm * (r_b + 0.5 * hm * q_b))
        if (j_lo != int(aux[A_JLO]) or j_hi - j_lo + 1 != int(aux[A_NPAIRS])
                or flank != int(aux[A_FLANK])):
            # only right at a switching instant: redo the first stage on the step's contact
            rhs(tau, y, seg, P, comp_p, comp_g, clearance, j_lo, j_hi, False, flank, k1, no_aux)
        for i in range(N_STATE):
            tmp[i] = y[i] + 0.5 * h * k1[i]
        rhs(tau + 0.5 * h, tmp, seg, P, comp_p, comp_g, clearance, j_lo, j_hi, False, flank,
            k2, no_aux)
        for i in range(N_STATE):
            tmp[i] = y[i] + 0.5 * h * k2[i]
        rhs(tau + 0.5 * h, tmp, seg, P, comp_p, comp_g, clearance, j_lo, j_hi, False, flank,
            k3, no_aux)
        for i in range(N_STATE):
            tmp[i] = y[i] + h * k3[i]
        rhs(tau + h, tmp, seg, P, comp_p, comp_g, clearance, j_lo, j_hi, False, flank, k4,
            no_aux)
        for i in range(N_STATE):
            y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        tau += h
        n_steps += 1
    return n_steps


@njit(cache=True, error_model="numpy")
def run_segments(y: np.ndarray, segs: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
                 comp_g: np.ndarray, clearance: float, max_step: float, out_aux: np.ndarray,
                 out_state: np.ndarray, out_acc: np.ndarray) -> int:
    """Integrate across consecutive segments; record outputs at each segment's end.

    ``segs`` (n, NSEG): the segment table; its angles must chain (see ``chain_angles``).
    ``out_aux`` (n, N_AUX), ``out_state`` (n, N_STATE), ``out_acc`` (n, 4): derived
    quantities, state and gear-centre accelerations at the end of each segment.
    Returns the total number of RK4 steps.
    """
    dy = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    work = np.empty((WORK_ROWS, N_STATE))
    total = 0
    for i in range(segs.shape[0]):
        seg = segs[i]
        # dy and aux are the first stage's work space, then the outputs at the end
        total += advance_segment_in(y, seg, P, comp_p, comp_g, clearance, max_step, dy, aux,
                                    False, work)
        rhs(seg[SEG_H], y, seg, P, comp_p, comp_g, clearance, 0, -1, True, AUTO_FLANK, dy,
            aux)
        for k in range(N_AUX):
            out_aux[i, k] = aux[k]
        for k in range(N_STATE):
            out_state[i, k] = y[k]
        out_acc[i, 0] = dy[5]
        out_acc[i, 1] = dy[6]
        out_acc[i, 2] = dy[7]
        out_acc[i, 3] = dy[8]
    return total


@njit(cache=True, error_model="numpy")
def advance_batch(ys: np.ndarray, clearances: np.ndarray, seg: np.ndarray, P: np.ndarray,
                  comp_p: np.ndarray, comp_g: np.ndarray, max_step: float) -> None:
    """Advance N states (rows of ``ys``) across one segment in one call (UKF sigma points).

    Each state gets its own bearing clearance and its own switching instants.
    """
    k1, aux, work = np.empty(N_STATE), np.empty(N_AUX), np.empty((WORK_ROWS, N_STATE))
    for n in range(ys.shape[0]):
        advance_segment_in(ys[n], seg, P, comp_p, comp_g, clearances[n], max_step, k1, aux,
                           False, work)


@njit(cache=True, error_model="numpy")
def accelerations_batch(ys: np.ndarray, clearances: np.ndarray, seg: np.ndarray, tau: float,
                        P: np.ndarray, comp_p: np.ndarray, comp_g: np.ndarray,
                        out_acc: np.ndarray, out_aux: np.ndarray) -> None:
    """Gear-centre accelerations (a_xp, a_yp, a_xg, a_yg) and derived outputs of N states."""
    dy = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    for n in range(ys.shape[0]):
        rhs(tau, ys[n], seg, P, comp_p, comp_g, clearances[n], 0, -1, True, AUTO_FLANK, dy,
            aux)
        out_acc[n, 0] = dy[5]
        out_acc[n, 1] = dy[6]
        out_acc[n, 2] = dy[7]
        out_acc[n, 3] = dy[8]
        for k in range(N_AUX):
            out_aux[n, k] = aux[k]


def chain_angles(segs: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """Fill the start angle of each segment from the speeds (in place); returns ``segs``."""
    if segs.ndim != 2 or segs.shape[1] != NSEG:
        raise ValueError(f"segment table must have shape (n, {NSEG}), got {segs.shape}")
    incr = 0.5 * (segs[:, SEG_W0] + segs[:, SEG_W1]) * segs[:, SEG_H]
    segs[:, SEG_PHI0] = phi0 + np.concatenate(([0.0], np.cumsum(incr)[:-1]))
    return segs
