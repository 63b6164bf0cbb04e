"""The loop's ports: what a source delivers to the twin's loop and what a sink receives.

The loop (:mod:`twin.loop`) knows nothing of Zenoh, MCAP or Rerun (those are ``bridges``): a
:class:`Source` hands it decoded samples, :class:`Rejection` records (a message the source
could not decode) and :class:`SourceEvent` records (a plant joined or left); a :class:`Sink`
takes :class:`OutputBatch` es. :class:`IterSource` and :class:`PacedSource` are the two
sources that need no network: any iterable, and any source released at data-time pace.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Protocol

from .signals import (
    AccelBlock,
    Estimate,
    SpeedSample,
    Status,
    TorqueSample,
    TruthState,
    TwinState,
    sample_time_ns,
)

INPUT_TYPES = (SpeedSample, TorqueSample, AccelBlock, TruthState)
"""What a source may deliver (besides rejections and events)."""

PACING_HORIZON_NS = 10_000_000_000
"""A sample whose data time is this far (10 s) beyond the pacing clock is released at once:
one far-future time must not hold back everything queued behind it (the loop rejects it)."""


@dataclass(frozen=True)
class Rejection:
    """A message a source received but could not turn into a sample."""

    topic: str
    reason: str
    detail: str = ""


@dataclass(frozen=True)
class SourceEvent:
    """A change in who feeds the twin: ``join`` or ``leave`` of a plant (liveliness)."""

    kind: str
    who: str = "plant"


class Source(Protocol):
    def poll(self, max_items: int) -> list[object]:
        """Up to ``max_items`` samples, rejections and events, oldest first; never blocks."""
        ...

    @property
    def exhausted(self) -> bool:
        """True when nothing more will ever come (end of a file); always False when live."""
        ...

    def close(self) -> None: ...


@dataclass
class OutputBatch:
    """What the loop hands to the sinks at once (each list in data-time order)."""

    inputs: list[object] = field(default_factory=list)
    """Accepted inputs: speed, torque, accelerometer blocks, truth."""
    states: list[TwinState] = field(default_factory=list)
    estimates: list[Estimate] = field(default_factory=list)
    statuses: list[Status] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.inputs) + len(self.states) + len(self.estimates) + len(self.statuses)

    def samples(self) -> list[object]:
        """Everything, merged in data-time order (statuses last among equal times)."""
        out = self.inputs + self.states + self.estimates + self.statuses
        out.sort(key=sample_time_ns)
        return out


class Sink(Protocol):
    def write(self, batch: OutputBatch) -> None: ...

    def close(self) -> None: ...


class IterSource:
    """A source over any iterable of samples (a recording, a plant): exhausted at its end."""

    def __init__(self, items: Iterable[object]) -> None:
        self._it: Iterator[object] = iter(items)
        self._done = False

    def poll(self, max_items: int) -> list[object]:
        out: list[object] = []
        if self._done:
            return out
        for _ in range(max_items):
            try:
                out.append(next(self._it))
            except StopIteration:
                self._done = True
                break
        return out

    @property
    def exhausted(self) -> bool:
        return self._done

    def close(self) -> None:
        self._done = True


def release_time_ns(item: object) -> int | None:
    """Data time at which an input exists: a block once its last row has been taken; None for
    rejections and events (due at once)."""
    if not isinstance(item, INPUT_TYPES):
        return None
    if isinstance(item, AccelBlock):
        return item.t_end_ns
    return sample_time_ns(item)


class PacedSource:
    """Releases a source's samples no faster than data time x ``speedup`` of wall time."""

    def __init__(self, source: Source, speedup: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (speedup > 0 and math.isfinite(speedup)):
            raise ValueError(f"speedup must be positive and finite, got {speedup!r}")
        self.source = source
        self.speedup = float(speedup)
        self._clock = clock
        self._held: deque[object] = deque()
        self._t0: tuple[float, int] | None = None  # (wall, data) at the first sample

    def _due_s(self, item: object, now: float) -> float:
        """Wall seconds until ``item`` is due (<= 0: due now)."""
        t = release_time_ns(item)
        if t is None:
            return 0.0
        if self._t0 is None:
            self._t0 = (now, t)
        ahead_ns = t - self._t0[1] - (now - self._t0[0]) * self.speedup * 1e9
        if ahead_ns > PACING_HORIZON_NS:
            return 0.0
        return ahead_ns * 1e-9 / self.speedup

    def poll(self, max_items: int) -> list[object]:
        if len(self._held) < max_items and not self.source.exhausted:
            self._held.extend(self.source.poll(max_items))
        now = self._clock()
        out: list[object] = []
        while self._held and len(out) < max_items and self._due_s(self._held[0], now) <= 0:
            out.append(self._held.popleft())
        return out

    def next_due_s(self) -> float:
        """Wall seconds until the next held sample is due (0 if one is due or none held)."""
        if not self._held or self._t0 is None:
            return 0.0
        return max(0.0, self._due_s(self._held[0], self._clock()))

    @property
    def exhausted(self) -> bool:
        return self.source.exhausted and not self._held

    def close(self) -> None:
        self.source.close()
