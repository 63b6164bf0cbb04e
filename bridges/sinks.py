"""Output sinks of the twin's loop: Zenoh publishers, MCAP files, Rerun.

Each implements :class:`twin.loop.Sink`: ``write(batch)`` with an :class:`twin.loop.OutputBatch`
and ``close()``. None of them may hold the loop back. The Zenoh sink publishes from its own
thread (a slow subscriber of a BLOCK publisher would otherwise stall the loop, and publishing
and draining in one thread can deadlock). The MCAP and Rerun sinks encode, compress and write
on a writer thread each (:mod:`bridges.writer_thread`), behind a queue bounded in samples.

Shedding, when a writer cannot keep up (its queue is full) and the sink was made with
``shed=True`` (the live twin; otherwise the loop waits for the writer), by a fixed policy:

* Rerun frames go first: a frame (what the loop produced in ``flush_interval_s``) that finds
  the Rerun queue full is shed whole, reason ``backlog``. Rerun is a view, not the record.
* MCAP inputs are never shed while the writer makes progress: a batch that finds the MCAP
  queue full sheds its ``twin/state`` samples (reason ``backlog:twin/state``; the states are
  recomputed by a replay of the inputs) and queues the rest beyond the bound, up to twice it.
  Beyond that the loop waits up to ``stall_timeout_s`` for room, and only then, with the
  writer stuck (a hung disk), is the whole batch shed (reason ``writer_stalled``).

Every shed sample is counted by reason in the sink's :attr:`dropped_by_reason`, samples that
cannot be encoded (a NaN) in :attr:`skipped`, failed writes under ``write_error``; at close,
``written + dropped + skipped == offered`` holds exactly. ``close()`` drains the queue, so the
files come out finished with everything that was queued.

Both file sinks can split their files into pieces (:mod:`bridges.pieces`) and keep each plant
restart apart on the timeline (:mod:`bridges.epochs`).
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
import uuid

import zenoh

from bridges import codec
from bridges import zenoh_io as bz
from bridges.epochs import EpochClock, EpochPart, epoch_metadata_name
from bridges.mcap_io import McapWriter
from bridges.pieces import PieceNamer, Retention, SplitPolicy
from bridges.rerun_log import RerunLogger
from bridges.writer_thread import WriterThread
from twin.loop import OutputBatch
from twin.signals import Estimate, Status, TwinState, sample_time_ns

log = logging.getLogger("bridges.sinks")

DEFAULT_QUEUE_ITEMS = 20_000
"""Samples a file sink's writer queue holds (about 6 s of a 3500 rpm UKF twin's output)."""
STALL_TIMEOUT_S = 0.25
"""The longest an MCAP sink makes the loop wait for its writer (only when it is stuck)."""
CLOSE_TIMEOUT_S = 60.0
SPLIT_CHUNK_BYTES = 128 * 1024
"""MCAP chunk size of a log split by size (a piece overshoots its size by about a chunk)."""
LIVE_FRAME_INTERVAL_S = 0.25
"""Rerun frame period with a viewer connected over gRPC: what it sees lags by about this."""
FILE_FRAME_INTERVAL_S = 1.0
"""Rerun frame period into a file alone. A frame costs about 5 ms of the writer thread per
sample type, holding the GIL, almost regardless of its length (25 or 400 states: 4.7 or
5.4 ms): at 0.25 s the Rerun writer took a fifth of the loop's wall time at 3500 rpm."""
EPOCH_ENTITY = "/epoch"
"""Rerun entity of the text entries that mark each epoch's start."""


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


