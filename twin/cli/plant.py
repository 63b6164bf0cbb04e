"""``twin plant``: publish a drive over Zenoh in real time, as a test rig would.

Either the simulated plant on a profile (as ``twin record``: constant, run-up, load steps) or a
recorded drive (``--drive FILE.mcap``, its input topics sent as recorded, payloads untouched).
Paced at data time x ``--speedup`` of wall time; data time starts at 0 for every run (the
twin starts a new epoch when a new plant's liveliness token appears). Publishers use
congestion control BLOCK: a slow twin slows the plant instead of losing data. Simulated
messages carry a per-stream ``seq`` (0, 1, 2, ...), so that the twin counts any it never
received; a recorded drive is sent byte for byte as recorded, with the recording's own ``seq``
numbers if it has them.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Iterator

from twin.signals import AccelBlock, sample_time_ns

from . import CliError
from .common import add_parameters_arg, non_negative_float, positive_float
from .common import speed_rpm as speed_rpm_type
from .common import speedup as speedup_type
from .live import StopFlag
from .plant_receipt import TwinReceipt
from .sensor_args import add_sensor_model_args, sensor_model_from_args
from .zenoh_links import add_zenoh_args, open_session, unreachable_reason, zenoh_config

PROFILES = ("constant", "runup", "steps")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plant", help="publish a drive (simulated plant or a recording) over Zenoh",
        description="Publish speed, torque, accelerometer blocks and truth on "
                    "<prefix>/drive/*, <prefix>/sensors/accel, <prefix>/truth/state in real "
                    "time, with a liveliness token <prefix>/alive/plant. By default it "
                    "connects to tcp/127.0.0.1:7447 (a `twin run` there).")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--profile", choices=PROFILES, default=None,
                     help="simulated plant profile (default constant)")
    src.add_argument("--drive", metavar="FILE.mcap",
                     help="publish a recorded drive instead of simulating one")
    p.add_argument("--speed-rpm", type=speed_rpm_type, default=1000.0,
                   help="speed (start speed of a run-up), default 1000")
    p.add_argument("--to-speed-rpm", type=speed_rpm_type, default=None,
                   help="end speed of a run-up")
    p.add_argument("--duration-s", type=positive_float, default=10.0,
                   help="drive length of a simulated profile (default 10 s)")
    p.add_argument("--bearing-clearance-um", type=non_negative_float, default=None,
                   help="true bearing clearance of the simulated plant")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the simulated plant")
    p.add_argument("--load-step", dest="load_steps", action="append", default=[],
                   metavar="T_S:DT_NM", help="extra load step (as twin record)")
    p.add_argument("--steady-torque", action="store_true",
                   help="drop the torque fluctuations of Eq. 31-32")
    add_parameters_arg(p)
    p.add_argument("--speedup", type=speedup_type, default=1.0,
                   help="data seconds per wall second, in [0.001, 1000] (default 1: real time)")
    p.add_argument("--no-truth", action="store_true", help="do not publish truth/state")
    p.add_argument("--wait-s", type=non_negative_float, default=30.0,
                   help="wait this long for a twin to subscribe before sending (default 30)")
    add_sensor_model_args(p)
    add_zenoh_args(p, "plant")


def _simulated(args: argparse.Namespace) -> tuple[Iterator[object], str]:
    from twin.plant import Plant

    from .record import _load_step, build_drive, true_parameters

    ns = argparse.Namespace(**vars(args))
    ns.profile = args.profile or "constant"
    ns.settings = []
    try:
        ns.load_steps = [_load_step(s) for s in args.load_steps]
    except argparse.ArgumentTypeError as exc:
        raise CliError(str(exc)) from None
    params = true_parameters(ns)
    drive = build_drive(ns, params)
    try:
        plant = Plant(params, drive, seed=args.seed, sensor_model=sensor_model_from_args(args))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    what = (f"simulated plant, {ns.profile} {args.speed_rpm:g} rpm, {args.duration_s:g} s, "
            f"true clearance {params.bearing.clearance_m * 1e6:g} um")
    return plant.samples(args.duration_s), what


def _recorded(path: str) -> tuple[list, str]:
    from bridges.mcap_io import NotMcapError
    from bridges.sources import iter_recording

    try:
        msgs = list(iter_recording(path))
    except (FileNotFoundError, NotMcapError) as exc:
        raise CliError(str(exc)) from None
    if not msgs:
        raise CliError(f"{path} holds no drive (no speed, torque or accelerometer messages)")
    return msgs, f"recording {path} ({len(msgs)} messages)"


def publish_drive(args: argparse.Namespace, *, out=None, stop: StopFlag | None = None) -> int:
    """Open a session, announce the plant, pace and publish; returns the messages sent."""
    out = sys.stdout if out is None else out
    from bridges import codec
    from bridges import zenoh_io as bz

    if args.drive:
        items, what = _recorded(args.drive)
    else:
        items, what = _simulated(args)
    config = zenoh_config(args, "plant")
    session = open_session(config, "twin plant")
    stop = (stop or StopFlag()).install()
    pubs: dict[str, bz.Publisher] = {}
    token = None
    receipt = None
    sent = 0
    seqs: dict[str, int] = {}  # messages sent per stream, the next seq
    try:
        for topic in ("drive/speed", "drive/torque", "sensors/accel", "truth/state"):
            pubs[topic] = bz.Publisher(session, f"{args.prefix}/{topic}", block=True)
        receipt = TwinReceipt(session, args.prefix)
        token = bz.declare_liveliness_token(session, bz.alive_key(args.prefix, "plant"))
        print(f"twin plant: {what}; prefix {args.prefix}; waiting for a twin", file=out,
              flush=True)
        deadline = time.monotonic() + args.wait_s
        hint_at = time.monotonic() + 3.0  # why we wait, said once, long before the deadline
        while not (stop() or pubs["sensors/accel"].wait_for_subscribers(0.1)):
            if hint_at < time.monotonic() < deadline - 1.0:
                hint_at = float("inf")
                print(f"twin plant: still waiting: {unreachable_reason(session, config)}",
                      file=sys.stderr, flush=True)
            if time.monotonic() > deadline:
                raise CliError(f"no twin subscribed to {args.prefix}/sensors/accel within "
                               f"{args.wait_s:g} s: {unreachable_reason(session, config)}")
        # A moment for the twin's other subscribers (declared together) to be matched too.
        for topic in ("drive/speed", "drive/torque"):
            pubs[topic].wait_for_subscribers(1.0)
        receipt.take_baseline()
        print("twin plant: publishing", file=out, flush=True)
        t_wall0 = time.monotonic()
        t_data0: int | None = None
        for item in items:
            if stop():
                break
            if args.drive:
                topic, t_ns, payload = item.topic.lstrip("/"), item.log_time_ns, item.payload
            else:
                topic = type(item).TOPIC
                t_ns = item.t_end_ns if isinstance(item, AccelBlock) else sample_time_ns(item)
                payload = None
            if topic == "truth/state" and args.no_truth:
                continue
            if payload is None:
                # numbered per stream, so that the twin counts what it never received
                item = dataclasses.replace(item, seq=seqs.get(topic, 0))
            seqs[topic] = seqs.get(topic, 0) + 1
            if t_data0 is None:
                t_data0 = t_ns
            delay = t_wall0 + (t_ns - t_data0) * 1e-9 / args.speedup - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[topic].put(payload if payload is not None else codec.encode(item))
            sent += 1
        per_stream = ", ".join(f"{n} {topic}" for topic, n in seqs.items())
        print(f"twin plant: sent {sent} messages in {time.monotonic() - t_wall0:.1f} s "
              f"({per_stream})", file=out, flush=True)
        _linger(receipt, sent, stop, out)
    finally:
        if receipt is not None:
            receipt.close()
        if token is not None:
            token.undeclare()
        for p in pubs.values():
            p.close()
        stop.restore()
        session.close()
    return sent


def _linger(receipt: TwinReceipt, sent: int, stop: StopFlag, out) -> None:
    """Keep the session open until the twin has taken every message still queued for it
    (``twin.cli.plant_receipt``): closing it earlier drops them uncounted."""
    def waiting(missing: int) -> None:
        print(f"twin plant: waiting for the twin to take the last {missing} messages (it is "
              "behind)", file=out, flush=True)

    confirmed = receipt.wait_taken(sent, stop, waiting)
    if confirmed is None:
        time.sleep(0.2)  # no twin status heard: a moment for the last messages to leave
    elif confirmed < sent and not stop():
        print(f"twin plant: warning: the twin accounts for {confirmed} of the {sent} messages "
              f"sent; it stopped taking them, so the last {sent - confirmed} may be lost",
              file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    if args.drive and (args.to_speed_rpm is not None or args.load_steps):
        raise CliError("--drive publishes a recording as it is: no profile options with it")
    stop = StopFlag()
    publish_drive(args, stop=stop)
    return stop.exit_status or 0
