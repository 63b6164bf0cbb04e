"""Benchmark of the UKF virtual sensor against the simulated plant.

For each scenario (true bearing clearance, drive, optional model mismatch) the plant streams
its samples; the estimator (twin/estimator.py, the defaults of EstimatorTuning unless told
otherwise) starts from the prior clearance at the static equilibrium under the first torques.
Printed per scenario: clearance error after 2 s, 2-sigma coverage of the truth afterwards,
the filter's own clearance at the end (what it would publish where it holds the prior: tooth
rattle, a model that misses the plant),
RMS error of the dynamic centre distance against the plant's truth with the mean reported std
and the fraction of |error| < 2 std, health flags, and the real-time factor (data time over the
wall time of the estimator's work plus a logging stand-in, measured in the same run), the
cost of one predict/update cycle, the estimated parameters (factor on the twin's nominal value
and relative std), and the fixed yardstick (bench/yardstick.py) before and after the runs.

    python bench/bench_estimator.py            # the full list (several minutes)
    python bench/bench_estimator.py --quick    # two short scenarios
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np
from yardstick import yardstick_line

from twin.drives import Drive
from twin.estimator import I_THETA, VirtualSensor
from twin.estimator_kernels import PARAMETER_COLUMNS, RATIO_PARAMETERS
from twin.estimator_sensor import ANGLE_PARAMETERS
from twin.estimator_tuning import EstimatorTuning
from twin.model import build_model
from twin.params import song2025
from twin.plant import Plant
from twin.sensors import SensorModel
from twin.signals import AccelBlock, TruthState
from twin.simulation import segment_table

SETTLE_S = 0.5


@dataclasses.dataclass
class Scenario:
    name: str
    clearance_m: float
    drive: Drive
    duration_s: float
    mismatch: bool = False
    plant_changes: dict = dataclasses.field(default_factory=dict)
    """Relative factors on the plant's parameters (dotted names), e.g. K_b x 1.05."""
    noise_m_per_s2: float = 0.1
    sensor: dict = dataclasses.field(default_factory=dict)
    """The plant's accelerometer faults (``twin.sensors.SensorModel`` fields; the twin
    assumes ideal sensors)."""


def scenarios(quick: bool) -> list[Scenario]:
    p = song2025()
    const = {rpm: Drive.from_params(p, speed_rpm=rpm) for rpm in (1000.0, 3500.0)}
    runup = Drive.from_params(p, speed_rpm=1000.0, to_speed_rpm=3500.0, ramp_start_s=0.5,
                              ramp_end_s=3.5)
    if quick:
        return [Scenario("c=20um 1000rpm", 20e-6, const[1000.0], 3.0),
                Scenario("c=5um 3500rpm", 5e-6, const[3500.0], 3.0)]
    out = []
    for c in (5e-6, 10e-6, 20e-6, 30e-6):
        for rpm, d in const.items():
            out.append(Scenario(f"c={c * 1e6:g}um {rpm:g}rpm", c, d, 4.0))
        out.append(Scenario(f"c={c * 1e6:g}um run-up", c, runup, 4.0))
    out.append(Scenario("mismatch c=20um 1000rpm", 20e-6, const[1000.0], 4.0, True))
    out.append(Scenario("mismatch c=20um 3500rpm", 20e-6, const[3500.0], 4.0, True))
    return out


KB = "bearing.hertz_constant_N_per_m1p5"
SUP = ("driven_support.stiffness_x_N_per_m", "driven_support.stiffness_y_N_per_m")
DAMP = "gears.mesh_damping_ratio"


