"""What the loop holds for one plant clock (an epoch): model time, inputs, waiting blocks.

A new plant, or a plant whose clock starts again, begins a new epoch: the loop then drops
this record and starts a fresh one (:meth:`twin.loop.TwinLoop` ``_restart``).
"""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np

from .admission import TimeWindow
from .inputs import DriveInputs, block_rows
from .signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TorqueSample


class Epoch:
    """The model's data time, the drive inputs, the pending blocks and each stream's time."""

    def __init__(self, max_time_jump_ns: int) -> None:
        self.t_int_ns: int | None = None
        """Data time the model has reached (None before the first block)."""
        self.inputs = DriveInputs()
        self.times = TimeWindow(max_time_jump_ns)
        self.pending: deque[tuple[AccelBlock, float]] = deque()
        """Accepted blocks not yet integrated, with their wall arrival, oldest first."""
        self.pending_bytes = 0
        self.period_ns: int | None = None
        """Sample period of the last block integrated."""
        self.newest_ns: int | None = None
        """Newest data time accepted on any stream."""
        self.restart_tracker = False
        """Restart the tracker at the next block (blocks were shed before it)."""
        self._last_block_end: int | None = None

    def order_fault(self, item: object, t: int) -> tuple[str, str] | None:
        """(reason, detail) if ``item`` at data time ``t`` is out of order, late or of no
        use; else None."""
        key = item.TOPIC  # type: ignore[attr-defined]
        last = self.times.last.get(key)
        if last is not None and t == last:
            return "duplicate", f"t = {t} ns again"
        if last is not None and t < last:
            return "out_of_order", f"t = {t} ns < {last} ns"
        if isinstance(item, AccelBlock):
            if self._last_block_end is not None and t < self._last_block_end:
                return "out_of_order", f"block at {t} ns overlaps the previous one"
            if self.t_int_ns is not None and t <= self.t_int_ns:
                return "late", f"block at {t} ns, twin already at {self.t_int_ns}"
            if not set(item.channels) & set(ACCEL_CHANNELS):
                return "unknown_channels", f"channels {item.channels}"
        elif isinstance(item, (SpeedSample, TorqueSample)):
            if self.t_int_ns is not None and t < self.t_int_ns:
                # In order, but the twin already integrated past it on the held last value.
                return "late", f"t = {t} ns, twin already at {self.t_int_ns}"
        return None

    def push(self, item: object, t: int, now: float) -> None:
        """Buffer an accepted input (truth samples are only timed here)."""
        if isinstance(item, AccelBlock):
            self.pending.append((item, now))
            self.pending_bytes += item.samples.nbytes
            self._last_block_end = item.t_end_ns
        elif isinstance(item, (SpeedSample, TorqueSample)):
            self.inputs.add(item)
        self.times.last[item.TOPIC] = t  # type: ignore[attr-defined]
        self.newest_ns = t if self.newest_ns is None else max(self.newest_ns, t)

    def pop(self) -> tuple[AccelBlock, float]:
        block, arrived = self.pending.popleft()
        self.pending_bytes -= block.samples.nbytes
        return block, arrived

    def lag_s(self) -> float:
        """Data time between the newest input accepted and the model (0 before a block)."""
        ref = self.t_int_ns
        if ref is None and self.pending:
            ref = self.pending[0][0].t0_ns
        if self.newest_ns is None or ref is None:
            return 0.0
        return max(0.0, (self.newest_ns - ref) * 1e-9)

    def head_covered(self) -> bool:
        """The oldest pending block has the speed and torque samples that cover it."""
        return bool(self.pending) and self.inputs.covered(self.pending[0][0].t_last_ns)

    def ready(self, block: AccelBlock, now: float, seen_wall: dict[str, float],
              hold_timeout_s: float) -> bool:
        """Whether ``block`` may be integrated: covered, or every stream still owing it a
        sample has been silent for ``hold_timeout_s`` (stamped at poll time, so that time
        spent integrating does not count as silence)."""
        t_last = block.t_last_ns
        if self.inputs.covered(t_last):
            return True
        owing = [k for k, st in (("drive/speed", self.inputs.speed),
                                 ("drive/torque", self.inputs.torque))
                 if st.last_t is None or st.last_t < t_last]
        return all(now - seen_wall.get(k, -math.inf) >= hold_timeout_s for k in owing)

    def partners(self, want_samples: int, now: float, seen_wall: dict[str, float],
                 hold_timeout_s: float, final: bool) -> int | None:
        """How many pending blocks after the oldest go into one tracker call with it, for a
        tracker that wants ``want_samples`` at once: the next blocks while they are ready and
        follow without a hole at the same rate. None: wait for the next block (not yet
        here, nor the accelerometer stream silent for ``hold_timeout_s``, nor ``final``)."""
        prev = self.pending[0][0]
        n, extra = prev.n_samples, 0
        for block, _arrived in itertools.islice(self.pending, 1, None):
            if n >= want_samples:
                return extra
            period_ns = 1e9 / prev.rate_hz
            if (block.rate_hz != prev.rate_hz
                    or not 0.5 * period_ns < block.t0_ns - prev.t_last_ns < 1.5 * period_ns):
                return extra
            if not (final or self.ready(block, now, seen_wall, hold_timeout_s)):
                return None
            n, extra, prev = n + block.n_samples, extra + 1, block
        silent = now - self.pending[-1][1] >= hold_timeout_s
        return extra if n >= want_samples or final or silent else None

    def block_rows(self, block: AccelBlock, max_gap_s: float
                   ) -> tuple[np.ndarray, np.ndarray, int, str]:
        """A block's sample times and rows, after the predicted rows of a gap before it
        (:func:`twin.inputs.block_rows`). Sets the model's time before the first block, and
        again after a gap longer than ``max_gap_s`` or after shed blocks, when the tracker
        must restart at this block: the last item says so (``gap``, ``shed`` or "")."""
        period = int(round(1e9 / block.rate_hz))
        if self.t_int_ns is None:
            self.t_int_ns = block.t0_ns - period
        restart = ""
        if self.restart_tracker:
            restart = "shed"
        elif block.t0_ns - self.t_int_ns > max_gap_s * 1e9:
            restart = "gap"
        if restart:
            self.restart_tracker = False
            self.t_int_ns = block.t0_ns - period
        # a gap is predicted at the stream's own rate, not at the new block's
        times, rows, n_gap = block_rows(block, self.t_int_ns, self.period_ns or period)
        self.period_ns = period
        return times, rows, n_gap, restart
