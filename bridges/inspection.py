"""Headless inspection of recordings (``.mcap`` and ``.rrd``): what is in them, at a glance.

:func:`inspect_file` returns a plain, JSON-serialisable dict::

    {"kind": "mcap" | "rrd",
     "recovered": bool,          # the file was unfinished and read by recovery
     "streams": {name: {"schema": str,
                        "count": int,
                        "t_first_ns": int | None,
                        "t_last_ns": int | None,
                        "fields": {field: {"min": x, "mean": x, "max": x}},
                        "skipped": {reason: n}}},   # only if any
     "files": n,                 # only when several files (pieces) were read as one
     "notes": [str]}             # the readers' warnings (a damaged file), only if any

MCAP: one stream per topic; ``schema`` is the schema name; fields are the numeric fields of
the JSON payloads (numbers in a nested object, such as ``rejected_by_reason``, appear as
``parent.key``; the data time ``t_ns``/``t0_ns`` is not repeated as a field). For
accelerometer blocks (payloads with ``t0_ns``, ``rate_hz``, ``channels`` and ``samples``)
the fields are the channels, over every sample of every block, and **count is the number of
samples** (not of blocks); ``t_last_ns`` is the time of the last sample of the last block.

RRD: one stream per entity with temporal data; ``schema`` lists its archetypes; count is the
number of rows; times are on the ``data_time`` timeline (None for entities not on it); the
one field, ``value``, summarises the entity's scalars (``Scalars``), if it has any.

Min, max, count and times are exact; means are float sums divided by counts. Payloads that
cannot be summarised are counted under ``skipped`` by reason, never raised: ``not_json``
(including nesting too deep to parse), ``bad_t_ns`` (a time that is not a finite integer in
int64; the log time is used), ``unrepresentable_number`` (infinite, or an integer too large
for a float), ``bad_block_time`` (``rate_hz`` not in (0, 1e9], or ``t0_ns`` not a time) and
``bad_block_samples``. :func:`inspect_files` reads several files (the pieces of a split log)
as one.
"""

from __future__ import annotations

import json
import math
import os
import stat
import warnings
from typing import Any

import numpy as np

MCAP_MAGIC = b"\x89MCAP0\r\n"
RRD_MAGIC = b"RRF2"
_TIME_KEYS = ("t_ns", "t0_ns")

__all__ = ["format_inspection", "inspect_file", "inspect_files"]


class _Stats:
    __slots__ = ("n", "total", "lo", "hi")

    def __init__(self) -> None:
        self.n = 0
        self.total = 0.0
        self.lo: Any = None
        self.hi: Any = None

    def add(self, x: int | float) -> None:
        self.n += 1
        self.total += x
        if self.lo is None or x < self.lo:
            self.lo = x
        if self.hi is None or x > self.hi:
            self.hi = x

    def add_array(self, a: np.ndarray) -> None:
        if a.size == 0:
            return
        lo, hi = a.min().item(), a.max().item()
        self.n += int(a.size)
        self.total += float(a.sum(dtype=np.float64))
        self.lo = lo if self.lo is None else min(self.lo, lo)
        self.hi = hi if self.hi is None else max(self.hi, hi)

    def result(self) -> dict[str, Any]:
        return {"min": self.lo, "mean": self.total / self.n if self.n else None, "max": self.hi}


class _Stream:
    def __init__(self, schema: str) -> None:
        self.schema = schema
        self.count = 0
        self.t_first: int | None = None
        self.t_last: int | None = None
        self.fields: dict[str, _Stats] = {}
        self.skipped: dict[str, int] = {}

    def skip(self, reason: str) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1

    def times(self, first: int, last: int) -> None:
        if self.t_first is None or first < self.t_first:
            self.t_first = first
        if self.t_last is None or last > self.t_last:
            self.t_last = last

    def field(self, name: str) -> _Stats:
        st = self.fields.get(name)
        if st is None:
            st = self.fields[name] = _Stats()
        return st

    def result(self) -> dict[str, Any]:
        out = {
            "schema": self.schema,
            "count": self.count,
            "t_first_ns": self.t_first,
            "t_last_ns": self.t_last,
            "fields": {k: v.result() for k, v in self.fields.items() if v.n},
        }
        if self.skipped:
            out["skipped"] = dict(sorted(self.skipped.items()))
        return out


_INT64 = 2**63


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _finite(v: Any) -> float | None:
    """``v`` as a finite float, or None (not a number, infinite, or an integer too large for
    a float, such as one of 400 digits)."""
    if not _is_number(v):
        return None
    try:
        x = float(v)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _time_ns(v: Any) -> int | None:
    """A data time in ns, if ``v`` is one (finite, integral, inside int64)."""
    x = _finite(v)
    if x is None or x != int(x) or not -_INT64 <= int(v) < _INT64:
        return None
    return int(v)


