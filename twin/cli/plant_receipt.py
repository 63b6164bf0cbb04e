"""How many of a plant's messages the twin has taken, from the twin's own ``twin/status``.

A publisher with congestion control BLOCK returns from ``put`` once a message is queued in its
session, not once a subscriber has it. A plant that closed its session while a twin behind it
was still draining its queue lost the messages queued last: no later message on their stream
revealed the gap in the sequence numbers, so the twin could not count them (``twin plant
--speedup 4`` at 3500 rpm into a UKF ``twin run``: 89 accelerometer blocks of 37,203 messages
gone, uncounted). So the plant stays until the twin's status accounts for every message it
sent: accepted, rejected, shed and counted lost alike.
"""

from __future__ import annotations

import time

STALL_S = 5.0
"""The twin has stopped taking messages (it left, or hangs) when its count has not moved for
this long: the plant then gives up waiting and says how many may be lost."""
BASELINE_WAIT_S = 1.0
"""How long to wait for a first status before publishing (the twin publishes one every
0.2 s): its counts so far are not this plant's."""


def taken(status) -> int:
    """Messages a twin's :class:`twin.signals.Status` accounts for, whatever became of them."""
    return (status.accepted + status.rejected + sum(status.shed_by_reason.values())
            + sum(status.lost_by_stream.values()))


class TwinReceipt:
    """The latest ``<prefix>/twin/status`` heard, kept in a ring of a few (never blocking the
    twin's status publisher), and the count it held before this plant sent anything."""

    def __init__(self, session, prefix: str) -> None:
        import zenoh

        self._sub = session.declare_subscriber(f"{prefix}/twin/status",
                                               zenoh.handlers.RingChannel(4))
        self.latest = None
        self.baseline: int | None = None

    def poll(self):
        """The newest status received so far (None before the first)."""
        from bridges import codec
        from twin.signals import Status

        while (sample := self._sub.try_recv()) is not None:
            try:
                self.latest = codec.decode(Status, bytes(sample.payload.to_bytes()))
            except codec.CodecError:
                continue  # not a twin's status: never a reason to stop the plant
        return self.latest

    def take_baseline(self, wait_s: float = BASELINE_WAIT_S) -> None:
        """Note the twin's count before the first message (waiting up to ``wait_s``)."""
        deadline = time.monotonic() + wait_s
        while self.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        self.baseline = None if self.latest is None else taken(self.latest)

    def confirmed(self) -> int | None:
        """Messages of this plant the twin accounts for (None: no baseline, not known)."""
        st = self.poll()
        if st is None or self.baseline is None:
            return None
        return taken(st) - self.baseline

    def wait_taken(self, sent: int, stop, on_wait=None) -> int | None:
        """Wait while the twin takes what is still queued for it, until it accounts for
        ``sent`` messages, its count stalls for ``STALL_S``, or ``stop()``; returns the
        count confirmed (None when no twin status was heard before sending).
        ``on_wait(missing)`` is called once if the wait lasts over a second."""
        if self.baseline is None:
            return None
        start = last_move = time.monotonic()
        last = self.confirmed()
        said = False
        while not stop():
            now_taken = self.confirmed()
            if now_taken >= sent:
                return now_taken
            now = time.monotonic()
            if now_taken != last:
                last, last_move = now_taken, now
            elif now - last_move > STALL_S:
                return now_taken
            if not said and now - start > 1.0 and on_wait is not None:
                said = True
                on_wait(sent - now_taken)
            time.sleep(0.05)
        return self.confirmed()

    def close(self) -> None:
        self._sub.undeclare()
