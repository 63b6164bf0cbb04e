"""Benchmark: the virtual sensor on a plant that is not its model, before and after calibration.

For each case the plant differs from the twin's ``song2025`` model (``twin record --set ...``,
noise, sensor faults, speed, profile). A 4 s monitoring drive at a true clearance of 17 um
(unless the case says otherwise) is replayed through the twin's loop with the UKF virtual
sensor, uncalibrated; then a separate 2 s commissioning drive of the same plant (another seed,
known clearance 10 um, constant 3500 rpm: the open-loop model must follow the plant, which it
does not at 6000 rpm) is fitted with ``twin calibrate`` and the monitoring drive is replayed
again with the calibrated parameter file. Per run it prints:

* the clearance at the end with its sigma, and its truth;
* the time until the clearance stays within 1 um of the truth, with a sigma below 1 um;
* 2-sigma coverage of clearance and centre distance after the first second;
* the centre distance RMS error (after the first second);
* health: fractions ok / degraded / recovering, and whether health was not ``ok`` whenever
  the clearance or centre distance was off by more than 2 sigma ("honest", with the share of
  estimates that broke it);
* wall time of the case beside the yardstick (bench/yardstick.py) measured in the same run.

Cases run in parallel processes (``--jobs``), each in its own temporary directory, through the
Python API (``twin.cli.main`` for record and calibrate; the replay's own tracker and loop with
an in-memory sink, so that no estimate is lost to a file encoder). Sensor-fault cases need the
plant's sensor model flags on ``twin record``; without them they are listed as pending.

    python bench/bench_mismatch.py --quick --jobs 2
    python bench/bench_mismatch.py --jobs 2 --json bench_mismatch.json
    python bench/bench_mismatch.py --jobs 2 --uncalibrated-only   # no twin calibrate
    python bench/bench_mismatch.py --jobs 2 --uncalibrated-only --other-values  # 27 more
    python bench/bench_mismatch.py --jobs 2 --uncalibrated-only --more-values   # 22 more
    python bench/bench_mismatch.py --jobs 2 --markdown docs/bench_mismatch.md \
        --figure docs/bench_mismatch.png   # the table and a figure, as in docs/
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field

import numpy as np

from twin.params import song2025

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

_NOMINAL = song2025()  # the twin's model: each case scales its constants
KB = _NOMINAL.bearing.hertz_constant_N_per_m1p5
SUPPORT = _NOMINAL.driven_support.stiffness_x_N_per_m
XI_M = _NOMINAL.gears.mesh_damping_ratio
EA = _NOMINAL.gears.ste_amplitude_m
CB = _NOMINAL.bearing.damping_Ns_per_m
C_SUPPORT = _NOMINAL.driven_support.damping_x_Ns_per_m
TRUTH_RATE_HZ = 10_000.0
"""The monitoring drives' truth at the accelerometer rate (see ``score``)."""
CALIBRATION_FIT = (
    "bearing.hertz_constant", "driven_support.stiffness_x", "driven_support.stiffness_y",
    "gears.mesh_damping_ratio", "gears.ste_amplitude", "bearing.damping",
    "driven_support.damping", "gears.mass_eccentricity_pinion",
    "gears.mass_eccentricity_gear", "loads.gravity_direction", "gears.bore_radius",
    "sensor.gain", "sensor.rotation", "sensor.delay", "sensor.bias")
"""What the bench asks ``twin calibrate`` to fit: every physical knob a case varies that the
model can represent, plus the sensor map, so that a sensor fault does not bias the physics."""
COMMISSIONING = dict(profile="constant", speed_rpm=3500.0, duration_s=2.0, clearance_um=10.0,
                     seed=2)


def _kb(f: float) -> str:
    return f"bearing.hertz_constant_N_per_m1p5={KB * f:.6g}"


def _support(f: float) -> list[str]:
    return [f"driven_support.stiffness_{a}_N_per_m={SUPPORT * f:.6g}" for a in "xy"]


