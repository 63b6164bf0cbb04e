"""Soak benchmark: memory of a long run, UKF with MCAP and Rerun on, at 3500 rpm.

Feeds the loop lazily from the simulated plant (twin.plant.Plant.samples is a generator: the
input itself never sits in memory), each sample encoded and decoded as on the wire, as fast as
it goes, for ``--minutes`` of data (default 10). Prints the process's resident memory (RSS,
psutil if installed, else /proc/self/status VmRSS) every ``--every-s`` data seconds, and at
the end its growth against the target of issue 12: < 50 MB over a 10-minute run. Growth is
counted from the first report (after ``--every-s`` of data: compiled kernels, sinks and the
first buffers are then in place) to the last; from the start too, for reference. The
yardstick of bench/yardstick.py is printed before and after.

Each report splits RSS into the Python heap (what :mod:`tracemalloc` traces: Python objects
and numpy buffers) and the rest ("native": the interpreter, numba's compiled code, the Rerun
SDK's and zstd's own buffers, malloc's free lists) when run with ``--trace``: tracing makes
the run several times slower (0.25x against 3.5x real time for the open-loop tracker here),
so it is off by default. Always printed: glibc malloc's bytes in use and the free bytes it
holds (``mallinfo2``). ``--top N`` (with ``--trace``) prints, at the end, the N tracebacks
whose Python memory grew most from the first report to the last. The last figure, the growth
over the second half of the run, tells a one-time rise (buffers and malloc's arenas reaching
their working size) from a leak. ``--tracker open_loop`` and
``--sinks none|mcap|rerun`` isolate where memory goes (the open-loop tracker is far cheaper).

The sinks write to a temporary directory (``--out-dir`` to keep the files); at 3500 rpm they
take about 2 MB a data second.

Where the memory went before (open-loop tracker, 2 min of data, under load): the Rerun SDK's
``.rrd`` footer manifest, about 0.5 kB kept in memory per chunk until the file closes, with a
chunk per series every 0.25 s frame of wall time: about 12 MB per data minute. The Rerun sink
now streams its file without the footer and adds it at close (bridges/sinks.py, RerunSink).
The MCAP library's chunk indexes (about 1 kB a chunk, for the summary) are the rest; 1 MiB
chunks keep them to the 0.5 s flushes. The loop, the open-loop tracker and the writer queues
(bounded in samples) do not grow.

Usage: python bench/bench_soak.py [--minutes 10] [--every-s 30] [--rpm 3500]
       [--tracker ukf|open_loop] [--sinks both|mcap|rerun|none] [--trace [--top 15]]
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import os
import sys
import tempfile
import time
import tracemalloc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_loop import (  # noqa: E402
    make_tracker,
    plant_messages,
    warm_messages,
)
from yardstick import yardstick_line  # noqa: E402

from bridges.sinks import McapSink, RerunSink  # noqa: E402
from bridges.sources import decode_input  # noqa: E402
from twin import parallel_kernels  # noqa: E402
from twin.loop import IterSource, TwinLoop  # noqa: E402

MB = 2**20
SINK_CHOICES = {"both": ("mcap", "rerun"), "mcap": ("mcap",), "rerun": ("rerun",), "none": ()}


def rss_bytes() -> int:
    """Resident set size of this process."""
    try:
        import psutil
    except ImportError:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
        raise RuntimeError("no psutil and no VmRSS in /proc/self/status") from None
    return psutil.Process().memory_info().rss


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                "usmblks", "fsmblks", "uordblks", "fordblks",
                                                "keepcost")]


def _libc():
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = _MallInfo2
        return libc
    except (OSError, AttributeError):  # not glibc >= 2.33
        return None


LIBC = _libc()


def malloc_bytes() -> tuple[int, int] | None:
    """glibc malloc's bytes in use (all arenas, mmapped blocks included) and free bytes it
    holds (freed but not returned to the OS); None without glibc >= 2.33."""
    if LIBC is None:
        return None
    m = LIBC.mallinfo2()
    return m.uordblks + m.hblkhd, m.fordblks


def python_heap_bytes() -> int | None:
    """What tracemalloc traces now (None when it is off)."""
    return tracemalloc.get_traced_memory()[0] if tracemalloc.is_tracing() else None


class Report:
    """One line of the table: data seconds, RSS, Python heap (or None), queued writer items."""

    def __init__(self, data_s: float, queued: int) -> None:
        self.data_s, self.queued = data_s, queued
        self.rss, self.heap = rss_bytes(), python_heap_bytes()
        self.malloc_used, self.malloc_free = malloc_bytes() or (None, None)

    @property
    def native(self) -> int | None:
        return None if self.heap is None else self.rss - self.heap

    def line(self, base: Report | None, wall_s: float | None = None, note: str = "") -> str:
        def mb(v: int | None, b: int | None) -> str:
            if v is None:
                return f"{'-':>8} {'':>7}"
            return f"{v / MB:8.1f} {'' if b is None else f'{(v - b) / MB:+7.1f}':>7}"
        b = base or self
        s = (f"{self.data_s:7.1f} {mb(self.rss, b.rss)} {mb(self.heap, b.heap)} "
             f"{mb(self.native, b.native)} {mb(self.malloc_used, b.malloc_used)} "
             f"{mb(self.malloc_free, b.malloc_free)} {self.queued:7d}")
        if wall_s:
            s += f"  {wall_s:6.0f} {self.data_s / wall_s:5.2f}"
        return s + note


HEADER = (f"{'data s':>7} {'RSS MB':>8} {'growth':>7} {'heap MB':>8} {'growth':>7} "
          f"{'native':>8} {'growth':>7} {'malloc':>8} {'growth':>7} {'free':>8} {'growth':>7} "
          f"{'queued':>7}  {'wall s':>6} {'x rt':>5}")


class RssProbe:
    """A sink (the loop hands it every batch, about every 50 ms of wall time) that takes a
    report each time the processed data time passes another ``every_s``; a tracemalloc
    snapshot at the first report for ``--top``."""

    def __init__(self, every_s: float, reports: list[Report], sinks: list, top: int) -> None:
        self.every_s, self.reports, self.sinks, self.top = every_s, reports, sinks, top
        self.loop: TwinLoop | None = None
        self.t_wall0 = time.perf_counter()
        self.first_snapshot: tracemalloc.Snapshot | None = None

    def write(self, batch) -> None:
        data_s = self.loop.processed_ns * 1e-9
        if data_s < len(self.reports) * self.every_s:
            return
        rep = Report(data_s, sum(getattr(s, "queued_items", 0) for s in self.sinks))
        self.reports.append(rep)
        if len(self.reports) == 2 and self.top and tracemalloc.is_tracing():
            self.first_snapshot = tracemalloc.take_snapshot()
        print(rep.line(self.reports[1], time.perf_counter() - self.t_wall0), flush=True)

    def close(self) -> None:
        pass


def soak(args: argparse.Namespace, out_dir: str) -> tuple[list[Report], object]:
    """Warm up, then run and report; returns the reports (the last after closing the sinks)
    and the traceback statistics of the Python heap's growth (or None)."""
    sink_kinds = SINK_CHOICES[args.sinks]
    logging.disable(logging.WARNING)  # the warm-up's cut drive holds its last block
    warm = list(plant_messages(args.rpm, 0.05, seed=1))
    loop = TwinLoop(make_tracker(args.tracker), chosen_sinks(out_dir, "warm", sink_kinds))
    loop.run(IterSource(decode_input(t, p) for t, p in warm_messages(warm)))
    for s in loop.sinks:
        s.close()
    logging.disable(logging.NOTSET)

    if args.trace:
        tracemalloc.start(args.frames)
    reports = [Report(0.0, 0)]
    print(HEADER, flush=True)
    print(reports[0].line(None, note="  (start, after the warm-up)"), flush=True)
    sinks = chosen_sinks(out_dir, "soak", sink_kinds)
    probe = RssProbe(args.every_s, reports, sinks, args.top)
    loop = TwinLoop(make_tracker(args.tracker), [probe, *sinks])
    probe.loop = loop
    src = IterSource(decode_input(t, p)
                     for t, p in plant_messages(args.rpm, args.minutes * 60.0, seed=2))
    loop.run(src)
    growth = None
    if probe.first_snapshot is not None:
        growth = tracemalloc.take_snapshot().compare_to(probe.first_snapshot, "traceback")
    t_close = time.perf_counter()
    for sink in sinks:
        sink.close()
    reports.append(Report(loop.processed_ns * 1e-9, 0))
    print(reports[-1].line(reports[1], note=f"  (after closing the sinks, "
                                            f"{time.perf_counter() - t_close:.1f} s)"),
          flush=True)
    shed = {type(s).__name__: s.dropped_by_reason for s in sinks if s.dropped}
    print(f"loop: {loop.rejected} rejected; sinks shed {shed or 'nothing'}", flush=True)
    return reports, growth


