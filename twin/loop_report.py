"""What the twin's loop counts and reports: one counters record, latencies, the run summary.

:class:`LoopCounters` is the single list of the loop's counts; the status (``twin/status``),
the summary of a run and the CLI's JSON all read it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, fields

import numpy as np

from .signals import Estimate, Status, TruthState, TwinState


def _bump(counts: dict[str, int], key: str, n: int = 1) -> None:
    counts[key] = counts.get(key, 0) + n


@dataclass
class LoopCounters:
    """Counts of a run (since the loop started, across epochs)."""

    accepted: int = 0
    """Input messages taken in (blocks later shed are not counted here)."""
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    shed_by_reason: dict[str, int] = field(default_factory=dict)
    """Accelerometer blocks received but skipped to catch up, by reason."""
    lost_by_stream: dict[str, int] = field(default_factory=dict)
    """Messages never received (gaps in their sequence numbers), by topic."""
    blocks: int = 0
    """Accelerometer blocks integrated."""
    samples: int = 0
    """Segments integrated (accelerometer rows and predicted gap samples)."""
    held_blocks: int = 0
    """Blocks integrated on held speed/torque (their covering samples never came)."""
    gap_samples: int = 0
    """Samples predicted across gaps between blocks, without measurements."""
    restarts: int = 0
    """New epochs (a new plant or a restarted clock)."""
    tracker_resets: int = 0
    """Tracker started again from scratch (a non-finite output)."""
    tracker_resumes: int = 0
    """Tracker started again after a hole in the data (a gap, shed blocks), keeping what it
    knew of slow parameters (``Tracker.resume``)."""
    sink_errors: int = 0
    processing_s: float = 0.0
    """Wall time spent building segments and in the tracker."""
    processed_ns: int = 0
    """Data time integrated."""

    @property
    def rejected(self) -> int:
        return sum(self.rejected_by_reason.values())

    @property
    def shed(self) -> int:
        return sum(self.shed_by_reason.values())

    @property
    def lost(self) -> int:
        return sum(self.lost_by_stream.values())

    def reject(self, reason: str) -> None:
        _bump(self.rejected_by_reason, reason)

    def shed_block(self, reason: str) -> None:
        _bump(self.shed_by_reason, reason)

    def lose(self, topic: str, n: int) -> None:
        if n:
            _bump(self.lost_by_stream, topic, n)

    def status(self, latency: LatencyWindow, *, t_ns: int, state: str, realtime_factor: float,
               lag_s: float) -> Status:
        """A ``twin/status`` sample of these counts."""
        p50, p99 = latency.percentiles_ms()
        return Status(t_ns=t_ns, state=state, realtime_factor=float(realtime_factor),
                      lag_s=float(lag_s), accepted=self.accepted, rejected=self.rejected,
                      rejected_by_reason=dict(self.rejected_by_reason),
                      shed_by_reason=dict(self.shed_by_reason),
                      lost_by_stream=dict(self.lost_by_stream),
                      latency_ms_p50=p50, latency_ms_p99=p99)

    def copy(self) -> LoopCounters:
        out = LoopCounters(**{f.name: getattr(self, f.name) for f in fields(self)})
        for name in ("rejected_by_reason", "shed_by_reason", "lost_by_stream"):
            setattr(out, name, dict(getattr(self, name)))
        return out


COUNTER_NAMES = frozenset(f.name for f in fields(LoopCounters)) | {"rejected", "shed", "lost"}


class CountersView:
    """Reads ``self.counters.<name>`` as ``self.<name>`` for every count of
    :class:`LoopCounters` (so that they are listed once, there)."""

    counters: LoopCounters

    def __getattr__(self, name: str):
        if name in COUNTER_NAMES:
            return getattr(self.__dict__["counters"], name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


class LatencyWindow:
    """Wall-clock latencies (s) of the most recent ``size`` blocks: arrival to hand-over."""

    def __init__(self, size: int = 4096) -> None:
        self._lat: deque[float] = deque(maxlen=size)

    def add(self, latency_s: float) -> None:
        self._lat.append(latency_s)

    def percentiles_ms(self) -> tuple[float, float]:
        """(p50, p99) in ms; (0, 0) before the first block."""
        if not self._lat:
            return 0.0, 0.0
        p50, p99 = np.percentile(np.fromiter(self._lat, float), [50.0, 99.0])
        return float(p50) * 1e3, float(p99) * 1e3


@dataclass
class LoopSummary(CountersView):
    """What a run did, for reports and ``--json`` (counts in :attr:`counters`, also readable
    as attributes: ``summary.accepted``)."""

    counters: LoopCounters
    duration_s: float
    """Data time integrated."""
    wall_s: float
    realtime_factor: float
    """Data time integrated per wall second spent integrating it."""
    latency_ms_p50: float
    latency_ms_p99: float
    state: str
    last_state: TwinState | None
    last_estimate: Estimate | None
    truth: TruthState | None
    """The truth sample nearest in time to the last estimate (or state)."""

    @classmethod
    def of(cls, counters: LoopCounters, latency: LatencyWindow, *, wall_s: float, state: str,
           last_state: TwinState | None, last_estimate: Estimate | None,
           truths: Iterable[TruthState]) -> LoopSummary:
        """The summary of a run so far (the counters are copied)."""
        last = last_estimate if last_estimate is not None else last_state
        truth = None
        if last is not None:
            truth = min(truths, key=lambda tr: abs(tr.t_ns - last.t_ns), default=None)
        c = counters
        p50, p99 = latency.percentiles_ms()
        return cls(counters=c.copy(), duration_s=c.processed_ns * 1e-9, wall_s=wall_s,
                   realtime_factor=c.processed_ns * 1e-9 / c.processing_s
                   if c.processing_s else 0.0,
                   latency_ms_p50=p50, latency_ms_p99=p99, state=state, last_state=last_state,
                   last_estimate=last_estimate, truth=truth)
