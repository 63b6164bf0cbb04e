"""``twin demo``: a plant and a twin talking over Zenoh on this machine, nothing to set up.

The plant is a child process (``twin plant``) publishing a shipped recording (default: the
1000 rpm one in ``recordings/``) in real time; the twin runs here, listening on a free
loopback port with scouting off, so the demo never talks to anything else on the host. It
shows a live status line and ends with a report and the files it wrote.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from . import CliError
from .common import (
    add_sensor_corrections_arg,
    add_tuning_args,
    check_output_dir,
    load_tuning,
    serve_port,
)
from .common import speedup as speedup_type
from .live import (
    LiveSession,
    StatusLine,
    StopFlag,
    check_tuning_applies,
    fmt_um,
    run_live,
    setup_logging,
)
from .summary import summary_dict

DEFAULT_RECORDING = "constant_1000rpm_10um.mcap"


def recordings_dirs() -> list[Path]:
    """Where shipped recordings are looked for: ./recordings, then beside the package."""
    here = Path(__file__).resolve().parents[2] / "recordings"
    cwd = Path.cwd() / "recordings"
    return [cwd] if cwd.resolve() == here.resolve() else [cwd, here]


def find_recording(name: str) -> Path | None:
    p = Path(name)
    if p.is_file():
        return p
    if p.parent == Path("."):
        for d in recordings_dirs():
            if (d / name).is_file():
                return d / name
    return None


def add_parser(sub) -> None:
    p = sub.add_parser(
        "demo", help="plant + twin over loopback Zenoh on a shipped recording",
        description="Start a plant (a child process publishing a recorded drive in real time) "
                    "and a twin listening on a free loopback port (no scouting: isolated from "
                    "the rest of the host), show the twin's status live, then report the "
                    "estimate and the MCAP and Rerun files written.")
    p.add_argument("--recording", default=None, metavar="FILE.mcap",
                   help=f"the drive to play (default recordings/{DEFAULT_RECORDING}; if that "
                        "is not installed, the simulated plant); a file given here must exist")
    p.add_argument("--out-dir", default="demo-output", metavar="DIR",
                   help="where the MCAP and .rrd files go (default ./demo-output)")
    p.add_argument("--estimator", choices=("ukf", "none"), default="ukf",
                   help="ukf: the virtual sensor (default); none: the model alone")
    p.add_argument("--parameters", default="song2025", metavar="NAME|FILE.json",
                   help="the twin's parameter set (default song2025)")
    add_sensor_corrections_arg(p)
    add_tuning_args(p)
    p.add_argument("--speedup", type=speedup_type, default=1.0,
                   help="play the drive this many times faster than real time, in [0.001, "
                        "1000] (default 1)")
    p.add_argument("--prefix", default="gearbox/demo", help="Zenoh key prefix")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh config file for both sides (default: isolated loopback)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="extra endpoint for both sides to connect to (e.g. a router)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint the twin listens on (default: a free loopback port)")
    p.add_argument("--rerun-serve", type=serve_port, metavar="PORT", default=None,
                   help="also serve the twin live to a Rerun viewer on 127.0.0.1:PORT")
    p.add_argument("--status-line", action=argparse.BooleanOptionalAction, default=True,
                   help="live status line on stderr (default on; off with --quiet)")


def _plant_command(args: argparse.Namespace, recording: Path | None, endpoint: str) -> list[str]:
    cmd = [sys.executable, "-m", "twin.cli", "plant", "--prefix", args.prefix,
           "--speedup", repr(args.speedup), "--wait-s", "60"]
    if recording is not None:
        cmd += ["--drive", str(recording)]
    else:
        cmd += ["--profile", "constant", "--speed-rpm", "1000", "--duration-s", "4"]
    if args.zenoh_config:
        cmd += ["--zenoh-config", args.zenoh_config]
    for e in [endpoint, *args.connect]:
        cmd += ["--connect", e]
    return cmd


def run(args: argparse.Namespace) -> int:
    from bridges import zenoh_io as bz

    setup_logging(args.verbose)
    check_tuning_applies(load_tuning(args), args.estimator)  # before the plant starts
    recording = find_recording(args.recording or DEFAULT_RECORDING)
    where = ", ".join(str(d) for d in recordings_dirs())
    if recording is None and args.recording is not None:
        raise CliError(f"recording {args.recording!r} not found (looked in {where})")
    if recording is None:
        print(f"twin demo: the shipped recording {DEFAULT_RECORDING} is not installed (looked "
              f"in {where}); playing the simulated plant (constant 1000 rpm, 4 s), which "
              "computes while it publishes", file=sys.stderr)
    check_output_dir(args.out_dir, "--out-dir")
    out_dir = Path(args.out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create {out_dir}: {exc}") from None
    mcap_path = out_dir / "twin_demo.mcap"
    rrd_path = out_dir / "twin_demo.rrd"
    endpoint = args.listen[0] if args.listen else bz.loopback_endpoint(bz.free_loopback_port())
    live = argparse.Namespace(
        prefix=args.prefix, zenoh_config=args.zenoh_config, connect=list(args.connect),
        listen=[endpoint, *args.listen[1:]], mode=None, parameters=args.parameters,
        sensor_corrections=args.sensor_corrections, tuning=args.tuning,
        tuning_file=args.tuning_file, estimator=args.estimator, mcap=str(mcap_path),
        rrd=str(rrd_path),
        rerun_serve=args.rerun_serve, hold_timeout_s=0.5, state_rate_hz=100.0,
        stale_after_s=2.0, duration_s=None, exit_when_plant_leaves=True,
        status_line=args.status_line)
    source_text = str(recording) if recording is not None else "the simulated plant"
    print(f"twin demo: plant ({source_text}) -> Zenoh {endpoint} (loopback, no scouting) -> "
          f"twin ({args.estimator})", flush=True)
    plant: subprocess.Popen | None = None
    plant_err: list[str] = []

    def start_plant(_live: LiveSession) -> None:
        nonlocal plant
        plant = subprocess.Popen(_plant_command(args, recording, endpoint),
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        threading.Thread(target=lambda: plant_err.extend(plant.stderr), daemon=True).start()

    died_at: list[float] = []

    def plant_failed(loop) -> bool:
        # A plant that exits without having sent anything (bad file, import error).
        if plant is None or plant.poll() is None or loop.accepted:
            return False
        died_at.append(time.monotonic())
        return time.monotonic() - died_at[0] > 1.0

    line = StatusLine("twin demo", args.status_line)
    t0 = time.monotonic()
    stop = StopFlag()
    try:
        summary, loop = run_live(live, label="twin demo", ready=start_plant, status_line=line,
                                 extra_stop=plant_failed, stop=stop)
    finally:
        if plant is not None:
            if plant.poll() is None:
                plant.terminate()
            try:
                plant.wait(10)
            except subprocess.TimeoutExpired:
                plant.kill()
                plant.wait(5)
    if plant is not None and plant.returncode not in (0, None) and summary.accepted == 0:
        raise CliError("the plant failed: " + "".join(plant_err[-5:]).strip())
    _report(summary, loop, mcap_path, rrd_path, time.monotonic() - t0)
    return stop.exit_status or 0


def _report(summary, loop, mcap_path: Path, rrd_path: Path, wall_s: float) -> None:
    d = summary_dict(summary)
    est = d["estimate"]
    print(f"\ntwin demo: {summary.duration_s:.2f} s of drive in {wall_s:.1f} s; twin computed "
          f"x{summary.realtime_factor:.1f} real time")
    print(f"  messages: {summary.accepted} accepted, {summary.rejected} rejected"
          + (f" {summary.rejected_by_reason}" if summary.rejected else "")
          + (f"; {summary.held_blocks} blocks on held inputs" if summary.held_blocks else ""))
    if est is not None:
        truth = d.get("truth")
        cl = f"{fmt_um(est['bearing_clearance_m'])}"
        if est["bearing_clearance_std_m"] is not None:
            cl += f" +/- {fmt_um(est['bearing_clearance_std_m'])}"
        cd = f"{est['center_distance_m'] * 1e3:.4f}"
        if est["center_distance_std_m"] is not None:
            cd += f" +/- {est['center_distance_std_m'] * 1e3:.4f}"
        print(f"  bearing clearance: {cl} um"
              + (f"   (true {fmt_um(truth['bearing_clearance_m'])} um)" if truth else ""))
        print(f"  centre distance:   {cd} mm"
              + (f"   (true {truth['center_distance_m'] * 1e3:.4f} mm)" if truth else ""))
        if est["source"] == "open_loop":
            print("  (open loop: the model alone, no estimator; run with --estimator ukf)")
    elif summary.accepted == 0:
        print("  the twin received nothing from the plant")
    for p, how in ((mcap_path, "open in Foxglove (Open local file) or `twin inspect "
                    f"{mcap_path}`; replay with `twin replay {mcap_path}`"),
                   (rrd_path, f"open with `rerun {rrd_path}`")):
        if p.exists():
            size = os.path.getsize(p)
            print(f"  wrote {p} ({size / 1e6:.1f} MB): {how}")
