"""What the live commands (``run``, ``plant``, ``replay``, ``demo``) share: the tracker, the
file sinks, signal handling and the live status line (Zenoh arguments and sessions are in
``twin.cli.zenoh_links``)."""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from twin import __version__
from twin.estimator_tuning_overrides import tuning_changes
from twin.loop import LoopConfig, LoopSummary, Sink, TwinLoop
from twin.params import SystemParams, load_parameters
from twin.signals import LoopState, Status

from . import CliError
from .common import (
    OPTIONS,
    add_parameters_arg,
    add_sensor_corrections_arg,
    add_tuning_args,
    load_sensor_correction,
    load_tuning,
    positive_float,
)
from .zenoh_links import (
    LinkReporter,
    listening_endpoints,
    open_session,
    zenoh_config,
)

ESTIMATORS = ("ukf", "none")
LIVE_SHED_LAG_S = 8.0
"""Backlog (data s) above which the live twin sheds blocks."""
LIVE_MAX_PENDING_BLOCKS = 1000
"""Pending blocks the live twin holds at most (10 s of 10 ms blocks, about 5 MB)."""


# --------------------------------------------------------------------------- shared arguments


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v


def add_loop_args(p: argparse.ArgumentParser) -> None:
    add_parameters_arg(p)
    add_sensor_corrections_arg(p)
    add_tuning_args(p)
    p.add_argument("--estimator", choices=ESTIMATORS, default="ukf",
                   help="ukf: the virtual sensor (default); none: the model alone, open loop")
    p.add_argument("--mcap", metavar="FILE.mcap", help="log inputs and outputs to MCAP")
    p.add_argument("--rrd", metavar="FILE.rrd", help="log to a Rerun file")
    g = p.add_argument_group(
        "long runs", "split the --mcap and --rrd logs into complete files named "
                     "STEM_ASSET_YYYYmmddTHHMMSSZ_INDEX.EXT (ASSET: the last part of --prefix)")
    g.add_argument("--split-s", type=positive_float, metavar="S",
                   help="start a new piece every S seconds of data time")
    g.add_argument("--split-mb", type=positive_float, metavar="MB",
                   help="start a new piece once one holds MB megabytes")
    g.add_argument("--keep-files", type=_positive_int, metavar="N",
                   help="keep only the newest N pieces of each log (needs a split)")
    g.add_argument("--keep-hours", type=positive_float, metavar="H",
                   help="remove pieces finished more than H hours ago (needs a split)")
    p.add_argument("--hold-timeout-s", type=positive_float, default=0.5,
                   help="input silence (wall s) after which a block not yet covered by "
                        "speed/torque samples holds the last values (default 0.5)")
    p.add_argument("-v", "--verbose", action="store_true", help="log the loop's events")


# --------------------------------------------------------------------------- tracker and sinks


def check_tuning_applies(tuning, estimator: str) -> None:
    """Settings of the virtual sensor (``--tuning``) with the open-loop model: a CliError."""
    if tuning is not None and estimator != "ukf":
        raise CliError("--tuning and --tuning-file set the UKF virtual sensor; they do not "
                       f"apply to --estimator {estimator}")


def make_tracker(params: SystemParams, estimator: str, tuning=None):
    """The UKF virtual sensor (or the open-loop model) started at the nominal loads;
    ``tuning``: the UKF's :class:`twin.estimator_tuning.EstimatorTuning` (None: defaults)."""
    from twin.model import build_model
    from twin.simulation import static_equilibrium

    check_tuning_applies(tuning, estimator)
    lo = params.loads
    model = build_model(params)
    if estimator == "ukf":
        try:
            from twin.estimator import VirtualSensor
        except ImportError as exc:
            raise CliError(f"the UKF estimator is not available ({exc}); use --estimator none"
                           ) from None
        return VirtualSensor.from_params(params, lo.input_torque_mean_Nm,
                                         lo.load_torque_mean_Nm, model=model, tuning=tuning)
    from twin.tracking import OpenLoopTracker

    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return OpenLoopTracker(model, y0, state_every=10)


def warm_up(tracker, params: SystemParams) -> None:
    """Compile the tracker's kernels before data arrives (numba compiles on first call, which
    would otherwise show as seconds of lag), then start it afresh. The segments come through
    the loop's own input path (:class:`twin.inputs.DriveInputs`), so that its compiled torque
    stencil is ready too: left to the first block, it made a twin on a cold cache 1.5 s late
    (``twin demo`` on a fresh clone read ``behind``)."""
    import numpy as np

    from twin.inputs import DriveInputs
    from twin.signals import SpeedSample, TorqueSample

    lo = params.loads
    inputs = DriveInputs()
    for k in range(8):  # 1 kHz, enough for the six-point stencil
        t_ns = k * 1_000_000
        inputs.add(SpeedSample(t_ns, lo.speed_rpm))
        inputs.add(TorqueSample(t_ns, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm))
    # a block in the middle of the samples: the stencil uses none beyond the block's end
    start_ns = 3_000_000
    times = start_ns + np.arange(1, 21, dtype=np.int64) * 100_000
    tracker.process(inputs.segments(start_ns, times), times, np.full((20, 4), np.nan))
    tracker.reset()


