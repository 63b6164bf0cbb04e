"""A file sink's encoding, compression and I/O on a thread of its own, behind a bounded queue.

The loop hands work over with :meth:`WriterThread.offer` (never waits) or
:meth:`WriterThread.put` (waits at most ``timeout_s``); what the queue cannot take is the
caller's to shed and count, by its own policy (see :mod:`bridges.sinks`). The queue is bounded
in items (samples), not in batches, since a batch of a fast replay can hold a hundred times
more than one of a live run. :meth:`WriterThread.close` drains the queue (everything queued is
written) and then runs the sink's finishing step, so the files come out complete.

While the queue stays empty for ``idle_s``, the thread calls ``on_idle`` (a flush), so that a
file is crash-safe to the last ``idle_s`` even when no more data comes.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable

log = logging.getLogger("bridges.writer_thread")

__all__ = ["WriterThread"]


class WriterThread:
    """Runs ``consume(work)`` for each piece of work, in order, on a daemon thread."""

    def __init__(self, name: str, consume: Callable[[object], None], *, max_items: int,
                 on_idle: Callable[[], None] | None = None, idle_s: float = 0.5,
                 on_error: Callable[[object, int, BaseException], None] | None = None) -> None:
        if max_items < 1:
            raise ValueError(f"max_items must be at least 1, got {max_items}")
        self.name = name
        self.max_items = int(max_items)
        self._consume = consume
        self._on_idle = on_idle
        self._on_error = on_error
        self.idle_s = float(idle_s)
        self._q: deque[tuple[object, int]] = deque()
        self._queued = 0
        self._cv = threading.Condition()
        self._closing = False
        self._busy = False
        self.peak_items = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def queued_items(self) -> int:
        """Items waiting (not counting the work in progress)."""
        return self._queued

    def room(self, n_items: int, limit: int | None = None) -> bool:
        """Whether ``n_items`` more fit under ``limit`` (default ``max_items``); an empty
        queue takes any work."""
        limit = self.max_items if limit is None else limit
        return self._queued + n_items <= limit or not self._queued

    def _push(self, work: object, n_items: int) -> None:
        self._q.append((work, n_items))
        self._queued += n_items
        self.peak_items = max(self.peak_items, self._queued)
        self._cv.notify_all()

    def offer(self, work: object, n_items: int, limit: int | None = None) -> bool:
        """Queue the work if it fits (an empty queue takes any work); never waits."""
        with self._cv:
            if self._closing:
                raise ValueError(f"{self.name} is closed")
            if not self.room(n_items, limit):
                return False
            self._push(work, n_items)
            return True

    def put(self, work: object, n_items: int, timeout_s: float, limit: int | None = None
            ) -> bool:
        """Queue the work, waiting up to ``timeout_s`` for room; False if there was none."""
        with self._cv:
            if self._closing:
                raise ValueError(f"{self.name} is closed")
            if not self._cv.wait_for(lambda: self.room(n_items, limit), timeout=timeout_s):
                return False
            self._push(work, n_items)
            return True

    def _run(self) -> None:
        dirty = False  # written since the last idle flush
        while True:
            with self._cv:
                if not self._q and not self._closing:
                    self._cv.wait(self.idle_s)
                if not self._q:
                    if self._closing:
                        return
                    item = None
                else:
                    item = self._q.popleft()
                    self._busy = True
            if item is None:
                if dirty:
                    self._call_idle()
                    dirty = False
                continue
            work, n = item
            try:
                self._consume(work)
            except Exception as exc:  # noqa: BLE001 - counted by the sink, never fatal
                if self._on_error is not None:
                    self._on_error(work, n, exc)
                else:
                    log.warning("%s: writing failed: %s", self.name, exc)
            finally:
                dirty = True
                with self._cv:
                    self._queued -= n
                    self._busy = False
                    self._cv.notify_all()

    def _call_idle(self) -> None:
        if self._on_idle is None:
            return
        try:
            self._on_idle()
        except Exception as exc:  # noqa: BLE001
            log.warning("%s: idle flush failed: %s", self.name, exc)

    def drain(self, timeout_s: float | None = None) -> bool:
        """Wait until everything queued so far is written; False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._q and not self._busy, timeout=timeout_s)

    def close(self, timeout_s: float | None = None) -> bool:
        """Write everything queued, then stop the thread; False if it did not finish within
        ``timeout_s`` (None: wait as long as it takes). Idempotent."""
        with self._cv:
            self._closing = True
            self._cv.notify_all()
        self._thread.join(timeout_s)
        return not self._thread.is_alive()
