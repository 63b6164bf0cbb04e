"""``twin status [--watch] [--json]``: the fleet view, one row per asset, over Zenoh.

It asks, with Zenoh ``get``, every twin's last-value queryable
(``gearbox/*/twin/last/{status,estimate}``), every supervisor of ``twin fleet``
(``gearbox/*/fleet/supervisor``), and the liveliness tokens (``gearbox/*/alive/*``), so it
needs nothing but the fleet's Zenoh configuration. A row shows health, the clearance with its
sigma, the centre distance, lag, real-time factor, rejected and shed messages, restarts, and
the age of the last estimate: in data time behind the twin's own status, and, with
``--watch``, in wall time since it last changed. An asset whose plant has left or whose input
stopped shows its loop state (``stale_input``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass

from twin.json_values import jsonable

from . import CliError
from .common import positive_float, serve_port
from .zenoh_links import add_zenoh_args, open_session, zenoh_config

ROOT = "gearbox"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "status", help="the fleet view: one row per asset, from Zenoh",
        description="Query gearbox/*/twin/last/*, gearbox/*/fleet/supervisor and the "
                    "liveliness tokens over Zenoh and show one row per asset.")
    p.add_argument("--watch", action="store_true", help="refresh until interrupted")
    p.add_argument("--every-s", type=positive_float, default=1.0,
                   help="refresh period with --watch (default 1 s)")
    p.add_argument("--count", type=int, default=None,
                   help="with --watch: stop after this many refreshes")
    p.add_argument("--timeout-s", type=positive_float, default=2.0,
                   help="how long to wait for the replies of one query (default 2 s)")
    p.add_argument("--json", action="store_true",
                   help="print JSON (one object; with --watch, one line per refresh)")
    p.add_argument("--rrd", metavar="FILE.rrd", default=None,
                   help="with --watch: log the fleet to a Rerun file, one entity per asset")
    p.add_argument("--rerun-serve", type=serve_port, metavar="PORT", default=None,
                   help="with --watch: serve the fleet view live on 127.0.0.1:PORT")
    add_zenoh_args(p, "plant")  # a client of the fleet, like a plant: it connects


@dataclass
class AssetRow:
    """What the fleet view knows of one asset (SI units; ``None`` where nothing came)."""

    asset: str
    twin_alive: bool = False
    plant_alive: bool = False
    state: str | None = None
    health: str | None = None
    bearing_clearance_m: float | None = None
    bearing_clearance_std_m: float | None = None
    center_distance_m: float | None = None
    center_distance_std_m: float | None = None
    lag_s: float | None = None
    realtime_factor: float | None = None
    accepted: int | None = None
    rejected: int | None = None
    shed: int | None = None
    lost: int | None = None
    restarts: int | None = None
    supervisor_state: str | None = None
    estimate_t_ns: int | None = None
    status_t_ns: int | None = None
    estimate_age_data_s: float | None = None
    """Data time between the last estimate and the twin's last status."""
    estimate_age_wall_s: float | None = None
    """Wall time since the estimate last changed (``--watch`` only)."""


def _asset_of(key: str, root: str) -> str | None:
    parts = key.split("/")
    return parts[1] if len(parts) >= 3 and parts[0] == root else None


def _replies(session, selector: str, timeout_s: float) -> list[tuple[str, dict]]:
    out = []
    for reply in session.get(selector, timeout=timeout_s):
        if reply.ok is None:
            continue
        try:
            payload = json.loads(reply.ok.payload.to_bytes())
        except (ValueError, UnicodeDecodeError):
            continue  # a foreign or broken answer is not a row
        if isinstance(payload, dict):
            out.append((str(reply.ok.key_expr), payload))
    return out


def _count(d: dict, name: str) -> int | None:
    v = d.get(name)
    if isinstance(v, dict):
        return int(sum(x for x in v.values() if isinstance(x, int | float)))
    return int(v) if isinstance(v, int | float) else None


def collect(session, root: str = ROOT, timeout_s: float = 2.0) -> dict[str, AssetRow]:
    """One snapshot of the fleet: rows by asset name."""
    rows: dict[str, AssetRow] = {}

    def row(asset: str) -> AssetRow:
        return rows.setdefault(asset, AssetRow(asset))

    for reply in session.liveliness().get(f"{root}/*/alive/*", timeout=timeout_s):
        if reply.ok is None:
            continue
        key = str(reply.ok.key_expr)
        asset = _asset_of(key, root)
        if asset is not None:
            role = key.rsplit("/", 1)[-1]
            r = row(asset)
            r.twin_alive |= role == "twin"
            r.plant_alive |= role == "plant"
    for key, d in _replies(session, f"{root}/*/twin/last/*", timeout_s):
        asset = _asset_of(key, root)
        if asset is None:
            continue
        r = row(asset)
        kind = key.rsplit("/", 1)[-1]
        if kind == "status":
            r.state = d.get("state")
            r.lag_s = d.get("lag_s")
            r.realtime_factor = d.get("realtime_factor")
            r.accepted = _count(d, "accepted")
            r.rejected = _count(d, "rejected")
            r.shed = _count(d, "shed") if "shed" in d else _count(d, "shed_by_reason")
            r.lost = _count(d, "lost") if "lost" in d else _count(d, "lost_by_stream")
            r.status_t_ns = d.get("t_ns")
        elif kind == "estimate":
            r.health = d.get("health")
            r.bearing_clearance_m = d.get("bearing_clearance_m")
            r.bearing_clearance_std_m = d.get("bearing_clearance_std_m")
            r.center_distance_m = d.get("center_distance_m")
            r.center_distance_std_m = d.get("center_distance_std_m")
            r.estimate_t_ns = d.get("t_ns")
        elif kind == "state" and r.center_distance_m is None:
            r.center_distance_m = d.get("center_distance_m")  # open loop: the model's
    for key, d in _replies(session, f"{root}/*/fleet/supervisor", timeout_s):
        asset = _asset_of(key, root)
        if asset is not None:
            r = row(asset)
            r.restarts = d.get("restarts")
            r.supervisor_state = d.get("state")
    for r in rows.values():
        if r.estimate_t_ns is not None and r.status_t_ns is not None:
            r.estimate_age_data_s = max(0.0, (r.status_t_ns - r.estimate_t_ns) * 1e-9)
    return dict(sorted(rows.items()))


