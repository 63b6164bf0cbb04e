"""``twin record``: write a drive of the simulated plant to MCAP (and optionally Rerun).

The file holds what a test rig would publish (``/drive/speed``, ``/drive/torque`` at 1 kHz,
``/sensors/accel`` in 10 ms blocks of 10 kHz samples) plus the plant's ``/truth/state`` at
1 kHz, a metadata record (version, profile, the drive-defining arguments, the true bearing
clearance) and attachments with the full true parameter set and the drive.

Profiles (drive time t from 0 to the duration T):

* ``constant``: ``--speed-rpm`` throughout;
* ``runup``: linear from ``--speed-rpm`` to ``--to-speed-rpm`` between 0.1 T and 0.9 T;
* ``steps``: constant speed, load torque +100 N m at T/3 and -150 N m at 2T/3 (the input
  torque follows, as a speed-controlled motor would), unless ``--load-step`` says otherwise.

Any profile takes extra ``--load-step T_S:DT_NM`` (repeatable). Step times are rounded to the
drive's 1 ms sample grid.

Sensor model (:class:`twin.sensors.SensorModel`, all ideal by default): ``--accel-gain``,
``--accel-bias``, ``--accel-misalignment-deg``, ``--accel-delay-us``, ``--accel-lowpass-hz``
(``--accel-lowpass-order``), ``--accel-adc-lsb``, ``--accel-adc-range``, ``--accel-housing``,
or a whole model from ``--sensor-model FILE.json`` (the flags override its fields). A
non-ideal model is noted in the metadata (``sensor_model``, JSON) and attached as
``sensor_model.json``; an ideal one leaves the file exactly as before.

Determinism: the same arguments give the same file byte for byte. Nothing in it depends on
the wall clock or the output path: attachments carry creation time 0 and chunks are closed by
size only (no timed flush), so a killed ``record`` loses at most its last 128 KiB chunk.
Accelerometer blocks are logged at their first sample time (``log_time`` = ``t0_ns``) with
``publish_time`` = the time of the sample after the block, when it was complete.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import types
from typing import TYPE_CHECKING

import numpy as np

from twin import __version__
from twin.drives import Drive
from twin.limits import MAX_SPEED_RPM
from twin.model import A_ALPHA, A_BETA, A_L, ACOEF, BCOEF
from twin.params import load_parameters
from twin.plant import Plant
from twin.signals import AccelBlock

from . import CliError
from .common import (
    Progress,
    add_parameters_arg,
    check_output_path,
    non_negative_float,
    positive_float,
)
from .common import speed_rpm as speed_rpm_type
from .sensor_args import SENSOR_FLAGS, add_sensor_model_args, sensor_model_from_args
from .views import VIEW_RATE_HZ, GearFrame, log_gear_frames

if TYPE_CHECKING:
    from bridges.mcap_io import McapWriter
    from twin.params import SystemParams
    from twin.sensors import SensorModel

PROFILES = ("constant", "runup", "steps")
RAMP_FRACTIONS = (0.1, 0.9)
"""Run-up from 10 % to 90 % of the duration."""
DEFAULT_STEPS = ((1.0 / 3.0, 100.0), (2.0 / 3.0, -150.0))
"""(fraction of the duration, load torque change N m) of the ``steps`` profile."""
MAX_DURATION_S = 3600.0
"""Gear-centre displacements are drawn 50x larger in the Rerun gear view (tens of um
would be invisible beside 100 mm gears)."""
RERUN_BATCH = 4000
"""Samples per Rerun batch (about 1.3 s of data): columnar sends, bounded memory."""
NO_TIMED_FLUSH_S = 1e12  # chunks close by size only: byte-identical files


def _one_line_error(parser: argparse.ArgumentParser, message: str) -> None:
    """argparse errors as one line with exit status 2 (no usage block)."""
    sys.stderr.write(f"twin record: error: {message}\n")
    raise SystemExit(2)


def _load_step(text: str) -> tuple[float, float]:
    t_text, sep, dt_text = text.partition(":")
    try:
        if not sep:
            raise ValueError
        t_s, d_torque = float(t_text), float(dt_text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected TIME_S:DELTA_NM such as 2.5:100, got {text!r}") from None
    if not (math.isfinite(t_s) and t_s >= 0 and math.isfinite(d_torque)):
        raise argparse.ArgumentTypeError(f"load step {text!r} needs a time >= 0 and a finite "
                                         "torque change")
    return t_s, d_torque


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    if v < 0 or v >= 2**63:
        raise argparse.ArgumentTypeError(f"seed must be in [0, 2^63), got {text!r}")
    return v


def _setting(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    try:
        if not sep or "." not in key:
            raise ValueError
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected GROUP.NAME=VALUE such as gears.mesh_damping_ratio=0.077, got {text!r}"
        ) from None


def add_parser(sub) -> None:
    p = sub.add_parser(
        "record", help="write a drive of the simulated plant to MCAP",
        description="Simulate the plant (hidden true parameters, 5 us RK4 steps) on a drive "
                    "profile and record speed, torque, accelerometer and truth streams to "
                    "MCAP; the same arguments give the same file byte for byte.")
    p.error = types.MethodType(_one_line_error, p)  # type: ignore[method-assign]
    p.add_argument("--profile", required=True, metavar="|".join(PROFILES),
                   help="constant speed, linear run-up over 10-90 %% of the drive, or load "
                        "steps (+100 N m at 1/3, -150 N m at 2/3)")
    p.add_argument("--speed-rpm", type=speed_rpm_type, required=True,
                   help="driving gear speed (the start speed of a run-up), "
                        f"(0, {MAX_SPEED_RPM:g}]")
    p.add_argument("--to-speed-rpm", type=speed_rpm_type, default=None,
                   help="end speed of a run-up (required for --profile runup)")
    p.add_argument("--duration-s", type=positive_float, required=True,
                   help="recorded data time; a whole number of 10 ms accelerometer blocks")
    p.add_argument("--bearing-clearance-um", type=non_negative_float, default=None,
                   help="true initial clearance of the driving bearing (default: the "
                        "parameter set's, 10 um)")
    p.add_argument("--seed", type=_seed, default=0, help="noise seed (default 0)")
    p.add_argument("--out", required=True, metavar="FILE.mcap", help="output MCAP file")
    p.add_argument("--rrd", metavar="FILE.rrd", default=None,
                   help="also log the drive to a Rerun file")
    add_parameters_arg(p)
    p.add_argument("--set", dest="settings", type=_setting, action="append", default=[],
                   metavar="GROUP.NAME=VALUE",
                   help="change one true parameter (repeatable), e.g. "
                        "driven_support.stiffness_x_N_per_m=1.1e8")
    p.add_argument("--accel-noise-rms", type=non_negative_float, default=0.1,
                   metavar="M_PER_S2", help="accelerometer white noise RMS (default 0.1 m/s^2)")
    p.add_argument("--accel-rate-hz", type=positive_float, default=10000.0,
                   help="accelerometer sample rate (default 10 kHz; must divide 1e9 ns)")
    p.add_argument("--truth-rate-hz", type=positive_float, default=1000.0,
                   help="rate of the /truth/state stream (default 1 kHz; a divisor of the "
                        "accelerometer rate, up to it)")
    p.add_argument("--load-step", dest="load_steps", type=_load_step, action="append",
                   default=[], metavar="T_S:DT_NM",
                   help="add a load torque step at T_S s of DT_NM N m (repeatable)")
    p.add_argument("--steady-torque", action="store_true",
                   help="drop the torque fluctuations of Eq. 31-32")
    p.add_argument("--settle-s", type=non_negative_float, default=0.5,
                   help="discarded start-up before the recording (default 0.5 s)")
    p.add_argument("--max-step-us", type=positive_float, default=5.0,
                   help="the plant's largest RK4 step (default 5 us)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    add_sensor_model_args(p)


def build_drive(args: argparse.Namespace, params) -> Drive:
    """The drive of a profile (see the module docstring)."""
    duration = args.duration_s
    changes: dict = {}
    if args.profile == "runup":
        if args.to_speed_rpm is None:
            raise CliError("--profile runup needs --to-speed-rpm")
        changes.update(to_speed_rpm=args.to_speed_rpm,
                       ramp_start_s=RAMP_FRACTIONS[0] * duration,
                       ramp_end_s=RAMP_FRACTIONS[1] * duration)
    elif args.to_speed_rpm is not None:
        raise CliError(f"--to-speed-rpm is only for --profile runup, not {args.profile}")
    steps = list(args.load_steps)
    if args.profile == "steps" and not steps:
        steps = [(f * duration, d) for f, d in DEFAULT_STEPS]
    # on the 1 ms drive grid, so a step starts at a sample
    steps = [(round(t * 1000.0) / 1000.0, d) for t, d in steps]
    for t, _ in steps:
        if t >= duration:
            raise CliError(f"load step at {t:g} s is not inside the {duration:g} s drive")
    changes["load_steps"] = tuple(sorted(steps))
    return Drive.from_params(params, args.speed_rpm, fluctuating=not args.steady_torque,
                             **changes)


def true_parameters(args: argparse.Namespace):
    params = load_parameters(args.parameters)
    changes: dict = dict(args.settings)
    if args.bearing_clearance_um is not None:
        if args.bearing_clearance_um >= 1000.0:  # a ball bearing's bound (BallBearing)
            raise CliError(f"--bearing-clearance-um {args.bearing_clearance_um:g} is not below "
                           "1000 um")
        # divided, not multiplied by 1e-6, so that 10 um is exactly the double nearest 1e-5 m
        changes["bearing.clearance_m"] = args.bearing_clearance_um / 1e6
    for key, value in list(changes.items()):
        group, _, name = key.partition(".")
        current = getattr(getattr(params, group, None), name, None)
        if current is None or isinstance(current, (str, tuple)):
            raise CliError(f"--set {key}: no such numeric parameter")
        if isinstance(current, int) and not isinstance(current, bool):
            if value != int(value):
                raise CliError(f"--set {key}: needs an integer, got {value!r}")
            changes[key] = int(value)
    return params.replace(**changes) if changes else params


def recording_arguments(args: argparse.Namespace) -> dict:
    """The arguments that define the drive (not the output paths: they do not change it)."""
    keep = ("profile", "speed_rpm", "to_speed_rpm", "duration_s", "bearing_clearance_um",
            "seed", "parameters", "settings", "accel_noise_rms", "accel_rate_hz", "load_steps",
            "steady_torque", "settle_s", "max_step_us")
    out = {k: getattr(args, k) for k in keep}
    if args.truth_rate_hz != 1000.0:  # only when given, as the sensor flags
        out["truth_rate_hz"] = args.truth_rate_hz
    for k in SENSOR_FLAGS:  # only when given: an ideal sensor's file stays as it was
        value = getattr(args, k, None)
        if value is not None:
            out[k] = dataclasses.asdict(value) if k == "accel_housing" else value
    return out


class _GearView:
    """Collects the plant's state at VIEW_RATE_HZ for the Rerun gear view."""

    def __init__(self, plant: Plant) -> None:
        self.every = max(1, int(round(plant.accelerometer.rate_hz / VIEW_RATE_HZ)))
        self.frames: list[tuple[int, np.ndarray, float, float, float, float]] = []
        self.a, self.b = plant.model.P[ACOEF], plant.model.P[BCOEF]
        self.period_ns = plant.period_ns
        self.t0_ns = plant.t0_ns

    def __call__(self, t_ns: np.ndarray, state: np.ndarray, aux: np.ndarray,
                 phi: np.ndarray) -> None:
        k = (t_ns - self.t0_ns) // self.period_ns
        for i in np.nonzero(k % self.every == 0)[0]:
            self.frames.append((int(t_ns[i]), state[i, :5].copy(), float(phi[i]),
                                float(aux[i, A_L]), float(aux[i, A_ALPHA]),
                                float(aux[i, A_BETA])))


