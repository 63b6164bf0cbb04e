"""Batch replays: many recorded drives through the twin, in parallel, one summary row each.

Replays are independent (one drive, one tracker, no shared state), so they run as separate
tasks: in a local process pool (``--jobs N``), or on Dask distributed (``--dask`` starts a
``LocalCluster`` on loopback; ``--scheduler tcp://HOST:PORT`` uses an existing cluster, whose
workers need this package installed). Each task runs exactly the code of ``twin replay FILE``
and collects every estimate it publishes, so a batch gives the same estimates as the files
replayed one at a time; the summary carries a digest of the whole estimate sequence to show
it. Dask is the optional extra ``pip install -e '.[fleet]'``.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import struct
import sys
import time
from dataclasses import fields

from twin.signals import Estimate

from . import CliError

# replay options that a batch passes on to each task (name in argparse, flag)
_PASSED_OPTIONS = (("parameters", "--parameters"), ("estimator", "--estimator"),
                   ("hold_timeout_s", "--hold-timeout-s"),
                   ("sensor_corrections", "--sensor-corrections"))


def add_batch_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("batch (several drives)")
    g.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="replay N drives at a time (default: the number of CPUs, at most the "
                        "number of drives)")
    g.add_argument("--dask", action="store_true",
                   help="run the replays on a Dask LocalCluster on loopback (needs the "
                        "'fleet' extra)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the replays on this existing Dask cluster")


class EstimateCollector:
    """A sink that keeps every estimate (the batch's proof of identity with serial runs)."""

    def __init__(self) -> None:
        self.estimates: list[Estimate] = []

    def write(self, batch) -> None:
        self.estimates.extend(batch.estimates)

    def close(self) -> None:
        pass


def estimates_digest(estimates: list[Estimate]) -> str:
    """SHA-256 over every numeric field of every estimate, as IEEE-754 doubles (exact)."""
    h = hashlib.sha256()
    for e in estimates:
        for f in fields(e):
            v = getattr(e, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                h.update(str(v).encode())
            elif isinstance(v, int):
                h.update(struct.pack("<q", v))
            else:
                h.update(struct.pack("<d", v))
    return h.hexdigest()


def replay_task(path: str, options: dict) -> dict:
    """One drive, as ``twin replay PATH --json`` computes it, plus its estimate digest.

    Runs in a worker process (pool or Dask): it must be importable and take only plain data.
    """
    from . import build_parser
    from .replay import replay_drive

    argv = ["replay", path]
    for name, flag in _PASSED_OPTIONS:
        if options.get(name) is not None:
            argv += [flag, str(options[name])]
    for item in options.get("tuning") or ():
        argv += ["--tuning", item]
    args = build_parser(only="replay").parse_args(argv)
    args.file = path
    args.progress = False
    collector = EstimateCollector()
    try:
        d = replay_drive(args, extra_sinks=(collector,))
    except CliError as exc:
        return {"file": path, "failure": str(exc)}
    d["estimates"] = {"count": len(collector.estimates),
                      "sha256": estimates_digest(collector.estimates)}
    return d


def _options(args: argparse.Namespace) -> dict:
    """The options each task gets: plain data, and the tuning as ``NAME=VALUE`` texts (read
    and checked here, once, so that a worker elsewhere needs no --tuning-file)."""
    from twin.estimator_tuning_overrides import tuning_assignments

    from .common import load_tuning

    out = {name: getattr(args, name, None) for name, _flag in _PASSED_OPTIONS}
    tuning = load_tuning(args)
    out["tuning"] = [] if tuning is None else tuning_assignments(tuning)
    return out


def _refuse_file_outputs(args: argparse.Namespace) -> None:
    if getattr(args, "mcap", None) or getattr(args, "rrd", None) or args.pace:
        raise CliError("--mcap, --rrd and --pace are for one drive; a batch prints summaries")


def run_local(paths: list[str], options: dict, jobs: int) -> list[dict]:
    """The replays in a pool of ``jobs`` fresh processes (spawned: no forked numba state)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if jobs == 1:
        return [replay_task(p, options) for p in paths]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        return list(pool.map(replay_task, paths, [options] * len(paths)))


def run_dask(paths: list[str], options: dict, jobs: int, scheduler: str | None) -> list[dict]:
    """The replays as Dask tasks: on ``scheduler``, or on a loopback ``LocalCluster``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise CliError("Dask is not installed: pip install -e '.[fleet]'") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CliError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        cluster = None
    else:
        # loopback only, no dashboard: nothing binds beyond this host
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(replay_task, paths, [options] * len(paths), pure=False)
        return client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _row(d: dict) -> list[str]:
    if "failure" in d:
        return [os.path.basename(d["file"]), "failed: " + d["failure"]] + [""] * 5
    est = d.get("estimate") or {}
    tr = d.get("truth") or {}

    def um(x):
        return "-" if x is None or not math.isfinite(x) else f"{x * 1e6:.2f}"

    clearance = f"{um(est.get('bearing_clearance_m'))} +/- {um(est.get('bearing_clearance_std_m'))}"
    return [os.path.basename(d["file"]), f"{d['duration_s']:.2f}", f"{d['wall_s']:.1f}",
            str(d["messages"]["accepted"]), clearance, um(tr.get("bearing_clearance_m")),
            est.get("health", est.get("source", "-"))]


HEADERS = ["drive", "data s", "wall s", "accepted", "clearance um", "true um", "health"]


def print_table(results: list[dict], wall_s: float, engine: str, out=None) -> None:
    out = out or sys.stdout
    rows = [_row(d) for d in results]
    title = f"twin replay: {len(results)} drives on {engine} in {wall_s:.1f} s"
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(HEADERS)]
        print(title, file=out)
        for r in [HEADERS, *rows]:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)), file=out)
        return
    table = Table(title=title)
    for h in HEADERS:
        table.add_column(h, justify="left" if h in ("drive", "health") else "right")
    for r in rows:
        table.add_row(*r)
    Console(file=out, width=120).print(table)


def run_batch(args: argparse.Namespace) -> int:
    """``twin replay A.mcap B.mcap ... [--jobs N] [--dask | --scheduler URL] [--json]``."""
    from .common import print_json

    _refuse_file_outputs(args)
    paths = [str(p) for p in args.files]
    for p in paths:
        if not (os.path.isfile(p) or os.path.isdir(p)):  # a directory: a split log's pieces
            raise CliError(f"no such recording: {p}")
    if args.jobs is not None and not 1 <= args.jobs <= 256:
        raise CliError(f"--jobs must be in [1, 256], got {args.jobs}")
    jobs = args.jobs or min(len(paths), os.cpu_count() or 1)
    t0 = time.monotonic()
    if args.dask or args.scheduler:
        engine = f"Dask {args.scheduler}" if args.scheduler else f"a Dask LocalCluster of {jobs}"
        results = run_dask(paths, _options(args), jobs, args.scheduler)
    else:
        engine = f"{jobs} local process{'es' if jobs > 1 else ''}"
        results = run_local(paths, _options(args), jobs)
    wall = time.monotonic() - t0
    if args.json:
        print_json({"engine": engine, "wall_s": wall, "drives": results})
    else:
        print_table(results, wall, engine)
    return 2 if any("failure" in d for d in results) else 0
