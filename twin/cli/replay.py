"""``twin replay FILE.mcap``: the live twin's loop on a recorded drive, as fast as the CPU
allows (``--pace`` for real time). The same inputs give the same estimates as a live run.

A drive is a file, or a split log: a directory of its pieces, or the pieces themselves (files
of one run, told by the ``recording_id`` of their metadata), read as one. Several drives are
replayed as a batch (:mod:`twin.cli.batch`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import warnings

from twin.estimator_tuning_overrides import tuning_changes
from twin.loop import LoopConfig, PacedSource, TwinLoop
from twin.params import load_parameters

from . import CliError
from .batch import add_batch_args, run_batch
from .common import Progress, load_sensor_correction, load_tuning, positive_float, print_json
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
from .summary import summary_dict


def add_parser(sub) -> None:
    p = sub.add_parser(
        "replay", help="run the twin on a recorded drive (MCAP)",
        description="Feed a recording's /drive/*, /sensors/accel and /truth/state to the twin's "
                    "loop, as fast as possible or paced, and report the final estimate (and its "
                    "error when the recording carries truth). SIGTERM/SIGINT stop a single "
                    "replay with its output files finished; exit status 128 + the signal's "
                    "number.")
    p.add_argument("files", nargs="+", metavar="FILE.mcap|DIR",
                   help="recorded drive (twin record, twin run): a file, or a split log (its "
                        "directory, or its pieces), read as one in order; several drives are "
                        "replayed as a batch, one summary row each (--jobs, --dask, "
                        "--scheduler)")
    add_loop_args(p)
    p.add_argument("--pace", action="store_true", help="replay in real time")
    p.add_argument("--speedup", type=positive_float, default=1.0,
                   help="with --pace: data seconds per wall second (default 1)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_batch_args(p)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")


def _expand(inputs: list[str]) -> list[str]:
    from bridges.pieces import expand_inputs

    try:
        return expand_inputs(inputs, (".mcap",))
    except FileNotFoundError as exc:
        raise CliError(f"no such recording: {exc.filename}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None


def drives_of(inputs: list[str]) -> list[tuple[str | None, list[str]]]:
    """``(argument, files)`` of each drive named on the command line: a directory is the
    pieces of one run; files are grouped by the run that wrote them (the argument is None for
    a run given as several files)."""
    from bridges.pieces import recording_groups

    drives: list[tuple[str | None, list[str]]] = []
    files: list[str] = []
    for x in inputs:
        if os.path.isdir(x):
            paths = _expand([x])
            if len(recording_groups(paths)) > 1:
                raise CliError(f"{x} holds the pieces of several runs; give one run's pieces, "
                               "or each run's own directory")
            drives.append((x, paths))
        else:
            files.extend(_expand([x]))
    for group in recording_groups(files):
        drives.append((group[0] if len(group) == 1 else None, group))
    return drives


def replay_drive(args: argparse.Namespace, extra_sinks: tuple = ()) -> dict:
    """Run the loop on ``args.file`` (a path, a directory of pieces or a list of pieces) and
    return the JSON-ready summary (``--json``'s keys); ``extra_sinks`` see every output too
    (batch runs collect the estimates with one)."""
    from bridges.mcap_io import NotMcapError
    from bridges.sources import McapSource

    setup_logging(args.verbose)
    params = load_parameters(args.parameters)
    correction = load_sensor_correction(args.parameters,
                                        getattr(args, "sensor_corrections", "auto"))
    tuning = load_tuning(args)
    tracker = make_tracker(params, args.estimator, tuning)
    paths = _expand([args.file] if isinstance(args.file, str) else list(args.file))
    name = paths[0] if len(paths) == 1 else f"{len(paths)} pieces from {paths[0]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # kept in source.warnings, printed below
        try:
            source = McapSource(paths[0] if len(paths) == 1 else paths)
        except (FileNotFoundError, NotMcapError) as exc:
            raise CliError(str(exc)) from None
    for w in source.warnings:  # stderr: stdout may be --json's
        print(f"twin replay: warning: {w}", file=sys.stderr, flush=True)
    t_first, t_last = source.time_range_ns()
    if t_first is None:
        raise CliError(f"{name} holds no drive (no speed, torque or accelerometer data)")
    span = max(1, t_last - t_first)
    own_sinks = file_sinks(args, params, "twin replay", tuning=tuning)
    sinks = [*own_sinks, *extra_sinks]
    loop_src = PacedSource(source, args.speedup) if args.pace else source
    progress = Progress("twin replay", enabled=args.progress)
    stop = StopFlag().install()  # SIGTERM/SIGINT: stop, drain and finish the files
    try:
        loop = TwinLoop(tracker, sinks, LoopConfig(hold_timeout_s=args.hold_timeout_s),
                        accel_correction=correction)

        def on_status(_st) -> None:
            if loop.t_int_ns is not None:
                progress(min(1.0, max(0.0, (loop.t_int_ns - t_first) / span)))

        summary = loop.run(loop_src, on_status=on_status, should_stop=stop)
        progress.done()
    finally:
        close_sinks(own_sinks)
        stop.restore()
    d = summary_dict(summary)
    d["file"] = paths[0] if len(paths) == 1 else paths
    d["sinks"] = sinks_report(own_sinks)
    d["estimator"] = args.estimator
    d["sensor_correction"] = None if correction is None else dataclasses.asdict(correction)
    d["tuning"] = {} if tuning is None else tuning_changes(tuning)
    d["warnings"] = [str(w) for w in source.warnings]
    if stop.signum is not None:
        print(f"twin replay: stopped by signal {stop.signum}; the files are finished",
              file=sys.stderr)
        d["stopped_by_signal"] = stop.signum
    return d


def run(args: argparse.Namespace) -> int:
    drives = drives_of(args.files)
    if len(drives) > 1 or args.jobs is not None or args.dask or args.scheduler:
        if any(arg is None for arg, _files in drives):
            raise CliError("a batch takes a split log as its directory, not as its pieces")
        args.files = [arg for arg, _files in drives]
        return run_batch(args)
    (arg, files), = drives
    args.file = arg if arg is not None else files
    d = replay_drive(args)
    status = 128 + d["stopped_by_signal"] if "stopped_by_signal" in d else 0
    if args.json:
        print_json(d)
        return status
    est = d["estimate"] or {}
    name = d["file"] if isinstance(d["file"], str) else f"{len(d['file'])} pieces"
    print(f"twin replay: {name}: {d['duration_s']:.2f} s of data in "
          f"{d['wall_s']:.2f} s (x{d['realtime_factor']:.1f} real time while computing)")
    if d["sensor_correction"] is not None:
        from twin.sensor_correction import SensorCorrection

        undone = SensorCorrection(**d["sensor_correction"]).describe()
        print(f"  accelerometer corrections undone (calibrated): {undone}")
    if d["tuning"]:
        print(f"  virtual sensor settings: {json.dumps(d['tuning'], sort_keys=True)}")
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
    for label, key in (("MCAP", "mcap"), ("Rerun", "rerun")):
        entry = d["sinks"].get(key)
        if entry and entry.get("files"):
            files = entry["files"]
            print(f"  wrote {label} {files[0]}" if len(files) == 1 else
                  f"  wrote {label} {len(files)} pieces, {files[0]} ... {files[-1]}")
        if entry and entry["dropped_by_reason"]:
            print(f"  {label} shed {entry['dropped_by_reason']}")
    return status
