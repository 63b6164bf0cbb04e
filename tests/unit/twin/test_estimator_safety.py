"""The UKF's numerical safeguards, each against what it must do (twin/estimator_safety.py,
the tempered start of twin/estimator_update.py)."""

from __future__ import annotations

import numpy as np
import pytest

from twin.estimator_safety import (
    carried_over,
    contract_points,
    physical,
    reinflated,
    symmetric_positive,
    usable_samples,
)
from twin.estimator_update import tempering


def test_tempering_decays_geometrically_to_one():
    assert tempering(1e4, 0.0, 0.3) == pytest.approx(1e4)
    assert tempering(1e4, 0.15, 0.3) == pytest.approx(100.0)  # half way: the square root
    assert tempering(1e4, 0.3, 0.3) == 1.0
    assert tempering(1e4, 5.0, 0.3) == 1.0
    assert tempering(1e4, 0.0, 0.0) == 1.0  # no start-up phase


def test_an_indefinite_covariance_is_made_positive_definite():
    rng = np.random.default_rng(0)
    v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    p = (v * np.array([5.0, 3.0, 1.0, 0.5, -0.2, -1e-3])) @ v.T
    fixed = symmetric_positive(p)
    np.linalg.cholesky(fixed)  # raises if not positive definite
    w = np.linalg.eigvalsh(fixed)
    assert np.allclose(np.sort(w)[2:], [0.5, 1.0, 3.0, 5.0])  # the positive part is kept
    good = (v * np.array([5.0, 3.0, 1.0, 0.5, 0.2, 0.1])) @ v.T
    np.testing.assert_allclose(symmetric_positive(good), good, rtol=1e-12, atol=1e-15)


def test_points_spread_is_bounded_about_their_mean():
    rng = np.random.default_rng(1)
    n = 9
    wm = np.full(n, 1.0 / n)
    pts = rng.normal(size=(n, 3)) * np.array([100.0, 1.0, 5.0]) + 7.0
    mean0 = wm @ pts
    cap = np.array([10.0, 10.0, 1.0])
    assert contract_points(pts, wm, wm, cap)
    std = np.sqrt(wm @ (pts - wm @ pts) ** 2)
    np.testing.assert_allclose(wm @ pts, mean0)          # the mean stays
    assert std[0] == pytest.approx(10.0) and std[2] == pytest.approx(1.0)
    before = pts.copy()
    assert not contract_points(pts, wm, wm, np.full(3, 1e3))  # within bounds: untouched
    np.testing.assert_array_equal(pts, before)


def test_reinflation_scales_variances_and_keeps_correlations():
    p = np.array([[4.0, 1.0, 0.2], [1.0, 1.0, 0.1], [0.2, 0.1, 0.04]])
    out = reinflated(p, 100.0, 2, prior_var=np.array([1.0]))
    assert out[0, 0] == pytest.approx(400.0) and out[1, 1] == pytest.approx(100.0)
    assert out[2, 2] == pytest.approx(1.0)  # capped at its prior
    corr = out / np.sqrt(np.outer(np.diag(out), np.diag(out)))
    np.testing.assert_allclose(corr, p / np.sqrt(np.outer(np.diag(p), np.diag(p))))


def test_reinflation_caps_the_coordinates_so_recoveries_do_not_compound():
    p = np.array([[4.0, 1.0, 0.2], [1.0, 1.0, 0.1], [0.2, 0.1, 0.04]])
    cap = np.array([900.0, 900.0])
    out = p
    for _ in range(3):  # back to back: each on the last one's P
        out = reinflated(out, 100.0, 2, prior_var=np.array([1.0]), coordinate_var_cap=cap)
    np.testing.assert_allclose(np.diag(out)[:2], cap)  # 4 -> 400 -> 900, 1 -> 100 -> 900
    assert out[2, 2] == pytest.approx(1.0)
    corr = out / np.sqrt(np.outer(np.diag(out), np.diag(out)))
    np.testing.assert_allclose(corr, p / np.sqrt(np.outer(np.diag(p), np.diag(p))))


