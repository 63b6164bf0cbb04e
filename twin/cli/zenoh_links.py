"""Zenoh for the live commands: their arguments and sessions, and what they say about their
links: where they listen, and why nobody is on the other side (from the session's state and
from Zenoh's log, see :mod:`bridges.zenoh_log`)."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from . import CliError
from .common import OPTIONS

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where ``twin run`` listens and ``twin plant`` connects when told nothing (loopback)."""


def add_zenoh_args(p: argparse.ArgumentParser, role: str) -> None:
    p.add_argument("--prefix", default="gearbox/demo",
                   help="Zenoh key prefix (default gearbox/demo)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh config file (JSON5): routers, TLS, authentication, access "
                        "control (examples in docs/zenoh/); replaces the isolated loopback "
                        "default")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect to this Zenoh endpoint (repeatable)"
                        + (f"; default {DEFAULT_ENDPOINT} unless --listen is given"
                           if role == "plant" else ""))
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen on this Zenoh endpoint (repeatable)"
                        + (f"; default {DEFAULT_ENDPOINT} unless --connect is given"
                           if role == "twin" else ""))
    p.add_argument("--mode", choices=("peer", "client"), default=None,
                   help="Zenoh session mode (default peer; client to go through a router)")


def zenoh_config(args: argparse.Namespace, role: str):
    """The session config: isolated on loopback unless a config file or endpoints say more."""
    from bridges import codec
    from bridges import zenoh_io as bz

    try:
        codec.validate_prefix(args.prefix)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    connect, listen = list(args.connect), list(args.listen)
    if args.zenoh_config is None and not connect and not listen:
        (listen if role == "twin" else connect).append(DEFAULT_ENDPOINT)
    try:
        return bz.make_config(args.zenoh_config, connect=connect, listen=listen, mode=args.mode)
    except Exception as exc:  # zenoh raises its own error types for bad files
        raise CliError(f"bad Zenoh configuration: {exc}") from None


OPEN_NOTICE_S = 2.0
"""After this long without a session (a client waiting for its router) the command says so."""


def open_session(config, label: str = "twin"):
    """Open the session, with Zenoh's log turned on first (once per process) so that refused
    connections can be explained (:mod:`bridges.zenoh_log`) and ``RUST_LOG`` works.

    ``zenoh.open`` blocks a client until its router answers (``make_config``: for ever, so
    that a twin may start before its router), and a signal cannot reach Python inside it:
    it runs on a thread of its own, while this one waits, says after ``OPEN_NOTICE_S`` what
    it waits for, and stays interruptible (Ctrl-C: exit 130)."""
    import threading

    import zenoh

    from bridges import zenoh_io as bz
    from bridges import zenoh_log

    zenoh_log.start(capture=OPTIONS.capture_zenoh_log, verbose=OPTIONS.verbose)
    got: dict = {}

    def _open() -> None:
        try:
            got["session"] = zenoh.open(config)
        except Exception as exc:  # noqa: BLE001 - e.g. the listen port is taken
            got["error"] = exc

    opener = threading.Thread(target=_open, name="zenoh-open", daemon=True)
    opener.start()
    opener.join(OPEN_NOTICE_S)
    if opener.is_alive():
        where = " ".join(bz.config_endpoints(config, "connect")) or "(none configured)"
        print(f"{label}: waiting for a Zenoh router at {where} (a client retries until one "
              "answers; Ctrl-C stops)", file=sys.stderr, flush=True)
        try:
            while opener.is_alive():
                opener.join(0.2)
        except KeyboardInterrupt:
            zenoh_log.orphaned_session()
            raise
    if "error" in got:
        raise CliError(f"cannot open the Zenoh session: {got['error']}") from None
    return got["session"]


def listening_endpoints(config, wait_s: float = 0.3) -> list[str]:
    """Where this session listens: what Zenoh said it can be reached at (the real ports, for
    ``:0`` too) when its log is read, else the config's ``listen`` endpoints."""
    from bridges import zenoh_io as bz
    from bridges import zenoh_log

    configured = bz.config_endpoints(config, "listen")
    if zenoh_log.DIAGNOSIS.active and configured:
        deadline = time.monotonic() + wait_s  # the log reader may be a moment behind
        while not zenoh_log.DIAGNOSIS.listening() and time.monotonic() < deadline:
            time.sleep(0.01)
        return zenoh_log.DIAGNOSIS.listening() or configured
    return configured


def unreachable_reason(session, config) -> str:
    """Why nobody on the other side is there, in words: from the session's state (connected
    to someone who does not subscribe) or from Zenoh's log (why a link failed)."""
    from bridges import zenoh_io as bz
    from bridges import zenoh_log

    info = session.info
    nodes = len(info.peers_zid()) + len(info.routers_zid())
    if nodes:
        return (f"connected to {nodes} Zenoh node(s), but none subscribes: another --prefix, or "
                "an access_control rule denies it")
    connect = bz.config_endpoints(config, "connect")
    if not connect:
        return "no connect endpoint and nobody connected to our listener"
    if not zenoh_log.DIAGNOSIS.active:
        return (f"nothing connected at {' '.join(connect)} (RUST_LOG=debug shows Zenoh's "
                "reasons)")
    why = zenoh_log.DIAGNOSIS.connect_failure(connect)
    if why is None:
        level = os.environ.get("RUST_LOG")
        hint = f" at RUST_LOG={level} (its debug level names it)" if level else ""
        return f"nothing connected at {' '.join(connect)}; Zenoh's log gave no reason{hint}"
    if "authentication refused" in why and not bz.uses_password(config):
        why += " (this side has no user/password configured)"
    return why


class LinkReporter:
    """Prints, as they happen, the connections Zenoh refused and why (a twin's own words)."""

    def __init__(self, label: str, session, config, every_s: float = 0.5,
                 repeat_s: float = 10.0, unreachable_after_s: float = 3.0) -> None:
        from bridges import zenoh_io as bz

        self.label, self.session, self.config = label, session, config
        self.every_s, self.repeat_s = every_s, repeat_s
        self._refused: dict[str, int] = {}
        self._said: dict[str, float] = {}
        self._next = time.monotonic() + every_s
        self._connect = bz.config_endpoints(config, "connect")
        self._unreachable_at = time.monotonic() + unreachable_after_s
        self._told_unreachable = False

    def __call__(self, final: bool = False) -> None:
        """Report what is new (at most every ``every_s``; everything held back if ``final``).
        A refusal is printed when first seen, then its repeats at most every ``repeat_s``."""
        from bridges import zenoh_log

        now = time.monotonic()
        if not zenoh_log.DIAGNOSIS.active or (now < self._next and not final):
            return
        self._next = now + self.every_s
        diag = zenoh_log.DIAGNOSIS
        connected = zenoh_log.link_peers(self.session) if diag.has_pending() else set()
        for text, n in diag.take_refusals(connected):
            self._refused[text] = self._refused.get(text, 0) + n
        for text, n in list(self._refused.items()):
            if now >= self._said.get(text, -math.inf) + self.repeat_s or final:
                times = "" if n == 1 else f" ({n} times)"
                print(f"{self.label}: refused {text}{times}", file=sys.stderr, flush=True)
                self._said[text] = now
                del self._refused[text]
        if self._connect and not self._told_unreachable and now > self._unreachable_at:
            # Checked once, at start-up: later losses show as stale input in the status.
            self._told_unreachable = True
            info = self.session.info
            if not info.peers_zid() and not info.routers_zid():
                print(f"{self.label}: warning: not connected: "
                      f"{unreachable_reason(self.session, self.config)}", file=sys.stderr,
                      flush=True)
