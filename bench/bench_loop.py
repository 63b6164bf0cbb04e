"""Benchmark: the twin's loop at 10 kHz accelerometer input, 3500 rpm, with MCAP and Rerun on.

For each tracker (the open-loop model, and the UKF virtual sensor when twin/estimator.py is
there), replays a 3500 rpm drive through the same loop the live twin runs (decode, ordering,
segments, tracker, MCAP sink of inputs and outputs, Rerun sink to an .rrd) as fast as it goes,
and prints, measured in this run:

  end-to-end real-time factor: data time / wall time of the whole run (decode + loop + sinks);
  tracker real-time factor:    data time / wall time spent in segment building + tracker;
  latency p50 and p99:         wall time from an accelerometer block's arrival to the hand-over
                               of its outputs to the sinks, in a second run paced at real time
                               (as live: the loop drains its source and sheds if it must);

after one short warm-up run (numba compiles on first call). The drive is
recordings/constant_3500rpm_20um.mcap when present, else the simulated plant (generated
first, not timed). Target (the estimator issue): >= 1.5x end-to-end with the UKF, goal 3x.

Usage: python bench/bench_loop.py [--seconds N] [--trackers open_loop,ukf]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

from bridges.sinks import McapSink, RerunSink
from bridges.sources import McapSource, decode_input
from twin.loop import IterSource, LoopConfig, PacedSource, TwinLoop
from twin.model import build_model
from twin.params import song2025
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT / "recordings" / "constant_3500rpm_20um.mcap"
RPM = 3500.0


def drive_messages(seconds: float) -> tuple[list, str]:
    """(topic, payload) pairs of the drive, in data-time order."""
    if RECORDING.exists():
        src = McapSource(RECORDING)
        # blocks starting before the end, and the drive samples covering the last of them
        msgs = [(m.topic.lstrip("/"), m.payload) for m in src._msgs
                if m.log_time_ns < seconds * 1e9
                or (m.log_time_ns == seconds * 1e9 and m.topic != "/sensors/accel")]
        return msgs, f"{RECORDING.name} (first {seconds:g} s)"
    from bridges import codec
    from twin.drives import Drive
    from twin.plant import Plant

    p = song2025()
    plant = Plant(p, Drive.from_params(p, speed_rpm=RPM), settle_s=0.1)
    msgs = [(type(s).TOPIC, codec.encode(s)) for s in plant.samples(seconds)]
    return msgs, f"simulated plant, {RPM:g} rpm, {seconds:g} s"


def make_tracker(kind: str):
    p = song2025()
    lo = p.loads
    model = build_model(p)
    if kind == "ukf":
        from twin.estimator import VirtualSensor

        return VirtualSensor.from_params(p, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm,
                                         model=model)
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return OpenLoopTracker(model, y0)


def run_once(kind: str, msgs: list, out_dir: str, tag: str, speedup: float | None = None):
    """One run; ``speedup``: paced at data time x speedup (as live), else as fast as it goes."""
    tracker = make_tracker(kind)
    sinks = [McapSink(os.path.join(out_dir, f"{tag}.mcap")),
             RerunSink(rrd_path=os.path.join(out_dir, f"{tag}.rrd"))]
    loop = TwinLoop(tracker, sinks, LoopConfig(shed_load=speedup is not None))
    t0 = time.perf_counter()
    # decoding is part of the measured work, as it is live
    source = IterSource(decode_input(t, p) for t, p in msgs)
    if speedup is not None:
        source = PacedSource(source, speedup)
    summary = loop.run(source)
    for s in sinks:
        s.close()
    wall = time.perf_counter() - t0
    return summary, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="data seconds (default 2)")
    ap.add_argument("--trackers", default="open_loop,ukf")
    ap.add_argument("--latency-speedup", type=float, default=1.0,
                    help="pace of the latency run, data s per wall s (default 1: real time)")
    args = ap.parse_args()
    msgs, what = drive_messages(args.seconds)
    print(f"drive: {what}; {len(msgs)} messages; 10 kHz accelerometers in 10 ms blocks")
    print(f"sinks: MCAP (inputs + outputs, zstd) and Rerun (.rrd); CPUs: {os.cpu_count()}")
    for kind in args.trackers.split(","):
        if kind == "ukf":
            try:
                import twin.estimator  # noqa: F401
            except ImportError as exc:
                print(f"{kind:>9}: not available ({exc})")
                continue
        with tempfile.TemporaryDirectory() as d:
            warm = [m for m in msgs if m[0] != "sensors/accel"][:40] + [
                m for m in msgs if m[0] == "sensors/accel"][:2]
            warm.sort(key=lambda m: m[0] != "sensors/accel")
            logging.disable(logging.WARNING)  # the warm-up's cut drive holds its last block
            run_once(kind, warm, d, "warm")
            logging.disable(logging.NOTSET)
            s, wall = run_once(kind, msgs, d, kind)
            size = sum(os.path.getsize(os.path.join(d, f)) for f in os.listdir(d)
                       if f.startswith(kind))
            paced, _ = run_once(kind, msgs, d, f"{kind}_paced", speedup=args.latency_speedup)
        print(f"{kind:>9}: {s.duration_s:.2f} s of data in {wall:.2f} s wall: end-to-end "
              f"x{s.duration_s / wall:.2f} real time; tracker x{s.realtime_factor:.2f} "
              f"({s.processing_s:.2f} s); {s.blocks} blocks, {s.rejected} rejected, "
              f"{s.held_blocks} held; logs {size / 1e6:.1f} MB")
        print(f"{'':>9}  latency, block arrival to its outputs at the sinks, paced at "
              f"x{args.latency_speedup:g}: p50 {paced.latency_ms_p50:.1f} ms, p99 "
              f"{paced.latency_ms_p99:.1f} ms ({paced.blocks} blocks, {paced.shed} shed)")


if __name__ == "__main__":
    main()
