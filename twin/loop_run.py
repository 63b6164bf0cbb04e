"""The pump of a :class:`twin.loop.TwinLoop`: poll the source, shed, process, report, repeat.

The loop itself only reacts to what it is given (:meth:`~twin.loop.TwinLoop.feed`,
:meth:`~twin.loop.TwinLoop.process`, :meth:`~twin.loop.TwinLoop.tick`); this module decides
when to poll and when to stop. With ``shed_load`` (the live twin) the source is drained on
every pass, up to ``max_polls`` batches; without it (a replay) the loop stops polling at the
queue bounds of :mod:`twin.overload` (back-pressure), so nothing is shed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from .heap import frozen_heap
from .ports import Source
from .signals import LoopState, Status

if TYPE_CHECKING:
    from .loop import TwinLoop
    from .loop_report import LoopSummary


def wants_input(loop: TwinLoop) -> bool:
    """Poll always with ``shed_load``; else only below the queue bounds (back-pressure),
    or when the oldest block still waits for the samples that cover it."""
    ep, cfg = loop.epoch, loop.cfg
    return (cfg.shed_load or not ep.pending
            or (len(ep.pending) < cfg.max_pending_blocks
                and ep.pending_bytes < cfg.max_pending_bytes)
            or not ep.head_covered())


def poll(loop: TwinLoop, source: Source, now: float) -> int | None:
    """Feed what the source has; the number of items, or None if it was not polled."""
    got = None
    for _ in range(loop.cfg.max_polls if loop.cfg.shed_load else 1):
        if not wants_input(loop):
            loop.restart_silence(now)
            break
        items = source.poll(loop.cfg.poll_batch)
        for item in items:
            loop.feed(item, now)
        got = (got or 0) + len(items)
        if len(items) < loop.cfg.poll_batch:
            break
    return got


def run_loop(loop: TwinLoop, source: Source, *, should_stop: Callable[[], bool] | None = None,
             stop_when_exhausted: bool = True,
             on_status: Callable[[Status], None] | None = None) -> LoopSummary:
    """Poll ``source``, process, report, until it is exhausted or ``should_stop()``; the
    last status is ``stopped``, and everything is flushed to the sinks even on an error.
    The objects alive at the start are kept out of the cyclic collector's scans
    (:func:`twin.heap.frozen_heap`): a full collection over them stalled every thread."""
    with frozen_heap():
        try:
            while True:
                now = loop.clock()
                got = poll(loop, source, now)
                exhausted = source.exhausted
                loop.shed()
                did = loop.process(now, final=exhausted and not got)
                # a plant's leave takes effect once the source was polled empty
                loop.settle(now, drained=got == 0)
                st = loop.tick(now)
                if on_status is not None and st is not None:
                    on_status(st)
                if exhausted and not got and not loop.epoch.pending and stop_when_exhausted:
                    break
                if should_stop is not None and should_stop():
                    break
                if not got and not did:
                    time.sleep(loop.cfg.idle_sleep_s)
        finally:
            loop.process(loop.clock(), final=True)
            final = loop.status(state=LoopState.STOPPED)
            loop.outbox.batch.statuses.append(final)
            if on_status is not None:
                on_status(final)
            loop.flush()
        return loop.summary(state=LoopState.STOPPED)
