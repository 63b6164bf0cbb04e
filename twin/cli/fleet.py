"""``twin fleet FLEET.toml``: start and supervise one ``twin run`` process per asset.

Each asset's twin subscribes under ``gearbox/<asset>`` through the fleet's shared Zenoh
configuration (routers, TLS, credentials): Zenoh is the distribution layer, so plants and
twins on other machines need only a router endpoint. The supervisor:

- starts every twin, with its own parameter file, estimator and directory of logs (files
  named with the start time, so that a restarted twin never overwrites its predecessor's);
- restarts a twin that crashes (exit status not 0, or killed), after a back-off that doubles
  from ``backoff_initial_s`` up to ``backoff_max_s`` and resets once a twin has run for
  ``stable_after_s``; every restart is counted, printed, and served over Zenoh on
  ``gearbox/<asset>/fleet/supervisor`` (``twin status`` shows it);
- on SIGTERM or SIGINT, sends SIGTERM to every twin (each finishes its files), waits up to
  ``stop_timeout_s``, kills what is left, and exits 0 (SIGTERM) or 130 (SIGINT).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from . import CliError
from .fleet_config import AssetConfig, FleetConfig, FleetConfigError, load_fleet

POLL_S = 0.2


def add_parser(sub) -> None:
    p = sub.add_parser(
        "fleet", help="start and supervise one twin per asset of a fleet file",
        description="Start one `twin run` per [[asset]] of FLEET.toml under gearbox/<asset>, "
                    "restart crashed twins with back-off, serve their supervision state on "
                    "gearbox/<asset>/fleet/supervisor, stop them all cleanly on SIGTERM. The "
                    "file's schema is docs/fleet.schema.json.",
        epilog="Exit status: 0 after SIGTERM or when every twin ended by itself, 130 after "
               "SIGINT, 2 for a bad fleet file.")
    p.add_argument("fleet_file", metavar="FLEET.toml", help="the fleet file")
    p.add_argument("--check", action="store_true",
                   help="validate the file, print the commands it would run, and exit")
    p.add_argument("--json", action="store_true", help="with --check: print as JSON")


def _stamp() -> str:
    return datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")


def twin_command(asset: AssetConfig, fleet: FleetConfig, stamp: str) -> list[str]:
    """The ``twin run`` command line of one asset's twin."""
    cmd = [sys.executable, "-m", "twin.cli", "run", "--prefix", asset.prefix,
           *fleet.zenoh.args(), "--parameters", asset.parameters,
           "--estimator", asset.estimator, "--state-rate-hz", repr(asset.state_rate_hz),
           "--stale-after-s", repr(asset.stale_after_s), "--no-status-line", "--json"]
    # split logs name their pieces with the asset and start time themselves
    split = any(a in ("--split-s", "--split-mb") for a in asset.extra_args)
    stem = "twin" if split else f"twin_{asset.name}_{stamp}"
    if asset.mcap:
        cmd += ["--mcap", str(asset.directory / f"{stem}.mcap")]
    if asset.rrd:
        cmd += ["--rrd", str(asset.directory / f"{stem}.rrd")]
    for item in asset.tuning:
        cmd += ["--tuning", item]
    return cmd + list(asset.extra_args)


@dataclass
class Supervised:
    """One asset's twin process and its supervision record."""

    asset: AssetConfig
    proc: subprocess.Popen | None = None
    state: str = "starting"
    """starting, running, backoff, stopped (by us) or finished (exited 0 by itself)."""
    restarts: int = 0
    failures_in_a_row: int = 0
    started_at: float = 0.0
    next_start_at: float = 0.0
    last_exit_code: int | None = None

    def info(self) -> dict:
        now = time.monotonic()
        return {
            "asset": self.asset.name, "prefix": self.asset.prefix, "state": self.state,
            "pid": self.proc.pid if self.proc is not None and self.proc.poll() is None
            else None,
            "restarts": self.restarts, "last_exit_code": self.last_exit_code,
            "uptime_s": now - self.started_at if self.state == "running" else 0.0,
            "restart_in_s": max(0.0, self.next_start_at - now) if self.state == "backoff"
            else None,
        }


