"""Zenoh's own log, read so that a refused connection can be explained in words.

Zenoh (Rust) logs nothing until ``zenoh.init_log_from_env_or`` is called, and then writes to
the process's file descriptor 1, where it would mix with the program's own output (JSON
summaries, for one). :func:`start` turns the log on once per process and, when asked to
capture, puts a pipe on descriptor 1: a reader thread passes the program's own lines through
to the real stdout unchanged, sends the Zenoh lines that the user asked for to stderr, and
feeds every Zenoh line to :class:`Diagnosis`, which keeps what matters for connecting:

* why a configured endpoint could not be reached (``Unable to connect to configured peer``);
* which endpoints were tried, so that a link that opened and then died in the Zenoh
  handshake (user/password refused: Zenoh logs no reason for that) can be told apart;
* incoming connections refused by this side (a TLS handshake alert, or a link accepted that
  never became one of the session's links).

The log levels captured when ``RUST_LOG`` is unset are chosen for diagnosis
(:data:`DIAGNOSIS_DIRECTIVES`); of them only errors (and warnings with ``-v``) reach stderr,
each kind once, and not those the command explains in its own words. With ``RUST_LOG`` set,
Zenoh logs what it asks and all of it reaches stderr.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import sys
import threading
import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

DIAGNOSIS_DIRECTIVES = ",".join((
    "warn",
    "zenoh::net::runtime::orchestrator=debug",
    "zenoh_link_tcp::unicast=debug",
    "zenoh_link_tls=debug",
))
"""What Zenoh is asked to log when RUST_LOG is unset and the log is captured."""
HANDSHAKE_GRACE_S = 1.5
"""An accepted link with no session after this long was refused in the Zenoh handshake."""
LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR")

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LINE = re.compile(r"^\S+Z\s+(?P<level>TRACE|DEBUG|INFO|WARN|ERROR)\s+(?P<rest>.*)$")
_TARGET = re.compile(r"(?:^|\s|:)(?P<target>[a-z_][a-z0-9_]*(?:::[a-z0-9_]+)+): (?P<msg>.*)$")
_UNABLE = re.compile(r"Unable to connect to (?:configured peer |any of )?(?P<ep>\S+?)! "
                     r"(?P<why>.*?)(?:\.? Retry in .*)?$")
_TRY = re.compile(r"Try to connect: (?P<ep>\S+):\s")
_REACHED = re.compile(r"Zenoh can be reached at: (?P<ep>\S+)")
_ACCEPTED = re.compile(r"Accepted (?P<proto>TCP|TLS) connection on \S+?: (?P<peer>[^\s.]+(?:"
                       r"\.[^\s.]+)*:\d+)")
_SOURCE = re.compile(r" at /\S+:\d+\.?")


@dataclass(frozen=True)
class LogRecord:
    level: str
    target: str
    message: str


def parse_line(text: str) -> LogRecord | None:
    """A Zenoh log line (ANSI colours removed) as a record; None for any other text."""
    m = _LINE.match(text.strip())
    if m is None:
        return None
    t = _TARGET.search(m["rest"])
    if t is None:
        return LogRecord(m["level"], "", m["rest"])
    return LogRecord(m["level"], t["target"], t["msg"])


# reason found in Zenoh's message -> what it means, in the twin's words
_EXPLANATIONS = (
    ("UnknownIssuer", "TLS: the other side's certificate is not signed by our "
                      "root_ca_certificate (unknown CA)"),
    ("UnknownCA", "TLS handshake refused: the other side does not trust our certificate "
                  "(unknown CA)"),
    ("NotValidForName", "TLS: the other side's certificate does not name the host we "
                        "connected to"),
    ("CertificateRequired", "mutual TLS: the listener requires a client certificate "
                            "(connect_certificate / connect_private_key)"),
    ("peer sent no certificates", "mutual TLS: the connecting side sent no client "
                                  "certificate"),
    ("Expired", "TLS: a certificate has expired"),
    ("in response to an OpenSyn", "the other side closed the session in the Zenoh handshake: "
                                  "authentication refused (wrong or missing user/password in "
                                  "transport/auth/usrpwd)"),
    ("in response to an InitSyn", "the other side closed the session in the Zenoh handshake "
                                  "(a Zenoh setting differs, or authentication refused)"),
    ("InvalidContentType", "TLS handshake failed: the other side spoke plain TCP to a TLS "
                           "listener (use a tls/ endpoint and the CA certificate)"),
    ("corrupt message", "TLS handshake failed: the other side did not speak TLS"),
    ("early eof", "the listener closed the connection in the handshake: it may be a TLS "
                  "listener (use a tls/ endpoint) or it refused us"),
    ("Connection refused", "nothing listens there (connection refused)"),
    ("No route to host", "no route to the host"),
    ("Network is unreachable", "no route to the network"),
    ("timed out", "the connection timed out"),
    ("failed to lookup", "unknown host name"),
    ("No such file", "a certificate or key file named in the Zenoh config does not exist"),
)


def named_reason(raw: str) -> str | None:
    """The reason a Zenoh message names, in the twin's words; None if not recognised."""
    low = raw.lower()
    for needle, meaning in _EXPLANATIONS:
        if needle.lower() in low:
            return meaning
    return None


