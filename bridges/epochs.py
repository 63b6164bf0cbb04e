"""Epochs on the files' timeline: a plant that restarts its clock must not overwrite its past.

The loop starts a new epoch when, after the plant left or fell silent, data arrives whose time
goes back (see :mod:`twin.loop`); the new drive's data time starts again near 0. Written as it
is, both drives would share the same stretch of log time in MCAP and Rerun and interleave.

The choice (documented in ``docs/protocol.md``, "Epochs"): **an offset log time**. Payloads
keep their data time ``t_ns`` untouched; the log time of epoch ``k`` (MCAP ``log_time``, Rerun
``data_time``) is ``t_ns + offset_k``, where ``offset_0 = 0`` and each later offset starts the
epoch on the first whole second at least one second after everything logged before. Each
epoch is also described by a metadata record ``gear_twin_epoch_<k>`` (MCAP) and a text entry
on ``/epoch`` (Rerun), which give the offset, so that ``t_ns = log_time - offset_k``.

:class:`EpochClock` finds the epochs in the loop's output batches: an accepted input (truth
included, as in the loop) whose time is not after the last accepted one of its stream can
only be the first of a new epoch; an output stream (states, estimates, statuses) whose time
goes back has moved on to the newest epoch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from twin.loop import OutputBatch
from twin.signals import AccelBlock

__all__ = ["EPOCH_GAP_NS", "Epoch", "EpochClock", "EpochPart", "epoch_metadata_name"]

EPOCH_GAP_NS = 1_000_000_000
"""At least this much log time between the end of one epoch and the start of the next."""

_SECOND_NS = 1_000_000_000
_OUTPUT_LISTS = ("states", "estimates", "statuses")


def utc_stamp(t_s: float | None = None) -> str:
    """``YYYYmmddTHHMMSSZ`` of a wall time (now by default)."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if t_s is None else t_s))


def epoch_metadata_name(index: int) -> str:
    return f"gear_twin_epoch_{index}"


@dataclass(frozen=True)
class Epoch:
    """One drive between two plant restarts: log time = data time + ``offset_ns``."""

    index: int
    offset_ns: int
    first_t_ns: int | None
    """Data time of the epoch's first accepted input (None before any)."""
    started_utc: str

    def metadata(self) -> dict[str, str]:
        return {
            "epoch": str(self.index),
            "log_time_offset_ns": str(self.offset_ns),
            "first_data_time_ns": "" if self.first_t_ns is None else str(self.first_t_ns),
            "started_utc": self.started_utc,
            "rule": "log_time = t_ns + log_time_offset_ns",
        }


@dataclass
class EpochPart:
    """The part of an output batch that belongs to one epoch."""

    epoch: Epoch
    batch: OutputBatch = field(default_factory=OutputBatch)


class EpochClock:
    """Splits output batches by epoch and gives each epoch its log-time offset."""

    def __init__(self) -> None:
        self.epochs: list[Epoch] = [Epoch(0, 0, None, utc_stamp())]
        self.max_log_ns = -1
        self._last_in: dict[type, int] = {}
        self._last_out: dict[str, int] = {}
        self._out_epoch: dict[str, int] = dict.fromkeys(_OUTPUT_LISTS, 0)

    @property
    def current(self) -> Epoch:
        return self.epochs[-1]

    def _start_epoch(self, first_t_ns: int) -> Epoch:
        whole = -(-(self.max_log_ns + 1) // _SECOND_NS) * _SECOND_NS  # ceil to a second
        offset = max(0, whole + EPOCH_GAP_NS)
        epoch = Epoch(len(self.epochs), offset, first_t_ns, utc_stamp())
        self.epochs.append(epoch)
        self._last_in.clear()
        return epoch

    def split(self, batch: OutputBatch) -> list[EpochPart]:
        """The batch cut into its epochs, oldest first (usually one part). Runs on the loop's
        thread for every batch, so it slices lists rather than moving samples one by one."""
        parts: dict[int, OutputBatch] = {}

        def part(index: int) -> OutputBatch:
            p = parts.get(index)
            if p is None:
                p = parts[index] = OutputBatch()
            return p

        ins = batch.inputs
        cur = len(self.epochs) - 1
        off = self.epochs[cur].offset_ns
        last_in = self._last_in
        max_log = self.max_log_ns
        start = 0
        for i, s in enumerate(ins):
            kind = type(s)
            t = s.t0_ns if kind is AccelBlock else s.t_ns
            last = last_in.get(kind)
            if last is not None and t <= last:
                if i > start:
                    part(cur).inputs.extend(ins[start:i])
                self.max_log_ns = max_log
                epoch = self._start_epoch(t)
                cur, off, start = epoch.index, epoch.offset_ns, i
            elif self.epochs[cur].first_t_ns is None:
                e = self.epochs[cur]
                self.epochs[cur] = Epoch(e.index, e.offset_ns, t, e.started_utc)
            last_in[kind] = t
            if t + off > max_log:
                max_log = t + off
        if len(ins) > start:
            part(cur).inputs.extend(ins[start:])
        for name in _OUTPUT_LISTS:
            items = getattr(batch, name)
            if not items:
                continue
            index = self._out_epoch[name]
            last = self._last_out.get(name)
            start = 0
            for i, s in enumerate(items):
                t = s.t_ns
                if last is not None and t < last and index != cur:
                    if i > start:
                        getattr(part(index), name).extend(items[start:i])
                    index, start = cur, i
                last = t
            getattr(part(index), name).extend(items[start:])
            self._out_epoch[name] = index
            self._last_out[name] = last
            max_log = max(max_log, last + self.epochs[index].offset_ns)
        self.max_log_ns = max_log
        return [EpochPart(self.epochs[k], parts[k]) for k in sorted(parts)]