def test_unusable_samples_are_marked_per_sample_and_channel():
    block = np.ones((5, 4)) + np.arange(20).reshape(5, 4) * 0.01
    block[1, 0] = np.nan
    block[2, 1] = 1e9
    block[:, 3] = 0.5  # a stuck channel
    ok = usable_samples(block, 2e4)
    assert not ok[1, 0] and not ok[2, 1] and not ok[:, 3].any()
    assert ok[:, 2].all() and ok[0, 0] and ok[3, 1]


def test_a_state_is_physical_only_finite_and_within_its_bound():
    scale = np.array([1e-6, 1e-3])
    bound = np.array([5e-3, 50.0])
    p = np.eye(3)
    assert physical(np.array([4999.0, 49_000.0, 123.0]), p, scale, bound)  # logs: unbounded
    assert not physical(np.array([5001.0, 0.0, 0.0]), p, scale, bound)
    assert not physical(np.array([0.0, -50_001.0, 0.0]), p, scale, bound)
    assert not physical(np.array([0.0, 0.0, np.nan]), p, scale, bound)
    p[2, 1] = np.inf
    assert not physical(np.zeros(3), p, scale, bound)


def test_compiled_checks_agree_with_their_numpy_definitions():
    """usable_samples and physical are compiled loops; their definitions in numpy (a second
    implementation) on random blocks with NaN, inf, stuck and out-of-range values."""
    rng = np.random.default_rng(7)
    for _ in range(500):
        n = int(rng.integers(1, 6))
        block = rng.normal(0.0, 1.0, (n, 4))
        if rng.random() < 0.4:
            block[:, rng.integers(4)] = 0.5  # stuck
        for bad in (np.nan, np.inf, 3.0):
            if rng.random() < 0.3:
                block[rng.integers(n), rng.integers(4)] = bad
        expect = np.isfinite(block) & (np.abs(block) < 2.0)
        if n >= 2:
            expect &= ~np.all(block == block[-1], axis=0)[None, :]
        np.testing.assert_array_equal(usable_samples(block, 2.0), expect)
        x, p = rng.normal(0.0, 1.0, 16), rng.normal(0.0, 1.0, (16, 16))
        if rng.random() < 0.2:
            x[rng.integers(16)] = np.nan
        if rng.random() < 0.2:
            p[rng.integers(16), rng.integers(16)] = np.inf
        scale, bound = np.abs(rng.normal(1.0, 0.5, 10)), np.full(10, 2.0)
        y = x[:10] * scale
        expect_ok = bool(np.isfinite(x).all() and np.isfinite(p).all()
                         and (np.abs(y) <= bound).all())
        assert physical(x, p, scale, bound) == expect_ok


def test_carried_over_keeps_the_slow_states_grows_them_and_caps_at_the_prior():
    """The slow block (from ``first``) is the old posterior plus the walks, each variance
    capped at the larger of the prior's and its own old one, its correlation kept; the fast
    block is the new prior's, uncorrelated with the slow one."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5))
    p_old = a @ a.T + 0.1 * np.eye(5)
    x_old = rng.normal(size=5)
    x_new, p_new = np.zeros(5), np.diag([9.0, 9.0, 9.0, 4.0, 4.0])
    var_old = np.diag(p_old)[3:]
    prior = np.array([var_old[0] + 10.0, var_old[1] + 0.5])  # the second walk passes it
    walk = np.array([1.0, 2.0])
    x, p = carried_over(x_new, p_new, x_old, p_old, 3, walk, prior)
    np.testing.assert_array_equal(x[:3], 0.0)
    np.testing.assert_array_equal(x[3:], x_old[3:])
    np.testing.assert_array_equal(p[:3, :3], p_new[:3, :3])
    assert not p[:3, 3:].any() and not p[3:, :3].any()
    assert p[3, 3] == pytest.approx(var_old[0] + 1.0)
    assert p[4, 4] == pytest.approx(prior[1])  # capped
    grown = p_old[3:, 3:] + np.diag(walk)
    rho = grown[0, 1] / np.sqrt(grown[0, 0] * grown[1, 1])
    assert p[3, 4] / np.sqrt(p[3, 3] * p[4, 4]) == pytest.approx(rho)
    np.linalg.cholesky(p)  # still a covariance
