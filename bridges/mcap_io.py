"""MCAP recording: a crash-safe writer and a reader that recovers unfinished files.

Two layers:

* a generic layer on bytes (:meth:`McapWriter.write_raw`, :func:`read_raw`), which knows
  topics, JSON Schemas and payloads but nothing of the twin's sample types;
* a typed layer on top of :mod:`bridges.codec` (:meth:`McapWriter.write`,
  :func:`read_samples`), which maps each signal type to its topic, schema and JSON payload.

Crash safety. The writer uses small chunks and closes the chunk in progress whenever
``flush_interval_s`` of wall time has passed since the last flush (checked on every write),
pushing it to the operating system. A process killed with SIGKILL therefore loses at most the
messages of the last ``flush_interval_s`` (plus any partly written record); the reader
recovers everything before the cut. SIGTERM/SIGINT can be made to finish every open writer
first (:func:`install_signal_handlers`), which leaves complete, indexed files.

Times are integer nanoseconds of data time (``t_ns`` of the sample, ``t0_ns`` of an
accelerometer block), used as the MCAP ``log_time``. Time-range filters are half-open:
``start_ns <= log_time < end_ns``.
"""

from __future__ import annotations

import io
import json
import operator
import os
import signal
import stat
import struct
import threading
import time
import types
import warnings
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import mcap.writer as _mcap_writer
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

import twin
from twin.signals import sample_time_ns

__all__ = [
    "MAGIC",
    "METADATA_NAME",
    "McapWriter",
    "NotMcapError",
    "RawMessage",
    "RecoveredFileWarning",
    "CorruptFileWarning",
    "close_all_writers",
    "install_signal_handlers",
    "is_finished",
    "read_attachments",
    "read_metadata",
    "read_raw",
    "read_samples",
    "uninstall_signal_handlers",
]

MAGIC = b"\x89MCAP0\r\n"
METADATA_NAME = "gear_twin"
"""Name of the metadata record the writer adds to every file."""

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
# Footer record: opcode (1) + length (8) + summary_start (8) + summary_offset_start (8) + crc (4).
_FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4


_MESSAGE_HEADER = struct.Struct("<BQHIQQ")


class _FastMessage(Message):
    """The mcap library's Message record, written with one struct.pack instead of six packs
    and two seeks: the same bytes (checked by the tests), a third of the cost per message,
    which is most of what logging costs the live loop."""

    def write(self, stream) -> None:
        buf = stream._buffer
        buf.write(_MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(self.data), self.channel_id,
                                       self.sequence, self.log_time, self.publish_time))
        buf.write(self.data)


class _FastWriter(Writer):
    """The library's Writer whose ``add_message`` builds :class:`_FastMessage` records.

    ``add_message`` is the library's own code (statistics, chunk indexes and all), bound to a
    copy of its module's globals in which ``Message`` is the fast record: nothing outside this
    class changes, and a new release's ``add_message`` is picked up as it is.
    """

    add_message = types.FunctionType(
        Writer.add_message.__code__,
        {**vars(_mcap_writer), "Message": _FastMessage},
        "add_message",
        Writer.add_message.__defaults__,
        Writer.add_message.__closure__,
    )


class NotMcapError(ValueError):
    """The file is not an MCAP file (empty, or wrong magic bytes)."""


class RecoveredFileWarning(UserWarning):
    """The file was not finished (writer killed, or file cut); messages were recovered."""


class CorruptFileWarning(RecoveredFileWarning):
    """A finished file failed a check (a chunk's CRC, its index): it was read record by record
    instead, skipping the damaged chunks, and the warning says how many messages were lost."""


class MalformedMessageWarning(UserWarning):
    """Some messages could not be decoded into samples and were skipped."""


class RawMessage(NamedTuple):
    """One message as read back: MCAP topic (with leading ``/``), log time, payload, schema."""

    topic: str
    log_time_ns: int
    payload: bytes
    schema_name: str


# --------------------------------------------------------------------------------------------
# Writer


_open_writers: set[McapWriter] = set()
_registry_lock = threading.Lock()
_tls = threading.local()  # .depth: how deep this thread is inside writer calls
_pending_signal: int | None = None
_previous_handlers: dict[int, Any] = {}
_handled_signals = (signal.SIGTERM, signal.SIGINT)


