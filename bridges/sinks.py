"""Output sinks of the twin's loop: Zenoh publishers, an MCAP file, Rerun.

Each implements :class:`twin.loop.Sink`: ``write(batch)`` with an :class:`twin.loop.OutputBatch`
and ``close()``. None of them may hold the loop back: the Zenoh sink publishes from its own
thread (a slow subscriber of a BLOCK publisher would otherwise stall the loop, and publishing
and draining in one thread can deadlock), the Rerun sink batches columns over a wall-clock
interval, and the MCAP writer flushes small chunks on a timer.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time

import zenoh

from bridges import codec
from bridges import zenoh_io as bz
from bridges.mcap_io import McapWriter
from bridges.rerun_log import RerunLogger
from twin.loop import OutputBatch
from twin.signals import Estimate, Status, TwinState

log = logging.getLogger("bridges.sinks")


class _Skips:
    """Outputs a sink could not encode (e.g. a NaN, which JSON cannot carry): counted by
    reason and logged once per reason, so one bad value never loses the rest of a batch."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.by_reason: dict[str, int] = {}

    def add(self, sample: object, exc: codec.CodecError) -> None:
        n = self.by_reason.get(exc.reason, 0)
        self.by_reason[exc.reason] = n + 1
        if n == 0:
            log.warning("%s: skipped an unencodable %s (%s); counted, logged once",
                        self.name, type(sample).__name__, exc)

    @property
    def total(self) -> int:
        return sum(self.by_reason.values())


class McapSink:
    """Everything the loop saw and concluded, in one crash-safe MCAP file: the accepted inputs
    (so that the file replays as a drive) and the twin's states, estimates and statuses."""

    def __init__(self, path: str | os.PathLike[str], *, metadata: dict[str, str] | None = None,
                 attachments: dict[str, bytes | str] | None = None,
                 include_inputs: bool = True, flush_interval_s: float = 0.5) -> None:
        self.path = os.fspath(path)
        self.include_inputs = include_inputs
        self.writer = McapWriter(self.path, metadata=metadata, attachments=attachments,
                                 flush_interval_s=flush_interval_s)
        self.skipped = _Skips(f"MCAP {self.path}")

    def write(self, batch: OutputBatch) -> None:
        samples = batch.samples() if self.include_inputs else (
            batch.states + batch.estimates + batch.statuses)
        w = self.writer.write
        for s in samples:
            try:
                w(s)
            except codec.CodecError as exc:
                self.skipped.add(s, exc)

    @property
    def message_count(self) -> int:
        return self.writer.message_count

    def close(self) -> None:
        self.writer.finish()


class RerunSink:
    """Columnar Rerun logging (``.rrd`` file and/or a loopback gRPC server), sent every
    ``flush_interval_s`` of wall time as one ``send_columns`` per series."""

    def __init__(self, *, rrd_path: str | os.PathLike[str] | None = None,
                 serve_grpc_port: int | None = None, flush_interval_s: float = 0.25,
                 include_inputs: bool = True) -> None:
        self.logger = RerunLogger(rrd_path=rrd_path, serve_grpc_port=serve_grpc_port)
        self.rrd_path = self.logger.rrd_path
        self.grpc_url = self.logger.grpc_url
        self.flush_interval_s = float(flush_interval_s)
        self.include_inputs = include_inputs
        self._buf: list[object] = []
        self._last = time.monotonic()

    def write(self, batch: OutputBatch) -> None:
        if self.include_inputs:
            self._buf.extend(batch.inputs)
        self._buf.extend(batch.states)
        self._buf.extend(batch.estimates)
        self._buf.extend(batch.statuses)
        if time.monotonic() - self._last >= self.flush_interval_s:
            self._send()

    def _send(self) -> None:
        self._last = time.monotonic()
        if self._buf:
            buf, self._buf = self._buf, []
            self.logger.log_samples(buf)

    def close(self) -> None:
        try:
            self._send()
        finally:
            self.logger.close()


_STOP = object()


