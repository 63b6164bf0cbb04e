"""The virtual sensor's health: its consistency monitor and the names it publishes.

The monitor watches the NIS ratio, the normalised innovation squared of an update divided by
its degrees of freedom. For a consistent filter its expectation is 1, whatever the number of
samples a cycle stacks, so the thresholds mean the same at every speed and cycle length. The
measurement noise is estimated from the part of each cycle's residual no state can explain
(``twin.estimator``), so a noisier sensor does not read as an inconsistency, while a model
that cannot follow the gearbox does.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum


class Health(StrEnum):
    """Filter health; the values are the wire strings of ``Estimate.health``."""

    OK = "ok"
    DEGRADED = "degraded"
    """Innovations inconsistent with the filter's own uncertainty, updates rejected, or an
    estimated parameter far outside its prior."""
    RECOVERING = "recovering"
    """The covariance was re-inflated after a divergence; the estimate is still published,
    with its (wide) uncertainty."""


class NisMonitor:
    """Windowed mean of the NIS ratio, never NaN: before any update it reports the last value
    it saw (0 at the start, meaning "no evidence yet")."""

    def __init__(self, window: int) -> None:
        self._values: deque[float] = deque(maxlen=window)
        self._sum = 0.0
        self.last = 0.0

    def add(self, ratio: float) -> None:
        """One update's NIS ratio (finite; the caller caps outliers)."""
        if len(self._values) == self._values.maxlen:
            self._sum -= self._values[0]
        self._values.append(ratio)
        self._sum += ratio
        self.last = ratio

    def clear(self) -> None:
        """Forget the window (after a re-inflation); ``mean`` keeps the last value."""
        self._values.clear()
        self._sum = 0.0

    @property
    def full(self) -> bool:
        return len(self._values) == self._values.maxlen

    def mean(self) -> float:
        if not self._values:
            return self.last
        return max(self._sum, 0.0) / len(self._values)


@dataclass
class FilterCounters:
    """What the filter did since the last reset (for status and benchmarks)."""

    updates: int = 0
    rejected_updates: int = 0
    dead_channel_samples: int = 0
    samples_used: int = 0
    recoveries: int = 0
    numerical_failures: int = 0
    contractions: int = 0
    """Predictions whose points' spread was bounded (``VirtualSensor._contract``)."""
    predict_wall_s: float = 0.0
    update_wall_s: float = 0.0
