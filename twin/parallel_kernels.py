"""The sigma points across a cycle on several cores: ``propagate_points`` of
``twin.estimator_kernels`` with the same signature and the same numbers.

The points are independent, so they split over threads; the compiled parts release the GIL
(``nogil``). Two schemes, chosen by ``configure(scheme=...)``:

- ``"threads"`` (default): a persistent worker thread and the caller each advance a share of
  the points; the reference trajectory of the defect correction (coarse and fine, about five
  points' work) runs in the first share, so that it overlaps with the points instead of
  preceding them, and its correction is added once both shares are done.
- ``"prange"``: numba's ``prange`` over the points (``parallel=True``), after the reference.

``configure(threads=1)`` (or ``TWIN_KERNEL_THREADS=1`` in the environment) is the serial kernel
of ``twin.estimator_kernels`` itself. The default uses two threads when ``os.cpu_count()`` > 1.
Every point's arithmetic is the serial kernel's, operation for operation: the results equal
the serial ones (``tests/unit/twin/test_parallel_kernels.py``).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit, prange

from . import estimator_kernels
from .estimator_kernels import _accelerations
from .integrate import advance_segment
from .model import N_AUX, N_STATE

__all__ = ["propagate_points", "configure", "threads", "scheme"]

REFERENCE_POINTS = 5.0
"""The reference's cost in points (two coarse and one fine pass at a quarter of the step):
the share of the points the reference's thread takes is smaller by this many."""
MIN_POINTS_PER_THREAD = 2
"""Below this many points a thread's hand-over costs more than it saves: serial."""


def _default_threads() -> int:
    env = os.environ.get("TWIN_KERNEL_THREADS", "").strip()
    if env:
        n = int(env)
        if n < 1:
            raise ValueError(f"TWIN_KERNEL_THREADS must be >= 1, not {env!r}")
        return n
    return 2 if (os.cpu_count() or 1) > 1 else 1


_settings = {"threads": _default_threads(), "scheme": "threads"}
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def configure(threads: int | None = None, scheme: str | None = None) -> None:
    """Set the number of threads (1: the serial kernel; None: keep) and the scheme
    (``"threads"`` or ``"prange"``; None: keep)."""
    global _pool
    if threads is not None:
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, not {threads}")
        _settings["threads"] = int(threads)
    if scheme is not None:
        if scheme not in ("threads", "prange"):
            raise ValueError(f"scheme must be 'threads' or 'prange', not {scheme!r}")
        _settings["scheme"] = scheme
    with _pool_lock:
        if _pool is not None:
            _pool.shutdown(wait=True)
            _pool = None
    if _settings["scheme"] == "prange" and _settings["threads"] > 1:
        import numba

        numba.set_num_threads(min(_settings["threads"], numba.config.NUMBA_NUM_THREADS))


def threads() -> int:
    return _settings["threads"]


def scheme() -> str:
    return _settings["scheme"]


def _workers(n: int) -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="twin-points")
        return _pool


# -- compiled parts (GIL released) -----------------------------------------------------------

@njit(cache=True, nogil=True, error_model="numpy")
def _reference_correction(y_ref: np.ndarray, P_ref: np.ndarray, clearance_ref: float,
                          segs: np.ndarray, comp_p: np.ndarray, comp_g: np.ndarray,
                          max_step: float, ref_step: float, d_acc: np.ndarray,
                          d_end: np.ndarray) -> None:
    """Fine-minus-coarse differences of the reference (``d_acc`` (k, 4) at every sample,
    ``d_end`` at the end); ``y_ref`` ends on the fine trajectory."""
    dy = np.empty(N_STATE)
    aux = np.empty(N_AUX)
    coarse = y_ref.copy()
    for i in range(segs.shape[0]):
        advance_segment(coarse, segs[i], P_ref, comp_p, comp_g, clearance_ref, max_step)
        advance_segment(y_ref, segs[i], P_ref, comp_p, comp_g, clearance_ref, ref_step)
        _accelerations(coarse, segs[i], P_ref, comp_p, comp_g, clearance_ref, dy, aux)
        for c in range(4):
            d_acc[i, c] = -dy[5 + c]
        _accelerations(y_ref, segs[i], P_ref, comp_p, comp_g, clearance_ref, dy, aux)
        for c in range(4):
            d_acc[i, c] += dy[5 + c]
    for j in range(N_STATE):
        d_end[j] = y_ref[j] - coarse[j]


@njit(cache=True, nogil=True, error_model="numpy")
def _advance_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray, segs: np.ndarray,
                    comp_p: np.ndarray, comp_g: np.ndarray, max_step: float, acc: np.ndarray,
                    lo: int, hi: int) -> None:
    """Points ``lo:hi`` across ``segs``, their uncorrected accelerations into ``acc``."""
    dyn = np.empty(N_STATE)
    auxn = np.empty(N_AUX)
    for n in range(lo, hi):
        for i in range(segs.shape[0]):
            advance_segment(ys[n], segs[i], Ps[n], comp_p, comp_g, clearances[n], max_step)
            _accelerations(ys[n], segs[i], Ps[n], comp_p, comp_g, clearances[n], dyn, auxn)
            for c in range(4):
                acc[n, i, c] = dyn[5 + c]


