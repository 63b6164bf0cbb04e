"""Thin, safe Zenoh plumbing: isolated configs, polling subscribers, publishers, liveliness.

No physics and no model work here, and no work in Zenoh callbacks: callbacks need the GIL and
starve under a busy Python loop, so every receiver below is a bounded channel that the loop
drains with ``try_recv`` between steps.

Why FIFO channels and not ring channels: a ring channel silently drops the oldest messages
when the loop falls behind, so the twin would integrate across a hole in the accelerometer
stream without knowing it. A FIFO channel never drops; when it is full, Zenoh's receive path
waits, the transport's queues fill, and a publisher declared with congestion control BLOCK
waits too. The plant is slowed down (back-pressure) instead of the twin losing data, and the
twin's lag, reported in ``twin/status``, shows it. Streams where losing a message is acceptable
(``twin/status``) are published with congestion control DROP, so a stalled consumer of status
can never hold the twin back.

The default configuration is isolated: no multicast or gossip scouting, listen and connect
only on the endpoints given, nothing bound beyond 127.0.0.1 unless asked. Users bring their
own network set-up (routers, TLS, authentication) as a Zenoh config file.

``python -m bridges.zenoh_io --router tcp/127.0.0.1:7447`` runs a Zenoh router (the Python package
can act as one; there is no separate router executable on PyPI).
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import zenoh

from bridges.codec import validate_prefix

DEFAULT_CAPACITY = 4096
"""Default depth of a subscriber channel: 40 s of 10 ms accelerometer blocks."""
CONNECT_RETRY_PERIOD_INIT_MS = 50
"""First retry period of a failed connect (Zenoh's default makes a peer wait ~1.5 s)."""
CONNECT_RETRY_PERIOD_MAX_MS = 1000
MODES = ("peer", "client", "router")
JSON_ENCODING = "application/json"


def loopback_endpoint(port: int) -> str:
    """A TCP endpoint on the loopback interface, e.g. ``tcp/127.0.0.1:7447``."""
    return f"tcp/127.0.0.1:{int(port)}"


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests and local set-ups)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _endpoints(value: str | Iterable[str]) -> list[str]:
    items = [value] if isinstance(value, str) else list(value)
    for e in items:
        if not isinstance(e, str) or "/" not in e:
            raise ValueError(f"not a Zenoh endpoint (e.g. tcp/127.0.0.1:7447): {e!r}")
    return items


def make_config(
    config_file: str | Path | None = None,
    connect: str | Iterable[str] = (),
    listen: str | Iterable[str] = (),
    mode: str | None = None,
) -> zenoh.Config:
    """A Zenoh configuration.

    Without ``config_file``: an isolated configuration in ``mode`` (default ``peer``) that
    scouts nobody (multicast and gossip off), listens only on ``listen`` and connects only to
    ``connect``; with neither, the session binds no socket at all. Failed connects are retried
    from 50 ms on, so a peer that starts before its listener still connects quickly.

    With ``config_file``: the user's file (``zenoh.Config.from_file``, JSON5), then only the
    overrides given explicitly here (non-empty ``connect``/``listen``, a ``mode``).
    """
    connect_eps = _endpoints(connect)
    listen_eps = _endpoints(listen)
    if mode is not None and mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if config_file is not None:
        config = zenoh.Config.from_file(str(config_file))
        if mode is not None:
            config.insert_json5("mode", json.dumps(mode))
        if connect_eps:
            config.insert_json5("connect/endpoints", json.dumps(connect_eps))
        if listen_eps:
            config.insert_json5("listen/endpoints", json.dumps(listen_eps))
        return config
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode or "peer"))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(listen_eps))
    config.insert_json5("connect/endpoints", json.dumps(connect_eps))
    retry = {
        "period_init_ms": CONNECT_RETRY_PERIOD_INIT_MS,
        "period_max_ms": CONNECT_RETRY_PERIOD_MAX_MS,
        "period_increase_factor": 2,
    }
    config.insert_json5("connect/retry", json.dumps(retry))
    if mode == "client":
        # A client retries its router for ever instead of failing to open.
        config.insert_json5("connect/timeout_ms", "-1")
        config.insert_json5("connect/exit_on_failure", "false")
    return config


