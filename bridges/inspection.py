"""Headless inspection of recordings (``.mcap`` and ``.rrd``): what is in them, at a glance.

:func:`inspect_file` returns a plain, JSON-serialisable dict::

    {"kind": "mcap" | "rrd",
     "recovered": bool,          # the file was unfinished and read by recovery
     "streams": {name: {"schema": str,
                        "count": int,
                        "t_first_ns": int | None,
                        "t_last_ns": int | None,
                        "fields": {field: {"min": x, "mean": x, "max": x}}}}}

MCAP: one stream per topic; ``schema`` is the schema name; fields are the numeric fields of
the JSON payloads (numbers in a nested object, such as ``rejected_by_reason``, appear as
``parent.key``; the data time ``t_ns``/``t0_ns`` is not repeated as a field). For
accelerometer blocks (payloads with ``t0_ns``, ``rate_hz``, ``channels`` and ``samples``)
the fields are the channels, over every sample of every block, and **count is the number of
samples** (not of blocks); ``t_last_ns`` is the time of the last sample of the last block.

RRD: one stream per entity with temporal data; ``schema`` lists its archetypes; count is the
number of rows; times are on the ``data_time`` timeline (None for entities not on it); the
one field, ``value``, summarises the entity's scalars (``Scalars``), if it has any.

Min, max, count and times are exact; means are float sums divided by counts.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any

import numpy as np

MCAP_MAGIC = b"\x89MCAP0\r\n"
RRD_MAGIC = b"RRF2"
_TIME_KEYS = ("t_ns", "t0_ns")

__all__ = ["format_inspection", "inspect_file"]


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
        return {
            "schema": self.schema,
            "count": self.count,
            "t_first_ns": self.t_first,
            "t_last_ns": self.t_last,
            "fields": {k: v.result() for k, v in self.fields.items() if v.n},
        }


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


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
    rows = _block_rows(obj)
    n = int(rows.shape[0]) if rows.ndim == 2 else 0
    t0 = int(obj["t0_ns"])
    st.count += n
    if n == 0:
        return
    # same rule as twin.signals.AccelBlock.times_ns: t0 + round(i * 1e9 / rate)
    t_last = t0 + int(np.round((n - 1) * (1e9 / float(obj["rate_hz"]))))
    st.times(t0, t_last)
    for j, ch in enumerate(obj["channels"]):
        if j < rows.shape[1]:
            st.field(str(ch)).add_array(rows[:, j])


def _add_object(st: _Stream, obj: dict, log_time_ns: int) -> None:
    st.count += 1
    t = obj.get("t_ns", log_time_ns)
    t = int(t) if _is_number(t) else log_time_ns
    st.times(t, t)
    for k, v in obj.items():
        if k in _TIME_KEYS:
            continue
        if _is_number(v):
            if isinstance(v, float) and not math.isfinite(v):
                continue
            st.field(k).add(v)
        elif isinstance(v, dict):
            for k2, v2 in v.items():
                if _is_number(v2):
                    st.field(f"{k}.{k2}").add(v2)


def _inspect_mcap(path: str) -> dict[str, Any]:
    from bridges.mcap_io import RecoveredFileWarning, read_raw

    streams: dict[str, _Stream] = {}
    recovered = False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecoveredFileWarning)
        for topic, log_time, payload, schema in read_raw(path):
            st = streams.get(topic)
            if st is None:
                st = streams[topic] = _Stream(schema)
            try:
                obj = json.loads(payload)
            except (ValueError, UnicodeDecodeError):
                obj = None
            if not isinstance(obj, dict):
                st.count += 1  # not a JSON object: counted, no fields
                st.times(log_time, log_time)
                continue
            if _is_block(obj):
                _add_block(st, obj)
            else:
                _add_object(st, obj, log_time)
    for w in caught:
        if issubclass(w.category, RecoveredFileWarning):
            recovered = True
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return {
        "kind": "mcap",
        "recovered": recovered,
        "streams": {k: v.result() for k, v in sorted(streams.items())},
    }


def _inspect_rrd(path: str) -> dict[str, Any]:
    from bridges.rerun_log import chunk_scalars, chunk_times_ns, read_rrd

    contents = read_rrd(path)
    streams: dict[str, _Stream] = {}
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
    return {
        "kind": "rrd",
        "recovered": contents.recovered,
        "streams": {k: v.result() for k, v in sorted(streams.items())},
    }


def inspect_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a ``.mcap`` or ``.rrd`` file (see the module docstring for the layout).

    The kind is told by the file's magic bytes, not its name. Raises ``FileNotFoundError``,
    or ``ValueError`` (:class:`bridges.mcap_io.NotMcapError` for MCAP-named files) for a file
    that is neither.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(RRD_MAGIC):
        return _inspect_rrd(path)
    if head == MCAP_MAGIC or path.lower().endswith(".mcap"):
        return _inspect_mcap(path)  # NotMcapError for empty / cut / foreign files
    if path.lower().endswith(".rrd"):
        raise ValueError(f"{path} is not an .rrd file (it starts with {head!r})")
    raise ValueError(f"{path} is neither MCAP nor RRD (it starts with {head!r})")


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
        + ("   (unfinished file: contents recovered up to the cut)" if d["recovered"] else ""),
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
        fields = s.get("fields", {})
        if fields:
            fw = max(len(f) for f in fields)
            for f, st in fields.items():
                lines.append(
                    f"    {f.ljust(fw)}  min {_fmt_num(st['min']):>13}  "
                    f"mean {_fmt_num(st['mean']):>13}  max {_fmt_num(st['max']):>13}"
                )
    return "\n".join(lines)
