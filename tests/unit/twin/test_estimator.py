"""The UKF virtual sensor: filterpy's math through the batched hooks, convergence on the plant,
and the handling of faulty samples."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from filterpy.kalman import (
    KalmanFilter,
    MerweScaledSigmaPoints,
    SimplexSigmaPoints,
    UnscentedKalmanFilter,
)

from twin.drives import Drive
from twin.estimator import (
    I_THETA,
    BatchedUKF,
    CachedSimplexSigmaPoints,
    VirtualSensor,
    robust_sqrt,
)
from twin.model import build_model
from twin.params import EstimatorTuning, ParameterError, song2025
from twin.plant import Plant
from twin.signals import AccelBlock, TruthState
from twin.simulation import segment_table
from twin.tracking import Tracker

DT = 1e-4
SETTLE_S = 0.3
K = song2025().estimator.update_every_samples


@pytest.fixture(scope="module")
def model():
    return build_model(song2025())


# --- filterpy's math through the hooks ---------------------------------------------------------


def test_cached_simplex_points_are_filterpys():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(11, 11))
    p = a @ a.T + 0.1 * np.eye(11)
    x = rng.normal(size=11)
    stock = SimplexSigmaPoints(11).sigma_points(x, p)
    cached = CachedSimplexSigmaPoints(11)
    pts = cached.sigma_points(x, p)
    np.testing.assert_allclose(pts, stock, rtol=0, atol=1e-12)
    # and they carry the mean and covariance (n + 1 points, equal weights)
    np.testing.assert_allclose(cached.Wm @ pts, x, atol=1e-12)
    np.testing.assert_allclose(((pts - x).T * cached.Wc) @ (pts - x), p, atol=1e-10)


def test_robust_sqrt_is_an_upper_factor_and_survives_indefinite_matrices():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6))
    p = a @ a.T + np.eye(6)
    u = robust_sqrt(p)
    np.testing.assert_allclose(u, np.triu(u))  # Cholesky's upper factor when it exists
    np.testing.assert_allclose(u.T @ u, p, rtol=1e-12, atol=1e-12)
    bad = p.copy()
    bad[0, 0] = -1.0  # indefinite: Cholesky fails
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(bad)
    u = robust_sqrt(bad)
    assert np.all(np.isfinite(u))
    w, v = np.linalg.eigh(bad)
    clipped = (v * np.clip(w, 0.0, None)) @ v.T
    np.testing.assert_allclose(u.T @ u, clipped, atol=1e-9)


def _model_filters(model, points_stock, points_batched):
    """The stock filterpy UKF (fx, hx per point) and BatchedUKF on the gear model."""
    est = VirtualSensor.from_params(song2025(), 300.0, 300.0, model=model)
    fx_batch, hx_batch = est._fx, est._hx

    def fx_one(x, dt, segs):
        return fx_batch(x[None, :], dt, segs)[0]

    def hx_one(x, seg):
        return hx_batch(x[None, :], seg)[0]

    stock = UnscentedKalmanFilter(11, 4, 1e-3, hx=hx_one, fx=fx_one, points=points_stock)
    batched = BatchedUKF(11, 4, 1e-3, hx=hx_batch, fx=fx_batch, points=points_batched)
    for f in (stock, batched):
        f.x = est.ukf.x.copy()
        f.P = est.initial_covariance() * 1e-4
        f.Q = est._process_noise(1e-3)
        f.R = np.eye(4) * 0.25
    return est, stock, batched


@pytest.mark.parametrize("kind", ["merwe", "simplex"])
def test_batched_hooks_give_stock_filterpy_results(model, kind):
    if kind == "merwe":
        pts = [MerweScaledSigmaPoints(11, 0.5, 2.0, 0.0, sqrt_method=robust_sqrt)
               for _ in range(2)]
    else:
        pts = [SimplexSigmaPoints(11, sqrt_method=robust_sqrt),
               CachedSimplexSigmaPoints(11, sqrt_method=robust_sqrt)]
    est, stock, batched = _model_filters(model, *pts)
    drive = Drive.from_params(song2025(), speed_rpm=2000.0)
    segs, _ = segment_table(drive, 0.0, 30, DT, 0.0)
    rng = np.random.default_rng(5)
    # the reference trajectory (defect correction) starts from the prior mean: stock fx is
    # called per point, so switch it off for an exact comparison
    est.tuning = dataclasses.replace(est.tuning, reference_max_step_s=0.0)
    for c in range(3):
        s = segs[10 * c:10 * c + 10]
        z = rng.normal(size=4) * 5.0
        for f in (stock, batched):
            f.predict(dt=1e-3, segs=s)
            f.update(z, seg=s[-1])
        # round-off only: the stiff model amplifies the last bits of the vectorised sums
        scale_x = np.max(np.abs(stock.x))
        np.testing.assert_allclose(batched.x, stock.x, rtol=0, atol=1e-9 * scale_x)
        np.testing.assert_allclose(batched.P, stock.P, rtol=0,
                                   atol=1e-7 * np.max(np.abs(stock.P)))
    assert np.max(np.abs(batched.x - est.ukf.x)) > 1e-6  # the filter did move


def test_ukf_equals_linear_kalman_filter_on_a_linear_problem():
    """A damped oscillator observed in position and acceleration: with a linear model the
    unscented transform is exact, so the UKF must be filterpy's KalmanFilter."""
    dt, w, zeta = 0.05, 2.0, 0.05
    a = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    f_mat = np.eye(2) + a * dt + a @ a * dt * dt / 2  # any linear map will do
    h_mat = np.array([[1.0, 0.0], [-w * w, -2 * zeta * w]])
    q = np.array([[1e-4, 0.0], [0.0, 1e-3]])
    r = np.diag([1e-2, 1e-2])
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.F, kf.H, kf.Q, kf.R = f_mat, h_mat, q, r
    kf.x = np.array([[1.0], [0.0]])
    kf.P = np.eye(2) * 0.5
    ukf = BatchedUKF(2, 2, dt, hx=lambda s: s @ h_mat.T, fx=lambda s, dt: s @ f_mat.T,
                     points=MerweScaledSigmaPoints(2, 0.5, 2.0, 0.0))
    ukf.x, ukf.P, ukf.Q, ukf.R = np.array([1.0, 0.0]), np.eye(2) * 0.5, q, r
    rng = np.random.default_rng(6)
    x_true = np.array([1.2, 0.3])
    for _ in range(60):
        x_true = f_mat @ x_true
        z = h_mat @ x_true + rng.normal(size=2) * np.sqrt(np.diag(r))
        kf.predict()
        kf.update(z)
        ukf.predict()
        ukf.update(z)
        np.testing.assert_allclose(ukf.x, kf.x.ravel(), rtol=1e-9, atol=1e-12)
        # KalmanFilter uses the Joseph form, the UKF P - K S K^T: equal up to cancellation
        np.testing.assert_allclose(ukf.P, kf.P, rtol=1e-9, atol=1e-12 * np.max(np.abs(kf.P)))


