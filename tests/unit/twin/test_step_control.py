"""The sigma points' step control: refine on a large reference shift, back off, never in rattle."""

import numpy as np

from twin.step_control import MAX_HOLD_FACTOR, SigmaStepControl


def _settled(c: SigmaStepControl) -> SigmaStepControl:
    """Past the start on the fine step (calm for the hold, then a coarse try that lasts)."""
    assert c.step_s == 0.5 * c.coarse_s  # every control starts fine
    while c.step_s != c.coarse_s:
        c.observe(_shift(0.01), True)
    for _ in range(c.base_hold + 1):
        c.observe(_shift(0.3), True)
    assert c.step_s == c.coarse_s and c.hold == c.base_hold  # a try that lasted: hold reset
    return c


def _shift(um: float) -> np.ndarray:
    s = np.zeros(10)
    s[2] = -um * 1e-6  # any position coordinate, either sign
    return s


def test_a_small_shift_keeps_the_coarse_step():
    c = _settled(SigmaStepControl(100e-6, 0.6e-6, 5))
    for _ in range(100):
        c.observe(_shift(0.4), True)
        assert c.step_s == 100e-6


def test_a_large_shift_halves_the_step_until_it_is_calm_for_the_hold():
    c = _settled(SigmaStepControl(100e-6, 0.6e-6, 5))
    c.observe(_shift(1.2), True)
    assert c.step_s == 50e-6
    for _ in range(4):
        c.observe(_shift(0.02), True)
        assert c.step_s == 50e-6
    c.observe(_shift(0.02), True)
    assert c.step_s == 100e-6  # the coarse step tried again
    c.observe(_shift(0.3), True)  # and it holds: stays coarse
    assert c.step_s == 100e-6


def test_a_regime_that_needs_the_fine_step_backs_off_its_trials():
    """Fine shift calm, coarse shift large at once (the 4500 rpm case): the trials of the
    coarse step become rarer, doubling up to the bound."""
    c = SigmaStepControl(100e-6, 0.6e-6, 4)
    coarse_cycles, total = 0, 0
    for _ in range(3000):
        coarse = c.step_s == 100e-6
        coarse_cycles += coarse
        total += 1
        c.observe(_shift(1.2 if coarse else 0.02), True)
    assert c.hold == MAX_HOLD_FACTOR * 4
    assert coarse_cycles < 0.02 * total


def test_a_shift_between_does_not_count_as_calm():
    c = _settled(SigmaStepControl(100e-6, 0.6e-6, 3))
    c.observe(_shift(1.0), True)
    for _ in range(50):
        c.observe(_shift(0.1), True)  # above a tenth of the threshold: stay fine
    assert c.step_s == 50e-6


def test_rattle_returns_to_the_coarse_step_and_zero_threshold_never_refines():
    c = SigmaStepControl(100e-6, 0.6e-6, 3)
    assert c.step_s == 50e-6
    c.observe(_shift(200.0), False)  # beyond the correction's bound: no step helps
    assert c.step_s == 100e-6
    off = SigmaStepControl(100e-6, 0.0, 3)
    off.observe(_shift(5.0), True)
    assert off.step_s == 100e-6


def test_a_fine_step_that_does_not_settle_is_unresolved_by_its_median():
    from twin.step_control import UNRESOLVED_CYCLES

    c = _settled(SigmaStepControl(100e-6, 0.6e-6, 1000))
    c.observe(_shift(1.0), True)  # refine
    assert not c.unresolved
    for k in range(UNRESOLVED_CYCLES):
        c.observe(_shift(0.7 if k % 5 == 0 else 0.03), True)  # spikes: not unresolved
        assert not c.unresolved and c.step_s == 50e-6
    for _ in range(UNRESOLVED_CYCLES):
        c.observe(_shift(0.14), True)  # the 4000 rpm case: the fine step does not settle
    assert c.unresolved
    c.observe(_shift(200.0), False)  # rattle: back to coarse, the fine history forgotten
    assert not c.unresolved