# --------------------------------------------------------------------------- presentation


def _um(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x * 1e6:.2f}"


def _num(x: float | int | None, fmt: str) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt % x


HEADERS = ("asset", "twin", "plant", "state", "health", "clearance um", "centre mm",
           "lag s", "x real time", "rejected", "shed", "lost", "restarts", "est. age s")


def cells(r: AssetRow) -> list[str]:
    age = r.estimate_age_wall_s if r.estimate_age_wall_s is not None else r.estimate_age_data_s
    return [r.asset, "alive" if r.twin_alive else "gone", "alive" if r.plant_alive else "gone",
            r.state or "-", r.health or "-",
            f"{_um(r.bearing_clearance_m)} +/- {_um(r.bearing_clearance_std_m)}",
            _num(None if r.center_distance_m is None else r.center_distance_m * 1e3, "%.4f"),
            _num(r.lag_s, "%.2f"), _num(r.realtime_factor, "%.1f"), _num(r.rejected, "%d"),
            _num(r.shed, "%d"), _num(r.lost, "%d"), _num(r.restarts, "%d"), _num(age, "%.1f")]


def render(rows: dict[str, AssetRow], title: str):
    """A rich Table when rich is installed, else plain text."""
    try:
        from rich.table import Table
    except ImportError:
        lines = [list(HEADERS), *(cells(r) for r in rows.values())]
        widths = [max(len(line[i]) for line in lines) for i in range(len(HEADERS))]
        body = "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True))
                         for line in lines)
        return f"{title}\n{body}"
    table = Table(title=title)
    for h in HEADERS:
        table.add_column(h, justify="left" if h in ("asset", "state", "health") else "right")
    for r in rows.values():
        style = None
        if r.state not in ("running", None) or (r.health not in ("ok", None)):
            style = "yellow"
        if not r.twin_alive:
            style = "red"
        table.add_row(*cells(r), style=style)
    return table


def _print(obj) -> None:
    try:
        from rich.console import Console
    except ImportError:
        print(obj, flush=True)
        return
    Console(width=160).print(obj)


def _as_json(rows: dict[str, AssetRow]) -> str:
    return json.dumps(jsonable({"t_unix_s": time.time(),
                                   "assets": {k: asdict(v) for k, v in rows.items()}}),
                      allow_nan=False)


def run(args: argparse.Namespace) -> int:
    if (args.rrd or args.rerun_serve is not None) and not args.watch:
        raise CliError("--rrd and --rerun-serve need --watch (the view is a time series)")
    if args.count is not None and args.count < 1:
        raise CliError(f"--count must be at least 1, got {args.count}")
    config = zenoh_config(args, "plant")
    if json.loads(config.get_json("mode")) == "client":
        # a live twin waits for its router for ever, by design; a query must not (it hung)
        config.insert_json5("connect/timeout_ms", str(max(1, round(args.timeout_s * 1000))))
    session = open_session(config, "twin status")
    view = None
    try:
        if not args.watch:
            rows = collect(session, timeout_s=args.timeout_s)
            info = session.info
            if not rows and not (info.peers_zid() or info.routers_zid()):
                from .zenoh_links import unreachable_reason

                # an empty table alone reads as an empty fleet (stderr: stdout may be JSON)
                print(f"twin status: warning: not connected: "
                      f"{unreachable_reason(session, config)}", file=sys.stderr)
            if args.json:
                print(_as_json(rows), flush=True)
            else:
                _print(render(rows, f"fleet: {len(rows)} assets"))
            return 0
        if args.rrd or args.rerun_serve is not None:
            from bridges.fleet_view import FleetRerunView

            view = FleetRerunView(rrd_path=args.rrd, serve_grpc_port=args.rerun_serve)
        return _watch(session, args, view)
    except KeyboardInterrupt:
        return 130
    finally:
        if view is not None:
            view.close()
        session.close()


def _watch(session, args: argparse.Namespace, view) -> int:
    changed_at: dict[str, tuple[int | None, float]] = {}
    n = 0
    live = None
    if not args.json:
        try:
            from rich.live import Live

            live = Live(render({}, "fleet"), refresh_per_second=4).__enter__()
        except ImportError:
            live = None
    try:
        while args.count is None or n < args.count:
            t0 = time.monotonic()
            rows = collect(session, timeout_s=args.timeout_s)
            for name, r in rows.items():
                last = changed_at.get(name)
                if last is None or last[0] != r.estimate_t_ns:
                    changed_at[name] = (r.estimate_t_ns, t0)
                if r.estimate_t_ns is not None:
                    r.estimate_age_wall_s = t0 - changed_at[name][1]
            n += 1
            if view is not None:
                view.log(rows, time.time())
            if args.json:
                print(_as_json(rows), flush=True)
            elif live is not None:
                live.update(render(rows, f"fleet: {len(rows)} assets"))
            else:
                _print(render(rows, f"fleet: {len(rows)} assets"))
            if args.count is not None and n >= args.count:
                break
            time.sleep(max(0.0, args.every_s - (time.monotonic() - t0)))
    finally:
        if live is not None:
            live.__exit__(None, None, None)
    return 0

