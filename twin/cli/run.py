"""``twin run``: the live twin. Subscribes to a plant's streams over Zenoh, runs the loop,
publishes ``twin/state`` (decimated), ``twin/estimate`` and ``twin/status``, and optionally
logs to MCAP and Rerun."""

from __future__ import annotations

import argparse
import json

from twin.loop import summary_dict

from . import CliError
from .common import non_negative_float, positive_float, print_json
from .live import DEFAULT_ENDPOINT, add_loop_args, add_zenoh_args, run_live, setup_logging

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
    p.add_argument("--rerun-serve", type=int, metavar="PORT", default=None,
                   help="serve a live Rerun stream on 127.0.0.1:PORT (rerun --connect ...)")
    p.add_argument("--state-rate-hz", type=positive_float, default=100.0,
                   help="rate of twin/state on Zenoh (default 100 Hz). MCAP and Rerun get "
                        "every state: with the UKF one per filter cycle, 2-4 ms apart (a cycle "
                        "ends every 40 samples and at every block end); with --estimator none "
                        "every 10th accelerometer sample")
    p.add_argument("--stale-after-s", type=positive_float, default=1.0,
                   help="wall time without input before the status says stale_input")
    p.add_argument("--duration-s", type=non_negative_float, default=None,
                   help="stop after this much wall time (default: run until interrupted)")
    p.add_argument("--exit-when-plant-leaves", action="store_true",
                   help="stop once a plant was seen and its liveliness token is gone")
    p.add_argument("--json", action="store_true", help="print the final summary as JSON")
    p.add_argument("--status-line", action=argparse.BooleanOptionalAction, default=None,
                   help="live status line on stderr (default: when stderr is a terminal)")


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    if args.rerun_serve is not None and not (0 < args.rerun_serve < 65536):
        raise CliError(f"--rerun-serve needs a TCP port, got {args.rerun_serve}")

    def ready(zid: str) -> None:
        eps = args.listen or args.connect or [DEFAULT_ENDPOINT]
        print(f"twin run: ready on {' '.join(eps)}, prefix {args.prefix}, estimator "
              f"{args.estimator}", flush=True)

    summary, _loop = run_live(args, ready=ready)
    d = summary_dict(summary)
    if args.json:
        print_json(d)
    else:
        print(f"twin run: stopped after {summary.wall_s:.1f} s: {summary.duration_s:.2f} s of "
              f"data, {summary.accepted} messages accepted, {summary.rejected} rejected "
              f"{json.dumps(summary.rejected_by_reason)}", flush=True)
        for label, path in (("MCAP", args.mcap), ("Rerun", args.rrd)):
            if path:
                print(f"twin run: wrote {label} {path}")
    return 0
