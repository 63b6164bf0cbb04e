"""Helpers shared by the subcommands: argument types, output paths, progress bar, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from twin.json_values import jsonable
from twin.limits import MAX_SPEED_RPM

from . import CliError

INTERRUPT_EPILOG = "SIGINT (Ctrl-C) interrupts it with exit status 130."
"""The --help epilog of a long-running command."""
CLEAN_STOP_EPILOG = ("SIGINT (Ctrl-C) or SIGTERM stops it cleanly, its files finished: exit "
                     "status 130 after SIGINT, 143 after SIGTERM.")
"""The --help epilog of a command that finishes its work on a signal."""


@dataclass
class CliOptions:
    """Options shared by every command (set by :func:`twin.cli.main`)."""

    verbose: bool = False
    quiet: bool = False
    """No progress bars, status lines or informational prints; errors and warnings stay."""
    capture_zenoh_log: bool = False
    """Read Zenoh's log to explain refused connections (a command-line process only)."""


OPTIONS = CliOptions()


def bounded_float(low: float, high: float, *, low_inclusive: bool = False,
                  high_inclusive: bool = True, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number in (low, high] (or [low, high], (low, high))."""
    opening = "[" if low_inclusive else "("
    closing = "]" if high_inclusive else ")"
    span = f"{opening}{low:g}, {high:g}{closing}" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        above_low = v >= low if low_inclusive else v > low
        below_high = v <= high if high_inclusive else v < high
        if not (math.isfinite(v) and above_low and below_high):
            raise argparse.ArgumentTypeError(f"must be in {span}, got {text!r}")
        return v

    parse.__name__ = f"number in {span}"
    return parse


def serve_port(text: str) -> int:
    """An argparse type for ``--rerun-serve``: a TCP port free on 127.0.0.1. Rerun's gRPC
    server binds it later; on a taken port it had only logged errors from its own thread,
    and the command ran on, serving nothing."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError(f"must be a TCP port in [1, 65535], got {port}")
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds it
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise argparse.ArgumentTypeError(
                f"127.0.0.1:{port} is not free ({exc.strerror or exc})") from None
    return port


SPEEDUP = (1e-3, 1e3)
"""Bounds of a pacing --speedup (data seconds per wall second)."""


def speedup(text: str) -> float:
    """An argparse type for --speedup, in [1e-3, 1e3]."""
    return bounded_float(*SPEEDUP, low_inclusive=True)(text)


def check_output_path(path: str | os.PathLike[str] | None, option: str) -> None:
    """Fail up front, as one line (:class:`CliError`, exit status 2), if ``path`` cannot be
    written: its directory is missing, it is a directory, or opening it for writing fails.

    A file that does not exist yet is created and removed again, so that a permission, a
    read-only file system or a special directory (``/proc``) is caught before any work.
    """
    if path is None or path == "":
        return
    p = os.fspath(path)
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise CliError(f"{option} {p}: directory {parent} does not exist")
    if os.path.isdir(p):
        raise CliError(f"{option} {p}: is a directory, not a file")
    existed = os.path.exists(p)
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise CliError(f"{option} {p}: cannot write it ({exc.strerror or exc})") from None
    if not existed:
        try:
            os.remove(p)
        except OSError:
            pass


def check_output_dir(path: str | os.PathLike[str], option: str) -> None:
    """Fail up front, as one line, if files cannot be created in directory ``path`` (its
    parent must exist; the directory itself is created by the command)."""
    p = os.path.abspath(os.fspath(path))
    if os.path.exists(p) and not os.path.isdir(p):
        raise CliError(f"{option} {path}: exists and is not a directory")
    parent = p if os.path.isdir(p) else os.path.dirname(p)
    if not os.path.isdir(parent):
        raise CliError(f"{option} {path}: directory {parent} does not exist")
    if os.path.isdir(p):
        check_output_path(os.path.join(p, f".twin-write-check-{os.getpid()}"), option)
    elif not os.access(parent, os.W_OK | os.X_OK):
        raise CliError(f"{option} {path}: cannot create it in {parent} (permission denied)")


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return v


def non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a non-negative finite number, got {text!r}")
    return v


def speed_rpm(text: str) -> float:
    v = positive_float(text)
    if v > MAX_SPEED_RPM:
        raise argparse.ArgumentTypeError(f"speed must be in (0, {MAX_SPEED_RPM:g}] rpm, got "
                                         f"{text!r}")
    return v


def add_parameters_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--parameters", default="song2025", metavar="NAME|FILE.json",
                   help="named parameter set or a JSON file (default: song2025)")