@dataclass
class Case:
    name: str
    sets: list[str] = field(default_factory=list)
    noise: float = 0.1
    speed_rpm: float = 3500.0
    profile: str = "constant"
    to_speed_rpm: float | None = None
    clearance_um: float = 17.0
    sensor_flags: list[str] = field(default_factory=list)
    """twin record sensor-model flags (pending when twin record lacks them)."""
    quick: bool = False


def cases() -> list[Case]:
    c = [Case("nothing", quick=True)]
    for f in (0.95, 1.05, 0.8, 1.25):
        c.append(Case(f"K_b x{f:g}", [_kb(f)], quick=f in (1.05, 1.25)))
    for f in (0.8, 1.2):
        c.append(Case(f"driven support x{f:g}", _support(f), quick=f == 1.2))
    c.append(Case("K_b x1.1, xi_m x1.2, support x0.9, noise 0.2",
                  [_kb(1.1), f"gears.mesh_damping_ratio={XI_M * 1.2:.6g}"] + _support(0.9),
                  noise=0.2, quick=True))
    c.append(Case("gravity +x", ["loads.gravity_direction_deg=0"]))
    c.append(Case("accel gain x1.05", sensor_flags=["--accel-gain", "1.05"]))
    c.append(Case("accel axes rotated 2 deg", sensor_flags=["--accel-misalignment-deg", "2"]))
    c.append(Case("accel one sample late", sensor_flags=["--accel-delay-us", "100"]))
    c.append(Case("mass eccentricity 20 um both",
                  ["gears.mass_eccentricity_pinion_m=2e-05",
                   "gears.mass_eccentricity_gear_m=2e-05"]))
    c.append(Case("noise 0.3", noise=0.3))
    c.append(Case("noise 1.0", noise=1.0))
    c.append(Case("nothing, 6000 rpm, 8 um", speed_rpm=6000.0, clearance_um=8.0))
    c.append(Case("nothing, 6000 rpm, 17 um", speed_rpm=6000.0))
    for f in (0.7, 1.3):
        c.append(Case(f"mesh damping x{f:g}", [f"gears.mesh_damping_ratio={XI_M * f:.6g}"]))
    c.append(Case("33 mm bore", ["gears.bore_radius_m=0.033"]))
    for f in (0.75, 1.25):
        c.append(Case(f"STE amplitude x{f:g}", [f"gears.ste_amplitude_m={EA * f:.6g}"]))
    for f in (0.5, 2.0):
        c.append(Case(f"bearing damping x{f:g}", [f"bearing.damping_Ns_per_m={CB * f:.6g}"]))
    c.append(Case("driven support damping x2",
                  [f"driven_support.damping_{a}_Ns_per_m={C_SUPPORT * 2:.6g}" for a in "xy"]))
    c.append(Case("run-up 1000-3500 rpm", speed_rpm=1000.0, profile="runup",
                  to_speed_rpm=3500.0))
    c.append(Case("load steps", profile="steps"))
    c.append(Case("accel offsets 0.5, -9.81, 2, 1", sensor_flags=["--accel-bias",
                                                                   "0.5,-9.81,2,1"]))
    c.append(Case("K_b x1.2, 300 rpm", [_kb(1.2)], speed_rpm=300.0))
    c.append(Case("driven support x0.8, 800 rpm", _support(0.8), speed_rpm=800.0))
    for axis, f in (("x", 0.6), ("y", 1.5)):  # a housing stiffer along one axis
        c.append(Case(f"driven support k_{axis} x{f:g}",
                      [f"driven_support.stiffness_{axis}_N_per_m={SUPPORT * f:.6g}"]))
    return c