class _Counts:
    """Samples counted by reason, from the loop's thread and the writer's."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_reason: dict[str, int] = {}

    def add(self, reason: str, n: int) -> None:
        if n <= 0:
            return
        with self._lock:
            first = reason not in self._by_reason
            self._by_reason[reason] = self._by_reason.get(reason, 0) + n
        if first:
            log.warning("shed %d samples (%s); counted by reason, logged once", n, reason)

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._by_reason)


class _PieceFiles:
    """The pieces of one file sink's run: naming, when to cut, which to remove."""

    def __init__(self, path: str | os.PathLike[str], split: SplitPolicy | None,
                 retention: Retention | None, asset: str | None) -> None:
        self.path = os.fspath(path)
        self.split = split if split is not None and split.enabled else None
        if retention is not None and self.split is None:
            raise ValueError("retention (keep files/hours) needs a split (split_s/split_mb)")
        self.retention = retention
        self.namer = PieceNamer(self.path, asset or "twin") if self.split else None
        self.recording_id = str(uuid.uuid4())
        self.finished: list[tuple[str, float]] = []
        self.removed: list[str] = []
        self.current: str | None = None
        self.current_index = -1
        self.current_utc = ""
        self._next_cut_ns: int | None = None

    def next_path(self) -> str:
        if self.namer is None:
            self.current, self.current_index = self.path, 0
            self.current_utc = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        else:
            self.current, self.current_index, self.current_utc = self.namer.next()
        return self.current

    def piece_metadata(self) -> dict[str, str]:
        meta = {"recording_id": self.recording_id, "piece_index": str(self.current_index),
                "piece_opened_utc": self.current_utc}
        if self.split is not None:
            meta["split_s"] = "" if self.split.split_s is None else f"{self.split.split_s:g}"
            meta["split_mb"] = "" if self.split.split_mb is None else f"{self.split.split_mb:g}"
        return meta

    def due(self, log_time_ns: int, size_bytes: int, empty: bool) -> bool:
        """Whether the message at ``log_time_ns`` starts a new piece."""
        if self.split is None:
            return False
        step = self.split.split_ns
        if step is not None:
            if self._next_cut_ns is None:
                self._next_cut_ns = log_time_ns + step
            elif log_time_ns > self._next_cut_ns:  # pieces hold (start, start + split]
                while self._next_cut_ns < log_time_ns:
                    self._next_cut_ns += step
                return not empty
        limit = self.split.split_bytes
        return limit is not None and size_bytes >= limit and not empty

    def finish_current(self) -> None:
        """Mark the current piece finished (its file complete)."""
        if self.current is not None:
            self.finished.append((self.current, time.time()))
            self.current = None

    def prune(self) -> list[str]:
        """Remove the finished pieces retention no longer keeps; returns them."""
        if self.retention is None:
            return []
        gone = self.retention.expired(self.finished, one_open=self.current is not None)
        for p in gone:
            try:
                os.remove(p)
            except FileNotFoundError:
                pass
            self.removed.append(p)
        self.finished = [f for f in self.finished if f[0] not in gone]
        return gone

    @property
    def paths(self) -> list[str]:
        """Pieces on disk, oldest first (the one being written last)."""
        out = [p for p, _t in self.finished]
        if self.current is not None:
            out.append(self.current)
        return out


class _FileSink:
    """What the MCAP and Rerun sinks share: epochs, the writer thread and the counts."""

    def __init__(self, name: str, *, queue_items: int, background: bool,
                 flush_interval_s: float) -> None:
        self._clock = EpochClock()
        self._shed = _Counts()
        self.offered = 0
        self._closed = False
        self._thread = (WriterThread(name, self._consume, max_items=queue_items,
                                     on_idle=self._idle_flush, idle_s=flush_interval_s,
                                     on_error=self._on_error)
                        if background else None)

    @property
    def dropped_by_reason(self) -> dict[str, int]:
        """Samples shed, by reason (see the module docstring)."""
        return self._shed.snapshot()

    @property
    def dropped(self) -> int:
        return sum(self.dropped_by_reason.values())

    @property
    def queued_items(self) -> int:
        return 0 if self._thread is None else self._thread.queued_items

    def _on_error(self, work: object, n: int, exc: BaseException) -> None:
        self._shed.add("write_error", n)
        log.warning("%s: writing failed: %s", type(self).__name__, exc)

    def _idle_flush(self) -> None:  # overridden
        pass

    def _consume(self, work: object) -> None:  # overridden
        raise NotImplementedError

    def _finish(self) -> None:  # overridden
        pass

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Write everything queued, then finish the files. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._thread is not None and not self._thread.close(timeout_s):
            left = self._thread.queued_items
            log.warning("%s: the writer did not drain in %.0f s; %d samples not written",
                        type(self).__name__, timeout_s, left)
            self._shed.add("not_written_at_close", left)
        self._finish()