def add_sensor_corrections_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sensor-corrections", default="auto", metavar="auto|none|FILE.json",
                   help="accelerometer corrections (gain, bias, axis rotation, delay) undone "
                        "on the samples before the twin uses them: auto (default) takes the "
                        "sensor_corrections of PARAMS.calibration.json beside a --parameters "
                        "file written by 'twin calibrate'; none applies none; or a JSON file "
                        "holding a sensor_corrections object")


def add_tuning_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tuning", action="append", default=[], metavar="NAME=VALUE",
                   help="a setting of the UKF virtual sensor (a field of "
                        "twin.estimator_tuning.EstimatorTuning, e.g. "
                        "accel_noise_std_m_per_s2=0.5 or sensor_gain=estimate); repeatable, "
                        "over --tuning-file")
    p.add_argument("--tuning-file", metavar="FILE.json",
                   help="settings of the UKF virtual sensor as a JSON object {NAME: VALUE}")


def load_tuning(args: argparse.Namespace):
    """The :class:`twin.estimator_tuning.EstimatorTuning` that ``--tuning-file`` and
    ``--tuning`` ask for (the latter wins), or None when neither is given."""
    items = getattr(args, "tuning", None) or []
    path = getattr(args, "tuning_file", None)
    if not items and not path:
        return None
    from twin.estimator_tuning_overrides import parse_assignments, tuning_with

    changes: dict = {}
    if path:
        if not os.path.isfile(path):
            raise CliError(f"--tuning-file: {path} is not a file" if os.path.exists(path)
                           else f"--tuning-file: no such file: {path}")
        try:
            with open(path, encoding="utf-8") as fh:
                loaded = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CliError(f"--tuning-file: {path} is not readable JSON ({exc})") from None
        if not isinstance(loaded, dict):
            raise CliError(f"--tuning-file: {path} must hold a JSON object {{NAME: VALUE}}, "
                           f"not {type(loaded).__name__}")
        changes.update(loaded)
    changes.update(parse_assignments(items))
    return tuning_with(changes)


def load_sensor_correction(parameters: str, choice: str = "auto"):
    """The :class:`twin.sensor_correction.SensorCorrection` that ``--sensor-corrections``
    names (None when there is none to apply); a bad file is a one-line CliError."""
    from twin.sensor_correction import SensorCorrection, calibration_path

    if choice == "none":
        return None
    path = calibration_path(parameters) if choice == "auto" else choice
    try:
        if choice == "auto":
            return SensorCorrection.for_parameters(parameters)
        correction = SensorCorrection.from_file(path)
    except (OSError, ValueError) as exc:
        raise CliError(f"--sensor-corrections {path}: {exc}") from None
    return None if correction.is_identity else correction


class Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal, unless forced)."""

    def __init__(self, label: str, enabled: bool | None = None, width: int = 30) -> None:
        self.label = label
        self.enabled = (sys.stderr.isatty() if enabled is None else enabled) and not OPTIONS.quiet
        self.width = width
        self.t0 = time.perf_counter()
        self._last = -1.0

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if fraction < 1.0 and now - self._last < 0.1:
            return
        self._last = now
        n = int(round(self.width * min(max(fraction, 0.0), 1.0)))
        bar = "#" * n + "-" * (self.width - n)
        elapsed = now - self.t0
        sys.stderr.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:6.1f} s")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    def done(self) -> None:
        self(1.0)


def print_json(obj) -> None:
    print(json.dumps(jsonable(obj), indent=2, sort_keys=False, allow_nan=False))


ProgressFn = Callable[[float], None]
