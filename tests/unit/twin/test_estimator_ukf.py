"""The filter's arithmetic against independent forms: filterpy's stock UKF, the linear Kalman
filter, the full stacked update, the Joseph form of a suboptimal gain; and that filterpy is
used through its documented hooks only."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest
from filterpy.kalman import (
    KalmanFilter,
    MerweScaledSigmaPoints,
    SimplexSigmaPoints,
    UnscentedKalmanFilter,
)

import twin.estimator as estimator_module
from twin.drives import Drive
from twin.estimator import VirtualSensor
from twin.estimator_health import Health, NisMonitor
from twin.estimator_tuning import EstimatorTuning
from twin.estimator_ukf import (
    BatchedUKF,
    CachedSimplexSigmaPoints,
    PropagatedPoints,
    robust_sqrt,
)
from twin.estimator_update import (
    adapt_noise_variance,
    consider_update,
    project_on_span,
)
from twin.model import build_model
from twin.params import ParameterError, SystemParams, song2025
from twin.simulation import segment_table

DT = 1e-4


@pytest.fixture(scope="module")
def model():
    return build_model(song2025())


def test_cached_simplex_points_are_filterpys():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(14, 14))
    p = a @ a.T + 0.1 * np.eye(14)
    x = rng.normal(size=14)
    stock = SimplexSigmaPoints(14).sigma_points(x, p)
    cached = CachedSimplexSigmaPoints(14)
    pts = cached.sigma_points(x, p)
    np.testing.assert_allclose(pts, stock, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cached.Wm @ pts, x, atol=1e-12)
    np.testing.assert_allclose(((pts - x).T * cached.Wc) @ (pts - x), p, atol=1e-10)



def test_mirrored_simplex_keeps_two_moments_and_flips_the_third():
    """Reflected through the mean, the simplex keeps mean and covariance, and the unscented
    mean of a cubic (true mean 0 for a zero-mean Gaussian along any direction) changes sign,
    so that alternating the two draws cancels the simplex's third-moment error."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(14, 14))
    p = a @ a.T + 0.1 * np.eye(14)
    x = np.zeros(14)
    pts = CachedSimplexSigmaPoints(14)
    plain = pts.sigma_points(x, p)
    pts.mirrored = True
    mirror = pts.sigma_points(x, p)
    np.testing.assert_allclose(mirror, -plain, atol=1e-12)
    np.testing.assert_allclose(pts.Wm @ mirror, x, atol=1e-12)
    np.testing.assert_allclose(((mirror - x).T * pts.Wc) @ (mirror - x), p, atol=1e-10)
    direction = rng.normal(size=14)
    cubic_plain = pts.Wm @ (plain @ direction) ** 3
    cubic_mirror = pts.Wm @ (mirror @ direction) ** 3
    scale = float(direction @ p @ direction) ** 1.5
    assert abs(cubic_plain) > 0.05 * scale  # the simplex's own third moment is not small
    assert abs(cubic_plain + cubic_mirror) < 1e-9 * scale

def test_robust_sqrt_is_an_upper_factor_and_survives_indefinite_matrices():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(6, 6))
    p = a @ a.T + np.eye(6)
    u = robust_sqrt(p)
    np.testing.assert_allclose(u, np.triu(u))
    np.testing.assert_allclose(u.T @ u, p, rtol=1e-12, atol=1e-12)
    bad = p.copy()
    bad[0, 0] = -1.0
    u = robust_sqrt(bad)
    w, v = np.linalg.eigh(bad)
    np.testing.assert_allclose(u.T @ u, (v * np.clip(w, 0.0, None)) @ v.T, atol=1e-9)