def _log_views(log, view: _GearView, params) -> None:
    log_gear_frames(log, [GearFrame(t, q, phi, alpha, beta)
                          for t, q, phi, _l, alpha, beta in view.frames],
                    params, view.a, view.b)


def recording_metadata(args: argparse.Namespace, params, plant: Plant, sensor) -> dict:
    """The MCAP metadata record ``gear_twin`` of a recording (nothing in it depends on
    the wall clock or the output path)."""
    metadata = {
        "command": "twin record",
        "version": __version__,
        "profile": args.profile,
        "arguments": json.dumps(recording_arguments(args), sort_keys=True),
        "true_bearing_clearance_m": repr(params.bearing.clearance_m),
        "duration_s": repr(args.duration_s),
        "t0_ns": str(plant.t0_ns),
        "seed": str(args.seed),
        "accel_rate_hz": repr(plant.accelerometer.rate_hz),
        "accel_block_s": repr(plant.accelerometer.block_ns * 1e-9),
        "accel_noise_rms_m_per_s2": repr(args.accel_noise_rms),
        "drive_rate_hz": repr(1e9 / (plant.drive_every * plant.period_ns)),
        "truth_rate_hz": repr(1e9 / (plant.truth_every * plant.period_ns)),
        "plant_max_step_s": repr(plant.max_step_s),
        "settle_s": repr(plant.settle_s),
        "parameter_set": params.name,
    }
    if not sensor.is_ideal:
        metadata["sensor_model"] = json.dumps(sensor.to_dict(), sort_keys=True)
        metadata["sensor_fine_steps_per_sample"] = str(plant.fine_steps)
    return metadata