def explain(raw: str) -> str:
    """Zenoh's wording of a link failure as a short reason (raw text if not recognised)."""
    named = named_reason(raw)
    if named is not None:
        return named
    text = _SOURCE.sub("", raw).strip()
    return text if len(text) <= 200 else text[:197] + "..."


class Diagnosis:
    """What Zenoh's log said about links (thread-safe: fed by the reader thread)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.active = False
        """Whether the log is captured (without it there is nothing to diagnose from)."""
        self._connect_error: dict[str, str] = {}
        self._attempts: dict[str, int] = {}
        self._reached: list[str] = []
        self._pending: dict[str, tuple[str, float]] = {}
        self._refusals: deque[str] = deque(maxlen=10_000)

    def observe(self, rec: LogRecord, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        msg = rec.message
        with self._lock:
            if (m := _UNABLE.search(msg)) is not None:
                self._connect_error[m["ep"]] = m["why"]
            elif (m := _TRY.search(msg)) is not None:
                self._attempts[m["ep"]] = self._attempts.get(m["ep"], 0) + 1
            elif (m := _REACHED.search(msg)) is not None:
                if m["ep"] not in self._reached:
                    self._reached.append(m["ep"])
            elif (m := _ACCEPTED.search(msg)) is not None:
                self._pending[m["peer"]] = (m["proto"], now)
            elif rec.level == "WARN" and rec.target.startswith("zenoh_link_tls"):
                self._refusals.append(f"a TLS connection: {explain(msg)}")

    def listening(self) -> list[str]:
        """Endpoints the session said it can be reached at (empty without capture)."""
        with self._lock:
            return list(self._reached)

    def connect_failure(self, endpoints: list[str]) -> str | None:
        """Why the given connect endpoints did not give a session, or None if nothing is known.

        A logged link error names the reason. A link that was tried, raised no error and still
        gave no session was closed by the other side in the Zenoh handshake; Zenoh logs no
        reason for that, and the usual one is a refused user/password.
        """
        with self._lock:
            for ep in endpoints:
                if ep in self._connect_error:
                    return f"{ep}: {explain(self._connect_error[ep])}"
            for ep in endpoints:
                if self._attempts.get(ep):
                    return (f"{ep}: the link opened but the other side closed it in the Zenoh "
                            "handshake: authentication refused (wrong or missing user/password "
                            "in transport/auth/usrpwd) or another Zenoh protocol setting "
                            "differs")
        return None

    def has_pending(self) -> bool:
        """Whether accepted links wait to be seen among the session's links."""
        with self._lock:
            return bool(self._pending)

    def take_refusals(self, connected: Iterable[str] = (), now: float | None = None
                      ) -> list[tuple[str, int]]:
        """Incoming connections refused since the last call: each distinct sentence once,
        with how many times it happened (a refused peer retries many times a second).

        ``connected``: the remote addresses (``host:port``) of the session's links now (see
        :func:`link_peers`); an accepted link among them got its session.
        """
        now = time.monotonic() if now is None else now
        connected = set(connected)
        with self._lock:
            for peer, (proto, t) in list(self._pending.items()):
                if peer in connected:
                    del self._pending[peer]
                elif now - t > HANDSHAKE_GRACE_S:
                    del self._pending[peer]
                    self._refusals.append(
                        f"a {proto} connection: closed in the Zenoh handshake (authentication "
                        "refused: wrong or missing user/password)")
            counts: dict[str, int] = {}
            for text in self._refusals:
                counts[text] = counts.get(text, 0) + 1
            self._refusals.clear()
        return list(counts.items())


