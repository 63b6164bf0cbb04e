"""The mismatch window: when the twin stops publishing its own bands, and when it resumes;
the slow states' drift test against a linear Kalman filter's closed form."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from twin.estimator_health import MismatchWindow, SlowStateDrift


def test_lost_after_half_the_window_and_found_after_nine_tenths_good():
    w = MismatchWindow(20)
    for _ in range(9):
        w.add(True)
    assert not w.lost  # 9 of 20: a passing doubt
    w.add(True)
    assert w.lost  # 10 of 20
    for _ in range(10):
        w.add(False)
    assert w.lost  # a full window, still half bad
    for _ in range(7):
        w.add(False)
    assert w.lost  # 3 bad of the last 20 is more than a tenth
    w.add(False)
    assert not w.lost  # 2 of 20


def test_after_the_hold_it_settles_until_the_clearance_stops_moving():
    w = MismatchWindow(10)
    for _ in range(10):
        w.add(True, 20e-6, 0.1e-6)
    assert w.lost and not w.settling
    c = 20e-6
    for _ in range(9):
        w.add(False, c, 0.1e-6)
    assert not w.lost and w.settling  # left the hold: a window of clearances to judge
    for _ in range(30):  # relaxing 0.03 um a cycle: 0.27 um a window, 2 sigma is 0.2
        c -= 0.03e-6
        w.add(False, c, 0.1e-6)
        assert w.settling
    for k in range(10):  # still: settled once the newest is within 2 sigma of a window ago
        w.add(False, c, 0.1e-6)
        assert w.settling == (k < 2)  # a window ago 0.03 um x (8 - k) above: > 0.2 um?
    for _ in range(5):
        w.add(True, c, 0.1e-6)
    assert w.lost and not w.settling
    w2 = MismatchWindow(4)
    for f in (False,) * 8:
        w2.add(f)  # never lost: never settling, with or without a clearance
        assert not w2.settling


@given(st.lists(st.booleans(), max_size=200), st.integers(1, 60))
def test_the_window_agrees_with_counting_by_hand(flags, n):
    w, lost = MismatchWindow(n), False
    for i, f in enumerate(flags):
        w.add(f)
        recent = flags[max(0, i + 1 - n):i + 1]
        bad = sum(recent)
        if bad >= 0.5 * n:
            lost = True
        elif bad <= 0.1 * n and len(recent) == n:
            lost = False
        assert w.lost == lost


def _kalman_on_constants(n_updates: int, start_off_sigmas: float, seed: int = 3):
    """A linear Kalman filter on two constants with random walks, measured three at a time
    through random rows at unit noise; started ``start_off_sigmas`` of its own sigma off
    (0: consistent). Yields each update's posterior mean and what it took off P."""
    rng = np.random.default_rng(seed)
    q, p0 = 1e-4, 0.01
    truth = rng.normal(size=2)
    x = truth + rng.normal(size=2) * np.sqrt(p0) + start_off_sigmas * np.sqrt(p0)
    p = np.eye(2) * p0
    for _ in range(n_updates):
        truth = truth + rng.normal(size=2) * np.sqrt(q)
        p = p + q * np.eye(2)
        h = rng.normal(size=(3, 2))
        z = h @ truth + rng.normal(size=3)
        s = h @ p @ h.T + np.eye(3)
        k = p @ h.T @ np.linalg.inv(s)
        x = x + k @ (z - h @ x)
        p_post = (np.eye(2) - k @ h) @ p
        yield x.copy(), p - p_post
        p = p_post


def test_the_drift_ratio_of_a_consistent_filter_is_one_on_average():
    """Closed form: in a consistent linear filter the mean moves over a window with the
    covariance the updates take off P, so d^T V^-1 d / 2 averages 1 (chi-square, 2 dof)
    over independent windows (300 windows: the mean's std is 0.06)."""
    drift, ratios = SlowStateDrift(20, 20, 2), []
    for i, (x, removed) in enumerate(_kalman_on_constants(300 * 21, 0.0)):
        drift.add(x, removed)
        if i % 21 == 20:
            ratios.append(drift.ratio())
            drift.clear()
    assert abs(np.mean(ratios) - 1.0) < 0.25
    assert np.mean(np.array(ratios) > 4.0) < 0.05  # chi2_2 > 8: 1.8 %


def test_a_start_far_off_its_own_sigma_reads_as_a_drift():
    """Started 30 of its sigmas off, the filter's mean has to travel further than its
    covariance allows: the ratio is far above 1 until the window has passed the start."""
    drift, first = SlowStateDrift(40, 20, 2), []
    for x, removed in _kalman_on_constants(400, 30.0):
        drift.add(x, removed)
        first.append(drift.ratio())
    assert first[:19] == [0.0] * 19  # fewer than min_updates: nothing said
    assert min(first[20:40]) > 10.0
    assert np.mean(first[-100:]) < 2.0  # settled, and the start out of the window
