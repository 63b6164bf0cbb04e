"""``twin calibrate DRIVE.mcap --known-clearance-um C --out params.json``: fit the twin's
uncertain parameters to a drive recorded while the bearing clearance was known (the
commissioning workflow; method in twin/calibrate.py). The output is a parameter file for
``--parameters`` of ``twin run``, ``replay`` and ``demo`` holding the fitted values; beside it
PARAMS.calibration.json (values with std, fit quality, residual spectrum bands, and the
fitted ``sensor_corrections`` that those commands undo on the accelerometer samples, see
twin/sensor_correction.py) and PARAMS.residual.png (the residual spectrum against the
measured one). Then the fitted twin replays the drive and must find the known clearance
(``--check``, exit status 1 when it does not)."""

from __future__ import annotations

import argparse
import json
import math
import os
import warnings

from twin.calibration_knobs import DEFAULT_FIT, GROUPS, KNOBS, from_study, resolve
from twin.estimator_tuning import EstimatorTuning
from twin.estimator_tuning_overrides import tuning_changes
from twin.json_values import jsonable
from twin.params import load_parameters

from . import CliError
from .common import (
    add_parameters_arg,
    add_tuning_args,
    check_output_path,
    load_sensor_correction,
    load_tuning,
    positive_float,
    print_json,
)


def recommended_from_summary(summary: dict) -> list[str] | None:
    """The list to fit from ``twin study identifiability``'s summary.json: its
    ``recommended.calibrate`` (the study's names, mapped to knobs), or a plain list under
    ``recommended``; None when it has neither."""
    rec = summary.get("recommended")
    if isinstance(rec, dict):
        rec = rec.get("calibrate")
    if isinstance(rec, list) and rec:
        return from_study([str(n) for n in rec])
    return None


def add_parser(sub) -> None:
    names = ", ".join(sorted(set(KNOBS) | set(GROUPS)))
    p = sub.add_parser(
        "calibrate", help="fit uncertain parameters to a drive at a known clearance",
        description="Fit the twin's uncertain parameters (batch least squares of the model's "
                    "accelerations against the drive's, scipy.optimize.least_squares) to a "
                    "drive recorded while the bearing clearance was known, and write a "
                    "parameter file for --parameters with the values, their std and the fit "
                    "quality.")
    p.add_argument("file", metavar="DRIVE.mcap", help="recorded drive (twin record, twin run)")
    p.add_argument("--known-clearance-um", type=float, required=True, metavar="C",
                   help="the driving bearing's clearance during the drive, [0, 1000) um")
    p.add_argument("--out", required=True, metavar="PARAMS.json", help="parameter file to write")
    p.add_argument("--fit", nargs="+", action="extend", default=None, metavar="NAME",
                   help=f"parameters to fit (default: the identifiability study's "
                        f"recommendation with --study-summary, else {' '.join(DEFAULT_FIT)}); "
                        f"one of {names}")
    p.add_argument("--study-summary", metavar="SUMMARY.json", default=None,
                   help="summary.json of 'twin study identifiability': fit its recommended "
                        "list when --fit is not given")
    add_parameters_arg(p)
    add_tuning_args(p)  # the check's UKF twin: monitor with the same settings
    p.add_argument("--max-step-us", type=positive_float, default=5.0,
                   help="RK4 step of the fitted model (default 5 us)")
    p.add_argument("--skip-s", type=positive_float, default=0.2,
                   help="start-up left out of the fit (default 0.2 s)")
    p.add_argument("--max-evaluations", type=int, default=40,
                   help="bound on the optimiser's residual evaluations (default 40)")
    p.add_argument("--multistart-fits", type=int, default=2, metavar="N",
                   help="fits run from the N best of the screened start points (gravity "
                        "direction a quarter turn apart, K_b and STE amplitude x1.25^-2 ... "
                        "x1.25^2; default 2)")
    p.add_argument("--figure", action=argparse.BooleanOptionalAction, default=True,
                   help="write the residual spectrum as PNG next to --out (default on)")
    p.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                   help="replay the drive through the UKF twin with the fitted parameters "
                        "and check that it finds the known clearance (default on); exit "
                        "status 1 when it does not (the files are still written, their "
                        "record says why)")
    p.add_argument("--json", action="store_true", help="print the fit summary as JSON")


