"""Benchmark: logging does not hold the loop back.

Prints, measured side by side in this run, the cost per simulated second of
  (a) the simulation itself: simulate() of 1 s at 3500 rpm with 25 us RK4 steps on the 10 kHz
      sample clock (the baseline, the model work the loop must do anyway);
  (b) MCAP logging (bridges.mcap_io.McapWriter, JSON, zstd, small chunks, timed flush) of one
      second of the twin's outputs: /twin/state at 1 kHz, /twin/estimate at 100 Hz,
      /twin/status at 10 Hz, and the inputs passed through: 100 accelerometer blocks of
      100 x 4 samples, /drive/speed and /drive/torque at 1 kHz each;
  (c) Rerun logging (bridges.rerun_log.RerunLogger to an .rrd file) of the same samples in 10 Hz
      batches, as the loop sends them: the time spent in the calls (what blocks the loop) and
      the time to the end of the final flush (the background encoding included);
and the ratios of (b) and (c) to (a). Best of several repeats (the machine is shared).

Usage: python bench/bench_logging.py [--seconds N] [--repeats R]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np

from bridges.mcap_io import McapWriter
from bridges.rerun_log import RerunLogger
from twin.drives import Drive
from twin.model import build_model
from twin.params import song2025
from twin.signals import (
    ACCEL_CHANNELS,
    AccelBlock,
    Estimate,
    SpeedSample,
    Status,
    TorqueSample,
    TwinState,
)
from twin.simulation import simulate

RPM = 3500.0
ACCEL_RATE_HZ = 10000.0


def simulation_cost(model, drive, repeats: int) -> tuple[float, object]:
    """Best wall time of simulate() over 1 s of data (after one warm-up for the JIT)."""
    simulate(model, drive, 0.01, sample_rate_hz=ACCEL_RATE_HZ, max_step_s=25e-6)
    best, result = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = simulate(model, drive, 1.0, sample_rate_hz=ACCEL_RATE_HZ, max_step_s=25e-6)
        best = min(best, time.perf_counter() - t0)
    return best, result


def workload(result, seconds: int) -> list[list[object]]:
    """The twin's outputs for ``seconds`` of data, grouped in 100 ms batches (time order)."""
    rng = np.random.default_rng(0)
    n_acc = result.t_s.size  # 1 s at 10 kHz; repeated for longer workloads
    batches: list[list[object]] = []
    for sec in range(seconds):
        base_ns = sec * 1_000_000_000
        for b in range(10):
            batch: list[object] = []
            for j in range(10):  # ten 10 ms accelerometer blocks per 100 ms
                blk = b * 10 + j
                lo = blk * 100 % n_acc
                t0_ns = base_ns + blk * 10_000_000
                batch.append(AccelBlock(t0_ns=t0_ns, rate_hz=ACCEL_RATE_HZ,
                                        channels=ACCEL_CHANNELS,
                                        samples=result.acc[lo:lo + 100] + rng.normal(
                                            0, 0.1, (100, 4))))
                for m in range(10):  # 1 kHz speed, torque and twin state
                    k = (blk * 10 + m) * 10 % n_acc
                    t_ns = t0_ns + m * 1_000_000
                    batch.append(SpeedSample(t_ns=t_ns, speed_rpm=RPM))
                    batch.append(TorqueSample(t_ns=t_ns, input_torque_Nm=300.0 + m,
                                              load_torque_Nm=300.0 - m))
                    batch.append(TwinState(
                        t_ns=t_ns, center_distance_m=float(result["center_distance_m"][k]),
                        deflection_angle_rad=float(result["deflection_angle_rad"][k]),
                        pressure_angle_rad=float(result["pressure_angle_rad"][k]),
                        contact_ratio=float(result["contact_ratio"][k]),
                        half_backlash_m=float(result["half_backlash_m"][k]),
                        dte_m=float(result["dte_m"][k]),
                        mesh_stiffness_N_per_m=float(result["mesh_stiffness_N_per_m"][k]),
                        mesh_force_N=float(result["mesh_force_N"][k]),
                        x_p_m=float(result["x_p_m"][k]), y_p_m=float(result["y_p_m"][k]),
                        x_g_m=float(result["x_g_m"][k]), y_g_m=float(result["y_g_m"][k]),
                        bearing_clearance_m=1e-5))
                t_ns = t0_ns + 9_000_000  # ~100 Hz estimate
                batch.append(Estimate(
                    t_ns=t_ns, center_distance_m=0.2002, center_distance_std_m=2e-6,
                    bearing_clearance_m=1.1e-5, bearing_clearance_std_m=1e-6,
                    pressure_angle_rad=0.352, pressure_angle_std_rad=1e-4,
                    contact_ratio=1.53, contact_ratio_std=1e-3, half_backlash_m=1.2e-4,
                    half_backlash_std_m=2e-6, mesh_force_N=8000.0, mesh_force_std_N=50.0,
                    nis=4.0 + float(rng.normal()), health="ok"))
            batch.append(Status(t_ns=base_ns + b * 100_000_000 + 99_000_000, state="running",
                                realtime_factor=5.0, lag_s=0.01, accepted=1000 * b,
                                rejected=0, rejected_by_reason={}))
            batches.append(batch)
    return batches


