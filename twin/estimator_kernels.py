"""Compiled kernels of the UKF virtual sensor: every sigma point across a cycle in one call.

Each sigma point carries its own packed constants (a row of ``Ps``): the augmented
parameters (``PARAMETER_COLUMNS``) differ from point to point. The loop over the points is
the one to parallelise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .integrate import WORK_ROWS, advance_segment_in, inputs_join
from .model import AUTO_FLANK, CM, CXG, CXP, CYG, CYP, EA, KB, KXG, KYG, N_AUX, N_STATE, SEG_H, rhs

PARAMETER_COLUMNS = {"hertz_constant": (KB,), "support_stiffness": (KYG, KXG),
                     "mesh_damping": (CM,), "ste_amplitude": (EA,),
                     "bearing_damping": (CXP, CYP), "support_damping": (CXG, CYG),
                     "support_anisotropy": (KXG,)}
"""Packed constants scaled by each uncertain parameter's factor exp(theta); the sensor's
states act on the predicted samples instead (``twin.estimator_sensor``). The support's
stiffness scales k_y and k_x together, its anisotropy k_x alone (k_x / k_y)."""
RATIO_PARAMETERS = ("support_anisotropy",)
"""Reported as the factor itself (nominal 1), not as the constant it scales."""


def factor_columns(index: dict[str, int]) -> np.ndarray:
    """Rows (state, packed constant's column) of ``scaled_constants`` for the parameters at
    the state ``index`` of each name, a state's columns adjacent."""
    return np.array([(i, col) for name, i in index.items()
                     for col in PARAMETER_COLUMNS.get(name, ())], dtype=np.int64).reshape(-1, 2)


def nominal_values(P: np.ndarray, names) -> dict[str, float]:
    """Each parameter's nominal value in the packed constants ``P`` (SI): the first constant
    it scales; 1 for a ratio and for the sensor's states."""
    return {n: 1.0 if n in RATIO_PARAMETERS or n not in PARAMETER_COLUMNS
            else float(P[PARAMETER_COLUMNS[n][0]]) for n in names}


@njit(cache=True, inline="always", error_model="numpy")
def _accelerations(y: np.ndarray, seg: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
                   comp_g: np.ndarray, clearance: float, dy: np.ndarray, aux: np.ndarray
                   ) -> None:
    """dy/dt at the end of ``seg``: dy[5:9] are the four gear-centre accelerations."""
    rhs(seg[SEG_H], y, seg, P, comp_p, comp_g, clearance, 0, -1, True, AUTO_FLANK, dy, aux)


@njit(cache=True, inline="always", error_model="numpy")
def _to_segment_end(y: np.ndarray, segs: np.ndarray, i: int, P: np.ndarray,
                    comp_p: np.ndarray, comp_g: np.ndarray, clearance: float, max_step: float,
                    dy: np.ndarray, aux: np.ndarray, work: np.ndarray) -> None:
    """``y`` across segment ``i``; ``dy`` then holds the right-hand side at its end (dy[5:9]
    the four gear-centre accelerations). Where the inputs join continuously, that right-hand
    side, computed for the accelerations, is also the first stage of the next segment's first
    step: one evaluation of five per sample saved, with the same numbers up to rounding."""
    joined = i > 0 and inputs_join(segs[i - 1], segs[i])
    advance_segment_in(y, segs[i], P, comp_p, comp_g, clearance, max_step, dy, aux, joined,
                       work)
    _accelerations(y, segs[i], P, comp_p, comp_g, clearance, dy, aux)


@njit(cache=True, inline="always", error_model="numpy")
def _put(out: np.ndarray, i: int, c: int, value: float, mode: int) -> None:
    """``out[i, c]`` set to ``value`` (``mode`` 0), to its negative (1), or added to (2)."""
    if mode == 0:
        out[i, c] = value
    elif mode == 1:
        out[i, c] = -value
    else:
        out[i, c] += value


@njit(cache=True, error_model="numpy")  # a loop of its own: the default one stays as lean
def across_segments_moments(y: np.ndarray, segs: np.ndarray, P: np.ndarray,
                            comp_p: np.ndarray, comp_g: np.ndarray, clearance: float,
                            max_step: float, out: np.ndarray, mode: int) -> None:
    """``across_segments`` into ``out`` (k, 12): columns 4-7 and 8-11 also receive each
    segment's two moments of the four accelerations, exact from the states at its ends
    (``twin.antialias``): the velocity's change, and the segment's length times the end
    velocity less the position's change."""
    dy, aux, start = np.empty(N_STATE), np.empty(N_AUX), np.empty(N_STATE)
    work = np.empty((WORK_ROWS, N_STATE))
    for i in range(segs.shape[0]):
        start[:] = y
        _to_segment_end(y, segs, i, P, comp_p, comp_g, clearance, max_step, dy, aux, work)
        h = segs[i, SEG_H]
        for c in range(4):
            _put(out, i, c, dy[5 + c], mode)
            _put(out, i, 4 + c, y[5 + c] - start[5 + c], mode)
            _put(out, i, 8 + c, h * y[5 + c] - (y[c] - start[c]), mode)


@njit(cache=True, inline="always", error_model="numpy")
def across_segments(y: np.ndarray, segs: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
                    comp_g: np.ndarray, clearance: float, max_step: float, out: np.ndarray,
                    mode: int) -> None:
    """Advance ``y`` across ``segs``; the accelerations at each segment's end go to ``out``
    (k, 4) (``_put``'s ``mode``); ``out`` (k, 12): see ``across_segments_moments``."""
    if out.shape[1] > 4:
        across_segments_moments(y, segs, P, comp_p, comp_g, clearance, max_step, out, mode)
        return
    dy, aux = np.empty(N_STATE), np.empty(N_AUX)
    work = np.empty((WORK_ROWS, N_STATE))
    for i in range(segs.shape[0]):
        _to_segment_end(y, segs, i, P, comp_p, comp_g, clearance, max_step, dy, aux, work)
        for c in range(4):
            _put(out, i, c, dy[5 + c], mode)


@njit(cache=True, nogil=True, error_model="numpy")
def reference_correction(y_ref: np.ndarray, P_ref: np.ndarray, clearance_ref: float,
                         segs: np.ndarray, comp_p: np.ndarray, comp_g: np.ndarray,
                         max_step: float, ref_step: float, d_acc: np.ndarray,
                         d_end: np.ndarray) -> None:
    """Fine-minus-coarse differences of the reference (``d_acc`` (k, 4) at every sample,
    ``d_end`` at the end); ``y_ref`` ends on the fine trajectory."""
    coarse = y_ref.copy()
    across_segments(coarse, segs, P_ref, comp_p, comp_g, clearance_ref, max_step, d_acc, 1)
    across_segments(y_ref, segs, P_ref, comp_p, comp_g, clearance_ref, ref_step, d_acc, 2)
    for j in range(N_STATE):
        d_end[j] = y_ref[j] - coarse[j]


@njit(cache=True, nogil=True, error_model="numpy")
def advance_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray, segs: np.ndarray,
                   comp_p: np.ndarray, comp_g: np.ndarray, max_step: float, acc: np.ndarray,
                   lo: int, hi: int) -> None:
    """Points ``lo:hi`` across ``segs``, their uncorrected accelerations into ``acc``."""
    for n in range(lo, hi):
        across_segments(ys[n], segs, Ps[n], comp_p, comp_g, clearances[n], max_step, acc[n], 0)


