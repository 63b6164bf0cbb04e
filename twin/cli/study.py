"""``twin study paper``: reproduce Song et al. 2025, Section 5 (figures, REPORT.md, summary).
``twin study identifiability``: Fisher information and Cramer-Rao bounds of the parameters
from the accelerometers (twin/study/identifiability*.py)."""

from __future__ import annotations

import argparse
import time

from twin.cli import CliError
from twin.cli.common import Progress, add_parameters_arg, print_json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("study", help="studies of the model (reproduce the paper)",
                              description="Studies of the model against Song et al. 2025.")
    sub = p.add_subparsers(dest="study", metavar="STUDY")
    q = sub.add_parser("paper", help="reproduce Section 5: figures, REPORT.md, summary.json")
    q.add_argument("--out", required=True, metavar="DIR", help="output directory")
    q.add_argument("--only", metavar="IDS", default=None,
                   help="comma-separated figure ids (fig03, fig06, fig09-fig14, sensitivity, "
                        "consistency); default: all")
    q.add_argument("--json", action="store_true", help="print summary.json to stdout")
    q.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    add_parameters_arg(q)
    r = sub.add_parser("identifiability",
                       help="which parameters the accelerometers identify: CRB, FIM, "
                            "clearance-K_b confounding; REPORT.md, figures, summary.json")
    r.add_argument("--out", required=True, metavar="DIR", help="output directory")
    r.add_argument("--quick", action="store_true",
                   help="short windows (0.06 s, 0.1 s settling): a few seconds, for tests")
    r.add_argument("--json", action="store_true", help="print summary.json to stdout")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    add_parameters_arg(r)


def _run_identifiability(args: argparse.Namespace) -> int:
    from twin.params import load_parameters
    from twin.study.identifiability_report import run_identifiability_study

    params = load_parameters(args.parameters)
    bar = Progress("study identifiability", enabled=args.progress)
    t0 = time.perf_counter()
    summary = run_identifiability_study(args.out, params, quick=args.quick, progress=bar)
    bar.done()
    if args.json:
        print_json(summary)
    else:
        rec = summary["recommended"]
        print(f"wrote REPORT.md, summary.json and {len(summary['figures'])} figures to "
              f"{args.out} in {time.perf_counter() - t0:.1f} s; augment: "
              f"{', '.join(rec['augment'])}")
    return 0


def run(args: argparse.Namespace) -> int:
    from twin.params import load_parameters
    from twin.study import FIGURES, run_paper_study

    if getattr(args, "study", None) == "identifiability":
        return _run_identifiability(args)
    if getattr(args, "study", None) != "paper":
        raise CliError("choose a study: paper, identifiability")
    only = None
    if args.only:
        only = [s.strip() for s in args.only.split(",") if s.strip()]
        bad = [s for s in only if s not in FIGURES]
        if bad or not only:
            raise CliError(f"unknown figure id(s) {bad}; choose from {', '.join(FIGURES)}")
    params = load_parameters(args.parameters)
    bar = Progress("study paper", enabled=args.progress)
    t0 = time.perf_counter()
    summary = run_paper_study(args.out, only=only, params=params, progress=bar)
    bar.done()
    if args.json:
        print_json(summary)
    else:
        print(f"wrote {len(summary['figures'])} figures, REPORT.md and summary.json to "
              f"{args.out} in {time.perf_counter() - t0:.1f} s")
    return 0