class ZenohSink:
    """Publishes ``twin/state`` (decimated to ``state_rate_hz``), ``twin/estimate`` and
    ``twin/status`` under ``prefix``, from a thread of its own, and declares the twin's
    liveliness token. Data streams use congestion control BLOCK (no loss to a slow reader:
    the thread waits); status uses DROP. If the thread's queue is full (a reader stalled the
    publisher for long), the oldest outputs are dropped and counted in :attr:`dropped`.

    It also answers Zenoh ``get`` queries on ``<prefix>/twin/last/{state,estimate,status}``
    with the latest of each, so a late reader sees the twin's last state even while its input
    is stale.
    """

    def __init__(self, session: zenoh.Session, prefix: str = codec.DEFAULT_PREFIX, *,
                 state_rate_hz: float | None = 100.0, queue_max: int = 20_000,
                 liveliness: bool = True) -> None:
        self.prefix = codec.validate_prefix(prefix)
        self.state_period_ns = 0 if not state_rate_hz else int(round(1e9 / state_rate_hz))
        self.dropped = 0
        self.published = 0
        self.skipped = _Skips("Zenoh sink")
        self._last_state_ns: int | None = None
        self._latest: dict[str, bytes] = {}
        self._latest_lock = threading.Lock()
        self._pubs = {
            TwinState: bz.Publisher(session, codec.zenoh_key(prefix, TwinState), block=True),
            Estimate: bz.Publisher(session, codec.zenoh_key(prefix, Estimate), block=True),
            Status: bz.Publisher(session, codec.zenoh_key(prefix, Status), block=False),
        }
        self._token = (bz.declare_liveliness_token(session, bz.alive_key(prefix, "twin"))
                       if liveliness else None)
        self._queryable = session.declare_queryable(
            f"{self.prefix}/twin/last/*", self._answer)
        self._q: queue.Queue = queue.Queue(maxsize=queue_max)
        self._thread = threading.Thread(target=self._publish, name="twin-zenoh-sink",
                                        daemon=True)
        self._thread.start()
        self._closed = False

    def _answer(self, query: zenoh.Query) -> None:
        # Runs in a Zenoh thread: only a dictionary look-up, no model work.
        with self._latest_lock:
            latest = dict(self._latest)
        for name, payload in latest.items():
            key = zenoh.KeyExpr(f"{self.prefix}/twin/last/{name}")
            if key.intersects(query.key_expr):
                query.reply(key, payload, encoding=zenoh.Encoding(bz.JSON_ENCODING))

    def _publish(self) -> None:
        while True:
            item = self._q.get()
            if item is _STOP:
                return
            kind, payload = item
            try:
                self._pubs[kind].put(payload)
                self.published += 1
            except zenoh.ZError as exc:  # session closing under us
                log.debug("publish failed: %s", exc)

    def _enqueue(self, sample: object) -> None:
        try:
            payload = codec.encode(sample)
        except codec.CodecError as exc:
            self.skipped.add(sample, exc)
            return
        with self._latest_lock:
            self._latest[type(sample).TOPIC.rsplit("/", 1)[-1]] = payload
        try:
            self._q.put_nowait((type(sample), payload))
        except queue.Full:
            try:  # drop the oldest: the newest state matters most to a live reader
                self._q.get_nowait()
                self.dropped += 1
            except queue.Empty:
                pass
            self._q.put_nowait((type(sample), payload))
            if self.dropped == 1:
                log.warning("Zenoh output queue full (a reader is stalled): dropping oldest")

    def write(self, batch: OutputBatch) -> None:
        for s in batch.states:
            if (self._last_state_ns is None or s.t_ns < self._last_state_ns
                    or s.t_ns - self._last_state_ns >= self.state_period_ns):
                self._last_state_ns = s.t_ns
                self._enqueue(s)
        if batch.states and batch.states[-1].t_ns != self._last_state_ns:
            # the queryable serves the newest state, published or decimated away
            try:
                payload = codec.encode(batch.states[-1])
            except codec.CodecError as exc:
                self.skipped.add(batch.states[-1], exc)
            else:
                with self._latest_lock:
                    self._latest["state"] = payload
        for e in batch.estimates:
            self._enqueue(e)
        for st in batch.statuses:
            self._enqueue(st)

    def close(self, timeout_s: float = 5.0) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._q.put(_STOP, timeout=timeout_s)
        except queue.Full:
            log.warning("Zenoh sink: the publisher is stuck; %d outputs not sent",
                        self._q.qsize())
        self._thread.join(timeout_s)
        try:
            self._queryable.undeclare()
        except zenoh.ZError:
            pass
        for p in self._pubs.values():
            p.close()
        if self._token is not None:
            try:
                self._token.undeclare()
            except zenoh.ZError:
                pass