class McapWriter:
    """Crash-safe MCAP writer of JSON messages with JSON Schemas.

    ``metadata`` goes into a metadata record named ``gear_twin`` (``gear_twin_version`` is
    added unless given); ``attachments`` maps names to bytes (or str), e.g. the full parameter
    set as ``params.json``. Schemas and channels are registered once, on first use of a topic.
    Use as a context manager, or call :meth:`finish` (idempotent).

    A chunk closes at ``chunk_size`` bytes (uncompressed) or at a flush, whichever comes
    first. The library keeps a chunk index (about 1 kB) per chunk in memory for the summary
    written at the end, so memory grows with the chunks: the default of 1 MiB (the mcap
    library's own) keeps that to the flushes, about 1 MB per 10 minutes with the default
    ``flush_interval_s`` (128 KiB chunks made about 7 MB per 10 minutes of a 3500 rpm twin).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        metadata: dict[str, str] | None = None,
        attachments: dict[str, bytes | str] | None = None,
        chunk_size: int = 1024 * 1024,
        flush_interval_s: float = 0.5,
        compression: str = "zstd",
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(
                f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}"
            )
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        if flush_interval_s < 0:
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s}")
        self.path = os.fspath(path)
        self.flush_interval_s = float(flush_interval_s)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self._writer = _FastWriter(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}  # topic -> (channel id, schema name)
        self._last_flush = time.monotonic()
        self._finished = False
        self._lock = threading.RLock()
        self.message_count = 0
        self._writer.start(profile="", library=f"gear_twin {twin.__version__}")
        meta = {"gear_twin_version": twin.__version__}
        meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        self._writer.add_metadata(METADATA_NAME, meta)
        now = time.time_ns()
        for name, data in (attachments or {}).items():
            self.add_attachment(name, data, create_time_ns=now)
        self.flush()
        with _registry_lock:
            _open_writers.add(self)

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    @property
    def finished(self) -> bool:
        return self._finished

    # -- writing ------------------------------------------------------------------------------

    def add_attachment(
        self,
        name: str,
        data: bytes | str,
        *,
        media_type: str | None = None,
        log_time_ns: int = 0,
        create_time_ns: int | None = None,
    ) -> None:
        """Attach a named blob (media type guessed from the name: JSON, text or bytes)."""
        self._check_open()
        if isinstance(data, str):
            data = data.encode("utf-8")
        if media_type is None:
            lower = name.lower()
            if lower.endswith(".json"):
                media_type = "application/json"
            elif lower.endswith((".txt", ".md", ".toml", ".yaml", ".yml")):
                media_type = "text/plain"
            else:
                media_type = "application/octet-stream"
        create = time.time_ns() if create_time_ns is None else int(create_time_ns)
        with _WriteGuard(self):
            self._writer.add_attachment(create, int(log_time_ns), name, media_type, bytes(data))

    def write_raw(
        self,
        topic: str,
        schema_name: str,
        schema: dict,
        payload: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Write one JSON payload on ``topic`` (leading ``/`` added if missing).

        The schema is registered the first time ``schema_name`` is seen, the channel the first
        time ``topic`` is seen; a later message on the same topic with another schema name is
        refused (a channel has one schema).
        """
        self._check_open()
        if not topic.startswith("/"):
            topic = "/" + topic
        log_time = int(log_time_ns)
        if log_time < 0:
            raise ValueError(f"log_time_ns must be >= 0 (uint64 in MCAP), got {log_time}")
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        with _WriteGuard(self):
            self._check_open()  # again: another thread may have finished us meanwhile
            entry = self._channels.get(topic)
            if entry is None:
                schema_id = self._schemas.get(schema_name)
                if schema_id is None:
                    schema_bytes = json.dumps(schema, sort_keys=True).encode("utf-8")
                    schema_id = self._writer.register_schema(
                        schema_name, SCHEMA_ENCODING, schema_bytes
                    )
                    self._schemas[schema_name] = schema_id
                channel_id = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id)
                entry = self._channels[topic] = (channel_id, schema_name)
            elif entry[1] != schema_name:
                raise ValueError(
                    f"topic {topic!r} is registered with schema {entry[1]!r}, not {schema_name!r}"
                )
            self._writer.add_message(
                entry[0], log_time, payload, publish_time, sequence=self.message_count
            )
            self.message_count += 1
            if time.monotonic() - self._last_flush >= self.flush_interval_s:
                self._flush_locked()

    def write(self, sample: object, publish_time_ns: int | None = None, *,
              log_time_ns: int | None = None) -> None:
        """Write one twin sample (any type of :mod:`twin.signals`) via :mod:`bridges.codec`
        (a sample that was decoded from a payload is written as that payload). The log time
        is the sample's data time unless ``log_time_ns`` is given (an epoch's offset time)."""
        codec = _codec()
        topic, name, schema = _kind_info(type(sample))
        self.write_raw(
            topic, name, schema, codec.payload_of(sample),
            sample_time_ns(sample) if log_time_ns is None else log_time_ns, publish_time_ns
        )

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        """One more metadata record (e.g. an epoch's description)."""
        self._check_open()
        with _WriteGuard(self):
            self._writer.add_metadata(name, {str(k): str(v) for k, v in metadata.items()})

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the file so far (the chunk in progress not included)."""
        return 0 if self._finished else self._file.tell()

    def write_many(self, samples: Iterable[object]) -> None:
        for s in samples:
            self.write(s)

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written so far to the OS."""
        if self._finished:
            return
        with _WriteGuard(self):
            if not self._finished:
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()
        self._last_flush = time.monotonic()

    def finish(self) -> None:
        """Write the summary and indexes and close the file. Safe to call more than once,
        and from another thread than the writing one (it waits for the record in progress)."""
        with self._lock:
            if self._finished:
                return
            self._finished = True
            with _registry_lock:
                _open_writers.discard(self)
            try:
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()

    close = finish

    def _check_open(self) -> None:
        if self._finished:
            raise ValueError(f"MCAP writer for {self.path} is already finished")


