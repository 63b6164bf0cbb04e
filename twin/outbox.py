"""The loop's outputs on their way to the sinks: batched on the wall clock, latency measured.

The latency of a block is the wall time from its arrival (when the loop polled it) to the
hand-over of the outputs computed from it to the sinks: queueing, waiting for the speed and
torque samples that cover it, integration and filtering, and the wait for the next batch.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from .loop_report import LatencyWindow
from .ports import OutputBatch, Sink


class Outbox:
    """What accumulated for the sinks since the last :meth:`flush`."""

    def __init__(self, sinks: Iterable[Sink],
                 on_error: Callable[[Sink, Exception], None]) -> None:
        self.sinks = list(sinks)
        self.batch = OutputBatch()
        self.latency = LatencyWindow()
        self._on_error = on_error
        self._arrivals: list[float] = []  # wall arrival of the blocks not yet handed over

    def block_done(self, arrived_wall: float) -> None:
        """The outputs of a block that arrived at ``arrived_wall`` are in the batch."""
        self._arrivals.append(arrived_wall)

    def flush(self, now: float) -> None:
        """Hand the batch to every sink; a failing sink is reported, never fatal."""
        for arrived in self._arrivals:
            self.latency.add(now - arrived)
        self._arrivals.clear()
        if not len(self.batch):
            return
        batch, self.batch = self.batch, OutputBatch()
        for sink in self.sinks:
            try:
                sink.write(batch)
            except Exception as exc:  # noqa: BLE001 - a sink must not stop the twin
                self._on_error(sink, exc)
