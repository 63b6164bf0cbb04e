"""The parallel sigma-point propagation equals the serial kernel (a second implementation of
the same arithmetic), for every thread count and scheme, odd point counts included."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from twin import estimator_kernels, parallel_kernels
from twin.drives import RPM_TO_RAD_S
from twin.model import CM, KB, KXG, NSEG, build_model
from twin.params import song2025
from twin.simulation import static_equilibrium


def _cycle(n_pts: int, k: int = 40, rpm: float = 3500.0, seed: int = 1):
    """A UKF cycle's inputs: points scattered about the equilibrium with their own constants
    and clearances, k samples at 10 kHz."""
    p = song2025()
    lo = p.loads
    model = build_model(p)
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm, 20e-6)
    rng = np.random.default_rng(seed)
    ys = y0[None, :] + rng.normal(0.0, 1.0, (n_pts, y0.size)) * np.r_[
        np.full(5, 1e-7), np.full(5, 1e-4)]
    ps = np.repeat(model.P[None, :], n_pts, axis=0)
    for col in (KB, KXG, CM):
        ps[:, col] *= np.exp(rng.normal(0.0, 0.1, n_pts))
    cl = 20e-6 * np.exp(rng.normal(0.0, 0.1, n_pts))
    w = rpm * RPM_TO_RAD_S
    segs = np.zeros((k, NSEG))
    segs[:, 0] = 1e-4
    segs[:, 1] = np.arange(k) * w * 1e-4
    segs[:, 2:4] = w
    segs[:, 4:6] = lo.input_torque_mean_Nm
    segs[:, 6:8] = lo.load_torque_mean_Nm
    return model, np.ascontiguousarray(ys), ps, cl, segs, y0.copy()


def _run(fn, n_pts, ref_step, **kw):
    model, ys, ps, cl, segs, y_ref = _cycle(n_pts, **kw)
    acc = np.empty((n_pts, segs.shape[0], 4))
    fn(ys, ps, cl, segs, model.comp_p, model.comp_g, 100e-6, y_ref, model.P, 20e-6,
       ref_step, acc)
    return ys, acc, y_ref


def _assert_close(a, b):
    # compiled floats may round differently in another build: rtol of the array's scale
    for x, y in zip(a, b, strict=True):
        scale = np.max(np.abs(y), axis=tuple(range(y.ndim - 1)), keepdims=True)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * np.max(scale))
        assert np.all(np.abs(x - y) <= 1e-12 * np.maximum(scale, 1e-300))


@pytest.fixture(autouse=True)
def _restore():
    keep = parallel_kernels.threads(), parallel_kernels.scheme()
    yield
    parallel_kernels.configure(*keep)


@pytest.mark.parametrize("scheme", ["threads", "prange"])
@pytest.mark.parametrize("threads", [1, 2, 3])
@pytest.mark.parametrize("n_pts", [1, 15, 29])
@pytest.mark.parametrize("ref_step", [25e-6, 0.0])
def test_parallel_equals_serial(scheme, threads, n_pts, ref_step):
    parallel_kernels.configure(threads=threads, scheme=scheme)
    serial = _run(estimator_kernels.propagate_points, n_pts, ref_step)
    par = _run(parallel_kernels.propagate_points, n_pts, ref_step)
    _assert_close(par, serial)
    # the propagation did something: the cycle moved the points and the correction is live
    assert np.all(np.isfinite(serial[1]))
    moved = _cycle(n_pts)[1]
    assert np.max(np.abs(serial[0] - moved)) > 0.0


def test_reference_correction_is_applied():
    """With a reference step the points differ from the uncorrected ones by the reference's
    fine-minus-coarse difference: the correction is not lost in the parallel split."""
    parallel_kernels.configure(threads=2, scheme="threads")
    with_ref = _run(parallel_kernels.propagate_points, 15, 25e-6)
    without = _run(parallel_kernels.propagate_points, 15, 0.0)
    d = with_ref[1] - without[1]
    # one common shift for every point, at every sample
    np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), rtol=0,
                               atol=1e-9 * np.max(np.abs(with_ref[1])))
    assert np.max(np.abs(d)) > 0.0


@pytest.mark.parametrize("scheme", ["threads", "prange"])
@pytest.mark.parametrize("threads", [1, 2])
def test_reference_shift_beyond_its_bound_is_skipped(scheme, threads):
    """The correction is applied while the reference's end shift is within ``max_shift`` and
    skipped (the points then equal the uncorrected ones) beyond it, in every scheme."""
    parallel_kernels.configure(threads=threads, scheme=scheme)
    model, ys, ps, cl, segs, y_ref = _cycle(15)
    args = (ps, cl, segs, model.comp_p, model.comp_g, 100e-6)
    outs = {}
    for name, bound, ref_step in (("none", None, 0.0), ("wide", np.full(10, 1.0), 25e-6),
                                  ("zero", np.zeros(10), 25e-6), ("free", None, 25e-6)):
        y, acc, yr = ys.copy(), np.empty((15, segs.shape[0], 4)), y_ref.copy()
        applied = parallel_kernels.propagate_points(y, *args, yr, model.P, 20e-6, ref_step,
                                                    acc, bound)
        outs[name] = (applied, y, acc)
    assert outs["wide"][0] and outs["free"][0]
    assert not outs["zero"][0] and not outs["none"][0]
    _assert_close(outs["zero"][1:], outs["none"][1:])
    _assert_close(outs["wide"][1:], outs["free"][1:])
    assert np.max(np.abs(outs["wide"][2] - outs["none"][2])) > 0.0
    # the bound is per coordinate: one just below the actual shift refuses it
    shift = np.abs(outs["free"][1][0] - outs["none"][1][0])
    assert not parallel_kernels.shift_within(shift, 0.999 * shift)
    assert parallel_kernels.shift_within(shift, shift)


def test_chunks_cover_every_point_once():
    for n_pts in (2, 3, 15, 29, 100):
        for th in (2, 3):
            b = parallel_kernels.chunk_bounds(n_pts, th)
            assert b[0] == 0 and b[-1] == n_pts
            assert all(hi - lo >= 1 for lo, hi in zip(b[:-1], b[1:], strict=True))


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="threads"):
        parallel_kernels.configure(threads=0)
    with pytest.raises(ValueError, match="scheme"):
        parallel_kernels.configure(scheme="gpu")


@pytest.mark.parametrize(("env", "expect"), [("1", "1"), ("3", "3"), ("", None), ("0", "error"),
                                             ("two", "error")])
def test_thread_count_from_the_environment(env, expect):
    code = "from twin import parallel_kernels as k; print(k.threads())"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "TWIN_KERNEL_THREADS": env}, timeout=120)
    if expect == "error":
        assert r.returncode != 0 and "TWIN_KERNEL_THREADS must be" in r.stderr
    else:
        default = "2" if (os.cpu_count() or 1) > 1 else "1"
        assert r.stdout.strip() == (expect or default), r.stderr