_kind_cache: dict[type, tuple[str, str, dict]] = {}


_CODEC = None


def _codec():
    """bridges.codec, imported on first use (the generic layer does not need it)."""
    global _CODEC
    if _CODEC is None:
        from bridges import codec

        _CODEC = codec
    return _CODEC


def _kind_info(kind: type) -> tuple[str, str, dict]:
    """(MCAP topic, schema name, JSON Schema) of a sample type, computed once."""
    info = _kind_cache.get(kind)
    if info is None:
        codec = _codec()
        info = (codec.mcap_topic(kind), codec.schema_name(kind), codec.schema_for(kind))
        _kind_cache[kind] = info
    return info


# -- signals ---------------------------------------------------------------------------------


class _WriteGuard:
    """A writer's critical section: holds the writer's lock (so another thread's finish
    waits for the record in progress) and marks the thread busy, so that a SIGTERM/SIGINT
    interrupting the main thread inside it is acted on only at its end, never on a
    half-updated writer."""

    __slots__ = ("_lock",)

    def __init__(self, writer: McapWriter) -> None:
        self._lock = writer._lock

    def __enter__(self) -> None:
        _tls.depth = getattr(_tls, "depth", 0) + 1
        self._lock.acquire()

    def __exit__(self, *exc: object) -> None:
        self._lock.release()
        _tls.depth -= 1
        if (
            _tls.depth == 0
            and _pending_signal is not None
            and threading.current_thread() is threading.main_thread()
        ):
            _finish_and_exit(_pending_signal)


def close_all_writers() -> int:
    """Finish every open :class:`McapWriter`; returns how many were finished."""
    with _registry_lock:
        writers = list(_open_writers)
    n = 0
    for w in writers:
        try:
            w.finish()
            n += 1
        except Exception as exc:  # keep going: the other files matter too
            warnings.warn(f"could not finish MCAP file {w.path}: {exc}", stacklevel=2)
    return n


def _finish_and_exit(signum: int) -> None:
    global _pending_signal
    _pending_signal = None
    close_all_writers()
    uninstall_signal_handlers()
    raise SystemExit(128 + signum)


def _on_signal(signum: int, frame: object) -> None:
    global _pending_signal
    if _pending_signal is not None:  # a second signal while we are finishing: let it wait
        return
    _pending_signal = signum
    if getattr(_tls, "depth", 0) == 0:  # handlers run in the main thread
        _finish_and_exit(signum)
    # else: the main thread was inside a write; _WriteGuard acts when that write is done


def install_signal_handlers() -> None:
    """On SIGTERM/SIGINT, finish every open writer, restore the previous handlers and exit
    with status 128 + signal number (143 for SIGTERM, 130 for SIGINT) via ``SystemExit``,
    so ``finally`` blocks still run. Calling it again is harmless. Main thread only."""
    for sig in _handled_signals:
        current = signal.getsignal(sig)
        if current is _on_signal:
            continue
        _previous_handlers[sig] = current
        signal.signal(sig, _on_signal)