def drive_record(drive: Drive) -> str:
    """The attachment ``drive.json``: the drive profile as recorded."""
    return json.dumps({
        "speed_rpm": drive.speed_rpm, "to_speed_rpm": drive.to_speed_rpm,
        "ramp_start_s": drive.ramp_start_s, "ramp_end_s": drive.ramp_end_s,
        "input_torque_mean_Nm": drive.input_torque_mean_Nm,
        "input_torque_amplitude_Nm": drive.input_torque_amplitude_Nm,
        "load_torque_mean_Nm": drive.load_torque_mean_Nm,
        "load_torque_amplitude_Nm": drive.load_torque_amplitude_Nm,
        "gear_ratio": drive.gear_ratio, "load_steps": [list(s) for s in drive.load_steps],
    }, indent=2, sort_keys=True)


def _build_plant(args: argparse.Namespace, params: SystemParams, drive: Drive,
                 sensor: SensorModel) -> Plant:
    """The simulated plant of the command line; a bad setting is a one-line error."""
    try:
        return Plant(params, drive, accel_rate_hz=args.accel_rate_hz,
                     truth_rate_hz=args.truth_rate_hz,
                     accel_noise_rms_m_per_s2=args.accel_noise_rms, seed=args.seed,
                     max_step_s=args.max_step_us * 1e-6, settle_s=args.settle_s,
                     sensor_model=sensor)
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _write_attachments(writer: McapWriter, params: SystemParams, drive_json: str,
                       sensor: SensorModel) -> None:
    """The recording's ground truth: parameters, drive and (if not ideal) sensor model."""
    # creation time 0: nothing in the file depends on when it was written
    writer.add_attachment("true_parameters.json", params.to_json(), create_time_ns=0)
    writer.add_attachment("drive.json", drive_json, create_time_ns=0)
    if not sensor.is_ideal:
        writer.add_attachment("sensor_model.json",
                              json.dumps(sensor.to_dict(), indent=2, sort_keys=True),
                              create_time_ns=0)


