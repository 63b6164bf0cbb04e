"""The mismatch window: when the twin stops publishing its own bands, and when it resumes."""

from hypothesis import given
from hypothesis import strategies as st

from twin.estimator_health import MismatchWindow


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