def test_tuning_is_validated():
    with pytest.raises(ParameterError, match="sigma_points"):
        EstimatorTuning(sigma_points="julier")
    with pytest.raises(ParameterError, match="update_every_samples"):
        EstimatorTuning(update_every_samples=0)
    with pytest.raises(ParameterError, match="accel_noise_std_m_per_s2"):
        EstimatorTuning(accel_noise_std_m_per_s2=-1.0)


# --- against the plant -------------------------------------------------------------------------


def plant_stream(clearance_m: float, rpm: float, duration_s: float, seed: int = 2):
    """Segments, sample times, accelerations and truth of the plant, as the loop would give."""
    p = song2025().replace(**{"bearing.clearance_m": clearance_m})
    drive = Drive.from_params(p, speed_rpm=rpm)
    plant = Plant(p, drive, seed=seed, settle_s=SETTLE_S)
    _, phi0 = segment_table(drive, -SETTLE_S, int(round(SETTLE_S / DT)), DT, 0.0)
    t_ns, acc, truth = [], [], {}
    for s in plant.samples(duration_s):
        if isinstance(s, AccelBlock):
            t_ns.append(s.times_ns())
            acc.append(s.samples)
        elif isinstance(s, TruthState):
            truth[s.t_ns] = s
    t_ns, acc = np.concatenate(t_ns), np.concatenate(acc)  # segment i ends at row i
    segs, _ = segment_table(drive, 0.0, t_ns.size, DT, phi0)
    t_in, t_load = drive.torques_Nm(np.array([0.0]), np.array([phi0]))
    return segs, t_ns, acc, truth, (float(t_in[0]), float(t_load[0]))