def _names_to_fit(args: argparse.Namespace) -> list[str]:
    if args.fit:
        return list(args.fit)
    if args.study_summary:
        try:
            with open(args.study_summary, encoding="utf-8") as fh:
                summary = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise CliError(f"cannot read --study-summary {args.study_summary}: {exc}") from None
        names = recommended_from_summary(summary) if isinstance(summary, dict) else None
        if not names:
            raise CliError(f"{args.study_summary} has no recommended.calibrate list")
        return names
    return list(DEFAULT_FIT)


def figure_path(out: str) -> str:
    root, _ = os.path.splitext(out)
    return root + ".residual.png"


def record_path(out: str) -> str:
    """The calibration's record beside the parameter file: PARAMS.calibration.json."""
    from twin.sensor_correction import calibration_path

    return calibration_path(out)


CHECK_TOLERANCE_M = 0.5e-6
"""Beyond 2 sigma, how far the fitted twin's clearance may end from the known one."""
CHECK_OK_SHARE = 0.5
"""Least share of ``ok`` health over the drive's second half. Not the last estimate's
alone: a K_b x1.25 plant's fit (bench_mismatch) found 9.996 +- 0.155 um of 10 and was
``ok`` most of the drive, but ``degraded`` at its end, and failed."""


def check_fit(drive_path: str, params_path: str, clearance_m: float,
              with_corrections: bool, tuning=None) -> dict:
    """Replay the commissioning drive through the UKF twin with the fitted parameters (and
    their sensor corrections): a fit that explains the drive lets the twin find the known
    clearance; a fit gone to another minimum (K_b x0.8 in bench_mismatch: gravity at 51
    degrees, gains and turns off) does not, and says so here rather than in the monitoring
    weeks later. A fit right at this clearance that fails at another is not caught."""
    from twin.api import replay

    out = replay(drive_path, load_parameters(params_path),
                 sensor_corrections=record_path(params_path) if with_corrections else None,
                 tuning=tuning)
    est = out.estimates
    c, c_std = est["bearing_clearance_m"][-1], est["bearing_clearance_std_m"][-1]
    health = est["health"][-1]
    late = [str(h) for h in est["health"][len(est["health"]) // 2:]]
    ok_share = late.count("ok") / max(1, len(late))
    err = c - clearance_m
    passed = abs(err) <= 2.0 * c_std + CHECK_TOLERANCE_M and ok_share >= CHECK_OK_SHARE
    return {"clearance_m": float(c), "clearance_std_m": float(c_std),
            "error_m": float(err), "health": str(health), "ok_share": float(ok_share),
            "passed": bool(passed),
            "tuning": {} if tuning is None else tuning_changes(tuning),
            "criterion": f"|error| <= 2 std + {CHECK_TOLERANCE_M * 1e6:g} um at the end and "
                         f"health ok at least {CHECK_OK_SHARE:.0%} of the drive's second half, "
                         "UKF twin with the fitted parameters"}


def _write_record(out: str, record: dict) -> None:
    with open(record_path(out), "w", encoding="utf-8") as fh:
        json.dump(jsonable(record), fh, indent=2, sort_keys=True, allow_nan=False)
        fh.write("\n")


def _print_summary(args: argparse.Namespace, drive, result, fig: str | None, prior,
                   check: dict | None) -> None:
    """The text report of a fit: values, residuals, files written, warnings, the check."""
    print(f"twin calibrate: {args.file}: {drive.duration_s:.2f} s at a known clearance of "
          f"{args.known_clearance_um:g} um; {result.iterations} iterations, "
          f"{result.evaluations} model runs, {result.wall_s:.1f} s ({result.status})")
    for name, f in result.fitted.items():
        if not math.isfinite(f["std"]):
            print(f"  {name} = {f['value']:.6g} {f['unit']} (std not known)")
            continue
        rel = f" ({f['std'] / abs(f['value']) * 100:.2g} %)" if f["value"] else ""
        print(f"  {name} = {f['value']:.6g} +/- {f['std']:.3g} {f['unit']}{rel}")
    rms = ", ".join(f"{c} {v:.3g}" for c, v in result.residual_rms_m_per_s2.items())
    nom = ", ".join(f"{c} {v:.3g}" for c, v in result.nominal_residual_rms_m_per_s2.items())
    print(f"  residual RMS (m/s^2): {rms}; before the fit: {nom}")
    if result.sensor:
        print(f"  sensor corrections: recorded as sensor_corrections in {record_path(args.out)}"
              f"; twin run/replay/demo --parameters {args.out} undo them on the samples")
    print(f"  wrote {args.out}, {record_path(args.out)}" + (f" and {fig}" if fig else ""))
    if not result.follows_drive:
        shares = ", ".join(f"{c} {v:.2f}" for c, v in result.summary()["explained_share"].items())
        print(f"  warning: the fitted model does not follow this drive (share of each channel's "
              f"power it explains: {shares}; good fits 0.9999+), so its values mean nothing "
              "and their std is not known: the teeth separate and rattle at this speed or "
              "load? Commission at a moderate speed and load (docs/known-limits.md)")
    elif not all(math.isfinite(f["std"]) for f in result.fitted.values()):
        print("  warning: some parameters are not identifiable from this drive (std not finite)")
    if prior is not None and not result.sensor:
        print(f"  warning: the sensor corrections beside --parameters {args.parameters} "
              f"({prior.describe()}) are not carried into {args.out}: the fit reads the raw "
              "drive; fit the sensor.* knobs again with the others")
    from twin.calibration_quality import HIGH_BAND_SHARE, LOWPASS_SUSPECT_RATIO

    ratios = result.high_band_power_ratio()
    low = {c: r for c, r in ratios.items() if r < LOWPASS_SUSPECT_RATIO}  # NaN: never
    if low and result.follows_drive:  # a model that misses the drive misses its spectrum too
        shares = ", ".join(f"{c} {r:.0%}" for c, r in low.items())
        print(f"  warning: above {HIGH_BAND_SHARE * result.sample_rate_hz:.0f} Hz the samples "
              f"hold {shares} of the share of power the fitted model puts there: they look "
              "low-passed (an anti-alias filter?), and the twin models unfiltered samples "
              "(docs/known-limits.md, \"Anti-aliased accelerometers\")")
    if check is not None:
        verdict = "passed" if check["passed"] else "FAILED"
        print(f"  check {verdict}: the fitted twin finds {check['clearance_m'] * 1e6:.2f} +/- "
              f"{check['clearance_std_m'] * 1e6:.2f} um (known {args.known_clearance_um:g}), "
              f"health ok {check['ok_share']:.0%} of the second half"
              + ("" if check["passed"] else
                                             "; do not monitor with this fit"))


def run(args: argparse.Namespace) -> int:
    from twin.calibrate import (
        FitSettings,
        calibrate,
        calibration_record,
        check_clearance_um,
        collect_drive,
    )

    clearance_m = check_clearance_um(args.known_clearance_um)
    tuning = load_tuning(args)
    knobs = resolve(_names_to_fit(args))
    if args.max_evaluations < 2:
        raise CliError("--max-evaluations must be at least 2")
    if args.multistart_fits < 1:
        raise CliError("--multistart-fits must be at least 1")
    base = load_parameters(args.parameters)
    prior = load_sensor_correction(args.parameters)
    check_output_path(args.out, "--out")
    if not os.path.isfile(args.file):
        raise CliError(f"no such file: {args.file}")

    from bridges.mcap_io import NotMcapError
    from bridges.sources import McapSource

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            source = McapSource(args.file)
        except (FileNotFoundError, NotMcapError) as exc:
            raise CliError(str(exc)) from None
    try:
        drive = collect_drive(source)
    finally:
        source.close()
    settings = FitSettings(max_step_s=args.max_step_us * 1e-6, skip_s=args.skip_s,
                           presettle_s=EstimatorTuning().presettle_s,
                           max_nfev=args.max_evaluations,
                           multistart_fits=args.multistart_fits)
    result = calibrate(drive, base, clearance_m, knobs, settings)
    record = calibration_record(result, args.file, clearance_m, [k.name for k in knobs])
    record["parameter_file"] = os.path.basename(args.out)
    with open(args.out, "w", encoding="utf-8") as fh:
        fh.write(result.params.to_json() + "\n")
    _write_record(args.out, record)
    check = None
    if args.check:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check = check_fit(args.file, args.out, clearance_m, bool(result.sensor), tuning)
        record["check"] = check
        _write_record(args.out, record)
    status = 1 if check is not None and not check["passed"] else 0
    fig = None
    if args.figure:
        from twin.calibration_figure import residual_spectrum_figure

        fig = residual_spectrum_figure(result, figure_path(args.out))
    if args.json:
        print_json({**result.summary(), **({"check": check} if check else {})})
        return status
    _print_summary(args, drive, result, fig, prior, check)
    return status
