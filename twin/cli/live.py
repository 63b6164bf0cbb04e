"""What the live commands (``run``, ``plant``, ``replay``, ``demo``) share: Zenoh arguments and
sessions, the tracker, the file sinks, signal handling and the live status line."""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable

from twin import __version__
from twin.loop import LoopConfig, LoopSummary, Sink, TwinLoop
from twin.params import SystemParams, load_parameters
from twin.signals import Status

from . import CliError
from .common import add_parameters_arg, positive_float

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""Where ``twin run`` listens and ``twin plant`` connects when told nothing (loopback)."""
ESTIMATORS = ("ukf", "none")


# --------------------------------------------------------------------------- shared arguments


def add_zenoh_args(p: argparse.ArgumentParser, role: str) -> None:
    p.add_argument("--prefix", default="gearbox/demo",
                   help="Zenoh key prefix (default gearbox/demo)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh config file (JSON5): routers, TLS, authentication; replaces "
                        "the isolated loopback default")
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


def open_session(config):
    import zenoh

    try:
        return zenoh.open(config)
    except Exception as exc:  # e.g. the listen port is taken
        raise CliError(f"cannot open the Zenoh session: {exc}") from None


def add_loop_args(p: argparse.ArgumentParser) -> None:
    add_parameters_arg(p)
    p.add_argument("--estimator", choices=ESTIMATORS, default="ukf",
                   help="ukf: the virtual sensor (default); none: the model alone, open loop")
    p.add_argument("--mcap", metavar="FILE.mcap", help="log inputs and outputs to MCAP")
    p.add_argument("--rrd", metavar="FILE.rrd", help="log to a Rerun file")
    p.add_argument("--hold-timeout-s", type=positive_float, default=0.5,
                   help="input silence (wall s) after which a block not yet covered by "
                        "speed/torque samples holds the last values (default 0.5)")
    p.add_argument("-v", "--verbose", action="store_true", help="log the loop's events")


# --------------------------------------------------------------------------- tracker and sinks


def make_tracker(params: SystemParams, estimator: str):
    """The UKF virtual sensor (or the open-loop model) started at the nominal loads."""
    from twin.model import build_model
    from twin.simulation import static_equilibrium

    lo = params.loads
    model = build_model(params)
    if estimator == "ukf":
        try:
            from twin.estimator import VirtualSensor
        except ImportError as exc:
            raise CliError(f"the UKF estimator is not available ({exc}); use --estimator none"
                           ) from None
        return VirtualSensor.from_params(params, lo.input_torque_mean_Nm,
                                         lo.load_torque_mean_Nm, model=model)
    from twin.tracking import OpenLoopTracker

    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return OpenLoopTracker(model, y0, state_every=10)


def warm_up(tracker, params: SystemParams) -> None:
    """Compile the tracker's kernels before data arrives (numba compiles on first call, which
    would otherwise show as seconds of lag), then start it afresh."""
    import numpy as np

    from twin.drives import RPM_TO_RAD_S
    from twin.layout import make_segments

    lo = params.loads
    w = lo.speed_rpm * RPM_TO_RAD_S
    t_in, t_load = lo.input_torque_mean_Nm, lo.load_torque_mean_Nm
    segs = make_segments(1e-4, np.arange(20) * w * 1e-4, w, w, t_in, t_in, t_load, t_load)
    acc = np.full((20, 4), np.nan)
    tracker.process(segs, np.arange(1, 21, dtype=np.int64) * 100_000, acc)
    tracker.reset()


def file_sinks(args: argparse.Namespace, params: SystemParams, command: str,
               serve_port: int | None = None) -> list[Sink]:
    """MCAP and Rerun sinks asked for on the command line (closed by :func:`close_sinks`)."""
    from bridges.sinks import McapSink, RerunSink

    sinks: list[Sink] = []
    try:
        if getattr(args, "mcap", None):
            meta = {"command": command, "version": __version__,
                    "estimator": args.estimator, "parameter_set": params.name}
            sinks.append(McapSink(args.mcap, metadata=meta,
                                  attachments={"twin_parameters.json": params.to_json()}))
        if getattr(args, "rrd", None) or serve_port is not None:
            rerun = RerunSink(rrd_path=getattr(args, "rrd", None), serve_grpc_port=serve_port)
            # the views first: close_sinks stops them before the Rerun sink closes the logger
            sinks.append(live_views(rerun.logger, params, args.estimator))
            sinks.append(rerun)
    except OSError as exc:
        close_sinks(sinks)
        raise CliError(f"cannot open an output file: {exc}") from None
    return sinks


def live_views(logger, params: SystemParams, estimator: str):
    """The gear view and running spectra beside the Rerun sink, and the blueprint of what
    the live twin logs (the NIS panel only with the UKF)."""
    from bridges.rerun_log import live_blueprint
    from twin.model import ACOEF, BCOEF, build_model

    from .views import LiveViews

    if estimator != "ukf":  # the logger starts with the UKF's (default) blueprint
        logger.set_blueprint(live_blueprint(estimator=False))
    p = build_model(params).P
    return LiveViews(logger, params, p[ACOEF], p[BCOEF])


def close_sinks(sinks: list) -> None:
    """Close every sink, then compact the .rrd files written (many small chunks otherwise)."""
    for s in sinks:
        try:
            s.close()
        except Exception as exc:  # noqa: BLE001 - close the others anyway
            print(f"warning: closing {type(s).__name__} failed: {exc}", file=sys.stderr)
    for s in sinks:
        path = getattr(s, "rrd_path", None)
        if path and type(s).__name__ == "RerunSink":
            from bridges.rerun_log import optimize_rrd

            if not optimize_rrd(path):
                print(f"note: {path} left as written; `rerun rrd optimize {path} -o OUT` "
                      "compacts it", file=sys.stderr)


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(name)s: %(message)s", stream=sys.stderr)


class StopFlag:
    """Set by SIGINT/SIGTERM so the loop ends cleanly (files finished, tokens undeclared)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self._old: dict[int, object] = {}

    def install(self) -> StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, lambda *_: self.event.set())
        return self

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]

    def __call__(self) -> bool:
        return self.event.is_set()


