"""``twin simulate``: run the model offline on the paper's drive and summarise the response."""

from __future__ import annotations

import argparse
import math

import numpy as np

from twin import __version__
from twin.drives import Drive
from twin.model import ACOEF, BCOEF, build_model
from twin.params import load_parameters
from twin.signals import TwinState
from twin.simulation import SimulationResult, amplitude_spectrum, simulate, spectral_peaks

from . import CliError
from .common import Progress, add_parameters_arg, bounded_float, check_output_path, print_json
from .common import speed_rpm as speed_rpm_type
from .views import VIEW_RATE_HZ, GearFrame, log_gear_frames

# quantity in the summary -> (result column, factor to the reported unit)
SUMMARY = {
    "center_distance_m": ("center_distance_m", 1.0),
    "pressure_angle_deg": ("pressure_angle_rad", 180.0 / math.pi),
    "deflection_angle_deg": ("deflection_angle_rad", 180.0 / math.pi),
    "contact_ratio": ("contact_ratio", 1.0),
    "half_backlash_m": ("half_backlash_m", 1.0),
    "dte_m": ("dte_m", 1.0),
    "mesh_stiffness_N_per_m": ("mesh_stiffness_N_per_m", 1.0),
    "mesh_force_N": ("mesh_force_N", 1.0),
    "x_p_m": ("x_p_m", 1.0),
    "y_p_m": ("y_p_m", 1.0),
}


DURATION_S = (0.0, 3600.0)
SETTLE_S = (0.0, 60.0)
SAMPLE_RATE_HZ = (100.0, 1e6)
MAX_STEP_US = (0.1, 100.0)
CLEARANCE_UM = (0.0, 1000.0)
MAX_KEPT_SAMPLES = 2_000_000
"""Kept samples (duration x sample rate) held in memory, about 270 bytes each: 0.55 GB
(200 s at 10 kHz)."""


LABELS = {
    "center_distance_m": "centre distance", "pressure_angle_deg": "pressure angle",
    "deflection_angle_deg": "deflection angle", "contact_ratio": "contact ratio",
    "half_backlash_m": "half backlash", "dte_m": "DTE", "mesh_stiffness_N_per_m": "TVMS",
    "mesh_force_N": "mesh force", "x_p_m": "x_p", "y_p_m": "y_p",
}


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="run the gear-bearing model offline",
                       description="Integrate the 6-DOF gear-bearing model (Song et al. 2025) "
                                   "at constant speed with the paper's fluctuating torques "
                                   "(Eq. 31-32) and summarise the dynamic meshing parameters.")
    p.add_argument("--speed-rpm", type=speed_rpm_type, default=None,
                   help="driving gear speed (default: the parameter set's, 1000 rpm)")
    p.add_argument("--duration-s", type=bounded_float(*DURATION_S), default=1.0,
                   help=f"kept data time in (0, {DURATION_S[1]:g}] s (default 1 s); duration x "
                        f"sample rate at most {MAX_KEPT_SAMPLES:.0e} samples (memory)")
    p.add_argument("--settle-s", type=bounded_float(*SETTLE_S, low_inclusive=True),
                   default=0.3,
                   help=f"discarded start-up in [0, {SETTLE_S[1]:g}] s (default 0.3 s)")
    p.add_argument("--bearing-clearance-um",
                   type=bounded_float(*CLEARANCE_UM, low_inclusive=True,
                                      high_inclusive=False), default=None,
                   help="driving bearing's initial clearance in [0, 1000) um (default: "
                        "parameter set, 10 um)")
    p.add_argument("--model", choices=("dynamic", "classic"), default="dynamic",
                   help="dynamic meshing parameters (the paper's model) or the classic Eq. 30")
    p.add_argument("--sample-rate-hz", type=bounded_float(*SAMPLE_RATE_HZ, low_inclusive=True),
                   default=10000.0,
                   help=f"output sample rate in [{SAMPLE_RATE_HZ[0]:g}, {SAMPLE_RATE_HZ[1]:g}] Hz "
                        "(default 10 kHz)")
    p.add_argument("--max-step-us", type=bounded_float(*MAX_STEP_US, low_inclusive=True),
                   default=None,
                   help=f"largest RK4 step in [{MAX_STEP_US[0]:g}, {MAX_STEP_US[1]:g}] us "
                        "(default: parameter set, 25 us)")
    p.add_argument("--steady-torque", action="store_true",
                   help="drop the torque fluctuations of Eq. 31-32")
    add_parameters_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.add_argument("--mcap", metavar="FILE.mcap", help="also write the states to MCAP")
    p.add_argument("--rrd", metavar="FILE.rrd", help="also write the states to a Rerun file")