def mcap_cost(batches: list[list[object]], directory: str) -> float:
    path = os.path.join(directory, "bench.mcap")
    t0 = time.perf_counter()
    with McapWriter(path, metadata={"bench": "logging"}) as writer:
        for batch in batches:
            for sample in batch:
                writer.write(sample)
    return time.perf_counter() - t0


def rerun_cost(batches: list[list[object]], directory: str) -> tuple[float, float]:
    path = os.path.join(directory, "bench.rrd")
    logger = RerunLogger(rrd_path=path)
    in_calls = 0.0
    t_start = time.perf_counter()
    try:
        for batch in batches:
            t0 = time.perf_counter()
            logger.log_samples(batch)
            in_calls += time.perf_counter() - t0
    finally:
        logger.close()  # flushes: the background encoding and writing are done after this
    return in_calls, time.perf_counter() - t_start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=int, default=3, help="simulated seconds of outputs")
    ap.add_argument("--repeats", type=int, default=3, help="repeats (best is kept)")
    args = ap.parse_args()
    print(__import__("yardstick").yardstick_line(), flush=True)  # fixed workload, this run
    if args.seconds < 1 or args.repeats < 1:
        ap.error("--seconds and --repeats must be at least 1")
    params = song2025()
    model = build_model(params)
    drive = Drive.from_params(params, RPM)
    print(f"bench_logging: cost per simulated second, {RPM:g} rpm, best of {args.repeats}",
          flush=True)
    t_sim, result = simulation_cost(model, drive, args.repeats)
    batches = workload(result, args.seconds)
    n_msgs = sum(len(b) for b in batches) / args.seconds
    t_mcap = t_rr_calls = t_rr_total = math.inf
    with tempfile.TemporaryDirectory() as tmp:
        mcap_cost(batches[:2], tmp)  # warm-up (codec plans, imports)
        rerun_cost(batches[:2], tmp)
        for i in range(args.repeats):
            t_mcap = min(t_mcap, mcap_cost(batches, tmp) / args.seconds)
            calls, total = rerun_cost(batches, tmp)
            t_rr_calls = min(t_rr_calls, calls / args.seconds)
            t_rr_total = min(t_rr_total, total / args.seconds)
            print(f"  repeat {i + 1}/{args.repeats} done", flush=True)
        mcap_bytes = os.path.getsize(os.path.join(tmp, "bench.mcap")) / args.seconds
    print(f"  outputs per simulated second: {n_msgs:.0f} messages (1000 state, 100 estimate, "
          "10 status, 100 accel blocks of 100x4, 1000 speed, 1000 torque)")
    rows = [
        ("simulate() 1 s, 25 us RK4 steps (baseline)", t_sim),
        ("MCAP write (JSON, zstd) ", t_mcap),
        ("Rerun log_samples, time in calls", t_rr_calls),
        ("Rerun incl. final flush", t_rr_total),
        ("MCAP + Rerun (calls)", t_mcap + t_rr_calls),
    ]
    print(f"  {'work':<46}{'wall s / data s':>16}{'x simulate':>12}{'% of real time':>16}")
    for name, t in rows:
        print(f"  {name:<46}{t:>16.4f}{t / t_sim:>12.2f}{100 * t:>15.1f}%")
    print(f"  MCAP size: {mcap_bytes / 1e6:.2f} MB per simulated second")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
