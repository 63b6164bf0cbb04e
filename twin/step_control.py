"""The sigma points' RK4 step, chosen cycle by cycle from the reference's own error estimate.

Every cycle the reference trajectory (``twin.parallel_kernels.propagate_points``) is run at
the points' coarse step and at a fine one; their difference at the cycle's end, the shift, is
the coarse step's discretisation error there. Its correction removes that error from the
mean, but not from the differences between the points (the sensitivities the update uses).
Where the shift is large the coarse step's sensitivities are wrong too: at 4500 rpm
(song2025, the mesh mode near 2.55 kHz driven at twice the mesh frequency) a 100 us step
shifts the reference by 1.0-1.4 um a cycle and the filter ended 7.7 um off, health
``degraded``; at 50 us the shift is 0.02 um and the filter tracks (clearance 16.94 +- 0.15
um of 17, centre distance 0.05 um RMS, ``bench/bench_estimator.py --speeds``). From 300 to
3500 rpm the coarse shift stays below 0.4 um. Halving the step costs about 1.4 times the
points' work, so it is taken only where the shift asks for it.

Policy (a hysteresis with back-off):

- start on the fine step, for the whole start-up (``EstimatorTuning.startup_s``): a filter's
  first cycles, with its prior far wider than the unscented linearisation holds, are where
  wrong sensitivities do lasting harm (at 4500 rpm one first cycle at 100 us, every later
  one at 50 us, ended with the clearance covered 44 % of the time and health ``ok`` a third
  of it; all at 50 us: 100 % and ``ok`` throughout), and so is a change of step while the
  start-up's tempered updates run (a K_b x1.25 plant at 3500 rpm, four seeds: fine for the
  first 5 cycles, then coarse, covered the clearance after 1.25 s 53-100 % of the time;
  fine for the start-up's 30 cycles, or coarse throughout, 100 %);
- coarse, shift above ``refine_shift_m`` while the correction applies: halve the step;
- fine, shift below a tenth of that for ``hold_cycles`` cycles in a row: try the coarse step
  again. A try refined again at once doubles the hold (up to 64 times), so that a regime that
  needs the fine step pays for a rare trial only; a try that lasts resets it;
- a shift beyond the correction's bound (tooth rattle, the vibration not predictable at any
  step: ``EstimatorTuning.coordinate_bound``) returns to the coarse step, where a finer one
  gains nothing.

``unresolved``: fine-step cycles whose median shift (over the last ``UNRESOLVED_CYCLES``)
stays above a sixth of ``refine_shift_m`` mean that even the fine step does not settle the
prediction; the filter's health then reads ``degraded``. A median, because single cycles
spike: with an STE 1.25 times the nominal (plant and twin alike, 3500 rpm) the fine shift's
median is 0.033 um, its 90th percentile 0.06 and its largest 0.7, and a flag on any cycle
above a tenth read ``degraded`` throughout a filter that was white and consistent. At
4000 rpm, where the teeth separate a quarter of the time and the motion is barely
predictable (5 and 2.5 us plant steps 0.3 m/s^2 apart after 0.05 s, 14 after 0.3 s), the
fine shift is 0.14 um (median) and the filter, consistent by its NIS, had read ``ok``
1.1-1.5 um (6-9 sigma) off its plant's clearance for 0.35 s; at 4500 rpm the fine shift is
0.02 um.
"""

from __future__ import annotations

from collections import deque

import numpy as np

MAX_HOLD_FACTOR = 64
"""Largest back-off of the hold on the fine step, in multiples of ``hold_cycles``."""
UNRESOLVED_CYCLES = 20
"""Fine-step cycles whose median shift ``unresolved`` judges."""
UNRESOLVED_FRACTION = 1.0 / 6.0
"""``unresolved`` while that median exceeds this fraction of ``refine_shift_m`` (0.1 um)."""
CALM_FRACTION = 0.1
"""A shift below this fraction of ``refine_shift_m`` is calm."""


class SigmaStepControl:
    """The points' step for the next cycle, from each cycle's reference shift.

    Parameters
    ----------
    coarse_s : float
        The step where the coarse step's error is small (``sigma_max_step_s``).
    refine_shift_m : float
        Largest position shift of the reference over a cycle at the coarse step, m; 0 keeps
        the coarse step always.
    hold_cycles : int
        Calm cycles on the fine step before the coarse step is tried again.
    start_cycles : int
        Calm cycles on the fine step at the start before the first try: the filter's
        start-up (see the module).
    """

    def __init__(self, coarse_s: float, refine_shift_m: float, hold_cycles: int,
                 start_cycles: int = 30) -> None:
        self.coarse_s, self.refine_shift_m = coarse_s, refine_shift_m
        self.base_hold = max(1, int(hold_cycles))
        self.fine = refine_shift_m > 0.0  # start on the fine step (see the module)
        self.hold = max(1, int(start_cycles))  # calm cycles before the first coarse try
        self._calm = 0
        self._trial = False  # on the coarse step, freshly back from the fine one
        self._trial_cycles = 0
        self._fine_shifts: deque[float] = deque(maxlen=UNRESOLVED_CYCLES)

    @property
    def step_s(self) -> float:
        return 0.5 * self.coarse_s if self.fine else self.coarse_s

    @property
    def unresolved(self) -> bool:
        """Whether the recent fine-step cycles' median shift is large (see the module)."""
        f = self._fine_shifts
        return (len(f) >= f.maxlen // 2
                and float(np.median(f)) > UNRESOLVED_FRACTION * self.refine_shift_m)

    def observe(self, shift: np.ndarray, applied: bool) -> None:
        """Note one cycle: the reference's fine-minus-coarse shift (state, SI; positions first)
        and whether its correction was applied (the shift within its bound)."""
        if self.refine_shift_m <= 0.0:
            return
        size = float(np.max(np.abs(shift[:4])))
        calm = size < CALM_FRACTION * self.refine_shift_m
        if self.fine and applied:
            self._fine_shifts.append(size)
        else:
            self._fine_shifts.clear()
        if not applied:
            self.fine, self._calm, self._trial = False, 0, False
            return
        if not self.fine:
            if size > self.refine_shift_m:
                if self._trial and self._trial_cycles <= 1:
                    self.hold = min(2 * self.hold, MAX_HOLD_FACTOR * self.base_hold)
                self.fine, self._calm, self._trial = True, 0, False
            elif self._trial:
                self._trial_cycles += 1
                if self._trial_cycles > self.base_hold:
                    self._trial, self.hold = False, self.base_hold
            return
        self._calm = self._calm + 1 if calm else 0
        if self._calm >= self.hold:
            self.fine, self._calm, self._trial, self._trial_cycles = False, 0, True, 0