def other_cases() -> list[Case]:
    """Plants with values no issue names (``--other-values``): is the filter honest beyond
    the list it was built against?"""
    c = []
    for f in (0.7, 1.4):
        c.append(Case(f"K_b x{f:g}", [_kb(f)]))
    for f in (0.65, 1.35):
        c.append(Case(f"driven support x{f:g}", _support(f)))
    for f in (0.5, 1.6):
        c.append(Case(f"mesh damping x{f:g}", [f"gears.mesh_damping_ratio={XI_M * f:.6g}"]))
    c.append(Case("noise 0.5", noise=0.5))
    c.append(Case("noise 2.0", noise=2.0))
    c.append(Case("clearance 8 um", clearance_um=8.0))
    c.append(Case("clearance 30 um", clearance_um=30.0))
    c.append(Case("nothing, 2000 rpm", speed_rpm=2000.0))
    c.append(Case("nothing, 4500 rpm", speed_rpm=4500.0))
    c.append(Case("nothing, 4000 rpm", speed_rpm=4000.0))
    c.append(Case("nothing, 5000 rpm", speed_rpm=5000.0))
    c.append(Case("nothing, 5500 rpm", speed_rpm=5500.0))
    c.append(Case("K_b x1.2, 4500 rpm", [_kb(1.2)], speed_rpm=4500.0))
    c.append(Case("run-up 3000-5000 rpm", speed_rpm=3000.0, profile="runup", to_speed_rpm=5000.0))
    c.append(Case("run-up 500-2500 rpm", speed_rpm=500.0, profile="runup", to_speed_rpm=2500.0))
    c.append(Case("K_b x0.9, support x1.15, STE x1.15, xi_m x0.8",
                  [_kb(0.9), f"gears.ste_amplitude_m={EA * 1.15:.6g}",
                   f"gears.mesh_damping_ratio={XI_M * 0.8:.6g}"] + _support(1.15)))
    c.append(Case("gravity 45 deg off", ["loads.gravity_direction_deg=-45"]))
    c.append(Case("accel gain x0.97", sensor_flags=["--accel-gain", "0.97"]))
    c.append(Case("eccentricity 10 um pinion", ["gears.mass_eccentricity_pinion_m=1e-05"]))
    c.append(Case("accel axes rotated -3 deg", sensor_flags=["--accel-misalignment-deg", "-3"]))
    c.append(Case("bearing damping x0.7, support damping x1.5",
                  [f"bearing.damping_Ns_per_m={CB * 0.7:.6g}"]
                  + [f"driven_support.damping_{a}_Ns_per_m={C_SUPPORT * 1.5:.6g}" for a in "xy"]))
    c.append(Case("STE amplitude x0.6", [f"gears.ste_amplitude_m={EA * 0.6:.6g}"]))
    c.append(Case("load steps, K_b x1.15", [_kb(1.15)], profile="steps"))
    c.append(Case("K_b x0.85, 1500 rpm", [_kb(0.85)], speed_rpm=1500.0))
    return c


def more_cases() -> list[Case]:
    """A third set (``--more-values``), named by neither the issue nor the lists above:
    parameters past their priors' 1-sigma, the quietest and noisiest sensors, the smallest and
    largest clearances, the speeds between the others, sensor faults larger than the prior
    allows, combinations at other speeds."""
    c = [Case(f"K_b x{f:g}", [_kb(f)]) for f in (0.6, 1.6)]
    c += [Case(f"driven support x{f:g}", _support(f)) for f in (0.5, 1.6)]
    c += [Case(f"noise {n:g}", noise=n) for n in (3.0, 0.03)]
    c += [Case(f"clearance {u:g} um", clearance_um=u) for u in (3.0, 50.0)]
    c += [Case(f"nothing, {r:g} rpm", speed_rpm=r) for r in (1200.0, 2500.0, 3000.0)]
    c.append(Case("accel gain x1.1", sensor_flags=["--accel-gain", "1.1"]))
    c.append(Case("accel axes rotated 5 deg", sensor_flags=["--accel-misalignment-deg", "5"]))
    c.append(Case("accel half a sample late", sensor_flags=["--accel-delay-us", "50"]))
    c.append(Case("STE amplitude x1.5", [f"gears.ste_amplitude_m={EA * 1.5:.6g}"]))
    c.append(Case("K_b x1.3, 1000 rpm", [_kb(1.3)], speed_rpm=1000.0))
    c.append(Case("gravity 10 deg off", ["loads.gravity_direction_deg=-80"]))
    c.append(Case("eccentricity 5 um gear", ["gears.mass_eccentricity_gear_m=5e-06"]))
    c.append(Case("run-up 2000-4000 rpm", speed_rpm=2000.0, profile="runup",
                  to_speed_rpm=4000.0))
    c.append(Case("load steps, 1500 rpm", speed_rpm=1500.0, profile="steps"))
    c.append(Case("support x0.8, K_b x1.2, 2000 rpm", _support(0.8) + [_kb(1.2)],
                  speed_rpm=2000.0))
    c.append(Case("clearance 25 um, 2500 rpm, K_b x0.9", [_kb(0.9)], speed_rpm=2500.0,
                  clearance_um=25.0))
    return c