class Supervisor:
    """Runs the fleet's twins until stopped (see the module docstring)."""

    def __init__(self, fleet: FleetConfig, out=sys.stdout) -> None:
        self.fleet = fleet
        self.out = out
        self.members = [Supervised(a) for a in fleet.assets]
        self.stop_event = threading.Event()
        self.stop_signal: int | None = None
        self._lock = threading.Lock()

    def say(self, text: str) -> None:
        print(f"twin fleet: {text}", file=self.out, flush=True)

    def _start(self, m: Supervised) -> None:
        m.asset.directory.mkdir(parents=True, exist_ok=True)
        log = open(m.asset.directory / "twin.log", "ab")  # noqa: SIM115 - child keeps it
        try:
            m.proc = subprocess.Popen(twin_command(m.asset, self.fleet, _stamp()),
                                      stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL)
        finally:
            log.close()
        m.state = "running"
        m.started_at = time.monotonic()
        self.say(f"{m.asset.name}: started pid {m.proc.pid}"
                 + (f" (restart {m.restarts})" if m.restarts else ""))

    def _backoff_s(self, m: Supervised) -> float:
        s = self.fleet.supervisor
        return min(s.backoff_max_s, s.backoff_initial_s * 2.0 ** (m.failures_in_a_row - 1))

    def _on_exit(self, m: Supervised, code: int) -> None:
        m.last_exit_code = code
        ran_s = time.monotonic() - m.started_at
        policy = self.fleet.supervisor.restart
        crashed = code != 0
        if ran_s >= self.fleet.supervisor.stable_after_s:
            m.failures_in_a_row = 0
        if policy == "never" or (policy == "on-failure" and not crashed):
            m.state = "finished" if not crashed else "stopped"
            self.say(f"{m.asset.name}: exited with {code} after {ran_s:.1f} s; not restarted "
                     f"(restart = {policy})")
            return
        m.failures_in_a_row += 1
        delay = self._backoff_s(m)
        m.state = "backoff"
        m.next_start_at = time.monotonic() + delay
        self.say(f"{m.asset.name}: exited with {code} after {ran_s:.1f} s; restart "
                 f"{m.restarts + 1} in {delay:.1f} s")

    def step(self) -> None:
        """One supervision pass: reap exits, start what is due."""
        now = time.monotonic()
        with self._lock:
            for m in self.members:
                if m.state == "starting":
                    self._start(m)
                elif m.state == "running" and m.proc is not None:
                    code = m.proc.poll()
                    if code is not None:
                        self._on_exit(m, code)
                elif m.state == "backoff" and now >= m.next_start_at:
                    m.restarts += 1
                    self._start(m)

    def stop(self) -> None:
        """SIGTERM every twin (they finish their files), then SIGKILL after the timeout."""
        with self._lock:
            live = [m for m in self.members if m.proc is not None and m.proc.poll() is None]
            for m in self.members:
                if m.state in ("running", "backoff", "starting"):
                    m.state = "stopped"
        for m in live:
            m.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.fleet.supervisor.stop_timeout_s
        for m in live:
            try:
                m.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"{m.asset.name}: did not stop within "
                         f"{self.fleet.supervisor.stop_timeout_s:g} s; killed")
                m.proc.kill()
                m.proc.wait()
            m.last_exit_code = m.proc.returncode

    def infos(self) -> list[dict]:
        with self._lock:
            return [m.info() for m in self.members]

    def all_ended(self) -> bool:
        return all(m.state in ("finished", "stopped") for m in self.members)

    def run(self) -> None:
        while not self.stop_event.is_set():
            self.step()
            if self.all_ended():
                self.say("every twin has ended")
                return
            self.stop_event.wait(POLL_S)
        self.stop()


