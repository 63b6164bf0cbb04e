"""``twin inspect``: what is in an .mcap or .rrd file, without a viewer."""

from __future__ import annotations

import argparse

from . import CliError
from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("inspect", help="summarise an .mcap or .rrd file headlessly",
                       description="Streams (topics or entities) with message counts, time "
                                   "range and min/mean/max of every numeric field. A "
                                   "directory, or several files, are read as the pieces of "
                                   "one split log (MCAP and RRD pieces apart).")
    p.add_argument("file", metavar="FILE.mcap|FILE.rrd|DIR", nargs="+")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from bridges.inspection import format_inspection, inspect_files, kind_of
    from bridges.pieces import expand_inputs

    try:
        paths = expand_inputs(args.file, (".mcap", ".rrd"))
        by_kind: dict[str, list[str]] = {}
        for p in paths:
            by_kind.setdefault(kind_of(p), []).append(p)
        results = {kind: inspect_files(ps) for kind, ps in by_kind.items()}
    except FileNotFoundError as exc:
        raise CliError(f"no such file: {exc.filename}" if exc.filename else str(exc)) from None
    except (OSError, ValueError) as exc:  # NotMcapError, RrdError: one line
        raise CliError(str(exc)) from None
    if args.json:
        print_json(next(iter(results.values())) if len(results) == 1 else results)
    else:
        print("\n\n".join(format_inspection(r) for r in results.values()))
    return 0