def chosen_sinks(out_dir: str, tag: str, kinds: tuple[str, ...]) -> list:
    """The sinks of bench/bench_loop.py's make_sinks, only those asked for."""
    sinks: list = []
    if "mcap" in kinds:
        sinks.append(McapSink(os.path.join(out_dir, f"{tag}.mcap")))
    if "rerun" in kinds:
        sinks.append(RerunSink(rrd_path=os.path.join(out_dir, f"{tag}.rrd")))
    return sinks


def print_growth(stats, top: int) -> None:
    print(f"top {top} tracebacks by Python-heap growth from the first report to the end:")
    for st in stats[:top]:
        frames = " <- ".join(f"{_short(f.filename)}:{f.lineno}" for f in st.traceback[:4])
        print(f"  {st.size_diff / MB:+7.2f} MB {st.count_diff:+8d} blocks  {frames}")


def _short(filename: str) -> str:
    return filename.split("site-packages/")[-1].removeprefix(os.getcwd() + os.sep)


def summary(reports: list[Report], size_bytes: int) -> str:
    run = reports[:-1] if len(reports) > 2 else reports  # the sinks were open
    base, end = run[min(1, len(run) - 1)], run[-1]
    span = end.data_s - base.data_s

    def per_10(a: int | None, b: int | None) -> float:
        return (b - a) / MB / span * 600.0 if span > 0 and a is not None else float("nan")
    growth = (end.rss - base.rss) / MB
    rate = per_10(base.rss, end.rss)
    split = ""
    if base.heap is not None:
        split = (f"; Python heap {(end.heap - base.heap) / MB:+.1f} MB "
                 f"({per_10(base.heap, end.heap):+.0f} per 10 min), native "
                 f"{(end.native - base.native) / MB:+.1f} MB "
                 f"({per_10(base.native, end.native):+.0f} per 10 min)")
    return (f"end: {end.data_s:.1f} s data, RSS {end.rss / MB:.1f} MB; RSS growth "
            f"{growth:+.1f} MB from {base.data_s:.0f} s to {end.data_s:.0f} s of data "
            f"({rate:+.0f} MB per 10 min at that rate; "
            f"{(end.rss - reports[0].rss) / MB:+.1f} MB from the start){split}; "
            f"target < 50 MB over 10 min: {'met' if rate < 50 else 'NOT met'}; after closing "
            f"the sinks RSS {reports[-1].rss / MB:.1f} MB; logs {size_bytes / 1e6:.0f} MB"
            f"{second_half(run)}")


