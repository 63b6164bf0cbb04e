"""``twin replay FILE.mcap``: the live twin's loop on a recorded drive, as fast as the CPU
allows (``--pace`` for real time). The same inputs give the same estimates as a live run."""

from __future__ import annotations

import argparse
import json
import warnings

from twin.loop import LoopConfig, PacedSource, TwinLoop, summary_dict
from twin.params import load_parameters

from . import CliError
from .batch import add_batch_args, run_batch
from .common import Progress, positive_float, print_json
from .live import add_loop_args, close_sinks, file_sinks, fmt_um, make_tracker, setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser(
        "replay", help="run the twin on a recorded drive (MCAP)",
        description="Feed a recording's /drive/*, /sensors/accel and /truth/state to the twin's "
                    "loop, as fast as possible or paced, and report the final estimate (and its "
                    "error when the recording carries truth).")
    p.add_argument("files", nargs="+", metavar="FILE.mcap",
                   help="recorded drive (twin record, twin run); several drives are replayed "
                        "as a batch, one summary row each (--jobs, --dask, --scheduler)")
    add_loop_args(p)
    p.add_argument("--pace", action="store_true", help="replay in real time")
    p.add_argument("--speedup", type=positive_float, default=1.0,
                   help="with --pace: data seconds per wall second (default 1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_batch_args(p)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")


def replay_drive(args: argparse.Namespace, extra_sinks: tuple = ()) -> dict:
    """Run the loop on ``args.file`` and return the JSON-ready summary (``--json``'s keys);
    ``extra_sinks`` see every output too (batch runs collect the estimates with one)."""
    from bridges.mcap_io import NotMcapError
    from bridges.sources import McapSource

    setup_logging(args.verbose)
    params = load_parameters(args.parameters)
    tracker = make_tracker(params, args.estimator)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # kept in source.warnings, printed below
        try:
            source = McapSource(args.file)
        except (FileNotFoundError, NotMcapError) as exc:
            raise CliError(str(exc)) from None
    for w in source.warnings:
        print(f"twin replay: warning: {w}", flush=True)
    t_first, t_last = source.time_range_ns()
    if t_first is None:
        raise CliError(f"{args.file} holds no drive (no speed, torque or accelerometer data)")
    span = max(1, t_last - t_first)
    own_sinks = file_sinks(args, params, "twin replay")
    sinks = [*own_sinks, *extra_sinks]
    loop_src = PacedSource(source, args.speedup) if args.pace else source
    progress = Progress("twin replay", enabled=args.progress)
    try:
        loop = TwinLoop(tracker, sinks, LoopConfig(hold_timeout_s=args.hold_timeout_s))

        def on_status(_st) -> None:
            if loop.t_int_ns is not None:
                progress(min(1.0, max(0.0, (loop.t_int_ns - t_first) / span)))

        summary = loop.run(loop_src, on_status=on_status)
        progress.done()
    finally:
        close_sinks(own_sinks)
    d = summary_dict(summary)
    d["file"] = args.file
    d["estimator"] = args.estimator
    return d


def run(args: argparse.Namespace) -> int:
    if len(args.files) > 1 or args.jobs is not None or args.dask or args.scheduler:
        return run_batch(args)
    args.file = args.files[0]
    d = replay_drive(args)
    if args.json:
        print_json(d)
        return 0
    est = d["estimate"] or {}
    print(f"twin replay: {args.file}: {d['duration_s']:.2f} s of data in "
          f"{d['wall_s']:.2f} s (x{d['realtime_factor']:.1f} real time while computing)")
    m = d["messages"]
    print(f"  messages: {m['accepted']} accepted, {m['rejected']} rejected "
          f"{json.dumps(m['rejected_by_reason'])}; held blocks {d['held_blocks']}")
    if est:
        line = (f"  bearing clearance {fmt_um(est['bearing_clearance_m'])} +/- "
                f"{fmt_um(est['bearing_clearance_std_m'])} um, centre distance "
                f"{est['center_distance_m'] * 1e3:.4f} mm ({est['source']})")
        if "truth" in d:
            line += (f"; true {fmt_um(d['truth']['bearing_clearance_m'])} um, "
                     f"{d['truth']['center_distance_m'] * 1e3:.4f} mm")
        print(line)
    for label, path in (("MCAP", args.mcap), ("Rerun", args.rrd)):
        if path:
            print(f"  wrote {label} {path}")
    return 0