def _is_block(obj: dict) -> bool:
    channels = obj.get("channels")
    return (
        isinstance(channels, list)
        and (isinstance(obj.get("samples"), list)  # the former rows layout
             or all(isinstance(obj.get(str(c)), list) for c in channels))
        and _is_number(obj.get("rate_hz"))
        and _is_number(obj.get("t0_ns"))
    )


def _block_rows(obj: dict) -> np.ndarray:
    """(n, channels): from one array per channel, or from the former ``samples`` rows."""
    if "samples" in obj:
        return np.asarray(obj["samples"], dtype=np.float64)
    cols = [np.asarray(obj[str(c)], dtype=np.float64) for c in obj["channels"]]
    if not cols or len({c.shape for c in cols}) != 1 or cols[0].ndim != 1:
        return np.empty((0, 0))
    return np.column_stack(cols)


def _add_block(st: _Stream, obj: dict) -> None:
    rate, t0 = _finite(obj["rate_hz"]), _time_ns(obj["t0_ns"])
    if rate is None or not 0 < rate <= 1e9 or t0 is None:
        st.skip("bad_block_time")  # rate_hz 0 or not finite, t0_ns out of range
        return
    try:
        rows = _block_rows(obj)
    except (ValueError, TypeError, OverflowError):
        st.skip("bad_block_samples")
        return
    if rows.ndim != 2:
        st.skip("bad_block_samples")
        return
    n = int(rows.shape[0])
    st.count += n
    if n == 0:
        return
    # same rule as twin.signals.AccelBlock.times_ns: t0 + round(i * 1e9 / rate)
    t_last = t0 + int(np.round((n - 1) * (1e9 / rate)))
    st.times(t0, t_last)
    for j, ch in enumerate(obj["channels"]):
        if j < rows.shape[1]:
            col = rows[:, j]
            st.field(str(ch)).add_array(col[np.isfinite(col)])


def _add_object(st: _Stream, obj: dict, log_time_ns: int) -> None:
    st.count += 1
    t = _time_ns(obj.get("t_ns", log_time_ns))
    if t is None:
        st.skip("bad_t_ns")  # counted; its time is the log time
        t = log_time_ns
    st.times(t, t)
    for k, v in obj.items():
        if k in _TIME_KEYS:
            continue
        pairs = v.items() if isinstance(v, dict) else ((None, v),)
        for k2, v2 in pairs:
            if not _is_number(v2):
                continue
            x = _finite(v2)
            name = k if k2 is None else f"{k}.{k2}"
            if x is None:
                if not (isinstance(v2, float) and math.isnan(v2)):
                    st.skip("unrepresentable_number")
                continue
            st.field(name).add(v2 if isinstance(v2, float) or abs(v2) < 2**53 else x)


def _parse(payload: bytes) -> Any:
    try:
        return json.loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError):  # deep nesting: RecursionError
        return _NOT_JSON


_NOT_JSON = object()


def _inspect_mcap(paths: list[str], streams: dict[str, _Stream], notes: list[str]) -> bool:
    """Add the messages of the MCAP files (pieces of one recording) to ``streams``; True if
    any was recovered (the reader's reasons go to ``notes``)."""
    from bridges.mcap_io import RecoveredFileWarning
    from bridges.pieces import read_pieces

    recovered = False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecoveredFileWarning)
        for topic, log_time, payload, schema in read_pieces(paths):
            st = streams.get(topic)
            if st is None:
                st = streams[topic] = _Stream(schema)
            obj = _parse(payload)
            if not isinstance(obj, dict):
                st.count += 1  # not a JSON object: counted, no fields
                st.times(log_time, log_time)
                if obj is _NOT_JSON:
                    st.skip("not_json")
                continue
            if _is_block(obj):
                _add_block(st, obj)
            else:
                _add_object(st, obj, log_time)
    for w in caught:
        if issubclass(w.category, RecoveredFileWarning):
            recovered = True
            notes.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return recovered