@njit(cache=True, nogil=True, error_model="numpy")
def apply_correction(ys: np.ndarray, acc: np.ndarray, d_acc: np.ndarray,
                     d_end: np.ndarray) -> None:
    """Every point shifted by the reference's fine-minus-coarse differences."""
    for n in range(ys.shape[0]):
        for i in range(acc.shape[1]):
            for c in range(acc.shape[2]):
                acc[n, i, c] += d_acc[i, c]
        for j in range(N_STATE):
            ys[n, j] += d_end[j]


@njit(cache=True, error_model="numpy")
def propagate_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray, segs: np.ndarray,
                     comp_p: np.ndarray, comp_g: np.ndarray, max_step: float,
                     y_ref: np.ndarray, P_ref: np.ndarray, clearance_ref: float,
                     ref_step: float, acc: np.ndarray) -> None:
    """Advance the N rows of ``ys`` in place across ``segs`` (k, NSEG); ``acc`` (N, k, 4)
    receives each point's accelerations at the end of every segment (the samples' times).

    With ``ref_step`` > 0, ``y_ref`` (constants ``P_ref``) is advanced twice, with
    ``max_step`` and with the finer ``ref_step``, and every point's state at the end and its
    accelerations at every sample are shifted by the fine-minus-coarse difference (defect
    correction): the points keep the coarse step's differences between them while their
    common discretisation error is that of the fine step. ``y_ref`` ends on the fine
    trajectory.
    """
    d_acc = np.zeros((segs.shape[0], acc.shape[2]))
    d_end = np.zeros(N_STATE)
    advance_points(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc, 0, ys.shape[0])
    if ref_step > 0.0:
        reference_correction(y_ref, P_ref, clearance_ref, segs, comp_p, comp_g, max_step,
                             ref_step, d_acc, d_end)
        apply_correction(ys, acc, d_acc, d_end)


@njit(cache=True, error_model="numpy")
def scaled_constants(P: np.ndarray, sigmas: np.ndarray, factor_columns: np.ndarray,
                     ln_bound: float) -> np.ndarray:
    """The packed constants ``P`` of every point (rows of ``sigmas``): each column of
    ``factor_columns`` (rows: state, column) times exp of that state, clipped to
    +/- ``ln_bound``."""
    ps = np.empty((sigmas.shape[0], P.size))
    for n in range(sigmas.shape[0]):
        for c in range(P.size):
            ps[n, c] = P[c]
        last, f = -1, 1.0
        for r in range(factor_columns.shape[0]):
            i, col = factor_columns[r, 0], factor_columns[r, 1]
            if i != last:  # a state's columns are adjacent rows (the support's k_x and k_y)
                last, f = i, math.exp(min(max(sigmas[n, i], -ln_bound), ln_bound))
            ps[n, col] *= f
    return ps


@njit(cache=True, error_model="numpy")
def outputs_of_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray,
                      seg: np.ndarray, comp_p: np.ndarray, comp_g: np.ndarray,
                      out_acc: np.ndarray, out_aux: np.ndarray) -> None:
    """Accelerations (N, 4) and the model's derived outputs (N, N_AUX) of N states at the
    end of ``seg``, each with its own constants."""
    dy = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    for n in range(ys.shape[0]):
        _accelerations(ys[n], seg, Ps[n], comp_p, comp_g, clearances[n], dy, aux)
        for c in range(4):
            out_acc[n, c] = dy[5 + c]
        for c in range(N_AUX):
            out_aux[n, c] = aux[c]
