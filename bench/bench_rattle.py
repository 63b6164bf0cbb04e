"""Benchmark: how predictable the vibration is, speed by speed (why the virtual sensor cannot
follow tooth rattle).

For each speed, the plant's model (song2025, clearance 17 um) settles for 0.5 s at a 5 us
step; from that one state it is then integrated for ``--seconds`` at 5, 12.5 and 50 us steps
(the plant's, the filter's reference and its sigma points' steps). Where the motion is
regular the three end within a fraction of a micrometre; where the teeth separate and rattle
(6000 rpm, light load) they end tens to hundreds of micrometres apart: no model-based filter
can then predict the gear centres to the 0.1 um the virtual sensor needs between updates.
Also: the share of samples with the teeth separated, and how far the plant's accelerations at
5 us are from those at 2.5 us (its own convergence: small where the motion is predictable).
Also printed: RK4 steps per sample at the sigma points' step (the stepper's cost), and the
fixed yardstick (bench/yardstick.py) before and after.

Usage: python bench/bench_rattle.py [--rpms 1000,3500,6000] [--seconds 0.1] [--light-load]
[--set GROUP.FIELD=VALUE ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from yardstick import yardstick_line  # noqa: E402

from twin.drives import Drive  # noqa: E402
from twin.integrate import run_segments  # noqa: E402
from twin.layout import A_FLANK, FLANK_NONE, N_AUX, N_STATE  # noqa: E402
from twin.model import build_model  # noqa: E402
from twin.params import song2025  # noqa: E402
from twin.simulation import segment_table, static_equilibrium  # noqa: E402

DT_S = 1e-4
STEPS_S = (5e-6, 12.5e-6, 50e-6)
HALF_PLANT_STEP_S = 2.5e-6


def spread(rpm: float, seconds: float, light: bool, changes: dict | None = None) -> dict:
    """End positions (um) from one settled state at each step, and the steps per sample;
    ``changes``: parameters that differ from song2025 (dotted names, SI)."""
    c = 17e-6
    p = song2025().replace(**{"bearing.clearance_m": c, **(changes or {})})
    m = build_model(p)
    d = Drive.from_params(p, speed_rpm=rpm)
    if light:
        d = dataclasses.replace(d, input_torque_mean_Nm=20.0, load_torque_mean_Nm=20.0,
                                input_torque_amplitude_Nm=10.0, load_torque_amplitude_Nm=10.0)
    y = static_equilibrium(m, d.input_torque_mean_Nm, d.load_torque_mean_Nm)

    def run(y0, t0, n, phi, h, out=None):
        segs, phi_end = segment_table(d, t0, n, DT_S, phi)
        k = segs.shape[0]
        y1 = y0.copy()
        aux = np.empty((k, N_AUX))
        acc = np.empty((k, 4))
        steps = run_segments(y1, segs, m.P, m.comp_p, m.comp_g, c, h, aux,
                             np.empty((k, N_STATE)), acc)
        if out is not None:
            out[h] = (aux, acc)
        return y1, phi_end, steps / k

    y_set, phi, _ = run(y, 0.0, int(0.5 / DT_S), 0.0, STEPS_S[0])
    n = int(round(seconds / DT_S))
    ends, cost, series = [], [], {}
    for h in (*STEPS_S, HALF_PLANT_STEP_S):
        y_end, _, per_sample = run(y_set, 0.5, n, phi, h, series)
        ends.append(y_end[:4] * 1e6)
        cost.append(per_sample)
    ends = np.array(ends[:len(STEPS_S)])
    aux5, acc5 = series[STEPS_S[0]]
    # the plant's step against half of it: how far its own accelerations are from converged
    acc_gap = np.abs(acc5 - series[HALF_PLANT_STEP_S][1]).max(axis=1)
    return {"ends_um": ends, "spread_um": float(np.max(np.ptp(ends, axis=0))),
            "steps_per_sample": cost[len(STEPS_S) - 1],
            "separated": float(np.mean(aux5[:, A_FLANK] == FLANK_NONE)),
            "acc_gap_m_per_s2": float(acc_gap.max())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpms", default="1000,3500,6000")
    ap.add_argument("--seconds", type=float, default=0.1)
    ap.add_argument("--light-load", action="store_true",
                    help="20 N m mean torques (the teeth separate at any speed)")
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.FIELD=VALUE",
                    help="a parameter that differs from song2025 (repeatable), e.g. "
                         "gears.ste_amplitude_m=25e-6")
    args = ap.parse_args(argv)
    try:
        changes = {k: float(v) for k, v in (a.split("=", 1) for a in args.set)}
    except ValueError:
        ap.error("--set takes GROUP.FIELD=NUMBER")
    print(yardstick_line() + "  [before]", flush=True)
    for rpm in (float(r) for r in args.rpms.split(",")):
        r = spread(rpm, args.seconds, args.light_load, changes)
        x = ", ".join(f"{h * 1e6:g} us: {e[0]:8.2f}" for h, e in zip(STEPS_S, r["ends_um"],
                                                                      strict=True))
        print(f"{rpm:6.0f} rpm{' light load' if args.light_load else ''}: after "
              f"{args.seconds:g} s, x_p at {x} um; largest spread over x_p..y_g "
              f"{r['spread_um']:.3g} um; teeth separated {r['separated']:.0%} of the "
              f"samples; 5 vs 2.5 us accelerations up to {r['acc_gap_m_per_s2']:.3g} m/s^2 "
              f"apart; {r['steps_per_sample']:.2f} RK4 steps per sample at 50 us", flush=True)
    print(yardstick_line() + "  [after]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