def file_sinks(args: argparse.Namespace, params: SystemParams, command: str,
               serve_port: int | None = None, shed: bool = False,
               tuning=None) -> list[Sink]:
    """MCAP and Rerun sinks asked for on the command line (closed by :func:`close_sinks`);
    ``shed``: a live twin's sinks shed load when their writers fall behind (counted);
    ``tuning``: the UKF's settings, noted in the MCAP's metadata where not the defaults."""
    from bridges.pieces import Retention, SplitPolicy
    from bridges.sinks import McapSink, RerunSink

    split = SplitPolicy(getattr(args, "split_s", None), getattr(args, "split_mb", None))
    keep = (getattr(args, "keep_files", None), getattr(args, "keep_hours", None))
    retention = Retention(*keep) if any(k is not None for k in keep) else None
    if retention is not None and not split.enabled:
        raise CliError("--keep-files/--keep-hours need --split-s or --split-mb")
    pieces = {"split": split, "retention": retention, "asset": getattr(args, "prefix", None),
              "shed": shed}
    sinks: list[Sink] = []
    try:
        if getattr(args, "mcap", None):
            meta = {"command": command, "version": __version__,
                    "estimator": args.estimator, "parameter_set": params.name}
            if tuning is not None:
                meta["estimator_tuning"] = json.dumps(tuning_changes(tuning), sort_keys=True)
            sinks.append(McapSink(args.mcap, metadata=meta,
                                  attachments={"twin_parameters.json": params.to_json()},
                                  **pieces))
        if getattr(args, "rrd", None) or serve_port is not None:
            rerun = RerunSink(rrd_path=getattr(args, "rrd", None), serve_grpc_port=serve_port,
                              **pieces)
            # the views first: close_sinks stops them before the Rerun sink closes the logger
            sinks.append(live_views(rerun.logger, params, args.estimator))
            sinks.append(rerun)
    except OSError as exc:
        close_sinks(sinks)
        raise CliError(f"cannot open an output file: {exc}") from None
    return sinks


def sinks_report(sinks: list) -> dict:
    """What each sink wrote and shed, by reason, for the summaries (``--json``)."""
    out: dict = {}
    for s in sinks:
        name = {"McapSink": "mcap", "RerunSink": "rerun", "ZenohSink": "zenoh"}.get(
            type(s).__name__, type(s).__name__)
        entry: dict = {"dropped_by_reason": dict(getattr(s, "dropped_by_reason", {}))}
        skipped = getattr(s, "skipped", None)
        if skipped is not None:
            entry["skipped_by_reason"] = dict(skipped.by_reason)
        if hasattr(s, "paths"):
            entry["files"] = list(s.paths)
        out[name] = entry
    return out


def warn_shed(label: str, sinks: list) -> None:
    """One stderr line per sink that shed anything (the counts are in the JSON summary)."""
    for name, entry in sinks_report(sinks).items():
        if entry["dropped_by_reason"]:
            print(f"{label}: warning: the {name} sink shed samples "
                  f"{entry['dropped_by_reason']} (it could not keep up)", file=sys.stderr)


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
    """Close every sink (a Rerun sink compacts its files as it closes)."""
    for s in sinks:
        try:
            s.close()
        except Exception as exc:  # noqa: BLE001 - close the others anyway
            print(f"warning: closing {type(s).__name__} failed: {exc}", file=sys.stderr)


def setup_logging(verbose: bool) -> None:
    level = logging.INFO if verbose or OPTIONS.verbose else (
        logging.ERROR if OPTIONS.quiet else logging.WARNING)
    logging.basicConfig(level=level, format="%(name)s: %(message)s", stream=sys.stderr)