def config_endpoints(config: zenoh.Config, which: str) -> list[str]:
    """The ``listen`` or ``connect`` endpoints a config gives its own mode (a config file may
    give one list per mode); strategy groups are flattened to their locators."""
    if which not in ("listen", "connect"):
        raise ValueError(f"which must be listen or connect, got {which!r}")
    value = json.loads(config.get_json(f"{which}/endpoints") or "[]")
    if isinstance(value, dict):
        mode = json.loads(config.get_json("mode") or "null") or "peer"
        value = value.get(mode, [])
    out: list[str] = []
    for item in value or []:
        if isinstance(item, str):
            out.append(item)
        elif isinstance(item, dict):
            out.extend(str(e) for e in item.get("locators", []))
    return out


def uses_password(config: zenoh.Config) -> bool:
    """Whether the config sets a user/password for this side (``transport/auth/usrpwd``)."""
    return json.loads(config.get_json("transport/auth/usrpwd/user") or "null") is not None


@contextmanager
def open_session(config: zenoh.Config) -> Iterator[zenoh.Session]:
    """Open a session and always close it (a callback left declared at exit hangs Python)."""
    session = zenoh.open(config)
    try:
        yield session
    finally:
        session.close()


class PollingSubscriber:
    """A subscriber whose samples wait in a bounded FIFO channel until :meth:`drain`.

    No sample is ever dropped here: when the channel is full, Zenoh waits (see the module
    docstring for why). Drain at least as fast as data arrives.
    """

    def __init__(self, session: zenoh.Session, key_expr: str, capacity: int = DEFAULT_CAPACITY):
        if capacity < 1:
            raise ValueError("capacity must be at least 1")
        self.key_expr = key_expr
        self.capacity = capacity
        self.deletes = 0
        """DELETE samples seen and skipped (the protocol never sends them)."""
        self._sub = session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._closed = False

    def drain(self, max_messages: int | None = None) -> list[tuple[str, bytes]]:
        """Up to ``max_messages`` waiting ``(key, payload)`` pairs, oldest first; never blocks."""
        out: list[tuple[str, bytes]] = []
        if self._closed:
            return out
        try_recv = self._sub.try_recv
        put = zenoh.SampleKind.PUT
        while max_messages is None or len(out) < max_messages:
            sample = try_recv()
            if sample is None:
                break
            if sample.kind != put:
                self.deletes += 1
                continue
            out.append((str(sample.key_expr), sample.payload.to_bytes()))
        return out

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sub.undeclare()
            except zenoh.ZError:  # session already closed
                pass

    def __enter__(self) -> PollingSubscriber:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class Publisher:
    """A declared publisher of JSON payloads on one key.

    ``block=True`` (congestion control BLOCK) for data streams: a full queue makes ``put``
    wait rather than lose the message. ``block=False`` (DROP) only where losing a message is
    acceptable, such as ``twin/status``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        *,
        reliable: bool = True,
        block: bool = True,
        encoding: str = JSON_ENCODING,
    ):
        self.key = key
        self._pub = session.declare_publisher(
            key,
            encoding=zenoh.Encoding(encoding),
            congestion_control=(
                zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
            ),
            reliability=(zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT),
        )
        self._closed = False

    def put(self, payload: bytes) -> None:
        self._pub.put(payload)

    @property
    def matching(self) -> bool:
        """Whether a subscriber matches now (``matching_status`` itself is always truthy)."""
        return bool(self._pub.matching_status.matching)

    def wait_for_subscribers(self, timeout_s: float = 5.0) -> bool:
        """Wait until a subscriber matches; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while not self.matching:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._pub.undeclare()
            except zenoh.ZError:
                pass

    def __enter__(self) -> Publisher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- liveliness


