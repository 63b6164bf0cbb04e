"""The sigma points across a cycle on several cores: ``propagate_points`` of
``twin.estimator_kernels`` with the same signature and the same numbers.

The points are independent, so they split over threads; the compiled parts release the GIL
(``nogil``). Two schemes, chosen by ``configure(scheme=...)``:

- ``"threads"`` (default): persistent worker threads and the caller claim tasks one at a
  time: the reference trajectory of the defect correction (coarse and fine, about five
  points' work) first, so that it overlaps with the points instead of preceding them, then
  chunks of points; its correction is added once all are done. Claiming instead of fixed
  halves keeps a busy machine (a worker scheduled late) from making the caller wait.
- ``"prange"``: numba's ``prange`` over the points (``parallel=True``), after the reference.

The reference's correction is added only while its shift stays within ``max_shift``
(``propagate_points``).

``blas_on_one_thread()`` holds numpy's BLAS to one thread while the filter runs: its matrices
are small (a QR of 400 x 15 a cycle), BLAS's own threads gain nothing there and then
spin-wait on the cores the points need. Measured at 3500 rpm with both sinks on: CPU time per
2 s of data 1.25 -> 0.90 s, the whole loop 2.3x -> 2.6x real time.

``configure(threads=1)`` (or ``TWIN_KERNEL_THREADS=1`` in the environment) runs the serial
kernel's compiled parts (``reference_correction``, ``advance_points``, ``apply_correction``) on
the caller's thread. The default uses two threads when ``os.cpu_count()`` > 1.
Every point's arithmetic is the serial kernel's, operation for operation: the results equal
the serial ones (``tests/unit/twin/test_parallel_kernels.py``).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import queue
import threading

import numpy as np
from numba import njit, prange
from threadpoolctl import ThreadpoolController

from .estimator_kernels import (
    across_segments,
    advance_points,
    apply_correction,
    reference_correction,
)
from .model import N_STATE

__all__ = ["propagate_points", "configure", "threads", "scheme", "blas_on_one_thread"]

MIN_POINTS_PER_THREAD = 2
"""Below this many points a thread's hand-over costs more than it saves: serial; also the
smallest chunk of points a thread claims at once."""


def _default_threads() -> int:
    env = os.environ.get("TWIN_KERNEL_THREADS", "").strip()
    if env:
        if not env.isdigit() or int(env) < 1:
            raise ValueError(f"TWIN_KERNEL_THREADS must be a whole number >= 1, not {env!r}")
        return int(env)
    return 2 if (os.cpu_count() or 1) > 1 else 1


_settings = {"threads": _default_threads(), "scheme": "threads"}
_pool: _Workers | None = None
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


_blas: ThreadpoolController | None = None


def blas_on_one_thread() -> contextlib.AbstractContextManager:
    """Context holding the BLAS libraries loaded in this process to one thread (see the
    module docstring); a few microseconds to enter."""
    global _blas
    if _blas is None:  # made on first use, so that it finds the BLAS libraries loaded by then
        _blas = ThreadpoolController()
    return _blas.limit(limits=1, user_api="blas")


def threads() -> int:
    return _settings["threads"]


def scheme() -> str:
    return _settings["scheme"]


class _Workers:
    """Persistent daemon threads taking calls from one queue (a C ``SimpleQueue``: the
    hand-over costs a few microseconds, less than an executor's futures and locks)."""

    def __init__(self, n: int) -> None:
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.threads = [threading.Thread(target=self._run, name=f"twin-points-{i}",
                                         daemon=True) for i in range(n)]
        for t in self.threads:
            t.start()

    def _run(self) -> None:
        while (call := self.queue.get()) is not None:
            call.drain()

    def submit(self, call: _Call) -> None:
        self.queue.put(call)

    def shutdown(self, wait: bool = True) -> None:
        for _ in self.threads:
            self.queue.put(None)
        if wait:
            for t in self.threads:
                t.join()


def _workers(n: int) -> _Workers:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = _Workers(n)
        return _pool


# -- compiled parts (GIL released) -----------------------------------------------------------

@njit(cache=True, parallel=True, error_model="numpy")
def _advance_prange(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc):
    for n in prange(ys.shape[0]):
        across_segments(ys[n], segs, Ps[n], comp_p, comp_g, clearances[n], max_step, acc[n], 0)


# -- the entry point ---------------------------------------------------------------------------

class _Call:
    """One propagation's tasks (the reference, then chunks of points), claimed one at a time
    by whichever thread is free: a worker that starts late (a busy machine) takes less, and
    the caller never waits for a thread that has not begun. ``next()`` on an
    ``itertools.count`` is atomic under the GIL; the compiled work runs without it."""

    def __init__(self, args: tuple, bounds: list[int], with_ref: bool, d_acc, d_end) -> None:
        self.args, self.d_acc, self.d_end = args, d_acc, d_end
        self.tasks = ([(0, 0, True)] if with_ref else []) + [
            (bounds[i], bounds[i + 1], False) for i in range(len(bounds) - 1)]
        self._claim = itertools.count()
        self._done = itertools.count(1)
        self.finished = threading.Event()
        self.error: BaseException | None = None

    def drain(self) -> None:
        n = len(self.tasks)
        while (i := next(self._claim)) < n:
            lo, hi, ref = self.tasks[i]
            try:
                if ref:
                    ys, Ps, cl, segs, cp, cg, step, y_ref, P_ref, c_ref, ref_step, _ = self.args
                    reference_correction(y_ref, P_ref, c_ref, segs, cp, cg, step, ref_step,
                                         self.d_acc, self.d_end)
                else:
                    ys, Ps, cl, segs, cp, cg, step, *_, acc = self.args
                    advance_points(ys, Ps, cl, segs, cp, cg, step, acc, lo, hi)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller
                self.error = exc
            if next(self._done) == n:
                self.finished.set()


def chunk_bounds(n_pts: int, n_threads: int) -> list[int]:
    """Bounds of the chunks of points: about four a thread, at least two points each."""
    size = max(MIN_POINTS_PER_THREAD, -(-n_pts // (4 * n_threads)))
    return list(range(0, n_pts, size)) + [n_pts]


def shift_within(d_end: np.ndarray, max_shift: np.ndarray | None) -> bool:
    """Whether the reference's fine-minus-coarse shift at the end of the cycle stays within
    ``max_shift`` in every coordinate (always, without a bound)."""
    return max_shift is None or bool(np.all(np.abs(d_end) <= max_shift))


def propagate_points(ys: np.ndarray, Ps: np.ndarray, clearances: np.ndarray, segs: np.ndarray,
                     comp_p: np.ndarray, comp_g: np.ndarray, max_step: float,
                     y_ref: np.ndarray, P_ref: np.ndarray, clearance_ref: float,
                     ref_step: float, acc: np.ndarray,
                     max_shift: np.ndarray | None = None,
                     shift_out: np.ndarray | None = None) -> bool:
    """``twin.estimator_kernels.propagate_points`` on ``threads()`` threads (see there for the
    arguments): the N rows of ``ys`` advanced in place, ``acc`` (N, k, 4) filled.

    Returns whether the reference's correction was applied. With ``max_shift`` (N_STATE) it
    is applied only while its shift at the end stays within it: a defect correction assumes
    the coarse and fine trajectories are neighbours, and where the vibration is chaotic
    (tooth rattle at 6000 rpm: shifts of 100-260 um a cycle, against at most 1.6 um from 300
    to 3500 rpm) the shift is no discretisation error and, added to every point cycle after
    cycle, threw the mean out by metres. ``shift_out`` (N_STATE), if given, receives the shift
    (zeros without a reference): the coarse step's error estimate (``twin.step_control``).
    """
    args = (ys, Ps, clearances, segs, comp_p, comp_g, max_step, y_ref, P_ref, clearance_ref,
            ref_step, acc)
    with_ref = ref_step > 0.0
    n_threads = min(_settings["threads"], max(1, ys.shape[0] // MIN_POINTS_PER_THREAD))
    d_acc = np.zeros((segs.shape[0], acc.shape[2]))  # 4, or 12 with the moments
    d_end = np.zeros(N_STATE)
    if n_threads <= 1 or _settings["scheme"] == "prange":
        if with_ref:
            reference_correction(y_ref, P_ref, clearance_ref, segs, comp_p, comp_g, max_step,
                                 ref_step, d_acc, d_end)
        if n_threads <= 1:
            advance_points(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc, 0,
                           ys.shape[0])
        else:
            _advance_prange(ys, Ps, clearances, segs, comp_p, comp_g, max_step, acc)
    else:
        call = _Call(args, chunk_bounds(ys.shape[0], n_threads), with_ref, d_acc, d_end)
        pool = _workers(n_threads - 1)
        for _ in range(n_threads - 1):
            pool.submit(call)
        call.drain()
        call.finished.wait()
        if call.error is not None:
            raise call.error
    if shift_out is not None:
        shift_out[:] = d_end
    applied = with_ref and shift_within(d_end, max_shift)
    if applied:
        apply_correction(ys, acc, d_acc, d_end)
    return applied
