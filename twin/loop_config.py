"""Settings of the twin's loop (:class:`twin.loop.TwinLoop`): timing, bounds, overload."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LoopConfig:
    hold_timeout_s: float = 0.5
    """Wall time a speed or torque stream that owes a block its covering sample may stay
    silent before the block holds the last value."""
    stale_after_s: float = 1.0
    """Wall time without any input after which the twin reports ``stale_input``."""
    status_interval_s: float = 0.2
    """Wall time between status messages."""
    sink_interval_s: float = 0.01
    """Wall time between batches handed to the sinks. The file sinks only enqueue (their
    writer threads encode and write), so a short interval costs little and bounds the time
    an estimate waits before it is published: the latency floor is half of it on average."""
    max_pending_blocks: int = 200
    """Blocks buffered before the loop stops polling (or, with ``shed_load``, sheds)."""
    max_pending_bytes: int = 64 * 1024 * 1024
    """Bytes of buffered block samples before the same."""
    max_gap_s: float = 1.0
    """Gaps between blocks up to this are predicted across (no measurements); longer ones
    restart the tracker at the new block."""
    max_time_jump_s: float = 5.0
    """Largest step of data time from one message to the next on a stream; larger ones wait
    for the stream's next message to confirm them (see :mod:`twin.admission`)."""
    min_rate_hz: float = 1.0
    max_rate_hz: float = 1e6
    """Accepted accelerometer rates."""
    max_block_s: float = 1.0
    """Longest accelerometer block (rows / rate): bounds the work one block causes."""
    shed_load: bool = False
    """Drain the source always and shed blocks when behind (live); else back-pressure."""
    behind_lag_s: float = 1.0
    """Lag (data s) above which the state is ``behind`` (with ``shed_load``)."""
    shed_lag_s: float = 3.0
    """Lag above which the oldest pending blocks are shed (with ``shed_load``)."""
    catchup_lag_s: float = 0.5
    """Lag left after shedding."""
    max_busy_s: float = 0.05
    """Wall time one :meth:`TwinLoop.process` call may integrate before the loop polls, reports
    and checks for a stop again."""
    poll_batch: int = 512
    max_polls: int = 8
    """Polls per pass while the source keeps delivering full batches (with ``shed_load``)."""
    idle_sleep_s: float = 0.001