class McapSink(_FileSink):
    """Everything the loop saw and concluded, in crash-safe MCAP files: the accepted inputs
    (so that the file replays as a drive) and the twin's states, estimates and statuses.

    ``split`` cuts the log into pieces (``retention`` removes old ones), each a complete MCAP
    file with the metadata and attachments; ``asset`` names them (:mod:`bridges.pieces`).
    Epochs get offset log times and one metadata record each (:mod:`bridges.epochs`).
    ``shed=True`` (the live twin) sheds by the policy of the module docstring when the
    writer falls behind; by default the loop waits for the writer instead (replay, batch
    work: nothing is lost, the loop goes at the writer's pace). ``background=False`` writes
    on the caller's thread.
    """

    def __init__(self, path: str | os.PathLike[str], *, metadata: dict[str, str] | None = None,
                 attachments: dict[str, bytes | str] | None = None,
                 include_inputs: bool = True, flush_interval_s: float = 0.5,
                 split: SplitPolicy | None = None, retention: Retention | None = None,
                 asset: str | None = None, queue_items: int = DEFAULT_QUEUE_ITEMS,
                 stall_timeout_s: float = STALL_TIMEOUT_S, shed: bool = False,
                 background: bool = True) -> None:
        self.path = os.fspath(path)
        self.shed = shed
        self.include_inputs = include_inputs
        self.flush_interval_s = flush_interval_s
        self.stall_timeout_s = float(stall_timeout_s)
        self._metadata = dict(metadata or {})
        self._attachments = dict(attachments or {})
        self._pieces = _PieceFiles(self.path, split, retention, asset)
        self._written_before = 0  # messages in finished pieces
        self._epochs_here: set[int] = set()
        self.writer = self._open_piece()
        self.skipped = _Skips(f"MCAP {self.path}")
        super().__init__(f"twin-mcap-writer {os.path.basename(self.path)}",
                         queue_items=queue_items, background=background,
                         flush_interval_s=flush_interval_s)

    # -- the loop's side -----------------------------------------------------------------

    def write(self, batch: OutputBatch) -> None:
        parts = self._clock.split(batch)
        if not self.include_inputs:
            for p in parts:
                p.batch.inputs = []
        n = sum(len(p.batch) for p in parts)
        self.offered += n
        if self._thread is None:
            self._consume(parts)
            return
        if self._thread.offer(parts, n):
            return
        if not self.shed:  # replay and batch work: the loop waits for the writer
            self._thread.put(parts, n, None)
            return
        # the writer is behind: shed the states (a replay of the inputs recomputes them)
        n_states = sum(len(p.batch.states) for p in parts)
        for p in parts:
            p.batch.states = []
        rest, hard = n - n_states, 2 * self._thread.max_items
        if (self._thread.offer(parts, rest, limit=hard)
                or self._thread.put(parts, rest, self.stall_timeout_s, limit=hard)):
            self._shed.add("backlog:twin/state", n_states)
        else:
            self._shed.add("writer_stalled", n)

    @property
    def message_count(self) -> int:
        """Messages written so far, over all pieces."""
        return self._written_before + self.writer.message_count

    @property
    def paths(self) -> list[str]:
        """The files on disk, oldest first (one unless the sink splits)."""
        return self._pieces.paths

    @property
    def removed_paths(self) -> list[str]:
        return list(self._pieces.removed)

    # -- the writer's side ---------------------------------------------------------------

    def _open_piece(self) -> McapWriter:
        path = self._pieces.next_path()
        meta = dict(self._metadata)
        meta.update(self._pieces.piece_metadata())
        self._epochs_here = set()
        # a piece cut by size overshoots by the chunk in progress: small chunks keep it close
        by_size = self._pieces.split is not None and self._pieces.split.split_bytes is not None
        return McapWriter(path, metadata=meta, attachments=self._attachments,
                          flush_interval_s=self.flush_interval_s,
                          **({"chunk_size": SPLIT_CHUNK_BYTES} if by_size else {}))

    def _rotate(self) -> None:
        self._written_before += self.writer.message_count
        self.writer.finish()
        self._pieces.finish_current()
        self.writer = self._open_piece()
        self._pieces.prune()

    def _consume(self, parts: list[EpochPart]) -> None:
        left = sum(len(p.batch) for p in parts)
        try:
            for part in parts:
                for s in part.batch.samples():
                    self._write_one(s, part.epoch)
                    left -= 1
        except Exception as exc:  # noqa: BLE001 - a failing disk: count what is lost
            self._shed.add("write_error", left)
            log.warning("MCAP sink: writing %s failed: %s", self.writer.path, exc)

    def _write_one(self, s: object, epoch) -> None:
        log_ns = sample_time_ns(s) + epoch.offset_ns
        w = self.writer
        # (the file's size is a system call: asked only of a split log)
        if (self._pieces.split is not None
                and self._pieces.due(log_ns, w.bytes_written, w.message_count == 0)):
            self._rotate()
            w = self.writer
        if epoch.index not in self._epochs_here:
            self._epochs_here.add(epoch.index)
            w.add_metadata(epoch_metadata_name(epoch.index), epoch.metadata())
        try:
            w.write(s, log_time_ns=log_ns)
        except codec.CodecError as exc:
            self.skipped.add(s, exc)

    def _idle_flush(self) -> None:
        self.writer.flush()

    def _finish(self) -> None:
        self.writer.finish()
        self._pieces.finish_current()
        self._pieces.prune()