def link_peers(session) -> set[str]:
    """Remote ``host:port`` of every link the session has now."""
    try:
        return {str(link.dst).split("/", 1)[-1] for link in session.info.links()}
    except Exception:  # noqa: BLE001 - a closed session has no links
        return set()


DIAGNOSIS = Diagnosis()
"""The process's diagnosis (there is one Zenoh log per process)."""
_started = False
_start_lock = threading.Lock()


def _write_all(fd: int, data: bytes) -> None:
    """Write everything (a signal can cut a write short); a closed reader drops it."""
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view):]
    except OSError:  # e.g. stdout piped into `head`, which has exited
        pass


class _Capture:
    """Descriptor 1 through a pipe: the program's lines pass, Zenoh's are sorted out."""

    def __init__(self, echo_level: str | None) -> None:
        self.echo_at = None if echo_level is None else LEVELS.index(echo_level)
        self._echoed: set[tuple[str, str]] = set()
        if sys.stdout is None:  # started with descriptor 1 closed
            raise OSError("no standard output")
        sys.stdout.flush()
        read_fd, write_fd = os.pipe()
        self._out = os.dup(1)
        os.dup2(write_fd, 1)
        os.close(write_fd)
        self._thread = threading.Thread(target=self._read, args=(read_fd,), daemon=True,
                                        name="zenoh-log")
        self._thread.start()
        atexit.register(self.stop)

    def _read(self, fd: int) -> None:
        # This thread must outlive any error: if it stopped reading, the pipe would fill and
        # every later print of the program would block for ever.
        buf = b""
        while chunk := os.read(fd, 65536):
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for line in lines:
                self._line(line + b"\n")
            # The program's own text without a newline yet (a prompt) is not held back.
            if buf and not (buf.startswith(b"\x1b") or buf[:1].isdigit()):
                _write_all(self._out, buf)
                buf = b""
        if buf:
            self._line(buf)
        os.close(fd)

    def _line(self, raw: bytes) -> None:
        try:
            text = _ANSI.sub("", raw.decode("utf-8", "replace"))
            rec = parse_line(text)
        except Exception:  # noqa: BLE001 - never lose the program's output
            rec = None
        if rec is None:
            _write_all(self._out, raw)
            return
        DIAGNOSIS.observe(rec)
        if self.echo_at is None:  # RUST_LOG: the user asked for exactly this
            _write_all(2, ("zenoh: " + text.strip() + "\n").encode())
        elif LEVELS.index(rec.level) >= self.echo_at and named_reason(rec.message) is None:
            # A link failure is told in the command's own words instead; anything else once
            # (a refused peer retries many times a second).
            key = (rec.target, _SOURCE.sub("", rec.message)[:80])
            if key not in self._echoed:
                self._echoed.add(key)
                _write_all(2, ("zenoh: " + text.strip() + "\n").encode())

    def stop(self) -> None:
        try:
            sys.stdout.flush()
        except (AttributeError, OSError, ValueError):
            pass
        os.dup2(self._out, 1)  # closes the pipe's writing end: the reader sees the end
        self._thread.join(1.0)
        if _orphaned:  # its debug lines would now reach the real stdout until the very end
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), 1)


_orphaned = False


def orphaned_session() -> None:
    """A session left opening (a client interrupted while it waits for its router): its
    retries go on logging until the process ends, which the capture must not hand to
    stdout when it stops at exit."""
    global _orphaned
    _orphaned = True


def start(*, capture: bool = False, verbose: bool = False) -> None:
    """Turn Zenoh's log on, once per process; ``RUST_LOG`` is honoured.

    ``capture``: put the log through :class:`Diagnosis` (for a command-line process: it
    takes over descriptor 1). Without capture, Zenoh writes errors (or what RUST_LOG asks)
    to stdout as it always does. Captured, Zenoh's errors go to stderr, and its warnings
    too with ``verbose``.
    """
    global _started
    import zenoh

    with _start_lock:
        if _started:
            return
        _started = True
        user_level = os.environ.get("RUST_LOG")
        if capture:
            try:
                _Capture(None if user_level else ("WARN" if verbose else "ERROR"))
            except OSError:  # no usable descriptor 1 (closed): nothing to take over
                capture = False
        if capture:
            DIAGNOSIS.active = True
            zenoh.init_log_from_env_or(DIAGNOSIS_DIRECTIVES)
        else:
            zenoh.init_log_from_env_or("error")
