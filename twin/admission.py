"""What gets into the twin's loop: data-time windows, block bounds and sequence gaps.

A message can pass the wire schema and still be absurd for the loop. Three guards decide,
each per input stream (topic), before a sample is buffered:

- :func:`entry_fault`: an accelerometer block's rate and duration must bound the integration
  work it causes (``bad_rate``, ``block_too_long``), times must fit int64
  (``time_out_of_range``), and a shaft angle must be one a double resolves (``bad_angle``);
- :class:`TimeWindow`: data time may move on a stream by at most a window per message. A
  message beyond it is held aside as a *suspect*; the next message on the stream decides.
  Near the suspect (and after it): the stream really jumped, and both go on. Near the old
  time: the suspect was a single outlier, rejected as ``time_jump``, and the stream goes on
  as if it had not come. A suspect that no later message on its stream decides (the end of
  the data, a leave) is judged by the other streams' time. So one far-future ``t_ns`` can
  neither freeze a stream nor make every later message ``out_of_order``, and a real jump
  costs no message.
- :class:`SeqCounter`: messages carry an optional per-stream ``seq``; a gap is counted as
  lost, by stream, less the messages of that stream the source rejected undecoded (those
  were received, and counted as rejected).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .signals import AccelBlock

LOOP_REASONS = ("duplicate", "out_of_order", "late", "unknown_channels", "no_inputs",
                "time_jump", "time_out_of_range", "bad_rate", "block_too_long", "bad_angle")
"""Rejections decided by the loop (the codec's reasons come from the source)."""

MAX_DATA_NS = 2**62
"""Latest accepted data time (146 years): block ends and gap arithmetic stay inside int64."""
MAX_ANGLE_RAD = 1e12
"""Largest accepted shaft angle (15 years at 20000 rpm). Beyond it a double no longer
resolves a tooth's phase, and the compiled stepper, whose steps no longer advance the
angle, never finishes a segment (1e300 rad, valid on the wire, hung it)."""


def block_fault(block: AccelBlock, min_rate_hz: float, max_rate_hz: float,
                max_block_s: float) -> tuple[str, str] | None:
    """(reason, detail) if ``block`` must not be integrated, else None.

    The work of a block is its rows times the integrator's steps per row; with the rate in
    [min_rate_hz, max_rate_hz] and at most ``max_block_s`` of data, it is at most that of
    ``max_block_s`` of data at the highest rate (and at most the codec's row limit)."""
    rate = block.rate_hz
    if not (min_rate_hz <= rate <= max_rate_hz):
        return "bad_rate", f"rate_hz {rate!r} outside [{min_rate_hz:g}, {max_rate_hz:g}]"
    if block.duration_ns > max_block_s * 1e9:
        return "block_too_long", (f"{block.n_samples} rows at {rate:g} Hz last "
                                  f"{block.duration_ns * 1e-9:g} s > {max_block_s:g} s")
    if block.t_end_ns > MAX_DATA_NS:
        return "time_out_of_range", f"block ends at {block.t_end_ns} ns > 2^62"
    return None


def entry_fault(item: object, t_ns: int, cfg) -> tuple[str, str] | None:
    """(reason, detail) if an input at data time ``t_ns`` is unusable whatever came before:
    a time beyond :data:`MAX_DATA_NS`, or a block failing :func:`block_fault` under the
    bounds of ``cfg`` (a :class:`twin.loop_config.LoopConfig`)."""
    if isinstance(item, AccelBlock):
        fault = block_fault(item, cfg.min_rate_hz, cfg.max_rate_hz, cfg.max_block_s)
        if fault is not None:
            return fault
    angle = getattr(item, "angle_rad", None)
    if angle is not None and not abs(angle) <= MAX_ANGLE_RAD:
        return "bad_angle", f"angle_rad {angle!r} beyond +/-{MAX_ANGLE_RAD:g}"
    if not 0 <= t_ns <= MAX_DATA_NS:
        return "time_out_of_range", f"t = {t_ns} ns"
    return None


@dataclass
class _Suspect:
    item: object
    t_ns: int


@dataclass
class TimeWindow:
    """Per-stream data time, with one suspect slot per stream (see the module docstring)."""

    window_ns: int
    last: dict[str, int] = field(default_factory=dict)
    """Stream -> data time of its last accepted message."""
    suspects: dict[str, _Suspect] = field(default_factory=dict)

    def reference(self, key: str) -> int | None:
        """The time a message on ``key`` is compared with: the stream's last, else the
        newest of any stream (all senders share one data clock)."""
        last = self.last.get(key)
        if last is not None:
            return last
        return max(self.last.values()) if self.last else None

    def far(self, key: str, t_ns: int) -> bool:
        ref = self.reference(key)
        return ref is not None and abs(t_ns - ref) > self.window_ns

    def hold(self, key: str, item: object, t_ns: int) -> None:
        self.suspects[key] = _Suspect(item, t_ns)

    def resolve(self, key: str, t_ns: int) -> tuple[object | None, bool]:
        """Decide the suspect of ``key`` on the arrival of a message at ``t_ns``:
        (suspect, True) when the jump is confirmed, (suspect, False) when it was an outlier,
        (None, False) when there was none."""
        s = self.suspects.pop(key, None)
        if s is None:
            return None, False
        return s.item, s.t_ns < t_ns <= s.t_ns + self.window_ns

    def take_suspects(self) -> list[object]:
        """Every suspect still held, removed (to be judged again in a new epoch)."""
        out = [s.item for s in self.suspects.values()]
        self.suspects.clear()
        return out

    def settle_suspects(self) -> tuple[list[object], list[object]]:
        """Decide every suspect still held, when nothing more will come on its stream:
        (confirmed, outliers). A suspect near the newest time of the other streams is
        confirmed by them; any other is an outlier."""
        confirmed, outliers = [], []
        for key, s in self.suspects.items():
            others = [t for k, t in self.last.items() if k != key]
            near = bool(others) and abs(s.t_ns - max(others)) <= self.window_ns
            (confirmed if near else outliers).append(s.item)
        self.suspects.clear()
        return confirmed, outliers

    def clear(self) -> None:
        self.last.clear()
        self.suspects.clear()


@dataclass
class SeqCounter:
    """Lost messages per stream from gaps in the optional ``seq`` numbers.

    Counted from the first numbered message received on a stream; a ``seq`` of 0 below the
    expected one is a sender that started again, any other lower ``seq`` a duplicate or a
    reordered message (the time checks deal with it)."""

    expected: dict[str, int] = field(default_factory=dict)
    unnumbered_rejections: dict[str, int] = field(default_factory=dict)

    def rejected(self, topic: str) -> None:
        """A message on ``topic`` that the source could not decode (its seq unknown)."""
        self.unnumbered_rejections[topic] = self.unnumbered_rejections.get(topic, 0) + 1

    def observe(self, topic: str, seq: int | None) -> int:
        """Messages found lost on ``topic`` by the arrival of ``seq``."""
        if seq is None:
            return 0
        want = self.expected.get(topic)
        if want is None or seq == want or (seq == 0 and want > 0):
            self.expected[topic] = seq + 1
            self.unnumbered_rejections.pop(topic, None)
            return 0
        if seq < want:
            return 0
        credit = self.unnumbered_rejections.pop(topic, 0)
        self.expected[topic] = seq + 1
        return max(0, seq - want - credit)