# ----------------------------------------------------------------------------- one case


def _twin(argv: list[str], ok_codes: tuple[int, ...] = (0,)) -> str:
    """Run ``twin ARGV`` in this process; its stdout, or RuntimeError with its stderr."""
    from twin.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    if rc not in ok_codes:
        raise RuntimeError(f"twin {argv[0]} exited {rc}: {err.getvalue().strip()}")
    return out.getvalue()


def record_sensor_flags_supported(flags: list[str]) -> bool:
    """Whether ``twin record`` has the sensor flags (helper plant's sensor model)."""
    if not flags:
        return True
    from twin.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    rec = sub.choices["record"]
    known = {s for a in rec._actions for s in a.option_strings}
    return all(f in known for f in flags if f.startswith("--"))


def _record(case: Case, out: str, *, profile: str, speed: float, to_speed: float | None,
            duration: float, clearance_um: float, seed: int, truth_rate_hz: float = 1000.0
            ) -> None:
    argv = ["record", "--profile", profile, "--speed-rpm", f"{speed:g}", "--duration-s",
            f"{duration:g}", "--bearing-clearance-um", f"{clearance_um:g}", "--seed", str(seed),
            "--accel-noise-rms", f"{case.noise:g}", "--truth-rate-hz", f"{truth_rate_hz:g}",
            "--out", out, "--no-progress"]
    if to_speed is not None:
        argv += ["--to-speed-rpm", f"{to_speed:g}"]
    for s in case.sets:
        argv += ["--set", s]
    _twin(argv + case.sensor_flags)


class _Collect:
    """A loop sink that keeps every estimate in memory."""

    def __init__(self) -> None:
        self.estimates: list = []

    def write(self, batch) -> None:
        self.estimates.extend(batch.estimates)

    def close(self) -> None:
        pass


def replay(path: str, parameters: str) -> tuple[list, float]:
    """The estimates of ``twin replay PATH --parameters P`` (its tracker and loop), wall s."""
    from bridges.sources import McapSource
    from twin.cli.live import make_tracker
    from twin.loop import LoopConfig, TwinLoop
    from twin.params import load_parameters
    from twin.sensor_correction import SensorCorrection

    params = load_parameters(parameters)
    correction = SensorCorrection.for_parameters(parameters)  # as twin replay's "auto"
    sink = _Collect()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        TwinLoop(make_tracker(params, "ukf"), [sink], LoopConfig(),
                 accel_correction=correction).run(McapSource(path))
    return sink.estimates, time.perf_counter() - t0


def truth_of(path: str) -> dict[int, tuple[float, float]]:
    from bridges.mcap_io import read_samples

    return {s.t_ns: (s.bearing_clearance_m, s.center_distance_m)
            for s in read_samples(path, topics=["/truth/state"])}


