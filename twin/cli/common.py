"""Helpers shared by the subcommands: argument types, progress bar, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable

import numpy as np

from twin.limits import MAX_SPEED_RPM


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


class Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal, unless forced)."""

    def __init__(self, label: str, enabled: bool | None = None, width: int = 30) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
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


def to_jsonable(obj):
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj) -> None:
    print(json.dumps(to_jsonable(obj), indent=2, sort_keys=False, allow_nan=False))


ProgressFn = Callable[[float], None]
