"""Benchmark: how predictable the vibration is, speed by speed (why the virtual sensor cannot
follow tooth rattle).

For each speed, the plant's model (song2025, clearance 17 um) settles for 0.5 s at a 5 us
step; from that one state it is then integrated for ``--seconds`` at 5, 12.5 and 50 us steps
(the plant's, the filter's reference and its sigma points' steps). Where the motion is
regular the three end within a fraction of a micrometre; where the teeth separate and rattle
(6000 rpm, light load) they end tens to hundreds of micrometres apart: no model-based filter
can then predict the gear centres to the 0.1 um the virtual sensor needs across its 10 ms
cycle. ``--horizons STARTS`` shows over which horizon it still can: from STARTS states along
the plant's trajectory, the gap of the 2.5 us (the plant's own uncertainty), 8.3 us (the
reference's) and 100 us (the points') runs to the plant's 5 us run after 1, 2, 5 and 10 ms,
and the growth rate of a 1 nm offset.
Also: the share of samples with the teeth separated, and how far the plant's accelerations at
5 us are from those at 2.5 us (its own convergence: small where the motion is predictable).
Also printed: RK4 steps per sample at the sigma points' step (the stepper's cost), and the
fixed yardstick (bench/yardstick.py) before and after.

Usage: python bench/bench_rattle.py [--rpms 1000,3500,6000] [--seconds 0.1] [--light-load]
[--set GROUP.FIELD=VALUE ...] [--horizons STARTS]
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


class _Plant:
    """The plant's model (song2025, clearance 17 um, ``changes`` applied) at ``rpm``, its
    static equilibrium under the first torques, and runs of it at any step."""

    def __init__(self, rpm: float, light: bool, changes: dict | None) -> None:
        self.c = 17e-6
        p = song2025().replace(**{"bearing.clearance_m": self.c, **(changes or {})})
        self.m = build_model(p)
        d = Drive.from_params(p, speed_rpm=rpm)
        if light:
            d = dataclasses.replace(d, input_torque_mean_Nm=20.0, load_torque_mean_Nm=20.0,
                                    input_torque_amplitude_Nm=10.0,
                                    load_torque_amplitude_Nm=10.0)
        self.d = d
        self.y0 = static_equilibrium(self.m, d.input_torque_mean_Nm, d.load_torque_mean_Nm)

    def run(self, y0, t0, n, phi, h):
        """``n`` samples from state ``y0`` at time ``t0`` and angle ``phi`` at step ``h``:
        (end state, end angle, states, aux, accelerations per sample, RK4 steps per sample)."""
        segs, phi_end = segment_table(self.d, t0, n, DT_S, phi)
        k = segs.shape[0]
        y1 = y0.copy()
        states, aux, acc = np.empty((k, N_STATE)), np.empty((k, N_AUX)), np.empty((k, 4))
        m = self.m
        steps = run_segments(y1, segs, m.P, m.comp_p, m.comp_g, self.c, h, aux, states, acc)
        return y1, phi_end, states, aux, acc, steps / k


def spread(rpm: float, seconds: float, light: bool, changes: dict | None = None) -> dict:
    """End positions (um) from one settled state at each step, and the steps per sample;
    ``changes``: parameters that differ from song2025 (dotted names, SI)."""
    plant = _Plant(rpm, light, changes)
    y = plant.y0

    def run(y0, t0, n, phi, h, out=None):
        y1, phi_end, _, aux, acc, per_sample = plant.run(y0, t0, n, phi, h)
        if out is not None:
            out[h] = (aux, acc)
        return y1, phi_end, per_sample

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


HORIZONS_S = (1e-3, 2e-3, 5e-3, 10e-3)
"""Prediction horizons of ``horizons``: 10 ms is the filter's cycle (100 samples)."""