def score(estimates: list, truth: dict[int, tuple[float, float]], t_start_ns: int) -> dict:
    """The figures of one replay against the recorded truth (module docstring)."""
    # a calibrated sensor delay re-stamps the blocks, so the estimates may fall between the
    # truth's instants (recorded at the accelerometer rate): the nearest one within half a
    # sample stands for it
    t_truth = np.array(sorted(truth))
    half_ns = 0.5e9 / TRUTH_RATE_HZ
    rows = []
    for e in estimates:
        k = int(np.clip(np.searchsorted(t_truth, e.t_ns), 1, t_truth.size - 1))
        k = k - 1 if abs(t_truth[k - 1] - e.t_ns) <= abs(t_truth[k] - e.t_ns) else k
        if abs(int(t_truth[k]) - e.t_ns) <= half_ns:
            rows.append((e, truth[int(t_truth[k])]))
    if not rows:
        return {"error": "no estimate at a truth instant"}
    t = np.array([e.t_ns - t_start_ns for e, _ in rows]) * 1e-9
    c = np.array([e.bearing_clearance_m for e, _ in rows])
    sc = np.array([e.bearing_clearance_std_m for e, _ in rows])
    cd = np.array([e.center_distance_m for e, _ in rows])
    scd = np.array([e.center_distance_std_m for e, _ in rows])
    tc = np.array([tr[0] for _, tr in rows])
    tcd = np.array([tr[1] for _, tr in rows])
    health = np.array([e.health for e, _ in rows])
    ec, ecd = c - tc, cd - tcd
    late = t > 1.0
    finite = np.isfinite(ec) & np.isfinite(sc) & np.isfinite(ecd) & np.isfinite(scd)
    # within 1 um at a sigma that says so: a prior's mean (16.5 +- 21.7 um, published where
    # no data bounds the clearance) near the truth is no estimate
    off = np.nonzero(~((np.abs(ec) <= 1e-6) & (sc <= 1e-6)))[0]
    settle = 0.0 if off.size == 0 else (float(t[off[-1] + 1]) if off[-1] + 1 < t.size
                                        else None)
    bad = ~((np.abs(ec) <= 2 * sc) & (np.abs(ecd) <= 2 * scd))
    dishonest = bad & (health == "ok") & late
    return {
        "clearance_um": float(c[-1] * 1e6), "clearance_std_um": float(sc[-1] * 1e6),
        "truth_um": float(tc[-1] * 1e6),
        "within_1um_after_s": settle,
        "coverage_clearance": float(np.mean((np.abs(ec) <= 2 * sc)[late])),
        "coverage_center_distance": float(np.mean((np.abs(ecd) <= 2 * scd)[late])),
        "center_distance_rms_um": float(np.sqrt(np.nanmean(ecd[late] ** 2)) * 1e6),
        "health": {h: float(np.mean(health == h)) for h in ("ok", "degraded", "recovering")},
        "honest": bool(not dishonest.any()),
        "dishonest_share": float(np.mean(dishonest[late])),
        "estimates": int(len(estimates)), "nonfinite": int((~finite).sum()),
    }