@njit(cache=True, nogil=True, error_model="numpy")
def _share(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc, lo, hi,
           y_ref, P_ref, clearance_ref, ref_step, d_acc, d_end, with_reference):
    """One thread's work: the reference (when asked), then points ``lo:hi``."""
    if with_reference:
        _reference_correction(y_ref, P_ref, clearance_ref, segs, comp_p, comp_g, max_step,
                              ref_step, d_acc, d_end)
    _advance_points(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc, lo, hi)


@njit(cache=True, nogil=True, error_model="numpy")
def _apply_correction(ys: np.ndarray, acc: np.ndarray, d_acc: np.ndarray,
                      d_end: np.ndarray) -> None:
    for n in range(ys.shape[0]):
        for i in range(acc.shape[1]):
            for c in range(4):
                acc[n, i, c] += d_acc[i, c]
        for j in range(N_STATE):
            ys[n, j] += d_end[j]


@njit(cache=True, parallel=True, error_model="numpy")
def _propagate_prange(ys, Ps, clearances, segs, comp_p, comp_g, max_step, y_ref, P_ref,
                      clearance_ref, ref_step, acc):
    k = segs.shape[0]
    d_acc = np.zeros((k, 4))
    d_end = np.zeros(N_STATE)
    if ref_step > 0.0:
        _reference_correction(y_ref, P_ref, clearance_ref, segs, comp_p, comp_g, max_step,
                              ref_step, d_acc, d_end)
    for n in prange(ys.shape[0]):
        dyn = np.empty(N_STATE)
        auxn = np.empty(N_AUX)
        for i in range(k):
            advance_segment(ys[n], segs[i], Ps[n], comp_p, comp_g, clearances[n], max_step)
            _accelerations(ys[n], segs[i], Ps[n], comp_p, comp_g, clearances[n], dyn, auxn)
            for c in range(4):
                acc[n, i, c] = dyn[5 + c] + d_acc[i, c]
        for j in range(N_STATE):
            ys[n, j] += d_end[j]


# -- the entry point ---------------------------------------------------------------------------

def split_points(n_pts: int, n_threads: int, with_reference: bool) -> list[int]:
    """Bounds of the threads' shares of ``n_pts`` points; the first share, which also runs
    the reference when there is one, is smaller by ``REFERENCE_POINTS``."""
    extra = REFERENCE_POINTS if with_reference else 0.0
    per = (n_pts + extra) / n_threads
    bounds = [0]
    for t in range(1, n_threads):
        bounds.append(min(n_pts, max(bounds[-1], int(round(per * t - extra)))))
    bounds.append(n_pts)
    return bounds


def propagate_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray, segs: np.ndarray,
                     comp_p: np.ndarray, comp_g: np.ndarray, max_step: float,
                     y_ref: np.ndarray, P_ref: np.ndarray, clearance_ref: float,
                     ref_step: float, acc: np.ndarray) -> None:
    """``twin.estimator_kernels.propagate_points`` on ``threads()`` threads (see there for the
    arguments): the N rows of ``ys`` advanced in place, ``acc`` (N, k, 4) filled."""
    n_threads = min(_settings["threads"], max(1, ys.shape[0] // MIN_POINTS_PER_THREAD))
    if n_threads <= 1:
        estimator_kernels.propagate_points(ys, Ps, clearances, segs, comp_p, comp_g, max_step,
                                           y_ref, P_ref, clearance_ref, ref_step, acc)
        return
    if _settings["scheme"] == "prange":
        _propagate_prange(ys, Ps, clearances, segs, comp_p, comp_g, max_step, y_ref, P_ref,
                          clearance_ref, ref_step, acc)
        return
    with_ref = ref_step > 0.0
    d_acc = np.zeros((segs.shape[0], 4))
    d_end = np.zeros(N_STATE)
    bounds = split_points(ys.shape[0], n_threads, with_ref)
    pool = _workers(n_threads - 1)
    futures = [pool.submit(_share, ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc,
                           bounds[t], bounds[t + 1], y_ref, P_ref, clearance_ref, ref_step,
                           d_acc, d_end, t == 0 and with_ref)
               for t in range(n_threads - 1)]
    # the caller's own share: the last, without the reference
    _share(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc, bounds[-2], bounds[-1],
           y_ref, P_ref, clearance_ref, ref_step, d_acc, d_end, n_threads == 1 and with_ref)
    for f in futures:
        f.result()
    if with_ref:
        _apply_correction(ys, acc, d_acc, d_end)