def _inspect_rrd(paths: list[str], streams: dict[str, _Stream], notes: list[str]) -> bool:
    """Add the chunks of the ``.rrd`` files to ``streams``; True if any was recovered."""
    from bridges.rerun_log import chunk_scalars, chunk_times_ns, read_rrd

    recovered = False
    for path in paths:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            contents = read_rrd(path)
        notes.extend(str(w.message) for w in caught)
        recovered |= contents.recovered
        for entity, batch in contents.chunks:
            archetypes = sorted(
                {n.split(":", 1)[0] for n in batch.schema.names if ":" in n and "." not in n}
            )
            st = streams.get(entity)
            if st is None:
                st = streams[entity] = _Stream(",".join(archetypes))
            elif archetypes:
                merged = sorted(set(st.schema.split(",")) - {""} | set(archetypes))
                st.schema = ",".join(merged)
            st.count += batch.num_rows
            t = chunk_times_ns(batch)
            if t is not None and t.size:
                st.times(int(t.min()), int(t.max()))
            sc = chunk_scalars(batch)
            if sc is not None:
                st.field("value").add_array(sc[1])
    return recovered


def kind_of(path: str) -> str:
    """``mcap`` or ``rrd``, told by the magic bytes (by the name for an empty or cut MCAP);
    ``ValueError`` for a file that is neither, or not a regular file (a FIFO would block)."""
    from bridges.mcap_io import NotMcapError

    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise NotMcapError(f"{path} is not a regular file (a FIFO, socket or device): not read")
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(RRD_MAGIC):
        return "rrd"
    if head == MCAP_MAGIC or path.lower().endswith(".mcap"):
        return "mcap"  # NotMcapError later for empty / cut / foreign files
    if path.lower().endswith(".rrd"):
        raise ValueError(f"{path} is not an .rrd file (it starts with {head!r})")
    raise ValueError(f"{path} is neither MCAP nor RRD (it starts with {head!r})")


def inspect_files(paths: list[str | os.PathLike[str]]) -> dict[str, Any]:
    """Summarise files of one kind, e.g. the pieces of a split log, as one recording (same
    layout as :func:`inspect_file`, plus ``files``: how many were read)."""
    paths = [os.fspath(p) for p in paths]
    kinds = {kind_of(p) for p in paths}
    if len(kinds) != 1:
        raise ValueError("cannot inspect MCAP and RRD files as one recording")
    kind = kinds.pop()
    streams: dict[str, _Stream] = {}
    notes: list[str] = []
    recovered = (_inspect_mcap if kind == "mcap" else _inspect_rrd)(paths, streams, notes)
    out: dict[str, Any] = {
        "kind": kind,
        "recovered": recovered,
        "streams": {k: v.result() for k, v in sorted(streams.items())},
    }
    if len(paths) > 1:
        out["files"] = len(paths)
    if notes:
        out["notes"] = notes
    return out


def inspect_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a ``.mcap`` or ``.rrd`` file (see the module docstring for the layout).

    The kind is told by the file's magic bytes, not its name. Raises ``FileNotFoundError``,
    or ``ValueError`` (:class:`bridges.mcap_io.NotMcapError` for MCAP-named files,
    :class:`bridges.rerun_log.RrdError` for a damaged ``.rrd``) for a file that is neither,
    and for a FIFO or device.
    """
    return inspect_files([path])


def _fmt_time(t: int | None) -> str:
    if t is None:
        return "-"
    return f"{t / 1e9:.9f}"


def _fmt_num(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, int):
        return str(x)
    return f"{x:.6g}"


def format_inspection(d: dict[str, Any]) -> str:
    """A readable table of :func:`inspect_file`'s result (times in seconds of data time)."""
    lines = [
        f"kind: {d['kind']}"
        + (f"   ({d['files']} files read as one)" if d.get("files") else "")
        + ("   (unfinished or damaged: contents recovered)" if d["recovered"] else ""),
        *(f"note: {n}" for n in d.get("notes", [])),
        f"streams: {len(d['streams'])}",
        "",
    ]
    head = ("stream", "schema", "count", "t_first [s]", "t_last [s]")
    rows = [
        (
            name,
            s.get("schema", ""),
            str(s["count"]),
            _fmt_time(s["t_first_ns"]),
            _fmt_time(s["t_last_ns"]),
        )
        for name, s in d["streams"].items()
    ]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def line(cells: tuple[str, ...]) -> str:
        return "  ".join(
            c.ljust(w) if i < 2 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    lines.append(line(head))
    lines.append("  ".join("-" * w for w in widths))
    for s, row in zip(d["streams"].values(), rows, strict=True):
        lines.append(line(row))
        if s.get("skipped"):
            lines.append(f"    skipped: {s['skipped']}")
        fields = s.get("fields", {})
        if fields:
            fw = max(len(f) for f in fields)
            for f, st in fields.items():
                lines.append(
                    f"    {f.ljust(fw)}  min {_fmt_num(st['min']):>13}  "
                    f"mean {_fmt_num(st['mean']):>13}  max {_fmt_num(st['max']):>13}"
                )
    return "\n".join(lines)