def alive_key(prefix: str, role: str) -> str:
    """Liveliness key of a participant, e.g. ``gearbox/demo/alive/plant``."""
    if not role or any(c in role for c in "/*$?# "):
        raise ValueError(f"bad liveliness role {role!r}")
    return f"{validate_prefix(prefix)}/alive/{role}"


def declare_liveliness_token(session: zenoh.Session, key: str) -> zenoh.LivelinessToken:
    """Announce this session as alive on ``key`` until the token is undeclared or we die."""
    return session.liveliness().declare_token(key)


@dataclass(frozen=True)
class LivelinessEvent:
    kind: str
    """``join`` or ``leave``."""
    key: str


class LivelinessWatcher:
    """Who is alive under ``key_expr``: join/leave events from a non-blocking :meth:`poll`.

    A liveliness subscriber (FIFO channel) reports changes; an initial liveliness ``get``
    reports tokens declared before the watcher. Events are deduplicated against the set of
    keys known alive, so a token seen by both yields one ``join``.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        capacity: int = 256,
        query_timeout_s: float = 5.0,
    ):
        self.key_expr = key_expr
        liveliness = session.liveliness()
        self._sub = liveliness.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._replies = liveliness.get(
            key_expr, zenoh.handlers.FifoChannel(capacity), timeout=query_timeout_s
        )
        self._alive: set[str] = set()
        self._closed = False

    @property
    def alive(self) -> frozenset[str]:
        return frozenset(self._alive)

    def _join(self, key: str, out: list[LivelinessEvent]) -> None:
        if key not in self._alive:
            self._alive.add(key)
            out.append(LivelinessEvent("join", key))

    def poll(self) -> list[LivelinessEvent]:
        """Events since the last poll, oldest first; never blocks."""
        out: list[LivelinessEvent] = []
        if self._closed:
            return out
        if self._replies is not None:
            while True:
                try:
                    reply = self._replies.try_recv()
                except zenoh.ZError:  # query finished and channel closed
                    reply = None
                    self._replies = None
                if reply is None:
                    break
                if reply.ok is not None:
                    self._join(str(reply.ok.key_expr), out)
        while (sample := self._sub.try_recv()) is not None:
            key = str(sample.key_expr)
            if sample.kind == zenoh.SampleKind.PUT:
                self._join(key, out)
            elif key in self._alive:
                self._alive.discard(key)
                out.append(LivelinessEvent("leave", key))
        return out

    def wait_for(self, kind: str, key: str, timeout_s: float = 5.0) -> bool:
        """Poll until ``key`` is alive (``join``) or gone (``leave``); False on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.poll()
            if (key in self._alive) == (kind == "join"):
                return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._sub.undeclare()
            except zenoh.ZError:
                pass

    def __enter__(self) -> LivelinessWatcher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- router


@contextmanager
def run_router(
    listen_endpoint: str | Sequence[str], config_file: str | Path | None = None
) -> Iterator[zenoh.Session]:
    """Run a Zenoh router in this process for the duration of the ``with`` block."""
    config = make_config(config_file, listen=listen_endpoint, mode="router")
    with open_session(config) as session:
        yield session


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bridges.zenoh_io", description="Zenoh helpers of the gear twin."
    )
    parser.add_argument(
        "--router",
        metavar="ENDPOINT",
        action="append",
        help="run a router listening on ENDPOINT (repeatable), until SIGINT/SIGTERM",
    )
    parser.add_argument("--config", metavar="FILE", help="Zenoh config file (JSON5)")
    args = parser.parse_args(argv)
    if not args.router:
        parser.print_help()
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with run_router(args.router, args.config) as session:
        print(f"router {session.zid()} listening on {' '.join(args.router)}", flush=True)
        while not stop.wait(0.2):
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
