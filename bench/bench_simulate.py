"""Benchmark of the physics core: real time and accuracy of ``simulate`` at 3500 rpm.

Prints, measured side by side in this run:
  (a) the real-time factor of the compiled stepper at its default step (25 us) on the paper's
      drive at 3500 rpm, and its dynamic transmission error against a tight reference (the
      same stepper at 0.5 us, itself checked against scipy DOP853 at rtol 1e-12 in the tests);
  (b) the same model integrated the way a user would first reach for: scipy solve_ivp (RK45)
      on the plain-Python right-hand side (the same source run with NUMBA_DISABLE_JIT=1, in a
      subprocess), at a tolerance that meets the same accuracy; and the speed ratio.

Usage: python bench/bench_simulate.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

RPM = 3500.0
RATE = 10000.0

BASELINE = r"""
import json, sys, time
import numpy as np
from scipy.integrate import solve_ivp
from twin.drives import Drive
from twin.model import build_model, A_DTE, N_AUX
from twin.params import song2025
from twin.simulation import segment_table
p = song2025(); m = build_model(p)
y0 = np.array(json.loads(sys.argv[1])); n = int(sys.argv[2]); rtol = float(sys.argv[3])
drive = Drive.from_params(p, 3500.0)
segs, _ = segment_table(drive, 0.0, n, 1e-4, 0.0)
dte = []
y = y0.copy()
evals = 0
t0 = time.perf_counter()
for seg in segs:  # the same piecewise-linear inputs, one sample period at a time
    def f(t, yy, seg=seg):
        return m.derivative(t, yy, seg)[0]
    sol = solve_ivp(f, (0.0, seg[0]), y, method="RK45", rtol=rtol, atol=rtol * 1e-6)
    evals += sol.nfev
    y = sol.y[:, -1]
    dte.append(float(m.derivative(seg[0], y, seg)[1][A_DTE]))
wall = time.perf_counter() - t0
print(json.dumps({"wall_s": wall, "dte": dte, "nfev": evals}))
"""


def run_stepper(model, drive, y0, n, h):
    from twin.integrate import run_segments
    from twin.model import N_AUX, N_STATE
    from twin.simulation import segment_table

    segs, _ = segment_table(drive, 0.0, n, 1.0 / RATE, 0.0)
    oa, os_, oc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
    y = y0.copy()
    t0 = time.perf_counter()
    steps = run_segments(y, segs, model.P, model.comp_p, model.comp_g, model.clearance_m, h,
                         oa, os_, oc)
    return time.perf_counter() - t0, oa, steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    args = ap.parse_args()
    print(__import__("yardstick").yardstick_line(), flush=True)  # fixed workload, this run

    from twin.drives import Drive
    from twin.model import A_DTE, build_model
    from twin.params import song2025
    from twin.simulation import simulate

    params = song2025()
    model = build_model(params)
    drive = Drive.from_params(params, RPM)
    print(f"model: {model.kind}, {RPM:g} rpm, Eq. 31-32 torques, accel clock {RATE:g} Hz, "
          f"default step {model.solver.max_step_s * 1e6:g} us")

    # settle once, then measure every method from the same state
    warm = simulate(model, drive, 0.01, settle_s=0.3)
    y0 = warm.state[-1].copy()
    n_acc = 500 if args.quick else 2000  # accuracy window: 50 or 200 ms
    t_ref, ref, _ = run_stepper(model, drive, y0, n_acc, 0.5e-6)
    peak = np.abs(ref[:, A_DTE]).max()
    t_def, out, steps = run_stepper(model, drive, y0, n_acc, model.solver.max_step_s)
    err_def = np.abs(out[:, A_DTE] - ref[:, A_DTE]).max() / peak
    t_50, out50, _ = run_stepper(model, drive, y0, n_acc, 50e-6)
    err_50 = np.abs(out50[:, A_DTE] - ref[:, A_DTE]).max() / peak

    # real time over a longer run (the simulate() path, as `twin simulate` runs it)
    dur = 1.0 if args.quick else 3.0
    res = simulate(model, drive, dur, settle_s=0.0, y0=y0)
    rtf = res.realtime_factor

    # baseline: scipy RK45 on the plain-Python right-hand side
    n_base = 20 if args.quick else 50
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    best = None
    for rtol in (1e-6, 1e-8):
        proc = subprocess.run([sys.executable, "-c", BASELINE, json.dumps(y0.tolist()),
                               str(n_base), repr(rtol)], capture_output=True, text=True,
                              env=env, check=True)
        b = json.loads(proc.stdout)
        err_b = np.abs(np.array(b["dte"]) - ref[:n_base, A_DTE]).max() / peak
        best = (rtol, b, err_b)
        if err_b < 1e-3:
            break
    rtol, b, err_b = best
    base_wall_per_s = b["wall_s"] / (n_base / RATE)
    ours_wall_per_s = res.wall_s / res.simulated_s

    print()
    print(f"{'method':<52}{'wall per data s':>16}{'x real time':>13}{'DTE err/peak':>14}")
    print(f"{'compiled RK4, 0.5 us (reference)':<52}{t_ref / (n_acc / RATE):>15.3f}s"
          f"{(n_acc / RATE) / t_ref:>13.2f}{0.0:>14.1e}")
    print(f"{'compiled RK4, 50 us, switching cuts':<52}{t_50 / (n_acc / RATE):>15.4f}s"
          f"{(n_acc / RATE) / t_50:>13.1f}{err_50:>14.2e}")
    print(f"{'compiled RK4, 25 us (default), switching cuts':<52}{ours_wall_per_s:>15.4f}s"
          f"{rtf:>13.1f}{err_def:>14.2e}")
    print(f"{f'scipy solve_ivp RK45 rtol={rtol:g}, plain Python RHS':<52}"
          f"{base_wall_per_s:>15.2f}s{1.0 / base_wall_per_s:>13.3f}{err_b:>14.2e}")
    print()
    print(f"(a) real-time factor of simulate at {RPM:g} rpm: {rtf:.1f}x "
          f"(target >= 20x) with DTE error {err_def:.1e} of peak (target <= 1e-3)")
    print(f"(b) speed-up over scipy RK45 on the plain-Python RHS: "
          f"{base_wall_per_s / ours_wall_per_s:.0f}x (target >= 100x); "
          f"{b['nfev'] / n_base:.0f} RHS evaluations per sample period")
    print(f"    {steps / (n_acc / RATE):.0f} RK4 steps per data second at the default step")
    ok = rtf >= 20 and err_def <= 1e-3 and base_wall_per_s / ours_wall_per_s >= 100
    print("PASS" if ok else "BELOW TARGET")
    return 0


if __name__ == "__main__":
    sys.exit(main())