def mismatch_scenarios(duration_s: float = 4.0) -> list[Scenario]:
    """The plant differs from the twin (issue 11's table, 3500 rpm, true clearance 17 um)."""
    d = Drive.from_params(song2025(), speed_rpm=3500.0)
    c = 17e-6
    cases: list[tuple[str, dict, float]] = [("nominal", {}, 0.1)]
    for f in (0.95, 1.05, 0.8, 1.25):
        cases.append((f"K_b x{f:g}", {KB: f}, 0.1))
    for f in (0.8, 1.2):
        cases.append((f"support x{f:g}", dict.fromkeys(SUP, f), 0.1))
    for f in (0.7, 1.3):
        cases.append((f"damping x{f:g}", {DAMP: f}, 0.1))
    cases.append(("K_b x1.1 damp x1.2 sup x0.9 n0.2", {KB: 1.1, DAMP: 1.2,
                                                      **dict.fromkeys(SUP, 0.9)}, 0.2))
    for n in (0.3, 1.0):
        cases.append((f"noise {n:g}", {}, n))
    out = [Scenario(name, c, d, duration_s, plant_changes=ch, noise_m_per_s2=n)
           for name, ch, n in cases]
    faults = {"accel gain x0.97": {"gain": (0.97,) * 4},
              "accel gain x1.05": {"gain": (1.05,) * 4},
              "accel axes turned 2 deg": {"misalignment_deg": (2.0, 2.0)},
              "accel axes turned 3/-1 deg": {"misalignment_deg": (3.0, -1.0)}}
    return out + [Scenario(n, c, d, duration_s, sensor=f) for n, f in faults.items()]


SHORT = {"hertz_constant": "K_b", "support_stiffness": "k_s", "support_anisotropy": "kx/ky",
         "mesh_damping": "c_m", "ste_amplitude": "e_a", "bearing_damping": "c_b",
         "support_damping": "c_s", "sensor_gain": "gain"}
"""Short names of the parameters in the printed rows."""


def speed_scenarios(duration_s: float = 4.0) -> list[Scenario]:
    """Plant == model over the speed range, run-ups, load steps and light load."""
    p = song2025()
    out = [Scenario(f"c=17um {rpm:g}rpm", 17e-6, Drive.from_params(p, speed_rpm=rpm),
                    duration_s)
           for rpm in (300.0, 1000.0, 3500.0, 4000.0, 4500.0, 5000.0, 6000.0)]
    out.append(Scenario("c=8um 6000rpm", 8e-6, Drive.from_params(p, speed_rpm=6000.0),
                        duration_s))
    out.append(Scenario("c=17um run-up 300-6000", 17e-6, Drive.from_params(
        p, speed_rpm=300.0, to_speed_rpm=6000.0, ramp_start_s=0.5, ramp_end_s=3.5), duration_s))
    out.append(Scenario("c=17um load steps 3500", 17e-6, Drive.from_params(
        p, speed_rpm=3500.0, load_steps=((1.5, 150.0), (2.5, -250.0))), duration_s))
    light = dataclasses.replace(Drive.from_params(p, speed_rpm=3500.0), input_torque_mean_Nm=20.0,
                                load_torque_mean_Nm=20.0, input_torque_amplitude_Nm=10.0,
                                load_torque_amplitude_Nm=10.0)
    out.append(Scenario("c=17um light load 3500", 17e-6, light, duration_s))
    return out


def plant_params(sc: Scenario):
    p = song2025().replace(**{"bearing.clearance_m": sc.clearance_m})
    if sc.mismatch:
        g, s = p.gears, p.driven_support
        p = p.replace(**{"gears.mesh_damping_ratio": g.mesh_damping_ratio * 1.1,
                         "driven_support.stiffness_x_N_per_m": s.stiffness_x_N_per_m * 1.1,
                         "driven_support.stiffness_y_N_per_m": s.stiffness_y_N_per_m * 1.1})
    changes = {}
    for key, factor in sc.plant_changes.items():
        group, name = key.split(".", 1)
        changes[key] = getattr(getattr(p, group), name) * factor
    return p.replace(**changes) if changes else p


