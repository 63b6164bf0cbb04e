"""Input sources of the twin's loop: Zenoh subscriptions and MCAP recordings.

A source turns payloads into the twin's samples (:mod:`twin.signals`) or into
:class:`twin.loop.Rejection` records naming the codec's reason, so that nothing received is
lost without being counted. The live source also reports the plant's liveliness as
:class:`twin.loop.SourceEvent` s. Both implement :class:`twin.loop.Source`.
"""

from __future__ import annotations

import bisect
import os
import warnings
from collections.abc import Iterator

import zenoh

from bridges import codec
from bridges import zenoh_io as bz
from bridges.mcap_io import RawMessage
from twin.loop import INPUT_TYPES, Rejection, SourceEvent

INPUT_TOPICS = tuple(k.TOPIC for k in INPUT_TYPES)
"""Topics a twin consumes: drive/speed, drive/torque, sensors/accel, truth/state."""


def decode_input(topic: str, payload: bytes) -> object:
    """A sample of the topic's type, or a :class:`Rejection` with the codec's reason."""
    kind = codec.TOPIC_KINDS.get(topic)
    if kind is None or kind not in INPUT_TYPES:
        return Rejection(topic, "unknown_topic", "not an input topic")
    try:
        return codec.decode(kind, payload)
    except codec.CodecError as exc:
        return Rejection(topic, exc.reason, str(exc))


class ZenohSource:
    """Live input: one FIFO subscriber per input key under ``prefix``, plus the plant's
    liveliness. ``poll`` reports liveliness events first, then the samples drained, each key
    in its arrival order."""

    def __init__(self, session: zenoh.Session, prefix: str = codec.DEFAULT_PREFIX, *,
                 capacity: int = bz.DEFAULT_CAPACITY, watch_plant: bool = True) -> None:
        self.prefix = codec.validate_prefix(prefix)
        self._subs: list[tuple[str, bz.PollingSubscriber]] = []
        self._watcher: bz.LivelinessWatcher | None = None
        self.received = 0
        try:
            for topic in INPUT_TOPICS:
                key = f"{self.prefix}/{topic}"
                self._subs.append((topic, bz.PollingSubscriber(session, key, capacity)))
            if watch_plant:
                self._watcher = bz.LivelinessWatcher(session, bz.alive_key(self.prefix, "plant"))
        except Exception:
            self.close()
            raise

    def poll(self, max_items: int) -> list[object]:
        out: list[object] = []
        if self._watcher is not None:
            out.extend(SourceEvent(ev.kind, "plant") for ev in self._watcher.poll())
        # Arrival order per key is kept as it is (the ordering checks are per key, and the
        # loop waits for speed/torque coverage, so it needs no order across keys); sorting
        # here would make the classification of a bad message depend on poll boundaries.
        share = max(1, max_items // len(self._subs))
        for topic, sub in self._subs:
            for _key, payload in sub.drain(share):
                self.received += 1
                out.append(decode_input(topic, payload))
        return out

    @property
    def exhausted(self) -> bool:
        return False

    def close(self) -> None:
        for _topic, sub in self._subs:
            sub.close()
        if self._watcher is not None:
            self._watcher.close()


def iter_recording(path: str | os.PathLike[str] | list) -> Iterator[RawMessage]:
    """The input messages of a recording (raw payloads), in log-time order; a list of paths
    is the pieces of one split recording (:func:`bridges.pieces.read_pieces`)."""
    from bridges.mcap_io import NotMcapError
    from bridges.pieces import read_pieces

    paths = [os.fspath(p) for p in path] if isinstance(path, list) else [os.fspath(path)]
    for p in paths:
        if not os.path.exists(p):
            raise FileNotFoundError(f"no such recording: {p}")
    try:
        yield from read_pieces(paths, topics=INPUT_TOPICS)
    except NotMcapError:
        raise
    except (OSError, ValueError) as exc:
        raise NotMcapError(f"{', '.join(paths)}: cannot read it as MCAP: {exc}") from exc


class McapSource:
    """A recorded drive: its input topics decoded in log-time order; other topics (a twin's
    own outputs in a file written by ``twin run --mcap``) are not read. Warnings of the reader
    (an unfinished file recovered) are kept in :attr:`warnings` and re-emitted. A list of
    paths is the pieces of one split recording. A recording of several epochs (a plant that
    restarted, :mod:`bridges.epochs`) gives a plant ``leave`` and ``join`` between them, as
    live."""

    def __init__(self, path: str | os.PathLike[str] | list) -> None:
        from bridges.pieces import epoch_offsets

        self.path = (", ".join(map(os.fspath, path)) if isinstance(path, list)
                     else os.fspath(path))
        self.warnings: list[str] = []
        self.messages = 0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self._msgs = list(iter_recording(path if isinstance(path, list) else self.path))
            offsets = epoch_offsets(path if isinstance(path, list) else [self.path])
        self._next = 0
        self._epoch_at = {bisect.bisect_left(self._msgs, off, key=lambda m: m.log_time_ns)
                          for off in offsets}
        for w in caught:
            self.warnings.append(str(w.message))
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        self._done = False

    def poll(self, max_items: int) -> list[object]:
        out: list[object] = []
        if self._done:
            return out
        start = self._next
        chunk = self._msgs[start:start + max_items]
        self._next += len(chunk)
        if self._next >= len(self._msgs):
            self._done = True
        self.messages += len(chunk)
        for i, m in enumerate(chunk):
            if start + i in self._epoch_at and start + i > 0:
                out += [SourceEvent("leave", "plant"), SourceEvent("join", "plant")]
            out.append(decode_input(m.topic.lstrip("/"), m.payload))
        return out

    def time_range_ns(self) -> tuple[int | None, int | None]:
        """Log times of the first and last input message (None, None when there is none)."""
        if not self._msgs:
            return None, None
        return self._msgs[0].log_time_ns, self._msgs[-1].log_time_ns

    @property
    def exhausted(self) -> bool:
        return self._done

    def close(self) -> None:
        self._done = True