class SupervisorService:
    """Serves each asset's supervision record on Zenoh (queryable + liveliness token)."""

    def __init__(self, supervisor: Supervisor) -> None:
        import zenoh

        from bridges import zenoh_io as bz

        z = supervisor.fleet.zenoh
        config = bz.make_config(z.config, connect=z.connect, mode=z.mode)
        config.insert_json5("listen/endpoints", "[]")  # the twins listen, if anyone does
        self._zenoh = zenoh
        self.supervisor = supervisor
        self.session = zenoh.open(config)
        self.queryables = []
        self.tokens = []
        for m in supervisor.members:
            key = f"{m.asset.prefix}/fleet/supervisor"
            self.queryables.append(self.session.declare_queryable(
                key, lambda q, name=m.asset.name: self._answer(q, name)))
            self.tokens.append(bz.declare_liveliness_token(
                self.session, bz.alive_key(m.asset.prefix, "supervisor")))

    def _answer(self, query, name: str) -> None:
        # in a Zenoh thread: a look-up only
        for info in self.supervisor.infos():
            if info["asset"] == name:
                query.reply(f"{info['prefix']}/fleet/supervisor",
                            json.dumps(info).encode(),
                            encoding=self._zenoh.Encoding("application/json"))

    def close(self) -> None:
        for q in self.queryables:
            q.undeclare()
        for t in self.tokens:
            t.undeclare()
        self.session.close()


def _can_make(directory: Path) -> bool:
    """Whether ``directory`` exists as a writable directory or could be made: its nearest
    existing ancestor is one."""
    p = directory.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p.is_dir() and os.access(p, os.W_OK | os.X_OK)


def check_assets(fleet: FleetConfig, make_dirs: bool) -> None:
    """Each asset's ``twin run`` command line parses, its tuning applies and its directory
    is made (``make_dirs``) or could be; otherwise a CliError naming the asset, before any
    twin starts: a twin that cannot start would be restarted with back-off for ever (an
    unknown flag in ``extra_args`` did so)."""
    from twin.cli import build_parser

    from .common import load_tuning
    from .live import check_tuning_applies

    parser = build_parser(only="run")
    for a in fleet.assets:
        where = f"{fleet.path}: asset {a.name!r}"
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err):
                args = parser.parse_args(twin_command(a, fleet, "check")[3:])
        except SystemExit:
            said = err.getvalue().strip().splitlines() or ["bad arguments"]
            raise CliError(f"{where}: its twin would not start: {said[-1]}") from None
        try:
            check_tuning_applies(load_tuning(args), args.estimator)
        except (CliError, ValueError) as exc:
            raise CliError(f"{where}: {exc}") from None
    for a in fleet.assets:  # every command line first: a refused fleet makes nothing
        try:
            if make_dirs:
                a.directory.mkdir(parents=True, exist_ok=True)
            elif not _can_make(a.directory):
                raise OSError("not a writable directory")
        except OSError as exc:
            raise CliError(f"{fleet.path}: asset {a.name!r}: out_dir: cannot make {a.directory} "
                           f"({exc.strerror or exc})") from None


def run(args: argparse.Namespace) -> int:
    try:
        fleet = load_fleet(args.fleet_file)
    except FleetConfigError as exc:
        raise CliError(str(exc)) from None
    check_assets(fleet, make_dirs=not args.check)
    if args.check:
        plan = [{"asset": a.name, "prefix": a.prefix, "directory": str(a.directory),
                 "command": twin_command(a, fleet, "<start time>")} for a in fleet.assets]
        if args.json:
            print(json.dumps({"fleet": str(fleet.path), "assets": plan}, indent=2))
        else:
            for item in plan:
                print(f"{item['asset']}: {' '.join(item['command'])}")
        return 0
    sup = Supervisor(fleet)
    old = {}

    def on_signal(signum, _frame) -> None:
        sup.stop_signal = signum
        sup.stop_event.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        old[sig] = signal.signal(sig, on_signal)
    try:
        service = SupervisorService(sup)
    except Exception as exc:  # zenoh's own error types: a bad config or endpoint
        raise CliError(f"cannot open the fleet's Zenoh session: {exc}") from None
    try:
        sup.say(f"{len(fleet.assets)} assets from {fleet.path}: "
                + ", ".join(a.name for a in fleet.assets))
        sup.run()
    finally:
        if not sup.all_ended():
            sup.stop()
        service.close()
        for sig, h in old.items():
            signal.signal(sig, h)
    restarts = sum(m.restarts for m in sup.members)
    sup.say(f"stopped; {restarts} restart{'s' if restarts != 1 else ''} in all")
    return 130 if sup.stop_signal == signal.SIGINT else 0


def write_schema(path: str | Path) -> None:
    """Write the fleet file's JSON Schema (docs/fleet.schema.json)."""
    from .fleet_config import schema_text

    Path(path).write_text(schema_text())