def uninstall_signal_handlers() -> None:
    """Restore the handlers that were in place before :func:`install_signal_handlers`."""
    for sig, previous in list(_previous_handlers.items()):
        if signal.getsignal(sig) is _on_signal:
            signal.signal(sig, previous if previous is not None else signal.SIG_DFL)
        del _previous_handlers[sig]


# --------------------------------------------------------------------------------------------
# Reader


def _check_magic(path: str) -> int:
    """Raise NotMcapError unless the path is a regular file that starts with the MCAP magic
    (a FIFO or a device would block the reader, or never end); returns its size."""
    st = os.stat(path)  # FileNotFoundError for a missing path
    if stat.S_ISDIR(st.st_mode):
        raise NotMcapError(f"{path} is a directory, not an MCAP file")
    if not stat.S_ISREG(st.st_mode):
        raise NotMcapError(f"{path} is not a regular file (a FIFO, socket or device): "
                           "not read")
    size = st.st_size
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if size == 0:
        raise NotMcapError(f"{path} is empty (0 bytes): not an MCAP file")
    if head != MAGIC:
        if MAGIC.startswith(head):
            raise NotMcapError(
                f"{path} has only {size} bytes, a cut MCAP magic: no messages to recover"
            )
        raise NotMcapError(
            f"{path} is not an MCAP file: it starts with {head!r}, expected {MAGIC!r}"
        )
    return size


def is_finished(path: str | os.PathLike[str]) -> bool:
    """True if the file ends with a footer and the closing magic (a finished MCAP file)."""
    path = os.fspath(path)
    size = _check_magic(path)
    if size < 2 * len(MAGIC) + _FOOTER_RECORD_SIZE:
        return False
    with open(path, "rb") as f:
        f.seek(size - len(MAGIC) - _FOOTER_RECORD_SIZE)
        tail = f.read()
    return tail[0] == Opcode.FOOTER and tail.endswith(MAGIC)


@dataclass
class _Scan:
    """What a linear scan of a (possibly cut or damaged) file found."""

    messages: list[RawMessage]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    complete: bool
    stop_offset: int
    """Byte offset of the first record that could not be read (file size if complete)."""
    reason: str
    damaged_chunks: int = 0
    """Chunks skipped because their CRC or compression was broken (their length was sound)."""


