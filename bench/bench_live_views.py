"""Benchmark: the live twin's gear view and running spectra stay off the loop's path.

Prints, measured side by side in this run, per second of data (10 kHz accelerometers in 10 ms
blocks, a twin state every 2 ms, one speed sample per block):
  (a) the loop's cost: LiveViews.write of every output batch (a queue put);
  (b) the views' own work on their thread: 5 gear frames and 2 spectra of 4 channels
      (LiveViews.process of the same batches, logging to an .rrd file);
  (c) a baseline the twin pays anyway: decoding the second's 100 accelerometer blocks;
and the yardstick. Best of several repeats (the machine is shared).

Usage: python bench/bench_live_views.py [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from yardstick import yardstick_line  # noqa: E402

from bridges import codec  # noqa: E402
from bridges.rerun_log import RerunLogger  # noqa: E402
from twin import signals as sig  # noqa: E402
from twin.cli.views import LiveViews  # noqa: E402
from twin.loop import OutputBatch  # noqa: E402
from twin.model import ACOEF, BCOEF, build_model  # noqa: E402
from twin.params import load_parameters  # noqa: E402


def _second(offset_ns: int, rng: np.random.Generator) -> list[OutputBatch]:
    out = []
    for k in range(100):
        t = offset_ns + k * 10_000_000
        block = sig.AccelBlock(t, 1e4, sig.ACCEL_CHANNELS, rng.normal(size=(100, 4)))
        states = [sig.TwinState(t + j * 2_000_000, *(rng.normal(size=13) * 1e-6))
                  for j in range(1, 6)]
        out.append(OutputBatch(inputs=[sig.SpeedSample(t, 1000.0), block], states=states))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    params = load_parameters("song2025")
    p = build_model(params).P
    rng = np.random.default_rng(0)
    best = {"write": 1e9, "process": 1e9, "decode": 1e9}
    with tempfile.TemporaryDirectory() as d, RerunLogger(rrd_path=os.path.join(d, "v.rrd")) as lg:
        views = LiveViews(lg, params, p[ACOEF], p[BCOEF])
        for b in _second(0, rng):
            views.process(b)  # warm up: imports, first logs
        for r in range(args.repeats):
            batches = _second((2 * r + 1) * 1_000_000_000, rng)
            t0 = time.perf_counter()
            for b in batches:
                views.write(b)
            best["write"] = min(best["write"], time.perf_counter() - t0)
            views.close()  # drain the thread before timing its work on this thread
            views = LiveViews(lg, params, p[ACOEF], p[BCOEF])
            batches = _second((2 * r + 2) * 1_000_000_000, rng)
            views.process(batches[0])
            t0 = time.perf_counter()
            for b in batches[1:]:
                views.process(b)
            best["process"] = min(best["process"], time.perf_counter() - t0)
            payloads = [codec.encode(b.inputs[1]) for b in batches]
            t0 = time.perf_counter()
            for x in payloads:
                codec.decode(sig.AccelBlock, x)
            best["decode"] = min(best["decode"], time.perf_counter() - t0)
        views.close()
    base = best["decode"]
    print("per second of data (best of", args.repeats, "):")
    print(f"  (a) loop: LiveViews.write of 100 batches   {best['write'] * 1e3:8.2f} ms"
          f"  ({best['write'] / base:.3f} x c)")
    print(f"  (b) views thread: 5 frames + 2 spectra     {best['process'] * 1e3:8.2f} ms"
          f"  ({best['process'] / base:.2f} x c)")
    print(f"  (c) baseline: decoding 100 accel blocks    {base * 1e3:8.2f} ms")
    print(yardstick_line())


if __name__ == "__main__":
    main()