@pytest.mark.parametrize("kind", ["merwe", "simplex"])
def test_batched_hooks_give_stock_filterpy_results(model, kind):
    """The gear model with its augmented parameters, per point (stock) and batched."""
    tuning = EstimatorTuning(reference_max_step_s=0.0)  # stock fx is called per point
    est = VirtualSensor.from_params(song2025(), 300.0, 300.0, model=model, tuning=tuning)
    n = est.dim_x
    if kind == "merwe":
        pts = [MerweScaledSigmaPoints(n, 0.5, 2.0, 0.0, sqrt_method=robust_sqrt)
               for _ in range(2)]
    else:
        pts = [SimplexSigmaPoints(n, sqrt_method=robust_sqrt),
               CachedSimplexSigmaPoints(n, sqrt_method=robust_sqrt)]

    def hx_batch(s, seg):
        return est._outputs(s, seg)[0]

    stock = UnscentedKalmanFilter(n, 4, 1e-3, points=pts[0],
                                  fx=lambda x, dt, segs: est._fx(x[None, :], dt, segs)[0],
                                  hx=lambda x, seg: hx_batch(x[None, :], seg)[0])
    batched = BatchedUKF(n, 4, 1e-3, hx=hx_batch, fx=est._fx, points=pts[1])
    for f in (stock, batched):
        f.x = est.ukf.x.copy()
        f.x[est.parameter_index["hertz_constant"]] = 0.2  # K_b off its nominal value
        f.P = est.initial_covariance() * 1e-4
        f.Q = est.process_noise(1e-3, 200.0)
        f.R = np.eye(4) * 0.25
    segs, _ = segment_table(Drive.from_params(song2025(), speed_rpm=2000.0), 0.0, 30, DT, 0.0)
    rng = np.random.default_rng(5)
    for c in range(3):
        s = segs[10 * c:10 * c + 10]
        z = rng.normal(size=4) * 5.0
        for f in (stock, batched):
            f.predict(dt=1e-3, segs=s)
            f.update(z, seg=s[-1])
        np.testing.assert_allclose(batched.x, stock.x, rtol=0,
                                   atol=1e-9 * np.max(np.abs(stock.x)))
        np.testing.assert_allclose(batched.P, stock.P, rtol=0,
                                   atol=1e-7 * np.max(np.abs(stock.P)))
    assert np.max(np.abs(batched.x - est.ukf.x)) > 1e-6  # the filter did move


def _oscillator():
    dt, w, zeta = 0.05, 2.0, 0.05
    a = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
    f_mat = np.eye(2) + a * dt + a @ a * dt * dt / 2
    h_mat = np.array([[1.0, 0.0], [-w * w, -2 * zeta * w]])
    return dt, f_mat, h_mat


@pytest.mark.parametrize("noise_before", [False, True])
def test_ukf_equals_linear_kalman_filter(noise_before):
    """Linear model: the unscented transform is exact, so the UKF is filterpy's KalmanFilter;
    with the noise added before the propagation and the propagated points kept
    (PropagatedPoints), it is the Kalman filter whose process noise is F Q F^T."""
    dt, f_mat, h_mat = _oscillator()
    q = np.array([[1e-4, 0.0], [0.0, 1e-3]])
    r = np.diag([1e-2, 1e-2])
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.F, kf.H, kf.R = f_mat, h_mat, r
    kf.Q = f_mat @ q @ f_mat.T if noise_before else q
    kf.x = np.array([[1.0], [0.0]])
    kf.P = np.eye(2) * 0.5
    pts = MerweScaledSigmaPoints(2, 0.5, 2.0, 0.0)
    ukf = BatchedUKF(2, 2, dt, hx=lambda s: s @ h_mat.T, fx=lambda s, dt: s @ f_mat.T,
                     points=PropagatedPoints(pts) if noise_before else pts)
    ukf.x, ukf.P, ukf.R = np.array([1.0, 0.0]), np.eye(2) * 0.5, r
    if noise_before:
        ukf.Q, ukf.process_noise_before = np.zeros((2, 2)), q
    else:
        ukf.Q = q
    rng = np.random.default_rng(6)
    x_true = np.array([1.2, 0.3])
    for _ in range(60):
        x_true = f_mat @ x_true
        z = h_mat @ x_true + rng.normal(size=2) * 0.1
        kf.predict()
        kf.update(z)
        ukf.predict()
        ukf.update(z)
        np.testing.assert_allclose(ukf.x, kf.x.ravel(), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ukf.P, kf.P, rtol=1e-9, atol=1e-12 * np.max(np.abs(kf.P)))