class StopFlag:
    """Set by SIGINT/SIGTERM so the loop ends cleanly (files finished, tokens undeclared);
    :attr:`exit_status` is then 128 + the signal (130 for SIGINT)."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.signum = signum
        self.event.set()

    def install(self) -> StopFlag:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._on_signal)
        return self

    @property
    def exit_status(self) -> int | None:
        """128 + the signal that stopped us, or None if none did."""
        return None if self.signum is None else 128 + int(self.signum)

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
    extra = "".join(f" / {sum(d.values())} {what}" for what, d in
                    (("shed", st.shed_by_reason), ("lost", st.lost_by_stream)) if d)
    return (f"{st.state:<11} t {st.t_ns * 1e-9:7.2f} s  x{st.realtime_factor:5.1f} real time  "
            f"lag {st.lag_s:5.2f} s  {st.accepted} ok / {st.rejected} rejected{extra}{tail}")


class StatusLine:
    """A live status line on stderr: rewritten in place on a terminal, else one line a second."""

    def __init__(self, label: str, enabled: bool | None = None, every_s: float = 1.0) -> None:
        self.label = label
        self.tty = sys.stderr.isatty()
        self.enabled = (self.tty if enabled is None else enabled) and not OPTIONS.quiet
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


class PlantPresence:
    """A source passed through, noting the plant's liveliness: whether one was ever seen and
    since when it has been gone with nothing more arriving (for ``--exit-when-plant-leaves``,
    which must also fire for a plant that left before sending any accelerometer block)."""

    def __init__(self, source) -> None:
        self.source = source
        self.seen = False
        self.gone_since: float | None = None

    def poll(self, max_items: int) -> list[object]:
        from twin.ports import SourceEvent

        items = self.source.poll(max_items)
        now = time.monotonic()
        for item in items:
            if isinstance(item, SourceEvent):
                if item.kind == "join":
                    self.seen, self.gone_since = True, None
                elif item.kind == "leave":
                    self.gone_since = now
            else:
                self.seen = True
                if self.gone_since is not None:  # data still draining after the leave
                    self.gone_since = now
        return items

    @property
    def exhausted(self) -> bool:
        return self.source.exhausted

    def left(self, loop: TwinLoop, quiet_s: float = 0.5) -> bool:
        """The plant was seen, has left, and its data is done: the loop has finished it
        (stale_input) or never had enough to run and nothing came for ``quiet_s``."""
        if not (self.seen and loop.plant_left and self.gone_since is not None):
            return False
        if loop.state == LoopState.STALE:
            return True
        return loop.state == LoopState.WAITING and time.monotonic() - self.gone_since >= quiet_s


@dataclass(frozen=True)
class LiveSession:
    """What a live command learns once its session is open (passed to ``ready``)."""

    zid: str
    listen: list[str]
    connect: list[str]


def run_live(args: argparse.Namespace, *, label: str = "twin run",
             ready: Callable[[LiveSession], None] | None = None,
             status_line: StatusLine | None = None,
             extra_stop: Callable[[TwinLoop], bool] | None = None,
             stop: StopFlag | None = None,
             ) -> tuple[LoopSummary, TwinLoop]:
    """The live twin until stopped; shared with ``twin demo``. ``stop`` (installed here)
    tells the caller afterwards whether a signal ended it."""
    from bridges import zenoh_io as bz
    from bridges.sinks import ZenohSink
    from bridges.sources import ZenohSource

    params = load_parameters(args.parameters)
    correction = load_sensor_correction(args.parameters,
                                        getattr(args, "sensor_corrections", "auto"))
    if correction is not None and not OPTIONS.quiet:
        print(f"{label}: undoing the calibrated accelerometer {correction.describe()}",
              file=sys.stderr, flush=True)
    tuning = load_tuning(args)
    tracker = make_tracker(params, args.estimator, tuning)
    warm_up(tracker, params)
    config = zenoh_config(args, "twin")
    session = open_session(config, label)
    stop = (stop or StopFlag()).install()
    sinks: list = []
    source = None
    try:
        sinks = file_sinks(args, params, label, getattr(args, "rerun_serve", None), shed=True,
                           tuning=tuning)
        zsink = ZenohSink(session, args.prefix, state_rate_hz=args.state_rate_hz)
        sinks.append(zsink)
        source = ZenohSource(session, args.prefix)
        presence = PlantPresence(source)
        # live: drain always and shed when far behind (twin.overload), so that the transport
        # never stays blocked (Zenoh closes such a link); a burst of up to LIVE_SHED_LAG_S
        # of backlog is absorbed without shedding
        cfg = LoopConfig(hold_timeout_s=args.hold_timeout_s, stale_after_s=args.stale_after_s,
                         shed_load=True, shed_lag_s=LIVE_SHED_LAG_S,
                         max_pending_blocks=LIVE_MAX_PENDING_BLOCKS)
        loop = TwinLoop(tracker, sinks, cfg, accel_correction=correction)
        line = status_line or StatusLine(label, args.status_line)
        links = LinkReporter(label, session, config)
        t_end = None if args.duration_s is None else time.monotonic() + args.duration_s

        def should_stop() -> bool:
            links()
            if stop() or (extra_stop is not None and extra_stop(loop)):
                return True
            if t_end is not None and time.monotonic() >= t_end:
                return True
            return bool(args.exit_when_plant_leaves and presence.left(loop))

        if ready is not None:
            ready(LiveSession(str(session.zid()), listening_endpoints(config),
                              bz.config_endpoints(config, "connect")))
        summary = loop.run(presence, should_stop=should_stop, stop_when_exhausted=False,
                           on_status=lambda st: line(st, loop))
        links(final=True)
        if zsink.dropped:
            print(f"{label}: warning: {zsink.dropped} outputs dropped on Zenoh (a reader "
                  "stalled)", file=sys.stderr)
        return summary, loop
    finally:
        if source is not None:
            source.close()
        close_sinks(sinks)
        warn_shed(label, [s for s in sinks if type(s).__name__ != "ZenohSink"])
        stop.restore()
        session.close()