def _summary_channels(path: str) -> tuple[dict[int, str], dict[int, tuple[str, int]]]:
    """Schemas and channels from a finished file's summary (empty if it is unreadable), so
    that a scan that skips a damaged chunk still knows the channels that chunk declared."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a damaged summary: the scan finds what it can
        return {}, {}
    if summary is None:
        return {}, {}
    schemas = {k: v.name for k, v in summary.schemas.items()}
    channels = {k: (v.topic, v.schema_id) for k, v in summary.channels.items()}
    return schemas, channels


def _scan(path: str, want_messages: bool = True) -> _Scan:
    """Read records one by one until the end of the data section or the first damaged
    record; a chunk whose CRC or compression is broken is skipped and counted (its length is
    known, so the records after it are still read)."""
    size = _check_magic(path)
    schemas, channels = _summary_channels(path) if want_messages else ({}, {})
    messages: list[RawMessage] = []
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    damaged = 0

    def on_record(rec: object) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name
        elif isinstance(rec, Channel):
            channels[rec.id] = (rec.topic, rec.schema_id)
        elif isinstance(rec, Message) and want_messages:
            ch = channels.get(rec.channel_id)
            if ch is not None:
                messages.append(
                    RawMessage(ch[0], rec.log_time, bytes(rec.data), schemas.get(ch[1], "")))

    offset = len(MAGIC)
    reason = "end of file inside the data section"
    complete = False
    with open(path, "rb") as f:
        f.seek(offset)
        while True:
            head = f.read(9)
            if len(head) < 9:
                reason = "end of file" if not head else "end of file inside a record header"
                break
            opcode, length = struct.unpack("<BQ", head)
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                complete = True
                reason = "finished"
                break
            if offset + 9 + length > size:
                reason = f"record (opcode 0x{opcode:02x}, {length} bytes) cut by the end of file"
                break
            body = f.read(length)
            try:
                if opcode == Opcode.CHUNK:
                    try:
                        # schemas and channels live inside chunks too: always break them up
                        records = list(breakup_chunk(Chunk.read(_ds(body)), validate_crc=True))
                    except Exception:  # noqa: BLE001 - CRC mismatch, broken compression
                        damaged += 1
                        records = []
                    for rec in records:
                        on_record(rec)
                elif opcode == Opcode.MESSAGE:
                    on_record(Message.read(_ds(body), length))
                elif opcode == Opcode.SCHEMA:
                    on_record(Schema.read(_ds(body)))
                elif opcode == Opcode.CHANNEL:
                    on_record(Channel.read(_ds(body)))
                elif opcode == Opcode.METADATA:
                    md = Metadata.read(_ds(body))
                    metadata[md.name] = dict(md.metadata)
                elif opcode == Opcode.ATTACHMENT:
                    att = Attachment.read(_ds(body))
                    attachments[att.name] = bytes(att.data)
                # other records (indexes, header) carry nothing we need
            except Exception as exc:  # damaged record: stop here, keep what came before
                reason = f"damaged record (opcode 0x{opcode:02x}): {exc}"
                break
            offset += 9 + length
    return _Scan(
        messages=messages,
        metadata=metadata,
        attachments=attachments,
        complete=complete,
        stop_offset=size if complete else offset,
        reason=reason,
        damaged_chunks=damaged,
    )


def _ds(body: bytes):
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(body))


def _norm_topics(topics: Iterable[str] | str | None) -> set[str] | None:
    if topics is None:
        return None
    if isinstance(topics, str):
        topics = [topics]
    return {t if t.startswith("/") else "/" + t for t in topics}


def _summary_message_count(path: str) -> int | None:
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return None if summary is None or summary.statistics is None else int(
            summary.statistics.message_count)
    except Exception:  # noqa: BLE001 - no trustworthy count
        return None


def read_raw(
    path: str | os.PathLike[str],
    start_ns: int | None = None,
    end_ns: int | None = None,
    topics: Iterable[str] | str | None = None,
) -> Iterator[RawMessage]:
    """Messages as :class:`RawMessage` ``(topic, log_time_ns, payload, schema_name)`` in
    log-time order across topics (file order among equal times).

    ``topics`` may be given with or without the leading ``/``. A finished file is read through
    its index, with every chunk's CRC checked. A file that fails a check (a flipped bit) is
    read record by record instead, skipping the damaged chunks, and a
    :class:`CorruptFileWarning` says how many messages were lost; an unfinished one (writer
    killed, file cut) is scanned up to the first incomplete record, and a
    :class:`RecoveredFileWarning` says how much was read. Never silently.
    Raises :class:`NotMcapError` for a file that is not MCAP (or not a regular file).
    """
    path = os.fspath(path)
    wanted = _norm_topics(topics)
    # checked here: a bad bound raised inside the indexed read would pass for a damaged file
    start_ns, end_ns = _time_bound("start_ns", start_ns), _time_bound("end_ns", end_ns)
    damage = ""
    if is_finished(path):
        try:
            # read to the end before yielding: a damaged chunk found half-way must not leave
            # the caller with half the messages and then a second, recovered copy
            msgs = list(_read_indexed(path, start_ns, end_ns, wanted))
        except Exception as exc:  # noqa: BLE001 - CRC mismatch, broken index or compression
            damage = f"{type(exc).__name__}: {exc}"
        else:
            yield from msgs
            return
    scan = _scan(path)
    msgs = scan.messages
    if damage or scan.damaged_chunks:
        total = _summary_message_count(path) if scan.complete else None
        lost = "an unknown number of" if total is None else str(max(0, total - len(msgs)))
        warnings.warn(
            CorruptFileWarning(
                f"{path} is damaged ({damage or 'a chunk failed its CRC'}); read record by "
                f"record: {scan.damaged_chunks} damaged chunk(s) skipped, {len(msgs)} "
                f"messages recovered, {lost} lost"
                + ("" if scan.complete else f"; reading stopped at byte {scan.stop_offset}")
            ),
            stacklevel=2,
        )
    elif not scan.complete:
        last = max((m.log_time_ns for m in msgs), default=None)
        warnings.warn(
            RecoveredFileWarning(
                f"{path} is unfinished ({scan.reason}); recovered {len(msgs)} messages, "
                f"reading stopped at byte {scan.stop_offset} of "
                f"{os.path.getsize(path)}, last message time "
                f"{'none' if last is None else f'{last} ns'}"
            ),
            stacklevel=2,
        )
    selected = [
        m
        for m in msgs
        if (wanted is None or m.topic in wanted)
        and (start_ns is None or m.log_time_ns >= start_ns)
        and (end_ns is None or m.log_time_ns < end_ns)
    ]
    selected.sort(key=lambda m: m.log_time_ns)  # stable: file order among equal times
    yield from selected


def _time_bound(name: str, value: Any) -> int | None:
    if value is None:
        return None
    try:
        return operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be whole nanoseconds or None, not "
                        f"{type(value).__name__}") from None


def _check_summary_crc(f) -> None:
    """Check the footer's CRC of the summary section (the mcap reader checks the chunks'
    CRCs, not this one; a flipped bit in a chunk index would reorder messages silently)."""
    size = f.seek(0, io.SEEK_END)
    f.seek(size - len(MAGIC) - _FOOTER_RECORD_SIZE)
    footer = f.read(_FOOTER_RECORD_SIZE)
    summary_start, _offsets, crc = struct.unpack_from("<QQI", footer, 9)
    if crc == 0 or summary_start == 0:
        return
    if not len(MAGIC) <= summary_start <= size - len(MAGIC) - _FOOTER_RECORD_SIZE:
        raise McapError(f"the footer's summary start {summary_start} is outside the file")
    f.seek(summary_start)
    covered = f.read(size - len(MAGIC) - 4 - summary_start)
    if zlib.crc32(covered) != crc:
        raise McapError("the summary section fails its CRC")
    f.seek(0)


def _read_indexed(
    path: str, start_ns: int | None, end_ns: int | None, wanted: set[str] | None
) -> Iterator[RawMessage]:
    with open(path, "rb") as f:
        _check_summary_crc(f)
        reader = make_reader(f, validate_crcs=True)
        kwargs: dict[str, Any] = {"log_time_order": True}
        if start_ns is not None:
            kwargs["starting_at"] = int(start_ns)
        if end_ns is not None:
            kwargs["ending_before"] = int(end_ns)
        if start_ns is not None and end_ns is not None and end_ns < start_ns:
            return
        for schema, channel, message in reader.iter_messages(
            topics=None if wanted is None else sorted(wanted), **kwargs
        ):
            yield RawMessage(
                channel.topic,
                message.log_time,
                bytes(message.data),
                schema.name if schema is not None else "",
            )


def read_samples(
    path: str | os.PathLike[str],
    start_ns: int | None = None,
    end_ns: int | None = None,
    topics: Iterable[str] | str | None = None,
) -> Iterator[object]:
    """Typed samples (types of :mod:`twin.signals`) decoded via :mod:`bridges.codec`.

    Messages on topics the codec does not know are skipped; malformed payloads are skipped
    and counted, and a :class:`MalformedMessageWarning` at the end reports the counts.
    """
    codec = _codec()
    bad: dict[str, int] = {}
    for topic, _t, payload, _schema in read_raw(path, start_ns, end_ns, topics):
        kind = codec.TOPIC_KINDS.get(topic.lstrip("/"))
        if kind is None:
            continue
        try:
            sample = codec.decode(kind, payload)
        except codec.CodecError as exc:
            key = f"{topic}: {getattr(exc, 'reason', exc)}"
            bad[key] = bad.get(key, 0) + 1
            continue
        yield sample
    if bad:
        warnings.warn(
            MalformedMessageWarning(f"{path}: skipped malformed messages: {bad}"), stacklevel=2
        )


def _summary_records(path: str | os.PathLike[str], kind: str) -> dict:
    """``kind`` (``metadata`` or ``attachments``) from a finished file's index, or by a scan
    of an unfinished or damaged one."""
    path = os.fspath(path)
    if is_finished(path):
        try:
            with open(path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)
                if kind == "metadata":
                    return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                return {a.name: bytes(a.data) for a in reader.iter_attachments()}
        except Exception:  # noqa: BLE001 - a damaged summary: scan instead
            pass
    return getattr(_scan(path, want_messages=False), kind)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """All metadata records as ``{name: {key: value}}`` (works on unfinished files too)."""
    return _summary_records(path, "metadata")


def read_attachments(path: str | os.PathLike[str]) -> dict[str, bytes]:
    """All attachments as ``{name: data}`` (works on unfinished files too)."""
    return _summary_records(path, "attachments")