def test_projected_update_is_the_full_stacked_update():
    """60 stacked measurements of a 5-state linear model: filterpy's update on all 60 values
    and on their projection on the points' span give the same mean and covariance, and the
    residual outside the span makes up the rest of the stacked NIS."""
    rng = np.random.default_rng(8)
    n, m = 5, 60
    h_mat = rng.normal(size=(m, n))
    a = rng.normal(size=(n, n))
    p0 = a @ a.T + np.eye(n)
    x0 = rng.normal(size=n)
    z = h_mat @ rng.normal(size=n) + rng.normal(size=m)
    res = []
    for project in (False, True):
        pts = CachedSimplexSigmaPoints(n)
        ukf = BatchedUKF(n, m, 1.0, hx=lambda s: s @ h_mat.T, fx=lambda s, dt: s, points=pts)
        ukf.x, ukf.P, ukf.Q = x0.copy(), p0.copy(), np.zeros((n, n))
        ukf.predict()
        if project:
            hw = ukf.sigmas_f @ h_mat.T
            zp, hz, e_perp, _ = project_on_span(hw, z, ukf.Wm)
            assert zp.size == n + 1
            ukf.update(zp, R=np.eye(zp.size), hx=lambda _s, hz=hz: hz)
        else:
            ukf.update(z, R=np.eye(m))
        res.append((ukf.x.copy(), ukf.P.copy(), float(ukf.y @ ukf.SI @ ukf.y)))
    (x_full, p_full, nis_full), (x_proj, p_proj, nis_proj) = res
    np.testing.assert_allclose(x_proj, x_full, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p_proj, p_full, rtol=1e-8, atol=1e-12)
    assert nis_proj + float(e_perp @ e_perp) == pytest.approx(nis_full, rel=1e-9)


