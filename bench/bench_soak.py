"""Soak benchmark: memory of a long run, UKF with MCAP and Rerun on, at 3500 rpm.

Feeds the loop lazily from the simulated plant (twin.plant.Plant.samples is a generator: the
input itself never sits in memory), each sample encoded and decoded as on the wire, as fast as
it goes, for ``--minutes`` of data (default 10). Prints the process's resident memory (RSS,
psutil if installed, else /proc/self/status VmRSS) every ``--every-s`` data seconds, and at
the end its growth against the target of issue 12: < 50 MB over a 10-minute run. Growth is
counted from the first report (after ``--every-s`` of data: compiled kernels, sinks and the
first buffers are then in place) to the last; from the start too, for reference. The
yardstick of bench/yardstick.py is printed before and after.

The sinks write to a temporary directory (``--out-dir`` to keep the files); at 3500 rpm they
take about 2 MB a data second.

Usage: python bench/bench_soak.py [--minutes 10] [--every-s 30] [--rpm 3500]
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_loop import make_sinks, make_tracker, plant_messages, warm_messages  # noqa: E402
from yardstick import yardstick_line  # noqa: E402

from bridges.sources import decode_input  # noqa: E402
from twin import parallel_kernels  # noqa: E402
from twin.loop import IterSource, TwinLoop  # noqa: E402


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


class RssProbe:
    """A sink (the loop hands it every batch, about every 50 ms of wall time) that reports
    RSS each time the processed data time passes another ``every_s``."""

    def __init__(self, every_s: float, reports: list[tuple[float, int]]) -> None:
        self.every_s, self.reports = every_s, reports
        self.loop: TwinLoop | None = None
        self.t_wall0 = time.perf_counter()

    def write(self, batch) -> None:
        data_s = self.loop.processed_ns * 1e-9
        if data_s < len(self.reports) * self.every_s:
            return
        rss = rss_bytes()
        self.reports.append((data_s, rss))
        wall = time.perf_counter() - self.t_wall0
        print(f"{data_s:8.1f} s data  RSS {rss / 2**20:8.1f} MB  "
              f"{(rss - self.reports[1][1]) / 2**20:+7.1f} MB since the first report  "
              f"(wall {wall:.0f} s, x{data_s / wall:.2f} real time; "
              f"{self.loop.rejected} rejected)", flush=True)

    def close(self) -> None:
        pass


def soak(minutes: float, every_s: float, rpm: float, out_dir: str) -> list[tuple[float, int]]:
    """Run and report; returns (data s, RSS bytes) at every report."""
    logging.disable(logging.WARNING)  # the warm-up's cut drive holds its last block
    warm = list(plant_messages(rpm, 0.05, seed=1))
    loop = TwinLoop(make_tracker("ukf"), make_sinks(out_dir, "warm", True))
    loop.run(IterSource(decode_input(t, p) for t, p in warm_messages(warm)))
    for s in loop.sinks:
        s.close()
    logging.disable(logging.NOTSET)

    reports = [(0.0, rss_bytes())]
    print(f"{0.0:8.1f} s data  RSS {reports[0][1] / 2**20:8.1f} MB  (start)", flush=True)
    probe = RssProbe(every_s, reports)
    sinks = make_sinks(out_dir, "soak", True)
    loop = TwinLoop(make_tracker("ukf"), [probe, *sinks])
    probe.loop = loop
    src = IterSource(decode_input(t, p) for t, p in plant_messages(rpm, minutes * 60.0, seed=2))
    loop.run(src)
    for sink in sinks:
        sink.close()
    data_s = loop.processed_ns * 1e-9
    reports.append((data_s, rss_bytes()))
    return reports


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="data minutes (default 10)")
    ap.add_argument("--every-s", type=float, default=30.0,
                    help="data seconds between RSS reports (default 30)")
    ap.add_argument("--rpm", type=float, default=3500.0)
    ap.add_argument("--out-dir", default=None, help="keep the MCAP and .rrd files here")
    args = ap.parse_args()
    print(yardstick_line() + "  [before]", flush=True)
    print(f"soak: UKF ({parallel_kernels.threads()} kernel threads), MCAP + Rerun on, "
          f"{args.rpm:g} rpm simulated plant fed lazily, {args.minutes:g} min of data; "
          f"RSS by {'psutil' if _has_psutil() else '/proc/self/status'}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out_dir or tmp
        os.makedirs(out, exist_ok=True)
        reports = soak(args.minutes, args.every_s, args.rpm, out)
        size = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out)
                   if f.startswith("soak"))
    # the last report taken while running (the sinks open), the first after the warm-up
    run = reports[:-1] if len(reports) > 2 else reports
    base, end = run[min(1, len(run) - 1)], run[-1]
    growth = (end[1] - base[1]) / 2**20
    span = end[0] - base[0]
    per_10_min = growth / span * 600.0 if span > 0 else float("nan")
    print(f"end: {end[0]:.1f} s data, RSS {end[1] / 2**20:.1f} MB; growth {growth:+.1f} MB "
          f"from {base[0]:.0f} s to {end[0]:.0f} s of data ({per_10_min:+.0f} MB per 10 min at "
          f"that rate; {(end[1] - reports[0][1]) / 2**20:+.1f} MB from the start); target "
          f"< 50 MB over 10 min: {'met' if per_10_min < 50 else 'NOT met'}; after closing the "
          f"sinks RSS {reports[-1][1] / 2**20:.1f} MB; logs {size / 1e6:.0f} MB", flush=True)
    print(yardstick_line() + "  [after]", flush=True)


def _has_psutil() -> bool:
    try:
        import psutil  # noqa: F401
    except ImportError:
        return False
    return True


if __name__ == "__main__":
    main()
