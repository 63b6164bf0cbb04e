"""The live loop's overload policy: when it is ``behind``, and which blocks it sheds.

The live twin (``LoopConfig.shed_load``; ``twin run`` uses an 8 s ``shed_lag_s`` and 1000
pending blocks, so that a burst is absorbed whole) drains its source on every pass, so the transport
never waits on it and its lag (the newest data time received minus the model's) is the whole
backlog, not capped by any queue's depth. Then:

- above ``behind_lag_s`` the state is ``behind``; below half of it, ``running`` again;
- above ``shed_lag_s``, or when the pending blocks exceed ``max_pending_blocks`` or
  ``max_pending_bytes``, the oldest pending blocks are shed until the lag is
  ``catchup_lag_s`` and the queue within its bounds, each counted by reason (``backlog`` or
  ``queue_full``) in ``shed_by_reason``. The tracker resumes at the first kept block, as after
  a long gap (``Tracker.resume``: the UKF starts its coordinates again and keeps the
  clearance and parameters it had, their variance grown over the hole): coasting open loop
  across the shed blocks would cost the UKF about as much as filtering them (its work is the
  propagation of its sigma points), so it would not catch up.

Without ``shed_load`` (a replay from a file), the loop stops polling at those bounds instead
(back-pressure) and sheds nothing.
"""

from __future__ import annotations

from collections.abc import Iterable

from .loop_config import LoopConfig
from .signals import AccelBlock, LoopState

SHED_REASONS = ("backlog", "queue_full")
"""Why blocks are shed: the lag passed ``shed_lag_s``, or the queue its bounds."""


def blocks_to_shed(pending: Iterable[tuple[AccelBlock, float]], n_pending: int,
                   pending_bytes: int, newest_ns: int, lag_s: float,
                   cfg: LoopConfig) -> tuple[int, str]:
    """How many of the oldest pending blocks to shed now, and why (0 and "" for none);
    the newest block is always kept."""
    full = n_pending > cfg.max_pending_blocks or pending_bytes > cfg.max_pending_bytes
    if not (full or lag_s > cfg.shed_lag_s):
        return 0, ""
    target_ns = newest_ns - int(cfg.catchup_lag_s * 1e9)
    n, count, size = 0, n_pending, pending_bytes
    for block, _arrived in pending:
        if count <= 1 or not (block.t_end_ns <= target_ns or count > cfg.max_pending_blocks
                              or size > cfg.max_pending_bytes):
            break
        n, count, size = n + 1, count - 1, size - block.samples.nbytes
    return n, "queue_full" if full else "backlog"


def pace_state(state: LoopState, lag_s: float, cfg: LoopConfig) -> LoopState:
    """``running`` <-> ``behind`` with hysteresis; other states are left as they are."""
    if state == LoopState.RUNNING and lag_s > cfg.behind_lag_s:
        return LoopState.BEHIND
    if state == LoopState.BEHIND and lag_s < 0.5 * cfg.behind_lag_s:
        return LoopState.RUNNING
    return state