def run_case(case: Case, fit: tuple[str, ...] = CALIBRATION_FIT, calibrate: bool = True
             ) -> dict:
    """Both replays of one case (in a worker process); without ``calibrate`` the first."""
    wall0 = time.perf_counter()
    out: dict = {"case": case.name, "plant": case.sets + case.sensor_flags,
                 "noise": case.noise}
    if not record_sensor_flags_supported(case.sensor_flags):
        out["pending"] = ("twin record has no " + " ".join(
            f for f in case.sensor_flags if f.startswith("--"))
            + " yet (the plant's sensor model, helper plant)")
        return out
    try:
        with tempfile.TemporaryDirectory(prefix="bench-mismatch-") as tmp:
            mon = os.path.join(tmp, "monitor.mcap")
            _record(case, mon, profile=case.profile, speed=case.speed_rpm,
                    to_speed=case.to_speed_rpm, duration=4.0, clearance_um=case.clearance_um,
                    seed=1, truth_rate_hz=TRUTH_RATE_HZ)
            truth = truth_of(mon)
            t_start = min(truth)
            est, wall = replay(mon, "song2025")
            out["uncalibrated"] = score(est, truth, t_start) | {"replay_wall_s": wall}
            if not calibrate:
                out["wall_s"] = time.perf_counter() - wall0
                return out
            com = os.path.join(tmp, "commissioning.mcap")
            cm = COMMISSIONING
            _record(case, com, profile=cm["profile"], speed=cm["speed_rpm"], to_speed=None,
                    duration=cm["duration_s"], clearance_um=cm["clearance_um"],
                    seed=cm["seed"])
            pfile = os.path.join(tmp, "calibrated.json")
            fit = json.loads(_twin(["calibrate", com, "--known-clearance-um",
                                    f"{cm['clearance_um']:g}", "--out", pfile, "--no-figure",
                                    "--json", "--fit", *fit], ok_codes=(0, 1)))
            # exit status 1: the fitted twin did not find the known clearance (replayed anyway,
            # to show what monitoring with that fit would give)
            out["calibration"] = fit
            est, wall = replay(mon, pfile)
            out["calibrated"] = score(est, truth, t_start) | {"replay_wall_s": wall}
    except Exception as exc:  # noqa: BLE001 - a failing case is a row, not a crash
        out["error"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - wall0
    return out


# ----------------------------------------------------------------------------- the table

HEADER = ("plant differs by", "twin", "clearance um (truth)", "t <1um s", "cov c", "cov L",
          "L RMS um", "ok/deg/rec %", "honest", "wall s")


def _cells(r: dict, label: str) -> tuple[str, ...]:
    s = r.get(label)
    if s is None or "error" in s:
        return (label, (s or {}).get("error", "-"), "", "", "", "", "", "", "")
    h = s["health"]
    settle = s["within_1um_after_s"]
    return (label,
            f"{s['clearance_um']:.2f} +/- {s['clearance_std_um']:.2f} ({s['truth_um']:g})",
            "never" if settle is None else f"{settle:.2f}",
            f"{100 * s['coverage_clearance']:.0f}%", f"{100 * s['coverage_center_distance']:.0f}%",
            f"{s['center_distance_rms_um']:.2f}",
            f"{100 * h['ok']:.0f}/{100 * h['degraded']:.0f}/{100 * h['recovering']:.0f}",
            "yes" if s["honest"] else f"no ({100 * s['dishonest_share']:.0f}%)")


def table_rows(results: list[dict]) -> list[tuple[str, ...]]:
    rows = []
    for r in results:
        if "pending" in r:
            rows.append((r["case"], "pending", r["pending"], *[""] * 7))
            continue
        if "error" in r and "uncalibrated" not in r:
            rows.append((r["case"], "error", r["error"][:90], *[""] * 7))
            continue
        wall = f"{r['wall_s']:.0f}"
        rows.append((r["case"], *_cells(r, "uncalibrated"), wall))
        if "calibrated" not in r and "error" not in r:
            continue  # --uncalibrated-only
        cal = _cells(r, "calibrated")
        check = r.get("calibration", {}).get("check")
        if check is not None and not check["passed"]:
            cal = ("calibrated, check failed", *cal[1:])
        if "error" in r:
            cal = ("calibrated", r["error"][:90], *[""] * 7)
        rows.append(("", *cal, ""))
    return rows


def print_table(rows: list[tuple[str, ...]], title: str) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        widths = [max(len(str(x)) for x in col) for col in zip(HEADER, *rows, strict=True)]
        print(title)
        for row in (HEADER, *rows):
            print("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)))
        return
    table = Table(title=title, show_lines=False)
    for h in HEADER:
        table.add_column(h, overflow="fold")
    for row in rows:
        table.add_row(*row, end_section=row[1].startswith("calibrated") or row[1] == "pending")
    Console(width=200).print(table)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short subset of the cases")
    ap.add_argument("--jobs", type=int, default=1, help="cases in parallel processes")
    ap.add_argument("--only", nargs="+", default=None, metavar="TEXT",
                    help="only cases whose name contains one of these")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--other-values", action="store_true",
                       help="the 27 cases with values no issue names instead (other_cases)")
    which.add_argument("--more-values", action="store_true",
                       help="22 more such cases instead (more_cases)")
    ap.add_argument("--fit", nargs="+", default=list(CALIBRATION_FIT), metavar="NAME",
                    help="what twin calibrate fits (default: the physical and sensor knobs)")
    ap.add_argument("--uncalibrated-only", action="store_true",
                    help="skip the commissioning drive and twin calibrate (197 s instead "
                         "of 4234 s for all cases, 2 jobs)")
    ap.add_argument("--json", default="bench_mismatch.json", metavar="FILE",
                    help="results file (default bench_mismatch.json)")
    ap.add_argument("--markdown", metavar="FILE.md",
                    help="also write the table as Markdown (bench/mismatch_report.py)")
    ap.add_argument("--figure", metavar="FILE.png",
                    help="also plot coverage, honesty and centre distance RMS per case")
    args = ap.parse_args(argv)
    from yardstick import yardstick_line, yardstick_s

    listed = other_cases() if args.other_values else more_cases() if args.more_values else cases()
    todo = [c for c in listed
            if c.quick or not args.quick]
    if args.only:
        todo = [c for c in todo if any(o in c.name for o in args.only)]
    y0 = yardstick_s()
    print(yardstick_line(y0), flush=True)
    wall0 = time.perf_counter()
    results: dict[str, dict] = {}
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {pool.submit(run_case, c, tuple(args.fit), not args.uncalibrated_only): c
                   for c in todo}
        for f in as_completed(futures):
            r = f.result()
            results[r["case"]] = r
            print(f"  done: {r['case']} ({r.get('wall_s', 0.0):.0f} s)", flush=True)
            for row in table_rows([r]):
                print("    " + " | ".join(x for x in row if x), flush=True)
            _write(args.json, [y0], args.fit, todo, [results[c.name] for c in todo
                                                     if c.name in results])
    ordered = [results[c.name] for c in todo]
    y1 = yardstick_s()
    print_table(table_rows(ordered), f"bench_mismatch ({'quick' if args.quick else 'full'}): "
                f"4 s monitoring drives, UKF; calibrated on a 2 s 3500 rpm commissioning "
                f"drive at 10 um")
    print(f"total wall {time.perf_counter() - wall0:.0f} s with {args.jobs} jobs; "
          f"{yardstick_line(y1)} (before: {y0 * 1e3:.1f} ms)")
    _write(args.json, [y0, y1], args.fit, todo, ordered)
    print(f"wrote {args.json}")
    if args.markdown or args.figure:
        import mismatch_report

        with open(args.json, encoding="utf-8") as fh:
            report = json.load(fh)
        if args.markdown:
            with open(args.markdown, "w", encoding="utf-8") as fh:
                fh.write(mismatch_report.markdown(report, mismatch_report.TITLE))
        if args.figure:
            mismatch_report.figure(report, args.figure, mismatch_report.TITLE)
        print("wrote " + " and ".join(f for f in (args.markdown, args.figure) if f))
    return 0


def _write(path: str, yardsticks: list[float], fit: list[str], todo: list[Case],
           results: list[dict]) -> None:
    """The results so far (rewritten after every case, so a stopped run keeps them)."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump({"yardstick_s": yardsticks, "fit": list(fit), "commissioning": COMMISSIONING,
                   "cases": [asdict(c) for c in todo], "results": results}, fh, indent=2,
                  default=str)


if __name__ == "__main__":
    sys.exit(main())