class RerunSink(_FileSink):
    """Columnar Rerun logging (``.rrd`` file and/or a loopback gRPC server), sent every
    ``flush_interval_s`` of wall time as one frame: one ``send_columns`` per series, on the
    writer thread (by default every :data:`LIVE_FRAME_INTERVAL_S` with a gRPC server, else
    every :data:`FILE_FRAME_INTERVAL_S`). ``split``/``retention``/``asset`` cut the file into
    pieces as for MCAP (then a gRPC server is fed by a second recording stream of its own,
    which is not split).
    ``shed=True`` (the live twin) sheds frames when the writer is behind; by default the loop
    waits for it.

    ``stream_file=True`` (the default) keeps memory flat in a long run: the ``.rrd`` is written
    without Rerun's footer, whose manifest the SDK would otherwise build in memory, one entry
    (about 0.5 kB) per chunk, until the file closes: a frame sends a chunk per series, so that
    grew by about 80 MB per 10 minutes of a UKF twin. At close each file (each piece) gets its
    footer and is compacted by :func:`bridges.rerun_log.optimize_rrd`, in a subprocess; a file
    over :data:`bridges.rerun_log.OPTIMIZE_MAX_BYTES` is left as written (complete, read by a
    scan; ``rerun rrd optimize`` adds the footer later). ``stream_file=False`` writes the
    footer as it goes (memory grows with the chunks); its file is compacted at close too.
    """

    def __init__(self, *, rrd_path: str | os.PathLike[str] | None = None,
                 serve_grpc_port: int | None = None, flush_interval_s: float | None = None,
                 include_inputs: bool = True, split: SplitPolicy | None = None,
                 retention: Retention | None = None, asset: str | None = None,
                 queue_items: int = DEFAULT_QUEUE_ITEMS, shed: bool = False,
                 background: bool = True, stream_file: bool = True) -> None:
        if flush_interval_s is None:
            flush_interval_s = (LIVE_FRAME_INTERVAL_S if serve_grpc_port is not None
                                else FILE_FRAME_INTERVAL_S)
        self.flush_interval_s = float(flush_interval_s)
        self.stream_file = bool(stream_file)
        self.shed = shed
        self.include_inputs = include_inputs
        # only a file is split; a gRPC stream alone has nothing to cut
        splitting = split is not None and split.enabled and rrd_path is not None
        self._pieces = (_PieceFiles(rrd_path, split, retention, asset)
                        if rrd_path is not None else None)
        recording_id = self._pieces.recording_id if self._pieces else None
        first = self._pieces.next_path() if self._pieces else None
        self.split = splitting
        self.logger = RerunLogger(rrd_path=first, recording_id=recording_id,
                                  serve_grpc_port=None if splitting else serve_grpc_port,
                                  write_footer=not self.stream_file)
        self._live = (RerunLogger(serve_grpc_port=serve_grpc_port, recording_id=recording_id)
                      if splitting and serve_grpc_port is not None else None)
        self.rrd_path = self.logger.rrd_path
        self.grpc_url = (self._live or self.logger).grpc_url
        self.written = 0
        self._piece_empty = True
        self._to_compact: list[str | None] = []
        self._epochs_here: set[int] = set()
        self._buf: list[EpochPart] = []
        self._buf_n = 0
        self._last = time.monotonic()
        super().__init__("twin-rerun-writer", queue_items=queue_items, background=background,
                         flush_interval_s=1.0)

    @property
    def paths(self) -> list[str]:
        return [] if self._pieces is None else self._pieces.paths

    def write(self, batch: OutputBatch) -> None:
        for part in self._clock.split(batch):
            if not self.include_inputs:
                part.batch.inputs = []
            n = len(part.batch)
            if not n:
                continue
            self.offered += n
            self._buf_n += n
            if self._buf and self._buf[-1].epoch.index == part.epoch.index:
                b, p = self._buf[-1].batch, part.batch
                b.inputs += p.inputs
                b.states += p.states
                b.estimates += p.estimates
                b.statuses += p.statuses
            else:
                self._buf.append(part)
        if time.monotonic() - self._last >= self.flush_interval_s:
            self._send()

    def _send(self, wait_s: float = 0.0) -> None:
        self._last = time.monotonic()
        if not self._buf:
            return
        frame, n = self._buf, self._buf_n
        self._buf, self._buf_n = [], 0
        if self._thread is None:
            self._consume(frame)
        elif not self.shed:
            self._thread.put(frame, n, None)
        elif not (self._thread.offer(frame, n)
                  or (wait_s > 0 and self._thread.put(frame, n, wait_s))):
            self._shed.add("backlog", n)  # a view, not the record: shed the frame whole

    def _consume(self, frame: list[EpochPart]) -> None:
        pieces = self._pieces
        for part in frame:
            samples = part.batch.samples()
            if pieces is None or pieces.split is None:
                self._log(part.epoch, samples)
                continue
            offset = part.epoch.offset_ns
            size = (os.path.getsize(self.logger.rrd_path)
                    if pieces.split.split_bytes is not None else 0)
            run: list[object] = []
            for s in samples:
                if pieces.due(sample_time_ns(s) + offset, size, self._piece_empty and not run):
                    self._log(part.epoch, run)
                    run = []
                    self._rotate()
                    size = 0
                run.append(s)
            self._log(part.epoch, run)

    def _log(self, epoch, samples: list[object]) -> None:
        if not samples:
            return
        for logger in (self.logger, self._live):
            if logger is None:
                continue
            if epoch.index not in self._epochs_here:
                logger.log_text(EPOCH_ENTITY, epoch.offset_ns,
                                f"epoch {epoch.index}: log time = t_ns + {epoch.offset_ns} ns "
                                f"(started {epoch.started_utc})")
            logger.log_samples(samples, time_offset_ns=epoch.offset_ns)
        self._epochs_here.add(epoch.index)
        self._piece_empty = False
        self.written += len(samples)

    def _rotate(self) -> None:
        finished = self._pieces.current
        self._pieces.finish_current()
        self.logger.rotate(self._pieces.next_path())  # flushes the finished piece first
        self._compact_pending()
        self._to_compact.append(finished)
        self._pieces.prune()
        self.rrd_path = self.logger.rrd_path

    def _compact_pending(self) -> None:
        """Compact the pieces finished before the last one (``rerun rrd optimize``, on the
        writer thread), so a split log's pieces come out near the chunk bound one by one."""
        from bridges.rerun_log import OPTIMIZE_MAX_BYTES, optimize_rrd

        for path in self._to_compact:
            if path is None or not os.path.exists(path) or optimize_rrd(path):
                continue
            if self.stream_file:
                size = os.path.getsize(path)
                why = (f"over {OPTIMIZE_MAX_BYTES / 2**20:.0f} MiB" if size > OPTIMIZE_MAX_BYTES
                       else "rerun rrd optimize failed")
                log.warning("%s (%.0f MiB) is left without its footer (%s): complete, read by a "
                            "scan; `rerun rrd optimize` adds it", path, size / 2**20, why)
        self._to_compact = []
        self._piece_empty = True
        self._epochs_here = set()

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Send the last frame, write everything queued, then finish the files."""
        if not self._closed:
            try:
                self._send(wait_s=timeout_s)
            finally:
                super().close(timeout_s)

    def _finish(self) -> None:
        try:
            for logger in (self.logger, self._live):
                if logger is not None:
                    logger.close()
        finally:
            if self._pieces is not None:
                last = self._pieces.current
                self._pieces.finish_current()
                self._pieces.prune()
                self._to_compact.append(last)
                self._compact_pending()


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

    @property
    def dropped_by_reason(self) -> dict[str, int]:
        """Outputs dropped, by reason (the oldest, when a stalled reader filled the queue)."""
        return {"queue_full": self.dropped} if self.dropped else {}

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