def summarise(result: SimulationResult) -> dict:
    out: dict = {
        "speed_rpm": result.speed_rpm,
        "duration_s": result.duration_s,
        "model": result.model_kind,
        "realtime_factor": result.realtime_factor,
        "sample_rate_hz": result.sample_rate_hz,
        "rk4_steps": result.rk4_steps,
    }
    for key, (column, factor) in SUMMARY.items():
        x = result[column] * factor
        out[key] = {"mean": float(x.mean()), "min": float(x.min()), "max": float(x.max()),
                    "std": float(x.std())}
    spec = {}
    for key, column in (("mesh_stiffness", "mesh_stiffness_N_per_m"), ("x_p", "x_p_m")):
        f, a = amplitude_spectrum(result[column], result.sample_rate_hz)
        spec[key] = [[fr, am] for fr, am in spectral_peaks(f, a, 10)]
    out["spectrum"] = spec
    out["spectrum_resolution_hz"] = result.sample_rate_hz / result.t_s.size
    return out


def twin_states(result: SimulationResult, clearance_m: float) -> list[TwinState]:
    t_ns = np.round(result.t_s * 1e9).astype(np.int64)
    cols = {name: result[name] for name in (
        "center_distance_m", "deflection_angle_rad", "pressure_angle_rad", "contact_ratio",
        "half_backlash_m", "dte_m", "mesh_stiffness_N_per_m", "mesh_force_N", "x_p_m", "y_p_m",
        "x_g_m", "y_g_m")}
    return [TwinState(t_ns=int(t_ns[i]), bearing_clearance_m=clearance_m,
                      **{k: float(v[i]) for k, v in cols.items()}) for i in range(t_ns.size)]


def gear_frames(result: SimulationResult, drive: Drive) -> list[GearFrame]:
    """Frames of the gear view at VIEW_RATE_HZ; the nominal angle integrated from the drive's
    start, on the sample grid, as simulate() integrates it."""
    n_total = int(round(result.simulated_s * result.sample_rate_hz))
    grid = np.arange(n_total + 1) / result.sample_rate_hz
    phi = drive.sample(grid)[1][n_total + 1 - result.t_s.size:]
    every = max(1, int(round(result.sample_rate_hz / VIEW_RATE_HZ)))
    return [GearFrame(int(round(result.t_s[i] * 1e9)), result.state[i, :5].copy(),
                      float(phi[i]), float(result["pressure_angle_rad"][i]),
                      float(result["deflection_angle_rad"][i]))
            for i in range(0, result.t_s.size, every)]


def write_outputs(result: SimulationResult, params, args: argparse.Namespace, model,
                  drive: Drive) -> None:
    clearance = params.bearing.clearance_m
    if args.mcap:
        from bridges.mcap_io import McapWriter

        meta = {"command": "twin simulate", "model": result.model_kind,
                "speed_rpm": repr(result.speed_rpm), "version": __version__}
        with McapWriter(args.mcap, metadata=meta,
                        attachments={"parameters.json": params.to_json().encode()}) as w:
            for s in twin_states(result, clearance):
                w.write(s)
    if args.rrd:
        from bridges.rerun_log import RerunLogger, simulate_blueprint

        t_ns = np.round(result.t_s * 1e9).astype(np.int64)
        with RerunLogger(rrd_path=args.rrd, blueprint=simulate_blueprint(("x_p",))) as log:
            log.log_batch(t_ns, {f"twin/{k}": result[k] for k in (
                "center_distance_m", "pressure_angle_rad", "contact_ratio", "half_backlash_m",
                "dte_m", "mesh_stiffness_N_per_m", "mesh_force_N", "deflection_angle_rad",
                "x_p_m", "y_p_m")})
            log.log_batch(t_ns, {f"sensors/{k}": result[k] for k in
                                 ("a_xp", "a_yp", "a_xg", "a_yg")})
            f, a = amplitude_spectrum(result["x_p_m"], result.sample_rate_hz)
            log.log_spectrum("/spectrum/x_p", f, a, int(t_ns[-1]))
            log_gear_frames(log, gear_frames(result, drive), params, model.P[ACOEF],
                            model.P[BCOEF])


