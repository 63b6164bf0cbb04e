"""``twin replay FILE.mcap``: the live twin's loop on a recorded drive, as fast as the CPU
allows (``--pace`` for real time). The same inputs give the same estimates as a live run."""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from twin.loop import LoopConfig, PacedSource, TwinLoop, summary_dict
from twin.params import load_parameters

from . import CliError
from .common import Progress, positive_float, print_json
from .live import (
    StopFlag,
    add_loop_args,
    close_sinks,
    file_sinks,
    fmt_um,
    make_tracker,
    setup_logging,
    sinks_report,
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "replay", help="run the twin on a recorded drive (MCAP)",
        description="Feed a recording's /drive/*, /sensors/accel and /truth/state to the twin's "
                    "loop, as fast as possible or paced, and report the final estimate (and its "
                    "error when the recording carries truth). SIGTERM/SIGINT stop it with the "
                    "output files finished; exit status 128 + the signal's number.")
    p.add_argument("file", metavar="FILE.mcap|DIR", nargs="+",
                   help="recorded drive (twin record, twin run): a file, or the pieces of a "
                        "split log (a directory, or the files), read as one in order")
    add_loop_args(p)
    p.add_argument("--pace", action="store_true", help="replay in real time")
    p.add_argument("--speedup", type=positive_float, default=1.0,
                   help="with --pace: data seconds per wall second (default 1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")


def recording_paths(inputs: list[str]) -> list[str]:
    """The files of the one recording named on the command line: a file, a directory of
    pieces, or pieces (a one-line error for anything else)."""
    from bridges.pieces import expand_inputs, recording_groups

    try:
        paths = expand_inputs(inputs, (".mcap",))
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(str(exc)) from None
    groups = recording_groups(paths)
    if len(groups) > 1:
        raise CliError(f"the inputs hold {len(groups)} recordings (runs), not the pieces of "
                       f"one: {', '.join(g[0] for g in groups)}; replay them one at a time")
    return paths


def run(args: argparse.Namespace) -> int:
    from bridges.mcap_io import NotMcapError
    from bridges.sources import McapSource

    setup_logging(args.verbose)
    params = load_parameters(args.parameters)
    tracker = make_tracker(params, args.estimator)
    paths = recording_paths(args.file)
    name = paths[0] if len(paths) == 1 else f"{len(paths)} pieces from {paths[0]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # kept in source.warnings, printed below
        try:
            source = McapSource(paths[0] if len(paths) == 1 else paths)
        except (FileNotFoundError, NotMcapError) as exc:
            raise CliError(str(exc)) from None
    for w in source.warnings:
        print(f"twin replay: warning: {w}", flush=True)
    t_first, t_last = source.time_range_ns()
    if t_first is None:
        raise CliError(f"{name} holds no drive (no speed, torque or accelerometer data)")
    span = max(1, t_last - t_first)
    sinks = file_sinks(args, params, "twin replay")
    loop_src = PacedSource(source, args.speedup) if args.pace else source
    progress = Progress("twin replay", enabled=args.progress)
    stop = StopFlag().install()  # SIGTERM/SIGINT: stop, drain and finish the files
    try:
        loop = TwinLoop(tracker, sinks, LoopConfig(hold_timeout_s=args.hold_timeout_s))

        def on_status(_st) -> None:
            if loop.t_int_ns is not None:
                progress(min(1.0, max(0.0, (loop.t_int_ns - t_first) / span)))

        summary = loop.run(loop_src, on_status=on_status, should_stop=stop)
        progress.done()
    finally:
        close_sinks(sinks)
        stop.restore()
    if stop.signum is not None:
        print(f"twin replay: stopped by signal {stop.signum}; the files are finished",
              file=sys.stderr)
    d = summary_dict(summary)
    d["file"] = paths[0] if len(paths) == 1 else paths
    d["sinks"] = sinks_report(sinks)
    d["estimator"] = args.estimator
    status = 0 if stop.signum is None else 128 + stop.signum
    if args.json:
        print_json(d)
        return status
    est = d["estimate"] or {}
    print(f"twin replay: {name}: {summary.duration_s:.2f} s of data in "
          f"{summary.wall_s:.2f} s (x{summary.realtime_factor:.1f} real time while computing)")
    print(f"  messages: {summary.accepted} accepted, {summary.rejected} rejected "
          f"{json.dumps(summary.rejected_by_reason)}; held blocks {summary.held_blocks}")
    if est:
        line = (f"  bearing clearance {fmt_um(est['bearing_clearance_m'])} +/- "
                f"{fmt_um(est['bearing_clearance_std_m'])} um, centre distance "
                f"{est['center_distance_m'] * 1e3:.4f} mm ({est['source']})")
        if "truth" in d:
            line += (f"; true {fmt_um(d['truth']['bearing_clearance_m'])} um, "
                     f"{d['truth']['center_distance_m'] * 1e3:.4f} mm")
        print(line)
    for label, key in (("MCAP", "mcap"), ("Rerun", "rerun")):
        entry = d["sinks"].get(key)
        if entry and entry.get("files"):
            files = entry["files"]
            print(f"  wrote {label} {files[0]}" if len(files) == 1 else
                  f"  wrote {label} {len(files)} pieces, {files[0]} ... {files[-1]}")
        if entry and entry["dropped_by_reason"]:
            print(f"  {label} shed {entry['dropped_by_reason']}")
    return status