# --------------------------------------------------------------------------- status line


def fmt_um(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x * 1e6:.2f}"


def status_text(st: Status, loop: TwinLoop) -> str:
    est = loop.last_estimate
    tail = ""
    if est is not None:
        tail = (f"  clearance {fmt_um(est.bearing_clearance_m)} +/- "
                f"{fmt_um(est.bearing_clearance_std_m)} um  {est.health}")
    elif loop.last_state is not None:
        tail = f"  centre distance {loop.last_state.center_distance_m * 1e3:.4f} mm"
    return (f"{st.state:<11} t {st.t_ns * 1e-9:7.2f} s  x{st.realtime_factor:5.1f} real time  "
            f"lag {st.lag_s:5.2f} s  {st.accepted} ok / {st.rejected} rejected{tail}")


class StatusLine:
    """A live status line on stderr: rewritten in place on a terminal, else one line a second."""

    def __init__(self, label: str, enabled: bool | None = None, every_s: float = 1.0) -> None:
        self.label = label
        self.tty = sys.stderr.isatty()
        self.enabled = self.tty if enabled is None else enabled
        self.every_s = every_s
        self._last = -math.inf
        self._width = 0

    def __call__(self, st: Status, loop: TwinLoop) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        final = st.state == "stopped"
        if not self.tty and not final and now - self._last < self.every_s:
            return
        self._last = now
        text = f"{self.label}: {status_text(st, loop)}"
        if self.tty:
            pad = max(0, self._width - len(text))
            self._width = len(text)
            sys.stderr.write("\r" + text + " " * pad + ("\n" if final else ""))
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()


# --------------------------------------------------------------------------- live loop


def run_live(args: argparse.Namespace, *, label: str = "twin run",
             ready: Callable[[str], None] | None = None,
             status_line: StatusLine | None = None,
             extra_stop: Callable[[TwinLoop], bool] | None = None
             ) -> tuple[LoopSummary, TwinLoop]:
    """The live twin until stopped; shared with ``twin demo``."""
    from bridges.sinks import ZenohSink
    from bridges.sources import ZenohSource

    params = load_parameters(args.parameters)
    tracker = make_tracker(params, args.estimator)
    warm_up(tracker, params)
    config = zenoh_config(args, "twin")
    session = open_session(config)
    stop = StopFlag().install()
    sinks: list = []
    source = None
    try:
        sinks = file_sinks(args, params, label, getattr(args, "rerun_serve", None))
        zsink = ZenohSink(session, args.prefix, state_rate_hz=args.state_rate_hz)
        sinks.append(zsink)
        source = ZenohSource(session, args.prefix)
        cfg = LoopConfig(hold_timeout_s=args.hold_timeout_s, stale_after_s=args.stale_after_s)
        loop = TwinLoop(tracker, sinks, cfg)
        line = status_line or StatusLine(label, args.status_line)
        t_end = None if args.duration_s is None else time.monotonic() + args.duration_s
        seen_plant = [False]

        def should_stop() -> bool:
            if stop() or (extra_stop is not None and extra_stop(loop)):
                return True
            if t_end is not None and time.monotonic() >= t_end:
                return True
            if args.exit_when_plant_leaves:
                if loop.accepted:
                    seen_plant[0] = True
                return seen_plant[0] and loop.plant_left and loop.state == "stale_input"
            return False

        if ready is not None:
            ready(session.zid().__str__())
        summary = loop.run(source, should_stop=should_stop, stop_when_exhausted=False,
                           on_status=lambda st: line(st, loop))
        if zsink.dropped:
            print(f"{label}: warning: {zsink.dropped} outputs dropped on Zenoh (a reader "
                  "stalled)", file=sys.stderr)
        return summary, loop
    finally:
        if source is not None:
            source.close()
        close_sinks(sinks)
        stop.restore()
        session.close()