def check_arguments(args: argparse.Namespace) -> None:
    """What the argument types cannot check alone: memory, and the output files."""
    kept = args.duration_s * args.sample_rate_hz
    if kept > MAX_KEPT_SAMPLES:
        raise CliError(f"--duration-s {args.duration_s:g} at --sample-rate-hz "
                       f"{args.sample_rate_hz:g} keeps {kept:.3g} samples, more than "
                       f"{MAX_KEPT_SAMPLES:.0e} (shorten the run or lower the rate)")
    check_output_path(args.mcap, "--mcap")
    check_output_path(args.rrd, "--rrd")


def run(args: argparse.Namespace) -> int:
    check_arguments(args)
    params = load_parameters(args.parameters)
    changes: dict = {}
    if args.bearing_clearance_um is not None:
        changes["bearing.clearance_m"] = args.bearing_clearance_um * 1e-6
    max_step_s = None if args.max_step_us is None else args.max_step_us * 1e-6
    if changes:
        params = params.replace(**changes)
    speed = params.loads.speed_rpm if args.speed_rpm is None else args.speed_rpm
    model = build_model(params, args.model)
    drive = Drive.from_params(params, speed, fluctuating=not args.steady_torque)
    long_run = args.duration_s + args.settle_s > 2.0
    progress = Progress("simulate", enabled=None if long_run else False)
    result = simulate(model, drive, args.duration_s, settle_s=args.settle_s,
                      sample_rate_hz=args.sample_rate_hz, max_step_s=max_step_s,
                      progress=progress)
    summary = summarise(result)
    write_outputs(result, params, args, model, drive)
    if args.json:
        print_json(summary)
        return 0
    print(f"twin simulate: {summary['model']} model, {speed:g} rpm, "
          f"{summary['duration_s']:g} s kept after {args.settle_s:g} s settling, "
          f"bearing clearance {params.bearing.clearance_m * 1e6:g} um")
    print(f"  {summary['rk4_steps']} RK4 steps, {summary['realtime_factor']:.1f}x real time")
    units = {"center_distance_m": (1e3, "mm"), "half_backlash_m": (1e6, "um"),
             "dte_m": (1e6, "um"), "x_p_m": (1e6, "um"), "y_p_m": (1e6, "um"),
             "mesh_stiffness_N_per_m": (1e-8, "1e8 N/m"), "mesh_force_N": (1.0, "N"),
             "pressure_angle_deg": (1.0, "deg"), "deflection_angle_deg": (1.0, "deg"),
             "contact_ratio": (1.0, "")}
    print(f"  {'quantity':<24}{'mean':>14}{'min':>14}{'max':>14}{'std':>14}  unit")
    for key in SUMMARY:
        f, unit = units[key]
        st = summary[key]
        name = LABELS[key]
        print(f"  {name:<24}" + "".join(f"{st[c] * f:>14.6g}" for c in ("mean", "min", "max",
                                                                          "std")) + f"  {unit}")
    res = summary["spectrum_resolution_hz"]
    for key, label in (("mesh_stiffness", "TVMS"), ("x_p", "x_p")):
        peaks = ", ".join(f"{fr:.2f} Hz" for fr, _ in summary["spectrum"][key][:6])
        print(f"  largest lines of {label} (resolution {res:.2f} Hz): {peaks}")
    for path in (args.mcap, args.rrd):
        if path:
            print(f"  wrote {path}")
    return 0
