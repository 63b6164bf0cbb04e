"""``twin run``: the live twin. Subscribes to a plant's streams over Zenoh, runs the loop,
publishes ``twin/state`` (decimated), ``twin/estimate`` and ``twin/status``, and optionally
logs to MCAP and Rerun."""

from __future__ import annotations

import argparse
import json

from twin.estimator_tuning_overrides import tuning_changes

from .common import (
    OPTIONS,
    bounded_float,
    check_output_path,
    non_negative_float,
    print_json,
    serve_port,
)
from .live import (
    LiveSession,
    StopFlag,
    add_loop_args,
    run_live,
    setup_logging,
    sinks_report,
)
from .summary import summary_dict
from .zenoh_links import DEFAULT_ENDPOINT, add_zenoh_args

STATE_RATE_HZ = (0.01, 10_000.0)
"""Bounds of --state-rate-hz (the fleet file's maximum too). Above the twin's own rate (one
state per filter cycle, 2-4 ms with the UKF) every state is published."""
STALE_AFTER_S = (0.01, 3600.0)

# --------------------------------------------------------------------------- command


def add_parser(sub) -> None:
    p = sub.add_parser(
        "run", help="run the live twin on a plant's Zenoh streams",
        description="Subscribe to <prefix>/drive/*, <prefix>/sensors/accel (and truth/state), "
                    "run the twin in data time, publish <prefix>/twin/{state,estimate,status}. "
                    "By default it listens on " + DEFAULT_ENDPOINT + " only (loopback, no "
                    "scouting).")
    add_zenoh_args(p, "twin")
    add_loop_args(p)
    p.add_argument("--rerun-serve", type=serve_port, metavar="PORT", default=None,
                   help="serve a live Rerun stream on 127.0.0.1:PORT (rerun --connect ...)")
    p.add_argument("--state-rate-hz", type=bounded_float(*STATE_RATE_HZ, unit="Hz"),
                   default=100.0,
                   help=f"rate of twin/state on Zenoh, in ({STATE_RATE_HZ[0]:g}, "
                        f"{STATE_RATE_HZ[1]:g}] Hz (default 100 Hz). MCAP and Rerun get "
                        "every state: with the UKF one per filter cycle, 2-4 ms apart (a cycle "
                        "ends every 40 samples and at every block end); with --estimator none "
                        "every 10th accelerometer sample")
    p.add_argument("--stale-after-s", type=bounded_float(*STALE_AFTER_S, unit="s"), default=1.0,
                   help="wall time without input before the status says stale_input, in "
                        f"({STALE_AFTER_S[0]:g}, {STALE_AFTER_S[1]:g}] s (default 1)")
    p.add_argument("--duration-s", type=non_negative_float, default=None,
                   help="stop after this much wall time (default: run until interrupted)")
    p.add_argument("--exit-when-plant-leaves", action="store_true",
                   help="stop once a plant was seen (its liveliness token or its data) and its "
                        "token is gone, also if it sent no accelerometer data")
    p.add_argument("--json", action="store_true", help="print the final summary as JSON")
    p.add_argument("--status-line", action=argparse.BooleanOptionalAction, default=None,
                   help="live status line on stderr (default: when stderr is a terminal)")


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    check_output_path(args.mcap, "--mcap")
    check_output_path(args.rrd, "--rrd")

    def ready(live: LiveSession) -> None:
        where = (f"listening on {' '.join(live.listen)}" if live.listen else "not listening")
        if live.connect:
            where += f", connecting to {' '.join(live.connect)}"
        if not OPTIONS.quiet:
            print(f"twin run: ready, {where}; prefix {args.prefix}, estimator "
                  f"{args.estimator}", flush=True)

    stop = StopFlag()
    summary, loop = run_live(args, ready=ready, stop=stop)
    d = summary_dict(summary, live=True)
    d["sinks"] = sinks_report(loop.sinks)  # written files, samples shed by reason
    tuning = getattr(loop.tracker, "tuning", None)  # what --tuning made (None: open loop)
    d["tuning"] = {} if tuning is None else tuning_changes(tuning)
    if args.json:
        print_json(d)
    else:
        print(f"twin run: stopped after {summary.wall_s:.1f} s: {summary.duration_s:.2f} s of "
              f"data, {summary.accepted} messages accepted, {summary.rejected} rejected "
              f"{json.dumps(summary.rejected_by_reason)}, {summary.shed} blocks shed "
              f"{json.dumps(summary.shed_by_reason)}, {summary.lost} lost "
              f"{json.dumps(summary.lost_by_stream)}; latency p50 "
              f"{summary.latency_ms_p50:.0f} ms, p99 {summary.latency_ms_p99:.0f} ms", flush=True)
        for label, path in (("MCAP", args.mcap), ("Rerun", args.rrd)):
            if path:
                print(f"twin run: wrote {label} {path}")
    return stop.exit_status or 0