def feed(est, segs, t_ns, acc, block=100):
    outs = []
    for i in range(0, t_ns.size, block):
        out = est.process(segs[i:i + block], t_ns[i:i + block], acc[i:i + block])
        outs.append((out, list(est.cycle_estimates)))
    return outs


CONVERGE_S = 1.2
FAULT_S = 0.5
TRUE_C = 20e-6


@pytest.fixture(scope="module")
def converged(model):
    segs, t_ns, acc, truth, torques = plant_stream(TRUE_C, 1000.0, CONVERGE_S + FAULT_S)
    n = int(round(CONVERGE_S / DT))
    est = VirtualSensor.from_params(song2025(), *torques, model=model)
    tracker: Tracker = est  # the protocol the loop drives (not runtime-checkable)
    assert callable(tracker.process) and callable(tracker.reset)
    outs = feed(est, segs[:n], t_ns[:n], acc[:n])
    rest = (segs[n:], t_ns[n:], acc[n:])
    return est, outs, rest, truth


def test_converges_to_the_plants_clearance_and_centre_distance(converged):
    est, outs, _, truth = converged
    e = est.last_estimate
    # from the 10 um prior to the plant's 20 um, with an honest band
    assert abs(e.bearing_clearance_m - TRUE_C) < 1.5e-6
    assert abs(e.bearing_clearance_m - TRUE_C) < 3.0 * e.bearing_clearance_std_m
    assert e.bearing_clearance_std_m < 2e-6
    assert e.health == "ok"
    # the dynamic centre distance against the plant's truth over the last half second
    errs, stds = [], []
    for _, ests in outs:
        for x in ests:
            if x.t_ns in truth and x.t_ns >= 0.7e9:
                errs.append(x.center_distance_m - truth[x.t_ns].center_distance_m)
                stds.append(x.center_distance_std_m)
    errs, stds = np.array(errs), np.array(stds)
    assert errs.size >= 0.45 / (K * DT)
    assert np.sqrt(np.mean(errs ** 2)) < 1e-6
    assert np.mean(np.abs(errs) < 3 * stds) > 0.9
    # the state stream: one state per cycle, at the cycle ends
    out, ests = outs[-1]
    assert [s.t_ns for s in out.states] == [x.t_ns for x in ests]
    assert out.estimate is ests[-1]


FIRST = int(round(CONVERGE_S / DT)) + 1
"""Sample number of the first row after convergence. Cycles end on multiples of K samples
and at the end of every block ``feed`` hands over (100 rows)."""


def cycle_ends(a: int, b: int, whole: bool = False) -> list[int]:
    """Rows in [a, b) that end a cycle (with ``whole``: whose cycle lies inside [a, b))."""
    ends = [i for i in range(b) if (FIRST + i) % K == 0 or (i + 1) % 100 == 0]
    starts = [0] + [e + 1 for e in ends[:-1]]
    return [e for s, e in zip(starts, ends, strict=True) if e >= a and (not whole or s >= a)]