def second_half(run: list[Report]) -> str:
    """RSS growth over the second half of the run: a one-time rise (buffers and malloc's
    arenas reaching their working size) shows in the whole run's rate, a leak in both."""
    if len(run) < 4:
        return ""
    mid, end = run[len(run) // 2], run[-1]
    span = end.data_s - mid.data_s
    return (f"; second half ({mid.data_s:.0f} s to {end.data_s:.0f} s) "
            f"{(end.rss - mid.rss) / MB:+.1f} MB ({(end.rss - mid.rss) / MB / span * 600:+.0f} "
            f"MB per 10 min)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="data minutes (default 10)")
    ap.add_argument("--every-s", type=float, default=30.0,
                    help="data seconds between RSS reports (default 30)")
    ap.add_argument("--rpm", type=float, default=3500.0)
    ap.add_argument("--tracker", choices=("ukf", "open_loop"), default="ukf")
    ap.add_argument("--sinks", choices=tuple(SINK_CHOICES), default="both")
    ap.add_argument("--trace", action="store_true",
                    help="tracemalloc on: the Python-heap/native split (several times slower)")
    ap.add_argument("--frames", type=int, default=1, help="traceback depth traced (default 1)")
    ap.add_argument("--top", type=int, default=0,
                    help="print the N tracebacks whose Python memory grew most")
    ap.add_argument("--out-dir", default=None, help="keep the MCAP and .rrd files here")
    args = ap.parse_args()
    print(yardstick_line() + "  [before]", flush=True)
    print(f"soak: {args.tracker} tracker ({parallel_kernels.threads()} kernel threads), sinks "
          f"{args.sinks}, {args.rpm:g} rpm simulated plant fed lazily, {args.minutes:g} min of "
          f"data; RSS by {'psutil' if _has_psutil() else '/proc/self/status'}, Python heap by "
          f"{f'tracemalloc ({args.frames} frame)' if args.trace else 'nothing (no --trace)'}",
          flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out_dir or tmp
        os.makedirs(out, exist_ok=True)
        reports, growth = soak(args, out)
        size = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out)
                   if f.startswith("soak"))
    if growth is not None:
        print_growth(growth, args.top)
    print(summary(reports, size), flush=True)
    print(yardstick_line() + "  [after]", flush=True)


def _has_psutil() -> bool:
    try:
        import psutil  # noqa: F401
    except ImportError:
        return False
    return True


if __name__ == "__main__":
    main()