def horizons(rpm: float, starts: int, light: bool, changes: dict | None = None,
             steps_s: tuple[float, ...] = (HALF_PLANT_STEP_S, 1e-4 / 12, 1e-4)) -> dict:
    """How far ahead the plant can be predicted at all: from ``starts`` states 10 ms apart
    along its own trajectory (5 us step, after 0.5 s of settling), each ``steps_s`` run
    against the plant's 5 us run over ``HORIZONS_S``; the gear centres' largest gap (m),
    median and largest over the starts, per step and horizon. At half the plant's step the
    gap is the plant's own numerical uncertainty: a filter cannot be asked to predict a
    cycle closer than that. Also the growth rate (1/s) of a 1 nm offset of x_p over 30 ms
    (a finite-time Lyapunov exponent: negative where the vibration forgets a disturbance)."""
    plant = _Plant(rpm, light, changes)

    def run(y0, t0, n, phi, h):
        y1, phi_end, states, *_ = plant.run(y0, t0, n, phi, h)
        return y1, phi_end, states[:, :4]

    y_t, phi, _ = run(plant.y0, 0.0, int(0.5 / DT_S), 0.0, STEPS_S[0])
    t, n = 0.5, int(round(max(HORIZONS_S) / DT_S))
    at = [int(round(hz / DT_S)) - 1 for hz in HORIZONS_S]
    gaps = {h: [] for h in steps_s}
    y_lyap = None
    for _ in range(starts):
        y_next, phi_next, truth = run(y_t, t, n, phi, STEPS_S[0])
        for h in steps_s:
            gap = np.abs(run(y_t, t, n, phi, h)[2] - truth).max(axis=1)
            gaps[h].append(gap[at])
        if y_lyap is None:
            y_lyap = (y_t.copy(), t, phi)
        y_t, phi, t = y_next, phi_next, t + n * DT_S
    y0, t0, phi0 = y_lyap
    n_l = int(round(0.03 / DT_S))
    base = run(y0, t0, n_l, phi0, HALF_PLANT_STEP_S)[2]
    offset = y0.copy()
    offset[0] += 1e-9
    sep = np.abs(run(offset, t0, n_l, phi0, HALF_PLANT_STEP_S)[2] - base).max(axis=1)
    tt = np.arange(1, n_l + 1) * DT_S
    use = (tt > 1e-3) & (sep > 0.0)
    rate = float(np.polyfit(tt[use], np.log(sep[use]), 1)[0]) if use.sum() > 2 else 0.0
    return {"gap_median_m": {h: np.median(g, axis=0) for h, g in gaps.items()},
            "gap_max_m": {h: np.max(g, axis=0) for h, g in gaps.items()},
            "growth_per_s": rate}


def print_horizons(rpm: float, r: dict, light: bool) -> None:
    hz = "/".join(f"{h * 1e3:g}" for h in HORIZONS_S)
    print(f"{rpm:6.0f} rpm{' light load' if light else ''}: 1 nm grows at "
          f"{r['growth_per_s']:+.0f} /s; gap to the plant's 5 us run after {hz} ms, "
          "median (largest) over the starts:", flush=True)
    for h, med in r["gap_median_m"].items():
        big = r["gap_max_m"][h]
        cells = ", ".join(f"{a * 1e9:.3g} ({b * 1e9:.3g})" for a, b in zip(med, big,
                                                                           strict=True))
        print(f"    at {h * 1e6:5.2f} us: {cells} nm", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpms", default="1000,3500,6000")
    ap.add_argument("--seconds", type=float, default=0.1)
    ap.add_argument("--light-load", action="store_true",
                    help="20 N m mean torques (the teeth separate at any speed)")
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.FIELD=VALUE",
                    help="a parameter that differs from song2025 (repeatable), e.g. "
                         "gears.ste_amplitude_m=25e-6")
    ap.add_argument("--horizons", type=int, default=0, metavar="STARTS",
                    help="instead: the gap to the plant's own run over one filter cycle, "
                         "from STARTS states along its trajectory (see horizons)")
    args = ap.parse_args(argv)
    try:
        changes = {k: float(v) for k, v in (a.split("=", 1) for a in args.set)}
    except ValueError:
        ap.error("--set takes GROUP.FIELD=NUMBER")
    print(yardstick_line() + "  [before]", flush=True)
    for rpm in (float(r) for r in args.rpms.split(",")):
        if args.horizons:
            print_horizons(rpm, horizons(rpm, args.horizons, args.light_load, changes),
                           args.light_load)
            continue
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