def _run_fault(converged, corrupt):
    est0, _, (segs, t_ns, acc, ), _ = converged
    est = copy.deepcopy(est0)
    acc = acc.copy()
    info = corrupt(acc)
    outs = feed(est, segs, t_ns, acc)
    health = [x.health for _, ests in outs for x in ests]
    return est, health, info, est0


def _recovered(est):
    e = est.last_estimate
    assert np.isfinite(e.bearing_clearance_m) and np.isfinite(e.center_distance_m)
    assert abs(e.bearing_clearance_m - TRUE_C) < 2e-6
    assert e.health == "ok"


def test_nan_block_and_absurd_samples_are_skipped(converged):
    def corrupt(acc):
        acc[1000:1100] = np.nan  # a whole 10 ms block lost
        # and absurd values at the ends of two later cycles
        ends = cycle_ends(1200, 1400)[:2]
        acc[ends[0], 0] = 1e7
        acc[ends[1], 2] = -np.inf
    est, health, _, est0 = _run_fault(converged, corrupt)
    # every channel of the block's cycles was dead, and one channel of two more cycles; the
    # rejections are not counted as bad updates and nothing is poisoned
    dead = est.counters.dead_channel_samples - est0.counters.dead_channel_samples
    assert dead == 4 * len(cycle_ends(1000, 1100)) + 2
    assert est.counters.rejected_updates - est0.counters.rejected_updates <= 3
    _recovered(est)


def test_channel_stuck_at_zero_is_not_used(converged):
    def corrupt(acc):
        acc[1000:2000, 1] = 0.0  # a_yp stuck for 0.1 s
    est, health, _, est0 = _run_fault(converged, corrupt)
    dead = est.counters.dead_channel_samples - est0.counters.dead_channel_samples
    assert dead == len(cycle_ends(1000, 2000, whole=True))
    _recovered(est)


def test_noise_burst_is_rejected_and_flagged(converged):
    rng = np.random.default_rng(7)

    def corrupt(acc):
        acc[1000:1500] += rng.normal(size=(500, 4)) * 10.0  # 100x the sensor noise, 50 ms
    est, health, _, est0 = _run_fault(converged, corrupt)
    rejected = est.counters.rejected_updates - est0.counters.rejected_updates
    assert rejected >= 0.6 * len(cycle_ends(1000, 1500))
    during = health[1000 // K:1500 // K]
    assert "degraded" in during or "recovering" in during
    _recovered(est)


def test_divergence_is_detected_and_recovered(converged):
    est0, _, (segs, t_ns, acc), truth = converged
    est = copy.deepcopy(est0)
    # 30 um off in y_p and sure of itself: a diverged filter, which the gate alone would keep
    # rejecting every sample
    est.ukf.x[1] += 30.0
    est.ukf.P *= 1e-10
    est.ukf.next_sigmas = None
    # Q alone would re-grow P until the gate lets the data in again after some 15 cycles;
    # a shorter patience makes the monitor step in first
    est.tuning = dataclasses.replace(est.tuning, max_rejections=5)
    outs = feed(est, segs, t_ns, acc)
    health = [x.health for _, ests in outs for x in ests]
    assert est.counters.recoveries > est0.counters.recoveries
    assert "degraded" in health[:3] and "recovering" in health[:10]
    tail = [x for _, ests in outs for x in ests if x.t_ns >= t_ns[-1] - 0.1e9]
    errs = [x.center_distance_m - truth[x.t_ns].center_distance_m for x in tail
            if x.t_ns in truth]
    assert np.sqrt(np.mean(np.square(errs))) < 1e-6


def test_reset_returns_to_the_prior(converged, model):
    est = copy.deepcopy(converged[0])
    est.reset()
    assert est.ukf.x[I_THETA] == 0.0
    assert est.clearance_m == pytest.approx(song2025().estimator.clearance_prior_m)
    np.testing.assert_array_equal(est.ukf.P[:10, :10], est.initial_covariance()[:10, :10])
