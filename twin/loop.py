"""The twin's real-time loop: merged inputs in, segments to the tracker, batches to the sinks.

The loop is the same for a live twin and for a replay; only the source and the sinks differ
(:mod:`twin.ports`). What gets in is decided by :mod:`twin.admission`, the segments are built
by :mod:`twin.inputs`, and what the loop counts is :class:`twin.loop_report.LoopCounters`.

Time. Data time (integer ns carried by every sample) drives the model; the wall clock only
paces, measures the real-time factor and latency, and detects silence. The model is at
``t_ns`` = :attr:`TwinLoop.t_int_ns`; each accelerometer row at ``t_i`` closes one segment
``[t_(i-1), t_i]``.

Determinism (replay == live). A block is processed only once speed and torque samples at or
after its last row have arrived, so the inputs it sees do not depend on arrival timing. The
last values are held instead (and the block counted in ``held_blocks``) only when they cannot
come any more: the stream that owes the block its sample (speed or torque) has been silent
for ``hold_timeout_s`` of wall time, the source is exhausted, or the plant left. Silence is
measured between polls of the source (samples are stamped when polled), never from when a
block arrived, so a twin that fell behind does not hold blocks whose inputs are merely queued.

Epochs. A new plant restarts its own clock. When, after the plant's token left or the input
fell silent, data arrives whose time goes back, the loop finishes what it holds, resets the
tracker and the ordering checks, and starts a new epoch (``restarts`` counts them); a status
with ``t_ns`` going back marks it. Liveliness and data travel apart, so a leave takes effect
only once the source is drained (:meth:`TwinLoop.settle`). A clock that goes back by more
than ``max_time_jump_s`` on a stream, confirmed by the stream's next message, is a new epoch
too (:mod:`twin.admission`).

Long cycles. A tracker whose ``samples_wanted`` exceeds a block (the settled UKF above
2500 rpm) gets the blocks that follow it without a hole, once ready, in one call
(:meth:`twin.epoch.Epoch.partners`): the loop waits for the next block, but not once the
accelerometers have been silent for ``hold_timeout_s`` or the data has ended.

Gaps. After a hole of more than ``max_gap_s`` between blocks, or shed blocks, the tracker
resumes (``Tracker.resume``, ``tracker_resumes``): the time not seen says nothing of the
bearing, so the UKF keeps its clearance and parameters and starts its coordinates again.

Overload. The live loop drains its source always and, when it cannot keep up, reports
``behind`` and sheds blocks by the policy of :mod:`twin.overload`; a replay waits instead.
:mod:`twin.loop_run` is the pump: it polls the source and drives the loop until done.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING

import numpy as np

from .admission import LOOP_REASONS, SeqCounter, entry_fault
from .epoch import Epoch
from .inputs import block_rows
from .loop_config import LoopConfig
from .loop_report import CountersView, LoopCounters, LoopSummary
from .loop_run import run_loop
from .outbox import Outbox
from .overload import blocks_to_shed, pace_state
from .ports import (
    INPUT_TYPES,
    IterSource,
    OutputBatch,
    PacedSource,
    Rejection,
    Sink,
    Source,
    SourceEvent,
)
from .signals import (
    AccelBlock,
    Estimate,
    LoopState,
    SpeedSample,
    Status,
    TorqueSample,
    TruthState,
    TwinState,
    sample_time_ns,
)
from .tracking import Tracker, TrackerOutput

if TYPE_CHECKING:
    from .sensor_correction import SensorCorrection

# The ports are re-exported for code written before they had a module of their own.
__all__ = ["INPUT_TYPES", "LOOP_REASONS", "IterSource", "LoopConfig", "LoopState", "LoopSummary",
           "OutputBatch", "PacedSource", "Rejection", "Sink", "Source", "SourceEvent", "TwinLoop"]

log = logging.getLogger("twin.loop")
_ACTIVE = (LoopState.RUNNING, LoopState.BEHIND)


class TwinLoop(CountersView):
    """Feeds a tracker from merged input streams and batches its outputs to sinks.

    Counts (``accepted``, ``rejected``, ``blocks``, ...) are those of :attr:`counters`."""

    def __init__(self, tracker: Tracker, sinks: Iterable[Sink] = (),
                 config: LoopConfig | None = None,
                 clock: Callable[[], float] = time.monotonic, *,
                 accel_correction: SensorCorrection | None = None) -> None:
        self.tracker = tracker
        self.accel_correction = accel_correction
        """Undoes a calibrated sensor map on each block before the tracker sees it."""
        self.cfg = config or LoopConfig()
        self.clock = clock
        self.state = LoopState.WAITING
        self.counters = LoopCounters()
        self.last_state: TwinState | None = None
        self.last_estimate: Estimate | None = None
        self.outbox = Outbox(sinks, self._sink_failed)
        self.epoch = Epoch(int(self.cfg.max_time_jump_s * 1e9))
        self._seqs = SeqCounter()
        self._truths: deque[TruthState] = deque(maxlen=4096)
        self._logged: set[str] = set()
        self._window = [0, 0.0]  # data ns and processing s since the last status
        self._last_rtf = 0.0
        self._start_wall = clock()
        self._last_input_wall: float | None = None
        self._seen_wall: dict[str, float] = {}
        self._last_status_wall = -math.inf
        self._last_sink_wall = self._start_wall
        self._plant_left = False
        self._await_epoch = False

    @property
    def t_int_ns(self) -> int | None:
        """Data time the model has reached in this epoch."""
        return self.epoch.t_int_ns

    @property
    def sinks(self) -> list[Sink]:
        return self.outbox.sinks

    @property
    def plant_left(self) -> bool:
        """The plant's liveliness token went away (and no new one came)."""
        return self._plant_left

    @property
    def pending_blocks(self) -> int:
        return len(self.epoch.pending)

    def lag_s(self) -> float:
        """Data time between the newest input received and the model."""
        return self.epoch.lag_s()

    def _once(self, key: str, message: str, *args: object) -> None:
        if key not in self._logged:
            self._logged.add(key)
            log.warning(message + " (logged once; counted in twin/status)", *args)

    def reject(self, topic: str, reason: str, detail: str = "") -> None:
        self.counters.reject(reason)
        self._once(f"reject:{reason}", "rejected a message on %s: %s %s", topic, reason, detail)

    # -- input ----------------------------------------------------------------------------

    def feed(self, item: object, now: float | None = None) -> None:
        """Take one item from a source: check it, buffer it, or count its rejection."""
        now = self.clock() if now is None else now
        if isinstance(item, SourceEvent):
            self._event(item)
            return
        if not isinstance(item, (Rejection, *INPUT_TYPES)):
            raise TypeError(f"a source delivered {type(item).__name__}, not an input sample")
        self._last_input_wall = now
        if isinstance(item, Rejection):
            self._seqs.rejected(item.topic)
            self.reject(item.topic, item.reason, item.detail)
            return
        key, t = item.TOPIC, sample_time_ns(item)
        if isinstance(item, (SpeedSample, TorqueSample)):
            self._seen_wall[key] = now
        self.counters.lose(key, self._seqs.observe(key, item.seq))
        fault = entry_fault(item, t, self.cfg)
        if fault is not None:
            self.reject(key, *fault)
            return
        times = self.epoch.times
        suspect, confirmed = times.resolve(key, t)
        if suspect is not None:
            if confirmed:
                self._take_jump(suspect, now)
            else:
                self.reject(key, "time_jump", f"t = {sample_time_ns(suspect)} ns, an outlier")
        last = self.epoch.times.last.get(key)
        if last is not None and t < last and self._await_epoch:
            # After a leave or a silence: a new (or restarted) plant's clock starts again. Any
            # stream may be the first to say so; the streams of one plant need not arrive in
            # the order it published them (its truth state has come before its speed). The
            # last message again (a publisher re-sending it on reconnect) is a duplicate: it
            # must not reset what the tracker learnt.
            self._restart(now, f"data time went back on {key} after the plant left or fell "
                               "silent")
        elif self.epoch.times.far(key, t):
            self.epoch.times.hold(key, item, t)
            return
        self._admit(item, t, now)

    def _take_jump(self, item: object, now: float) -> None:
        """A suspect confirmed by the next message on its stream: a clock that went back far
        is a new epoch; one that went forward, a gap."""
        key, t = item.TOPIC, sample_time_ns(item)  # type: ignore[attr-defined]
        last = self.epoch.times.last.get(key)
        if last is not None and t < last:
            self._restart(now, f"data time went back by {(last - t) * 1e-9:.3g} s on {key}")
        self._admit(item, t, now)

    def _admit(self, item: object, t: int, now: float) -> None:
        fault = self.epoch.order_fault(item, t)
        if fault is not None:
            self.reject(item.TOPIC, *fault)  # type: ignore[attr-defined]
            return
        self.epoch.push(item, t, now)
        if isinstance(item, TruthState):
            self._truths.append(item)
        self.counters.accepted += 1
        self.outbox.batch.inputs.append(item)
        if self.state == LoopState.STALE:
            log.info("input is back: running again")
        if self.state in (LoopState.STALE, LoopState.WAITING) and self._ready_to_run():
            self.state = LoopState.RUNNING

    def _ready_to_run(self) -> bool:
        return self.epoch.inputs.ready and bool(self.epoch.pending or self.counters.blocks)

    def _event(self, ev: SourceEvent) -> None:
        # Liveliness travels apart from the data: what the plant sent before leaving may still
        # be queued, so a leave only takes effect once the source is drained (see settle), and
        # a join does not reset anything by itself: the new plant's data, whose time goes back,
        # starts the new epoch.
        if ev.kind == "join":
            log.info("%s joined", ev.who)
            self._plant_left = False
        elif ev.kind == "leave":
            log.info("%s left: finishing what it sent, then stale_input", ev.who)
            self._plant_left = True
            self._await_epoch = True
        else:
            raise ValueError(f"unknown source event {ev.kind!r}")

    def settle(self, now: float | None = None, drained: bool = True) -> None:
        """After a poll: once the source is drained and the plant has left, finish what it
        sent (holding the last inputs) and report ``stale_input``."""
        now = self.clock() if now is None else now
        if drained and self._plant_left:
            self.process(now, final=True)
            if self.state in _ACTIVE:
                self.state = LoopState.STALE

    def _restart(self, now: float, why: str) -> None:
        self._await_epoch = False
        suspects = self.epoch.times.take_suspects()  # judged again against the new clock
        self.process(now, final=True)
        log.warning("new epoch: %s; tracker reset", why)
        self.counters.restarts += 1
        self.tracker.reset()
        self._truths.clear()  # another plant's: never the truth of this epoch's estimates
        self.epoch = Epoch(int(self.cfg.max_time_jump_s * 1e9))
        self.state = LoopState.WAITING
        for item in suspects:
            self._admit(item, sample_time_ns(item), now)

    # -- processing -----------------------------------------------------------------------

    def process(self, now: float | None = None, final: bool = False) -> int:
        """Process the blocks that are ready (for at most ``max_busy_s`` unless ``final``);
        returns how many were processed.

        ``final``: nothing more is coming, so uncovered blocks hold the last inputs now, and
        suspects that no later message can confirm are rejected.
        """
        now = self.clock() if now is None else now
        ep = self.epoch
        if final and ep.times.suspects:
            confirmed, outliers = ep.times.settle_suspects()
            for item in outliers:
                self.reject(item.TOPIC, "time_jump", "nothing came to confirm it")
            for item in confirmed:
                self._take_jump(item, now)
            ep = self.epoch  # a confirmed jump back starts a new epoch
        t_stop = time.perf_counter() + self.cfg.max_busy_s
        done = 0
        while ep.pending:
            block = ep.pending[0][0]
            if not ep.inputs.ready:
                if not final:
                    break
                # No speed or torque at all in this epoch: nothing to integrate with.
                ep.pop()
                self.reject(block.TOPIC, "no_inputs", "block without any speed/torque sample")
                self.counters.accepted -= 1
                continue
            if not (final or ep.ready(block, now, self._seen_wall, self.cfg.hold_timeout_s)):
                break
            want = getattr(self.tracker, "samples_wanted", 0)
            extra = 0 if want <= block.n_samples else ep.partners(
                want, now, self._seen_wall, self.cfg.hold_timeout_s, final)
            if extra is None:
                break  # the tracker's cycle is longer than this block: wait for the next
            taken = [ep.pop() for _ in range(1 + extra)]
            if held := sum(not ep.inputs.covered(b.t_last_ns) for b, _ in taken):
                self.counters.held_blocks += held
                self._once("held", "speed/torque did not cover a block (input silent, stream "
                           "stopped or end of data): holding the last values")
            self._run_block(taken)
            done += len(taken)
            if not final and time.perf_counter() > t_stop:
                break
        return done

    def _run_block(self, taken: list[tuple[AccelBlock, float]]) -> None:
        """One tracker call across ``taken``, blocks that follow each other (``partners``)."""
        w0 = time.perf_counter()
        if self.accel_correction is not None:
            taken = [(self.accel_correction.apply(b), a) for b, a in taken]
            taken = [(b, a) for b, a in taken if b.n_samples]  # all before data time 0?
            if not taken:
                return
        ep = self.epoch
        block = taken[0][0]
        hole_s = 0.0 if ep.t_int_ns is None else (block.t0_ns - ep.t_int_ns) * 1e-9
        times, rows, n_gap, restart = ep.block_rows(block, self.cfg.max_gap_s)
        if restart:
            # the time not seen says nothing of the bearing: the tracker keeps what it knew
            self.tracker.resume(hole_s)
            self.counters.tracker_resumes += 1
            if restart == "gap":
                self._once("gap_reset", "a gap of more than %g s between blocks: tracker "
                           "resumed", self.cfg.max_gap_s)
        parts = [(times, rows)]
        for more, _ in taken[1:]:  # each follows the last without a hole (Epoch.partners)
            parts.append(block_rows(more, int(parts[-1][0][-1]), ep.period_ns)[:2])
        if len(parts) > 1:
            times, rows = (np.concatenate(c) for c in zip(*parts, strict=True))
        self.counters.gap_samples += n_gap
        segs = ep.inputs.segments(ep.t_int_ns, times)
        self._take_output(self.tracker.process(segs, times, rows))
        advanced = int(times[-1]) - ep.t_int_ns
        ep.t_int_ns = int(times[-1])
        ep.inputs.prune(ep.t_int_ns)
        c = self.counters
        c.blocks += len(taken)
        c.samples += times.size
        dt = time.perf_counter() - w0
        c.processing_s += dt
        c.processed_ns += advanced
        self._window[0] += advanced
        self._window[1] += dt
        for _, arrived in taken:
            self.outbox.block_done(arrived)

    def _take_output(self, out: TrackerOutput) -> None:
        """Keep a tracker's outputs for the sinks; non-finite ones reset it instead."""
        bad = [s for s in out.states if not math.isfinite(s.center_distance_m)]
        est = out.estimate
        if bad or (est is not None and not math.isfinite(est.center_distance_m)):
            self._once("diverged", "the tracker produced non-finite values: reset")
            self.tracker.reset()
            self.counters.tracker_resets += 1
            out.states = [s for s in out.states if math.isfinite(s.center_distance_m)]
            est = None
        self.outbox.batch.states.extend(out.states)
        if out.states:
            self.last_state = out.states[-1]
        if est is not None:
            self.outbox.batch.estimates.append(est)
            self.last_estimate = est

    # -- overload -------------------------------------------------------------------------

    def shed(self) -> int:
        """With ``shed_load``: drop the oldest pending blocks by the policy of
        :mod:`twin.overload`; returns how many were shed."""
        ep = self.epoch
        if not self.cfg.shed_load or ep.newest_ns is None:
            return 0
        n, reason = blocks_to_shed(ep.pending, len(ep.pending), ep.pending_bytes,
                                   ep.newest_ns, ep.lag_s(), self.cfg)
        for _ in range(n):
            ep.pop()
            self.counters.shed_block(reason)
            self.counters.accepted -= 1
        if n:
            ep.restart_tracker = True
            self._once("shed", "cannot keep up: shedding blocks to catch up (%s)", reason)
        return n

    def _pace(self) -> None:
        if self.cfg.shed_load:
            state = pace_state(self.state, self.lag_s(), self.cfg)
            if state != self.state:
                log.warning("%s (lag %.2f s)", state.value, self.lag_s())
                self.state = state

    # -- status and sinks -------------------------------------------------------------------

    def status(self, now: float | None = None, state: LoopState | None = None) -> Status:
        """A status sample of the loop as it is now (``now`` is not needed: kept for
        symmetry with :meth:`tick`)."""
        data_ns, busy_s = self._window
        c = self.counters
        if state == LoopState.STOPPED and c.processing_s > 0:
            # the last word: the whole run's figure, not the last (often empty) window
            self._last_rtf = c.processed_ns * 1e-9 / c.processing_s
        elif busy_s > 0:
            self._last_rtf = data_ns * 1e-9 / busy_s
        elif self.state not in _ACTIVE:
            self._last_rtf = 0.0
        self._window = [0, 0.0]
        return c.status(self.outbox.latency, t_ns=max(0, self.t_int_ns or 0),
                        state=LoopState(state or self.state).value,
                        realtime_factor=self._last_rtf, lag_s=self.lag_s())

    def tick(self, now: float | None = None) -> Status | None:
        """Staleness, pace, status and sink batches on the wall clock; returns the status
        made, if one was due."""
        now = self.clock() if now is None else now
        if (self.state in _ACTIVE and self._last_input_wall is not None
                and now - self._last_input_wall >= self.cfg.stale_after_s):
            log.warning("no input for %.1f s: stale_input", now - self._last_input_wall)
            self.process(now, final=True)
            self.state = LoopState.STALE
            self._await_epoch = True
        self._pace()
        st = None
        if now - self._last_status_wall >= self.cfg.status_interval_s:
            self._last_status_wall = now
            st = self.status(now)
            self.outbox.batch.statuses.append(st)
        if now - self._last_sink_wall >= self.cfg.sink_interval_s:
            self.flush(now)
        return st

    def flush(self, now: float | None = None) -> None:
        """Hand what accumulated to every sink (a failing sink is logged once, not fatal)."""
        self._last_sink_wall = self.clock() if now is None else now
        self.outbox.flush(self._last_sink_wall)

    def _sink_failed(self, sink: Sink, exc: Exception) -> None:
        self.counters.sink_errors += 1
        self._once(f"sink:{type(sink).__name__}", "sink %s failed: %s", type(sink).__name__, exc)

    # -- the loop (pumped by twin.loop_run) ----------------------------------------------

    def restart_silence(self, now: float) -> None:
        """The loop does not listen now (back-pressure): what waits in the source meanwhile
        must neither hold blocks nor make the input stale, so silence is measured from ``now``."""
        self._last_input_wall = now
        self._seen_wall = dict.fromkeys(self._seen_wall, now)

    def run(self, source: Source, *, should_stop: Callable[[], bool] | None = None,
            stop_when_exhausted: bool = True,
            on_status: Callable[[Status], None] | None = None) -> LoopSummary:
        """Poll ``source``, process, report, until it is exhausted or ``should_stop()``
        (:func:`twin.loop_run.run_loop`)."""
        self._start_wall = self.clock()
        return run_loop(self, source, should_stop=should_stop,
                        stop_when_exhausted=stop_when_exhausted, on_status=on_status)

    def summary(self, state: LoopState | None = None) -> LoopSummary:
        return LoopSummary.of(self.counters, self.outbox.latency,
                              wall_s=self.clock() - self._start_wall,
                              state=LoopState(state or self.state).value,
                              last_state=self.last_state, last_estimate=self.last_estimate,
                              truths=self._truths)
