"""Benchmark: the twin's loop at 10 kHz accelerometer input, 1000, 3500 and 6000 rpm.

For each speed, tracker (the open-loop model; the UKF virtual sensor) and sink setting (none;
MCAP of inputs and outputs plus Rerun to an .rrd), replays the drive through the loop the live
twin runs (decode, ordering, segments, tracker, sinks) and prints, measured in this run:

  end-to-end real-time factor: data time / wall time of the whole run as fast as it goes
                               (decode + loop + sinks); beside it the same after the first
                               second of data (``STARTUP_S``: past the start-up, as a twin
                               that runs for weeks, without the sinks' close);
  tracker real-time factor:    data time / wall time in segment building + tracker;
  latency p50 / p99:           wall time from an accelerometer block's arrival to the moment
                               the loop hands the block's last output (the UKF's estimate,
                               the open loop's state) to its sinks, with the drive paced at
                               real time as live (``--latency-seconds``; 0 skips it),
                               over the whole paced run and without its first second
                               (``STARTUP_S``: the start-up's backlog);

and, once before and once after, and right around each configuration, the fixed yardstick
of bench/yardstick.py: figures from machines or runs compare only as ratios to it (these
shared machines change speed within minutes). First the speed-up of one compiled propagation
of the UKF's sigma points on several threads (twin.parallel_kernels) against the serial
kernel. Each configuration runs a short warm-up first (numba compiles on first call).

The drives are recordings/constant_1000rpm_10um.mcap and constant_3500rpm_20um.mcap, and a
6000 rpm drive simulated with twin.plant.Plant (generated first, not timed). Targets (issue
12): UKF with MCAP and Rerun >= 3x real time end to end at 3500 rpm, >= 1.5x at 6000 rpm,
p99 latency < 50 ms.

Usage: python bench/bench_loop.py [--seconds N] [--rpms 1000,3500,6000]
       [--trackers open_loop,ukf] [--sinks off,on] [--threads 1,2] [--latency-seconds S]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from yardstick import yardstick_line, yardstick_s  # noqa: E402

from bridges.sinks import McapSink, RerunSink  # noqa: E402
from bridges.sources import McapSource, decode_input  # noqa: E402
from twin import parallel_kernels  # noqa: E402
from twin.estimator_tuning import EstimatorTuning  # noqa: E402
from twin.loop import IterSource, OutputBatch, PacedSource, TwinLoop  # noqa: E402
from twin.model import build_model  # noqa: E402
from twin.params import song2025  # noqa: E402
from twin.signals import AccelBlock  # noqa: E402
from twin.simulation import static_equilibrium  # noqa: E402
from twin.tracking import OpenLoopTracker  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STARTUP_S = 1.0
"""The latency is also given without the blocks of the first second of data: a reset's
start-up (``EstimatorTuning.startup_s``, 0.3 s on Merwe's points and the halved step) costs
about three times a settled cycle, so a short paced run's p99 is its backlog, which a
settled twin no longer carries."""
RECORDINGS = {1000.0: ROOT / "recordings" / "constant_1000rpm_10um.mcap",
              3500.0: ROOT / "recordings" / "constant_3500rpm_20um.mcap"}


def drive_messages(rpm: float, seconds: float) -> tuple[list, str]:
    """(topic, payload) pairs of a constant-speed drive, in data-time order."""
    rec = RECORDINGS.get(rpm)
    if rec is not None and rec.exists():
        src = McapSource(rec)
        t0 = src._msgs[0].log_time_ns if src._msgs else 0
        end = t0 + seconds * 1e9
        # blocks starting before the end, and the drive samples covering the last of them
        msgs = [(m.topic.lstrip("/"), m.payload) for m in src._msgs
                if m.log_time_ns < end or (m.log_time_ns == end and m.topic != "/sensors/accel")]
        return msgs, f"{rec.name} (first {seconds:g} s)"
    return list(plant_messages(rpm, seconds)), f"simulated plant, {rpm:g} rpm, {seconds:g} s"


def plant_messages(rpm: float, seconds: float | None, seed: int = 0):
    """(topic, payload) pairs of the simulated plant at constant speed, lazily (None: endless)."""
    from bridges import codec
    from twin.drives import Drive
    from twin.plant import Plant

    p = song2025()
    plant = Plant(p, Drive.from_params(p, speed_rpm=rpm), settle_s=0.1, seed=seed)
    return ((type(s).TOPIC, codec.encode(s)) for s in plant.samples(seconds))


def make_tracker(kind: str):
    p = song2025()
    lo = p.loads
    model = build_model(p)
    if kind == "ukf":
        from twin.estimator import VirtualSensor

        return VirtualSensor.from_params(p, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm,
                                         model=model)
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return OpenLoopTracker(model, y0, state_every=10)


def make_sinks(out_dir: str, tag: str, on: bool) -> list:
    if not on:
        return []
    return [McapSink(os.path.join(out_dir, f"{tag}.mcap")),
            RerunSink(rrd_path=os.path.join(out_dir, f"{tag}.rrd"))]


class ArrivalSource:
    """Wraps a source; notes the wall time each accelerometer block is handed to the loop."""

    def __init__(self, source) -> None:
        self.source = source
        self.arrivals: dict[int, float] = {}

    def poll(self, max_items: int) -> list:
        items = self.source.poll(max_items)
        now = time.perf_counter()
        for it in items:
            if isinstance(it, AccelBlock):
                self.arrivals[it.t_end_ns] = now
        return items

    def next_due_s(self) -> float:
        return self.source.next_due_s()

    @property
    def exhausted(self) -> bool:
        return self.source.exhausted

    def close(self) -> None:
        self.source.close()


class OutputClock:
    """A sink (placed first) noting the wall time each output is handed to the sinks."""

    def __init__(self) -> None:
        self.handed: list[tuple[int, float]] = []

    def write(self, batch: OutputBatch) -> None:
        now = time.perf_counter()
        outs = batch.estimates or batch.states
        self.handed.extend((o.t_ns, now) for o in outs)

    def close(self) -> None:
        pass


def latencies_s(arrivals: dict[int, float], handed: list[tuple[int, float]],
                after_s: float = 0.0) -> np.ndarray:
    """Per block ending more than ``after_s`` of data time after the first block's end: the
    hand-over time of its last output (in (previous end, end]) minus its arrival."""
    ends = np.array(sorted(arrivals), dtype=np.int64)
    if ends.size == 0 or not handed:
        return np.empty(0)
    last = np.full(ends.size, np.nan)
    for t, w in handed:
        i = int(np.searchsorted(ends, t, side="left"))
        if i < ends.size:
            last[i] = w if np.isnan(last[i]) else max(last[i], w)
    arr = np.array([arrivals[int(e)] for e in ends])
    ok = ~np.isnan(last) & (ends > ends[0] + after_s * 1e9)
    return last[ok] - arr[ok]


def run_once(kind: str, msgs: list, out_dir: str, tag: str, sinks_on: bool, *,
             paced: bool = False):
    """One run; returns (summary, wall s, latencies s, settled real-time factor)."""
    tracker = make_tracker(kind)
    clock = OutputClock()
    sinks = [clock] + make_sinks(out_dir, tag, sinks_on)
    loop = TwinLoop(tracker, sinks)
    t0 = time.perf_counter()
    # decoding is part of the measured work, as it is live
    src = IterSource(decode_input(t, p) for t, p in msgs)
    source = ArrivalSource(PacedSource(src, speedup=1.0) if paced else src)
    summary = loop.run(source)
    for s in sinks:
        s.close()
    wall = time.perf_counter() - t0
    return summary, wall, [latencies_s(source.arrivals, clock.handed, after)
                           for after in (0.0, STARTUP_S)], settled_factor(clock.handed)


def settled_factor(handed: list[tuple[int, float]], after_s: float = STARTUP_S) -> float:
    """Data time over wall time between the outputs ``after_s`` of data into the run and the
    last (NaN on a shorter run): the pace of a twin past its start-up (the reset's
    start-up and the first cycles cost several settled ones, and a live twin runs for
    weeks), without the sinks' close."""
    if not handed:
        return float("nan")
    t_first = handed[0][0]
    late = [(t, w) for t, w in handed if t >= t_first + after_s * 1e9]
    if len(late) < 2 or late[-1][1] <= late[0][1]:
        return float("nan")
    return (late[-1][0] - late[0][0]) * 1e-9 / (late[-1][1] - late[0][1])


def warm_messages(msgs: list) -> list:
    warm = [m for m in msgs if m[0] != "sensors/accel"][:40] + [
        m for m in msgs if m[0] == "sensors/accel"][:2]
    warm.sort(key=lambda m: m[0] != "sensors/accel")
    return warm


def one_cycle_inputs(kind: str, k: int | None = None):
    """A cycle's kernel inputs from the UKF's own sigma points at start, of the filter with
    the ``kind`` of points ("simplex", settled; "merwe", the start-up's) (k: the tuning's
    samples per cycle)."""
    from twin.estimator import I_THETA, VirtualSensor
    from twin.model import NSEG

    k = EstimatorTuning().update_every_samples if k is None else k
    p = song2025()
    lo = p.loads
    vs = VirtualSensor.from_params(p, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    ukf = vs._filters[kind]
    sig = ukf.points_fn.base.sigma_points(vs.ukf.x, vs.ukf.P)
    w = lo.speed_rpm * np.pi / 30.0
    segs = np.zeros((k, NSEG))
    segs[:, 0] = 1e-4
    segs[:, 1] = np.arange(k) * w * 1e-4
    segs[:, 2:4] = w
    segs[:, 4:6] = lo.input_torque_mean_Nm
    segs[:, 6:8] = lo.load_torque_mean_Nm
    ys = np.ascontiguousarray(sig[:, :10] * vs.scale)
    tu, m = vs.tuning, vs.model
    args = (ys, vs.constants_of(sig), vs.clearances_of(sig[:, I_THETA]), segs, m.comp_p,
            m.comp_g, tu.sigma_max_step_s, vs.state.copy(), m.P, vs.clearance_m,
            tu.reference_max_step_s, np.empty((sig.shape[0], k, 4)))
    return args


def time_propagation(repeats: int) -> list[str]:
    from twin.estimator import VirtualSensor  # noqa: F401 - compiles the serial kernels

    lines = []
    keep = parallel_kernels.threads(), parallel_kernels.scheme()
    try:
        for kind in ("simplex", "merwe"):
            args = one_cycle_inputs(kind)
            n = args[0].shape[0]
            res = {}
            for label, th, sch in (("serial", 1, "threads"), ("2 threads", 2, "threads"),
                                   ("prange x2", 2, "prange")):
                parallel_kernels.configure(threads=th, scheme=sch)
                ts = []
                for r in range(repeats + 2):
                    a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
                    t0 = time.perf_counter()
                    parallel_kernels.propagate_points(*a)
                    if r >= 2:
                        ts.append(time.perf_counter() - t0)
                res[label] = statistics.median(ts)
            s = res["serial"]
            lines.append(f"propagate {n} {kind} points x {args[3].shape[0]} samples: serial "
                         f"{s * 1e3:.2f} ms; 2 threads {res['2 threads'] * 1e3:.2f} ms "
                         f"(x{s / res['2 threads']:.2f}); prange {res['prange x2'] * 1e3:.2f} "
                         f"ms (x{s / res['prange x2']:.2f})")
    finally:
        parallel_kernels.configure(*keep)
    return lines


def bench_config(rpm, kind, sinks_on, msgs, args) -> str:
    with tempfile.TemporaryDirectory() as d:
        logging.disable(logging.WARNING)  # the warm-up's cut drive holds its last block
        run_once(kind, warm_messages(msgs), d, "warm", sinks_on)
        logging.disable(logging.NOTSET)
        s, wall, _, settled = run_once(kind, msgs, d, kind, sinks_on)
        size = sum(os.path.getsize(os.path.join(d, f)) for f in os.listdir(d)
                   if f.startswith(kind))
        lat = ""
        if args.latency_seconds > 0:
            lat_msgs = drive_cut(msgs, args.latency_seconds)
            _, _, (ls, steady), _ = run_once(kind, lat_msgs, d, kind + "_paced", sinks_on,
                                          paced=True)
            if ls.size:
                lat = (f"; latency p50 {np.percentile(ls, 50) * 1e3:.1f} ms p99 "
                       f"{np.percentile(ls, 99) * 1e3:.1f} ms ({ls.size} blocks, paced)")
            if steady.size:
                lat += (f", after the first {STARTUP_S:g} s p50 "
                        f"{np.percentile(steady, 50) * 1e3:.1f} ms p99 "
                        f"{np.percentile(steady, 99) * 1e3:.1f} ms")
    th = f"kernel threads {parallel_kernels.threads()}" if kind == "ukf" else "-" * 16
    return (f"{rpm:>5g} rpm {kind:>9} sinks {'on ' if sinks_on else 'off'} {th}: "
            f"end-to-end x{s.duration_s / wall:.2f} (after the first {STARTUP_S:g} s "
            f"x{settled:.2f}), tracker "
            f"x{s.realtime_factor:.2f} ({s.duration_s:.2f} s data, {wall:.2f} s wall, "
            f"{s.blocks} blocks, {s.rejected} rejected, {s.held_blocks} held, "
            f"logs {size / 1e6:.1f} MB){lat}")


def drive_cut(msgs: list, seconds: float) -> list:
    """The first ``seconds`` of a drive's messages (by the accelerometer blocks' count)."""
    n_blocks = int(round(seconds / 0.01))
    out, seen = [], 0
    for m in msgs:
        if m[0] == "sensors/accel":
            if seen >= n_blocks:
                continue
            seen += 1
        out.append(m)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="data seconds (default 4)")
    ap.add_argument("--rpms", default="1000,3500,6000")
    ap.add_argument("--trackers", default="open_loop,ukf")
    ap.add_argument("--sinks", default="off,on", help="off, on or both (default off,on)")
    ap.add_argument("--threads", default=str(parallel_kernels.threads()),
                    help="UKF kernel threads, a list to compare (default: this machine's)")
    ap.add_argument("--latency-seconds", type=float, default=2.0,
                    help="data seconds of the paced latency run (0: skip; default 2)")
    ap.add_argument("--kernel-repeats", type=int, default=40)
    args = ap.parse_args()
    y0 = yardstick_s()
    print(yardstick_line(y0) + "  [before]", flush=True)
    print(f"CPUs: {os.cpu_count()}; sinks on: MCAP (inputs + outputs, zstd) and Rerun (.rrd); "
          f"measured under whatever load this machine carries: compare ratios to the yardstick",
          flush=True)
    if "ukf" in args.trackers and args.kernel_repeats > 0:
        for line in time_propagation(args.kernel_repeats):
            print(line, flush=True)
    for rpm in (float(r) for r in args.rpms.split(",")):
        msgs, what = drive_messages(rpm, args.seconds)
        print(f"drive: {what}; {len(msgs)} messages; 10 kHz accelerometers in 10 ms blocks",
              flush=True)
        for kind in args.trackers.split(","):
            for th in ([int(t) for t in args.threads.split(",")] if kind == "ukf" else [None]):
                if th is not None:
                    parallel_kernels.configure(threads=th)
                for sinks in args.sinks.split(","):
                    # this machine's speed moves within minutes (x0.6-1.7 seen within one
                    # run): each figure with the yardstick timed right around it
                    yb = yardstick_s()
                    line = bench_config(rpm, kind, sinks == "on", msgs, args)
                    ya = yardstick_s()
                    print(f"{line} [yardstick {yb * 1e3:.0f} / {ya * 1e3:.0f} ms before / "
                          "after]", flush=True)
    y1 = yardstick_s()
    print(yardstick_line(y1) + f"  [after; after/before x{y1 / y0:.2f}]", flush=True)


if __name__ == "__main__":
    main()
