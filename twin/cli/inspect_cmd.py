"""``twin inspect``: what is in an .mcap or .rrd file, without a viewer."""

from __future__ import annotations

import argparse
import os

from . import CliError
from .common import print_json


def add_parser(sub) -> None:
    p = sub.add_parser("inspect", help="summarise an .mcap or .rrd file headlessly",
                       description="Streams (topics or entities) with message counts, time "
                                   "range and min/mean/max of every numeric field.")
    p.add_argument("file", metavar="FILE.mcap|FILE.rrd")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from bridges.inspection import format_inspection, inspect_file
    from bridges.mcap_io import NotMcapError

    if not os.path.exists(args.file):
        raise CliError(f"no such file: {args.file}")
    try:
        result = inspect_file(args.file)
    except NotMcapError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print_json(result)
    else:
        print(format_inspection(result))
    return 0
