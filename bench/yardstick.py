"""A fixed yardstick for benchmarks: a small compiled kernel that never changes.

The machines this project runs on are shared and differ 2.5-4x in speed from one to the next
and from minute to minute. A benchmark figure therefore means something only beside a fixed
workload timed in the same run. This module is that workload: RK4 on a forced Duffing
oscillator (the same kind of arithmetic as the twin's stepper: a few dozen flops a stage, no
memory traffic), compiled by numba, timed as the median of several repeats.

Do not change the kernel, its sizes or its repeats: every figure ever printed beside it would
lose its meaning. Print ``yardstick_line()`` in every benchmark, and scale a figure measured
elsewhere by the ratio of the two machines' yardsticks.
"""

from __future__ import annotations

import math
import statistics
import time

from numba import njit

STEPS = 2_000_000
"""RK4 steps per timing (about 20-60 ms on this project's 2-core machines)."""
REPEATS = 7


@njit(cache=False)
def _duffing_rk4(steps: int) -> float:
    # x'' + 0.05 x' + x + x^3 = 0.3 cos(1.2 t); fixed step, fixed start
    h = 1e-3
    x = 0.1
    v = 0.0
    t = 0.0
    for _ in range(steps):
        k1x = v
        k1v = 0.3 * math.cos(1.2 * t) - 0.05 * v - x - x * x * x
        x2 = x + 0.5 * h * k1x
        v2 = v + 0.5 * h * k1v
        k2x = v2
        k2v = 0.3 * math.cos(1.2 * (t + 0.5 * h)) - 0.05 * v2 - x2 - x2 * x2 * x2
        x3 = x + 0.5 * h * k2x
        v3 = v + 0.5 * h * k2v
        k3x = v3
        k3v = 0.3 * math.cos(1.2 * (t + 0.5 * h)) - 0.05 * v3 - x3 - x3 * x3 * x3
        x4 = x + h * k3x
        v4 = v + h * k3v
        k4x = v4
        k4v = 0.3 * math.cos(1.2 * (t + h)) - 0.05 * v4 - x4 - x4 * x4 * x4
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        t += h
    return x + v


def yardstick_s() -> float:
    """Median wall time (s) of the fixed kernel; compilation is excluded."""
    _duffing_rk4(10)
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        _duffing_rk4(STEPS)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def yardstick_line(seconds: float | None = None) -> str:
    """One line for a benchmark's output: the yardstick's time and the reference it names."""
    s = yardstick_s() if seconds is None else seconds
    return (f"yardstick: {s * 1e3:.1f} ms for {STEPS:,} compiled Duffing RK4 steps "
            f"(median of {REPEATS}; scale figures between machines by this)")


if __name__ == "__main__":
    print(yardstick_line())