def run(args: argparse.Namespace) -> int:
    if args.profile not in PROFILES:
        raise CliError(f"unknown profile {args.profile!r}: use one of {', '.join(PROFILES)}")
    if args.duration_s > MAX_DURATION_S:
        raise CliError(f"--duration-s {args.duration_s:g} is above {MAX_DURATION_S:g} s")
    params = true_parameters(args)
    drive = build_drive(args, params)
    check_output_path(args.out, "--out")
    check_output_path(getattr(args, "rrd", None), "--rrd")

    from bridges.mcap_io import McapWriter, install_signal_handlers, uninstall_signal_handlers

    sensor = sensor_model_from_args(args)
    plant = _build_plant(args, params, drive, sensor)
    view = _GearView(plant)
    progress = Progress("twin record", enabled=args.progress)
    if args.rrd:
        plant.observer = view
    stream = plant.samples(args.duration_s, progress=progress)  # checks the duration now
    metadata = recording_metadata(args, params, plant, sensor)
    drive_json = drive_record(drive)

    logger = None
    if args.rrd:
        from bridges.rerun_log import RerunLogger, record_blueprint

        logger = RerunLogger(rrd_path=args.rrd, blueprint=record_blueprint(),
                             recording_id=f"twin-record-{args.profile}-{args.seed}")
    install_signal_handlers()
    counts: dict[str, int] = {}
    batch: list[object] = []
    try:
        with McapWriter(args.out, metadata=metadata,
                        flush_interval_s=NO_TIMED_FLUSH_S) as writer:
            _write_attachments(writer, params, drive_json, sensor)
            for sample in stream:
                if isinstance(sample, AccelBlock):
                    writer.write(sample, publish_time_ns=sample.t_end_ns)
                else:
                    writer.write(sample)
                name = type(sample).__name__
                counts[name] = counts.get(name, 0) + 1
                if logger is not None:
                    batch.append(sample)
                    if len(batch) >= RERUN_BATCH:
                        logger.log_samples(batch)
                        batch = []
            progress.done()
        if logger is not None:
            if batch:
                logger.log_samples(batch)
            _log_views(logger, view, params)
    finally:
        uninstall_signal_handlers()  # in-process callers get their own handlers back
        if logger is not None:
            logger.close()
    if args.rrd:
        from bridges.rerun_log import optimize_rrd

        optimize_rrd(args.rrd)  # merge the batches' small chunks (rerun rrd stats)
    size = os.path.getsize(args.out)
    parts = ", ".join(f"{n} {k}" for k, n in counts.items())
    print(f"twin record: wrote {args.out} ({size} bytes): {args.profile}, "
          f"{args.duration_s:g} s, true bearing clearance "
          f"{params.bearing.clearance_m * 1e6:g} um, seed {args.seed}; {parts}"
          + ("" if sensor.is_ideal else
             f"; non-ideal sensor model, {plant.accelerometer.clipped} readings clipped"))
    if args.rrd:
        print(f"twin record: wrote {args.rrd} ({os.path.getsize(args.rrd)} bytes)")
    return 0