@pytest.mark.parametrize(("prior_std", "k"), [(100.0, 40), (3.0, 40), (0.2, 40), (3.0, 2)])
def test_offset_rows_give_the_update_of_a_filter_with_offset_states(prior_std, k):
    """40 samples on each of 4 channels of a 5-state linear model, each channel offset by a
    constant of prior std ``prior_std`` about a guess: the update on the span plus one row
    per channel mean (``ChannelOffsets.split``, the offset's mean off and its variance
    added, ``ChannelOffsets.learn`` after) gives the posterior of x, and of the offsets, that
    a second implementation gives: the plain stacked update of all 160 values with the four
    offsets as states. With a flat prior (std 1e4, where the augmented update's own
    arithmetic fails), whatever offsets are added to the data, x's posterior does not move.
    Also on a cycle of 2 samples per channel (8 values: fewer than the points plus the four
    means, where the span is the whole rest)."""
    from twin.estimator_offsets import ChannelOffsets

    rng = np.random.default_rng(11)
    n, ch = 5, 4
    m = k * ch
    channel = np.tile(np.arange(ch), k)  # raveled (k, ch), as the filter's samples
    h_mat = rng.normal(size=(m, n)) + 0.5 * rng.normal(size=(1, n))  # with a DC part
    a = rng.normal(size=(n, n))
    p0 = a @ a.T + np.eye(n)
    x0 = rng.normal(size=n)
    guess = np.array([0.3, -1.0, 0.0, 2.0])
    offsets = guess + prior_std * np.array([0.7, -1.5, 1.2, 0.1])
    z = h_mat @ rng.normal(size=n) + rng.normal(size=m) + offsets[channel]
    sig = np.ones(ch)  # z is whitened already

    def with_rows(z, prior_std=prior_std):
        pts = CachedSimplexSigmaPoints(n)
        ukf = BatchedUKF(n, m, 1.0, hx=None, fx=lambda s, dt: s, points=pts)
        ukf.x, ukf.P, ukf.Q = x0.copy(), p0.copy(), np.zeros((n, n))
        ukf.predict()
        off = ChannelOffsets(ch, prior_std, 0.0)
        off.mean[:] = guess
        ok = np.ones((k, ch), dtype=bool)
        hw, zw, rows = off.split(ukf.sigmas_f @ h_mat.T, z, ok, ok.ravel(), sig)
        zp, hz, e_perp, q = project_on_span(hw, zw, ukf.Wm, rows.basis)
        assert np.abs(np.hstack([q, rows.basis]).T @ e_perp).max() < 1e-9  # outside both
        zs, hs = np.append(zp, rows.z), np.hstack([hz, rows.h])
        ukf.update(zs, R=np.diag(np.append(np.ones(zp.size), 1.0 + rows.var)),
                   hx=lambda _s: hs)
        off.learn(rows, sig, (ukf.SI @ ukf.y)[zp.size:], np.diag(ukf.SI)[zp.size:])
        return ukf.x.copy(), ukf.P.copy(), off

    # the second implementation: x augmented with the four offsets, all 160 values at once
    h_aug = np.hstack([h_mat, (channel[:, None] == np.arange(ch)).astype(float)])
    p_aug = np.zeros((n + ch, n + ch))
    p_aug[:n, :n], p_aug[n:, n:] = p0, prior_std ** 2 * np.eye(ch)
    x_aug = np.append(x0, guess)
    s_mat = h_aug @ p_aug @ h_aug.T + np.eye(m)
    gain = p_aug @ h_aug.T @ np.linalg.inv(s_mat)
    x_ref = x_aug + gain @ (z - h_aug @ x_aug)
    p_ref = p_aug - gain @ s_mat @ gain.T

    x1, p1, off = with_rows(z)
    np.testing.assert_allclose(x1, x_ref[:n], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(p1, p_ref[:n, :n], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(off.mean, x_ref[n:], rtol=1e-5, atol=1e-6 * prior_std)
    np.testing.assert_allclose(off.var, np.diag(p_ref)[n:], rtol=1e-4)
    if prior_std == 100.0:
        xf, pf, _ = with_rows(z, 1e4)
        x2, p2, _ = with_rows(z + np.array([-50.0, 9.81, 0.0, 3.3])[channel], 1e4)
        np.testing.assert_allclose(x2, xf, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(p2, pf, rtol=1e-6, atol=1e-9)


def test_consider_update_is_the_joseph_form_of_its_gain():
    """Schmidt's consider update against (I - G H) P (I - G H)^T + G R G^T, the covariance
    of any gain G on a linear measurement; the consider state keeps its prior."""
    rng = np.random.default_rng(9)
    n, m = 4, 3
    a = rng.normal(size=(n, n))
    p = a @ a.T + np.eye(n)
    h_mat = rng.normal(size=(m, n))
    r = np.eye(m) * 0.3
    s = h_mat @ p @ h_mat.T + r
    k = p @ h_mat.T @ np.linalg.inv(s)
    x = rng.normal(size=n)
    y = rng.normal(size=m)
    x_new, p_new = consider_update(x, p, k, s, y, [3])
    g = k.copy()
    g[3] = 0.0
    i_gh = np.eye(n) - g @ h_mat
    np.testing.assert_allclose(p_new, i_gh @ p @ i_gh.T + g @ r @ g.T, rtol=1e-10, atol=1e-12)
    assert x_new[3] == x[3] and p_new[3, 3] == pytest.approx(p[3, 3], rel=1e-12)
    # the estimated states' block is the optimal filter's
    np.testing.assert_allclose(p_new[:3, :3], (p - k @ s @ k.T)[:3, :3], rtol=1e-10)


def test_noise_estimate_finds_the_variance_of_white_noise():
    """Whitened residuals of a noise 3 times the assumed std: the estimate goes to 9."""
    rng = np.random.default_rng(10)
    var = np.ones(4)
    ok = np.ones((40, 4), dtype=bool)
    for _ in range(200):
        e = rng.normal(size=160) * 3.0 / np.sqrt(np.repeat(var[None, :], 40, 0).ravel())
        adapt_noise_variance(var, e, ok, ok.ravel(), 0.0, 0.05, 1e-6)
    np.testing.assert_allclose(var, 9.0, rtol=0.15)


def test_nis_monitor_is_never_nan():
    mon = NisMonitor(3)
    assert mon.mean() == 0.0
    for v in (1.0, 2.0, 3.0, 4.0):
        mon.add(v)
    assert mon.full and mon.mean() == pytest.approx(3.0)
    mon.clear()
    assert mon.mean() == 4.0
    assert Health.RECOVERING == "recovering" and str(Health.OK) == "ok"


class _GuardedUKF(BatchedUKF):
    """Records writes of filterpy's internals from outside filterpy and the hook."""

    written: set = set()

    def __setattr__(self, name, value):
        if name in {"_num_sigmas", "Wm", "Wc", "sigmas_f", "points_fn"}:
            caller = sys._getframe(1)
            inside = "filterpy" in caller.f_code.co_filename or (
                name == "sigmas_f" and caller.f_code.co_name == "compute_process_sigmas")
            if not inside:
                _GuardedUKF.written.add(name)
        super().__setattr__(name, value)


def test_filterpy_internals_are_never_written(model, monkeypatch):
    """Switching sigma-point sets (merwe at start, simplex after) changes filter objects,
    never filterpy's private fields."""
    monkeypatch.setattr(estimator_module, "BatchedUKF", _GuardedUKF)
    _GuardedUKF.written = set()
    # (the settled set stays the simplex however wide the posterior of 120 random samples)
    tuning = EstimatorTuning(startup_s=0.004, presettle_s=0.0, wide_clearance_ln_std=0.0)
    est = VirtualSensor.from_params(song2025(), 300.0, 300.0, model=model, tuning=tuning)
    assert est.points_kind == "simplex"
    segs, _ = segment_table(Drive.from_params(song2025(), speed_rpm=1000.0), 0.0, 120, DT, 0.0)
    t_ns = np.arange(1, 121) * 100_000
    acc = np.random.default_rng(1).normal(size=(120, 4))
    est.process(segs[:40], t_ns[:40], acc[:40])
    assert est.points_kind == "merwe" and est.ukf.Wm.size == 2 * est.dim_x + 1
    est.process(segs[40:], t_ns[40:], acc[40:])
    assert est.points_kind == "simplex" and est.ukf.Wm.size == est.dim_x + 1
    assert isinstance(est.ukf, _GuardedUKF)
    assert _GuardedUKF.written == set()


def test_tuning_is_validated_and_lives_apart_from_the_parameters():
    with pytest.raises(ParameterError, match="sigma_points"):
        EstimatorTuning(sigma_points="julier")
    with pytest.raises(ParameterError, match="update_every_samples"):
        EstimatorTuning(update_every_samples=0)
    with pytest.raises(ParameterError, match="long_cycle_factor"):
        EstimatorTuning(long_cycle_factor=0)
    with pytest.raises(ParameterError, match="long_cycle_min_rpm"):
        EstimatorTuning(long_cycle_min_rpm=-1.0)
    with pytest.raises(ParameterError, match="wide_sigma_points"):
        EstimatorTuning(wide_sigma_points="julier")
    with pytest.raises(ParameterError, match="narrow_clearance_ln_std"):
        EstimatorTuning(narrow_clearance_ln_std=0.01)  # above the bound to go wide
    EstimatorTuning(wide_clearance_ln_std=0.0, narrow_clearance_ln_std=0.01)  # never wide
    with pytest.raises(ParameterError, match="hertz_constant"):
        EstimatorTuning(hertz_constant="guess")
    with pytest.raises(ParameterError, match="support_stiffness_ln_std"):
        EstimatorTuning(support_stiffness_ln_std=-0.1)
    with pytest.raises(ParameterError, match="support_anisotropy_ln_std"):
        EstimatorTuning(support_anisotropy_ln_std=-0.1)
    for b in (2.0, 3.0, -1.0, math.inf):  # at or below the drift test's 3: a bound it hides
        with pytest.raises(ParameterError, match="parameter_bound_sigmas"):
            EstimatorTuning(parameter_bound_sigmas=b)
    EstimatorTuning(parameter_bound_sigmas=0.0)  # unbounded
    assert "estimator" not in song2025().to_dict()
    # a parameter file written before the move still loads; its filter settings are ignored
    old = song2025().to_dict()
    old["estimator"] = dataclasses.asdict(EstimatorTuning())
    assert SystemParams.from_dict(old) == SystemParams.from_dict(song2025().to_dict())


def test_parameter_roles_set_the_state(model):
    est = VirtualSensor.from_params(song2025(), 300.0, 300.0, model=model, tuning=EstimatorTuning(
        support_stiffness="fixed", mesh_damping="consider"))
    assert est.parameter_names == ["hertz_constant", "mesh_damping", "ste_amplitude",
                                   "bearing_damping", "support_damping",
                                   "sensor_turn_pinion", "sensor_turn_gear",
                                   "support_anisotropy"]
    assert est.dim_x == 19
    q = est.process_noise(4e-3, 100.0)
    assert q[est.parameter_index["mesh_damping"]].max() == 0.0  # a consider state never walks
    sd = est.prior_std()
    assert sd[est.parameter_index["hertz_constant"]] == 0.4


@pytest.mark.parametrize("k", [1, 40, 100, 250])
def test_blocks_are_cut_into_nearly_equal_cycles(k):
    """Every row in exactly one cycle, cycles within one row of each other in length and
    about k long: a block one row short of k is one cycle, not k - 1 and 1."""
    from twin.estimator_update import cycle_bounds

    assert cycle_bounds(0, k) == [0]
    for n in range(1, 1001):
        b = np.array(cycle_bounds(n, k))
        lengths = np.diff(b)
        assert b[0] == 0 and b[-1] == n and lengths.min() >= 1
        assert lengths.max() - lengths.min() <= 1
        assert lengths.size == max(1, round(n / k))
    assert cycle_bounds(99, 100) == [0, 99] and cycle_bounds(101, 100) == [0, 101]


def test_residual_whiteness_tells_sensor_noise_from_what_the_model_misses():
    """White noise: lag-1 autocorrelation within a few 1/sqrt(k) of 0; a residual that
    follows the mesh (a sinusoid in noise, as a model error is) is far from it. Nothing is
    reported before a window's worth; masked-out samples do not count."""
    from twin.estimator_health import ResidualWhiteness

    rng = np.random.default_rng(11)
    k, window = 100, 40
    white, tonal = ResidualWhiteness(window), ResidualWhiteness(window)
    mask = np.ones(k * 4, dtype=bool)
    mask[4 * 10:4 * 12] = False  # two samples unusable
    t = np.arange(k)[:, None]
    for i in range(window):
        assert white.worst() == 0.0 or i >= window // 4
        noise = rng.normal(size=(k, 4))
        white.add(noise.ravel()[mask], mask, (k, 4))
        tone = np.sin(2 * np.pi * 0.07 * t + i) + 0.3 * noise
        tonal.add(tone.ravel()[mask], mask, (k, 4))
    assert white.worst() < 4.0 / np.sqrt(k * window)
    assert tonal.worst() > 0.7
    tonal.clear()
    assert tonal.worst() == 0.0


def test_whiteness_takes_off_what_the_span_does_to_white_noise():
    """A 10-sample cycle of 4 channels with 12 smooth directions taken out (as the points'
    predictions span): white noise then reads about -0.25, beyond the 0.2 that says
    ``degraded``; with the span's expectation taken off it reads 0 within its scatter, and
    a residual coloured like a model error (AR(1), 0.5) still reads coloured. The expectation
    is checked against Monte Carlo."""
    from twin.estimator_health import ResidualWhiteness, white_noise_lag1

    rng = np.random.default_rng(5)
    k, ch, r, window = 10, 4, 12, 400
    t = np.linspace(0.0, 1.0, k)[:, None, None]
    raw, fixed, ar = (ResidualWhiteness(window) for _ in range(3))
    mask = np.ones(k * ch, dtype=bool)
    expected, mc = [], []
    for _ in range(window):
        freq = rng.uniform(0.2, 1.5, size=(1, ch, r))
        span = np.sin(2 * np.pi * freq * t + rng.uniform(0, 6.3, size=(1, ch, r)))
        basis, _ = np.linalg.qr(span.reshape(k * ch, r))
        noise = rng.normal(size=k * ch)
        e_perp = noise - basis @ (basis.T @ noise)
        raw.add(e_perp, mask, (k, ch))
        fixed.add(e_perp, mask, (k, ch), basis)
        coloured = np.empty((k, ch))
        coloured[0] = rng.normal(size=ch)
        for i in range(1, k):
            coloured[i] = 0.5 * coloured[i - 1] + np.sqrt(0.75) * rng.normal(size=ch)
        c = coloured.ravel()
        ar.add(c - basis @ (basis.T @ c), mask, (k, ch), basis)
        if len(expected) == 40:
            continue
        expected.append(white_noise_lag1(basis, mask, (k, ch)))
        x = rng.normal(size=(2000, k * ch))
        xp = (x - (x @ basis) @ basis.T).reshape(2000, k, ch)
        mc.append(np.sum(xp[:, 1:] * xp[:, :-1], axis=(0, 1)) / np.sum(xp * xp, axis=(0, 1)))
    print("expected", np.mean(expected, axis=0), "Monte Carlo", np.mean(mc, axis=0), "raw",
          raw.value, "corrected", fixed.value, "coloured", ar.value)
    assert np.allclose(np.mean(expected, axis=0), np.mean(mc, axis=0), atol=0.01)
    assert np.all(raw.value < -0.12)
    assert fixed.worst() < 0.08
    assert np.all(ar.value > 0.25)