def run(sc: Scenario, tuning: EstimatorTuning, model=None, seed: int = 1,
        trace: bool = False) -> dict:
    """Stream the plant into the estimator; score it."""
    twin_params = song2025()
    model = build_model(twin_params) if model is None else model
    plant = Plant(plant_params(sc), sc.drive, seed=seed, settle_s=SETTLE_S,
                  accel_noise_rms_m_per_s2=sc.noise_m_per_s2,
                  sensor_model=SensorModel(**sc.sensor))
    dt = 1e-4
    # the plant's nominal angle at data time 0 (its settling starts at angle 0): the estimator
    # starts there, so that sample k ends its k-th segment and its update cycles end on the
    # truth's grid
    _, phi = segment_table(sc.drive, -SETTLE_S, int(round(SETTLE_S / dt)), dt, 0.0)
    t_in0, t_l0 = sc.drive.torques_Nm(np.array([0.0]), np.array([phi]))
    est = VirtualSensor.from_params(twin_params, float(t_in0[0]), float(t_l0[0]), model=model,
                                    tuning=tuning)
    truth: dict[int, TruthState] = {}
    rows = []
    k_next = 1
    wall = 0.0
    log: list = []
    for s in plant.samples(sc.duration_s):
        if isinstance(s, TruthState):
            truth[s.t_ns] = s
        elif isinstance(s, AccelBlock):
            t_ns, acc = s.times_ns(), s.samples
            if t_ns[0] == 0:  # sample 0 is the starting state itself
                t_ns, acc = t_ns[1:], acc[1:]
            n = t_ns.size
            k0 = int(round(t_ns[0] * 1e-9 / dt))
            if k0 != k_next:
                raise RuntimeError("accelerometer blocks out of step")
            segs, phi = segment_table(sc.drive, (k0 - 1) * dt, n, dt, phi)
            t0 = time.perf_counter()
            out = est.process(segs, t_ns, acc)
            # logging stand-in: what a sink would encode per state and estimate
            log.append(json.dumps([dataclasses.asdict(st) for st in out.states]))
            log.append(json.dumps(dataclasses.asdict(out.estimate)))
            if len(log) > 100:
                log.clear()
            wall += time.perf_counter() - t0
            k_next = k0 + n
            if trace and t_ns[-1] % 50_000_000 == 0:
                e = out.estimate
                print(f"  t {t_ns[-1] * 1e-9:5.2f} c {e.bearing_clearance_m * 1e6:7.3f} "
                      f"+- {e.bearing_clearance_std_m * 1e6:6.3f} L {e.center_distance_m:.7f}"
                      f"+-{e.center_distance_std_m * 1e6:.3f}um nis {e.nis:.2f} {e.health} "
                      f"R {e.accel_noise_std_m_per_s2:.3f} " + " ".join(
                          f"{k[:10]} {v:.4g}" for k, (v, _) in est.parameter_estimates().items()))
            for e in est.cycle_estimates:
                rows.append((e.t_ns, e.center_distance_m, e.center_distance_std_m,
                             e.bearing_clearance_m, e.bearing_clearance_std_m, e.health,
                             e.nis))
    # score at every cycle's estimate
    t = np.array([r[0] for r in rows]) * 1e-9
    c_hat = np.array([r[3] for r in rows])
    c_std = np.array([r[4] for r in rows])
    health = [r[5] for r in rows]
    t_score = 2.0 if sc.duration_s > 2.5 else 0.5 * sc.duration_s  # short runs: second half
    after = t >= t_score
    c_true = sc.clearance_m
    # centre distance where the plant has a truth sample
    l_err = np.array([r[1] - truth[r[0]].center_distance_m for r in rows
                      if r[0] in truth and r[0] * 1e-9 >= t_score])
    l_std = np.array([r[2] for r in rows if r[0] in truth and r[0] * 1e-9 >= t_score])
    i2 = int(np.searchsorted(t, t_score))
    return {
        "scenario": sc.name,
        "clearance_true_um": c_true * 1e6,
        "clearance_at_2s_um": float(c_hat[min(i2, len(c_hat) - 1)]) * 1e6,
        "clearance_final_um": float(c_hat[-1]) * 1e6,
        "clearance_max_err_after_2s_um": float(np.max(np.abs(c_hat[after] - c_true))) * 1e6,
        "clearance_2sigma_coverage": float(np.mean(np.abs(c_hat[after] - c_true)
                                                   <= 2 * c_std[after])),
        "clearance_std_final_um": float(c_std[-1]) * 1e6,
        "centre_distance_rms_err_um": float(np.sqrt(np.mean(l_err ** 2))) * 1e6,
        "centre_distance_mean_std_um": float(np.mean(l_std)) * 1e6,
        "centre_distance_2sigma_coverage": float(np.mean(np.abs(l_err) <= 2 * l_std)),
        "health_after_2s": {h: health[i2:].count(h) for h in sorted(set(health[i2:]))},
        # honesty: estimates after t_score that read ok while more than 2 sigma off
        "ok_but_off": float(np.mean([
            h == "ok" and (abs(r[3] - c_true) > 2 * r[4] or abs(
                r[1] - truth[r[0]].center_distance_m) > 2 * r[2])
            for r, h in zip(rows, health, strict=True)
            if r[0] in truth and r[0] * 1e-9 >= t_score] or [0.0])),
        # the filter's own (lognormal median and std of ln c): where the twin publishes the
        # prior (rattle, a model that misses the plant) this is what it would have said
        "clearance_filter_final_um": float(est.clearances_of(est.ukf.x[None, I_THETA])[0]) * 1e6,
        "clearance_filter_ln_std": math.sqrt(max(float(est.ukf.P[I_THETA, I_THETA]), 0.0)),
        "nis_final": float(rows[-1][6]),
        "noise_std": float(est.last_estimate.accel_noise_std_m_per_s2 or 0.0),
        # factors on the nominal values with relative stds; the sensor turns in degrees
        "parameters": {k: ((math.degrees(v), math.degrees(s)) if k in ANGLE_PARAMETERS else
                           (v / (est.model.P[PARAMETER_COLUMNS[k][0]]
                                 if k in PARAMETER_COLUMNS and k not in RATIO_PARAMETERS
                                 else 1.0), s / v))
                       for k, (v, s) in est.parameter_estimates().items()},
        "cycle_ms": 1e3 * wall / max(1, len(rows)),
        "updates": est.counters.updates,
        "rejected": est.counters.rejected_updates,
        "recoveries": est.counters.recoveries,
        "realtime_factor": sc.duration_s / wall,
        "predict_share": est.counters.predict_wall_s / wall,
    }


class JsonSink:
    """Logging stand-in for the loop: encodes every output sample as JSON, as a sink would."""

    def __init__(self) -> None:
        self.n = 0

    def write(self, batch) -> None:
        for x in batch.states + batch.estimates + batch.statuses:
            json.dumps(dataclasses.asdict(x))
            self.n += 1

    def close(self) -> None:
        pass


def run_loop(rpm: float, clearance_m: float, duration_s: float, tuning: EstimatorTuning,
             model=None) -> dict:
    """The whole live loop (twin.loop.TwinLoop: segments from the speed and torque streams,
    the estimator, JSON sinks) on recorded plant samples; real time = data / wall time.

    The loop starts its nominal angle at 0 one sample before its first block, while the model
    depends on the absolute shaft angle (tooth phase of the STE, torque phase, and the ball
    positions through the cage, Eq. 22). The plant's settling is therefore chosen as a whole
    number of turns that also brings the balls back by whole ball pitches (67 turns for
    Table 2's bearing), plus one sample, so that both angles agree."""
    from twin.loop import IterSource, TwinLoop

    drive = Drive.from_params(song2025(), speed_rpm=rpm)
    balls = song2025().bearing.n_balls * song2025().bearing.cage_speed_ratio

    def whole(x: float) -> bool:
        return abs(x - round(x)) < 1e-9

    turns = next((n for n in range(1, 100000) if whole(n * 6e5 / rpm) and whole(n * balls)),
                 None)
    if turns is None:
        raise ValueError(f"{rpm} rpm: no whole number of turns is a whole number of samples")
    settle = turns * 60.0 / rpm + 1e-4
    p = song2025().replace(**{"bearing.clearance_m": clearance_m})
    plant = Plant(p, drive, seed=3, settle_s=settle)
    items = list(plant.samples(duration_s))
    twin_params = song2025()
    model = build_model(twin_params) if model is None else model
    t_in, t_load = drive.torques_Nm(np.array([0.0]), np.array([0.0]))
    est = VirtualSensor.from_params(twin_params, float(t_in[0]), float(t_load[0]), model=model,
                                    tuning=tuning)
    sink = JsonSink()
    loop = TwinLoop(est, [sink])
    t0 = time.perf_counter()
    summ = loop.run(IterSource(items))
    wall = time.perf_counter() - t0
    e = summ.last_estimate
    return {"data_s": summ.duration_s, "wall_s": wall, "rt_wall": summ.duration_s / wall,
            "rt_processing": summ.realtime_factor, "sink_samples": sink.n,
            "clearance_um": e.bearing_clearance_m * 1e6,
            "clearance_std_um": e.bearing_clearance_std_m * 1e6, "health": e.health}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two short scenarios")
    ap.add_argument("--mismatch", action="store_true",
                    help="the plant differs from the twin (issue 11's cases) instead")
    ap.add_argument("--speeds", action="store_true",
                    help="plant == model from 300 to 6000 rpm, run-up, load steps, light load")
    ap.add_argument("--only", default="",
                    help="run scenarios whose name contains this (comma: any of these)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override an EstimatorTuning field (repeatable)")
    ap.add_argument("--duration", type=float, default=0.0, help="override the durations, s")
    ap.add_argument("--trace", action="store_true", help="print the clearance every 0.05 s")
    ap.add_argument("--loop", action="store_true",
                    help="also time the whole live loop (twin.loop) at 3500 rpm")
    args = ap.parse_args(argv)
    print(yardstick_line(), flush=True)
    changes = {}
    for item in args.set:
        k, v = item.split("=", 1)
        default = getattr(EstimatorTuning(), k)
        if isinstance(default, bool):
            changes[k] = v.strip().lower() in ("1", "true", "yes", "on")
        else:
            changes[k] = type(default)(v) if not isinstance(default, str) else v
    tuning = dataclasses.replace(EstimatorTuning(), **changes)
    print("tuning:", {f.name: getattr(tuning, f.name) for f in dataclasses.fields(tuning)
                      if f.name in changes} or "defaults")
    model = build_model(song2025())
    results = []
    if args.mismatch:
        chosen = mismatch_scenarios()
    elif args.speeds:
        chosen = speed_scenarios()
    else:
        chosen = scenarios(args.quick)
    for sc in chosen:
        if args.only and not any(o in sc.name for o in args.only.split(",")):
            continue
        if args.duration:
            sc.duration_s = args.duration
        r = run(sc, tuning, model, trace=args.trace)
        results.append(r)
        print(f"{r['scenario']:32s} c@2s {r['clearance_at_2s_um']:6.2f} um "
              f"(true {r['clearance_true_um']:g}) final {r['clearance_final_um']:6.2f}"
              f"+-{r['clearance_std_final_um']:.2f} maxerr>2s "
              f"{r['clearance_max_err_after_2s_um']:5.2f} cov2s "
              f"{r['clearance_2sigma_coverage']:.2f} (filter's own "
              f"{r['clearance_filter_final_um']:.2f} um, ln std "
              f"{r['clearance_filter_ln_std']:.3f}) | L rms "
              f"{r['centre_distance_rms_err_um']:.3f} um std "
              f"{r['centre_distance_mean_std_um']:.3f} cov2s "
              f"{r['centre_distance_2sigma_coverage']:.2f} | nis {r['nis_final']:.1f} "
              f"R {r['noise_std']:.3f} "
              f"{r['health_after_2s']} ok-but-off {r['ok_but_off']:.0%} "
              f"rej {r['rejected']}/{r['updates']} | "
              f"RT x{r['realtime_factor']:.2f} (predict {r['predict_share']:.0%}, "
              f"{r['cycle_ms']:.2f} ms/cycle) | "
              + " ".join(f"{k.removeprefix('sensor_')[:7]} {v:.2f}+-{s:.2f} deg"
                         if k in ANGLE_PARAMETERS else f"{SHORT.get(k, k)} x{v:.3f}+-{s:.1%}"
                         for k, (v, s) in r["parameters"].items()),
              flush=True)
    if args.loop:
        r = run_loop(3500.0, 20e-6, args.duration or 3.0, tuning, model)
        print(f"whole loop 3500rpm c=20um: {r['data_s']:.2f} s of data in {r['wall_s']:.2f} s "
              f"wall: RT x{r['rt_wall']:.2f} (loop's processing RT x{r['rt_processing']:.2f}); "
              f"{r['sink_samples']} samples to the JSON sink; final clearance "
              f"{r['clearance_um']:.2f}+-{r['clearance_std_um']:.2f} um, {r['health']}",
              flush=True)
    print(yardstick_line(), flush=True)
    ok = [math.isfinite(r["realtime_factor"]) for r in results]
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main())
