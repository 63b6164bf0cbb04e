"""Undo a calibrated sensor map on the measured accelerometer blocks before the twin uses them.

``twin calibrate`` fits the sensor knobs of :class:`twin.calibration_knobs.SensorMap`, which
says how the model's gear-centre accelerations a reach the accelerometers:

    m_i(t) = g_i [R(-theta) a](t - tau)_i + b_i

(per-channel gain g and bias b, each gear's x-y pair read in axes turned by theta
counter-clockwise, one delay tau), the same convention as the plant's
:class:`twin.sensors.SensorModel`. :class:`SensorCorrection` inverts it on each block:
subtract the bias, divide by the gain, turn each gear's pair back by theta, and re-stamp the
block ``tau`` earlier, so that each sample sits at the instant it describes. The block stays
regular at its sample period; the loop interpolates the speed and torque streams at whatever
integer-ns times a block has (:meth:`twin.inputs.DriveInputs.segments`), so a delay of any
fraction of a sample needs no resampling of the accelerations.

A negative delay (drive stamps that lag the accelerometer) re-stamps later; it must stay below
one sample period, or the re-stamped block would overlap the next one in the loop's order.
Samples that would land before data time 0 are dropped (they fall within the first ``tau``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from .signals import ACCEL_CHANNELS, AccelBlock

__all__ = ["SensorCorrection", "calibration_path"]

GAIN_RANGE = (0.1, 10.0)
"""A gain outside this is not a mis-calibrated accelerometer but a wrong file."""
MAX_BIAS_M_PER_S2 = 1e4
MAX_DELAY_S = 0.1
_PAIRS = (("pinion", "a_xp", "a_yp"), ("gear", "a_xg", "a_yg"))


def calibration_path(parameters: str | os.PathLike[str]) -> str:
    """The calibration's record beside a parameter file: PARAMS.calibration.json."""
    root, _ = os.path.splitext(os.fspath(parameters))
    return root + ".calibration.json"


def _number(key: str, value: object, lo: float, hi: float) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not lo <= value <= hi:
        raise ValueError(f"sensor_corrections {key} = {value!r} is out of range: allowed "
                         f"[{lo:g}, {hi:g}]")
    return float(value)


@dataclass(frozen=True)
class SensorCorrection:
    """The inverse of a calibrated sensor map (see the module docstring)."""

    gain: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Of ACCEL_CHANNELS (a_xp, a_yp, a_xg, a_yg)."""
    bias_m_per_s2: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    rotation_deg: tuple[float, float] = (0.0, 0.0)
    """Of the pinion's and of the gear's x-y sensor pair, counter-clockwise."""
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        for name, n, lo, hi in (("gain", 4, *GAIN_RANGE),
                                ("bias_m_per_s2", 4, -MAX_BIAS_M_PER_S2, MAX_BIAS_M_PER_S2),
                                ("rotation_deg", 2, -180.0, 180.0)):
            values = getattr(self, name)
            if not isinstance(values, (tuple, list)) or len(values) != n:
                raise ValueError(f"sensor correction {name} must have {n} values, got "
                                 f"{values!r}")
            object.__setattr__(self, name, tuple(_number(name, v, lo, hi) for v in values))
        object.__setattr__(self, "delay_s",
                           _number("delay_s", self.delay_s, -MAX_DELAY_S, MAX_DELAY_S))

    @classmethod
    def from_corrections(cls, corrections: object) -> SensorCorrection:
        """From a parameter file's ``sensor_corrections``: ``{"sensor.gain.a_xp": 1.05,
        "sensor.bias.a_yp": 0.2 (m/s^2), "sensor.rotation.gear": 2.0 (deg), "sensor.delay":
        1e-4 (s)}``, as ``twin calibrate`` writes them; absent keys are ideal."""
        if not isinstance(corrections, dict):
            raise ValueError("sensor_corrections must be a JSON object, got "
                             f"{type(corrections).__name__}")
        gain, bias, rot, delay = [1.0] * 4, [0.0] * 4, [0.0, 0.0], 0.0
        for key, value in corrections.items():
            group, _, which = str(key).rpartition(".")
            if group == "sensor.gain" and which in ACCEL_CHANNELS:
                gain[ACCEL_CHANNELS.index(which)] = _number(key, value, *GAIN_RANGE)
            elif group == "sensor.bias" and which in ACCEL_CHANNELS:
                bias[ACCEL_CHANNELS.index(which)] = _number(key, value, -MAX_BIAS_M_PER_S2,
                                                            MAX_BIAS_M_PER_S2)
            elif group == "sensor.rotation" and which in ("pinion", "gear"):
                rot[0 if which == "pinion" else 1] = _number(key, value, -180.0, 180.0)
            elif key == "sensor.delay":
                delay = _number(key, value, -MAX_DELAY_S, MAX_DELAY_S)
            else:
                raise ValueError(f"unknown sensor correction {key!r}: allowed sensor.gain.CH, "
                                 f"sensor.bias.CH (CH in {', '.join(ACCEL_CHANNELS)}), "
                                 "sensor.rotation.pinion|gear, sensor.delay")
        return cls(tuple(gain), tuple(bias), tuple(rot), delay)

    def describe(self) -> str:
        """What is undone, in one line (only what differs from an ideal sensor)."""
        parts = [f"gain {ch} {g:.6g}" for ch, g in zip(ACCEL_CHANNELS, self.gain, strict=True)
                 if g != 1.0]
        parts += [f"bias {ch} {b:.4g} m/s^2"
                  for ch, b in zip(ACCEL_CHANNELS, self.bias_m_per_s2, strict=True) if b]
        parts += [f"rotation {gear} {r:.4g} deg"
                  for (gear, _, _), r in zip(_PAIRS, self.rotation_deg, strict=True) if r]
        if self.delay_s:
            parts.append(f"delay {self.delay_s * 1e6:.4g} us")
        return ", ".join(parts) or "none"

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> SensorCorrection:
        """From a JSON file holding a ``sensor_corrections`` object (a calibration record);
        OSError or a one-line ValueError."""
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
        if not isinstance(data, dict) or not isinstance(data.get("sensor_corrections", {}),
                                                        dict):
            raise ValueError("expected a JSON object with a sensor_corrections object")
        return cls.from_corrections(data.get("sensor_corrections", {}))

    @classmethod
    def for_parameters(cls, parameters: str) -> SensorCorrection | None:
        """The corrections that go with ``--parameters``: those of PARAMS.calibration.json
        beside a parameter file PARAMS.json (``twin calibrate`` writes both); None for a named
        set, without that file, or when it corrects nothing."""
        path = calibration_path(parameters)
        if not (str(parameters).endswith(".json") and os.path.isfile(path)):
            return None
        correction = cls.from_file(path)
        return None if correction.is_identity else correction

    @property
    def is_identity(self) -> bool:
        return self == SensorCorrection()

    def undo_amplitudes(self, samples: np.ndarray, channels: tuple[str, ...]) -> np.ndarray:
        """(m - b) / g per channel, then each gear's pair turned back by theta: the gear-centre
        accelerations (n, len(channels)). A rotated pair with one axis absent cannot be
        undone: its present axis becomes NaN (missing), not a wrong value."""
        out = np.array(samples, dtype=np.float64, copy=True)
        col = {ch: j for j, ch in enumerate(channels)}
        for ch, j in col.items():
            if ch in ACCEL_CHANNELS:
                i = ACCEL_CHANNELS.index(ch)
                out[:, j] = (out[:, j] - self.bias_m_per_s2[i]) / self.gain[i]
        for (_gear, cx, cy), deg in zip(_PAIRS, self.rotation_deg, strict=True):
            if deg == 0.0:
                continue
            jx, jy = col.get(cx), col.get(cy)
            if jx is None or jy is None:
                for j in (jx, jy):
                    if j is not None:
                        out[:, j] = np.nan
                continue
            c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
            mx, my = out[:, jx].copy(), out[:, jy].copy()
            # the sensor read R(theta) a with R = [[c, s], [-s, c]]; R^T turns it back
            out[:, jx], out[:, jy] = c * mx - s * my, s * mx + c * my
        return out

    def apply(self, block: AccelBlock) -> AccelBlock:
        """The block as ideal gear-centre sensors at the right instants would have given it.

        Raises ValueError for a negative delay of a sample period or more (see the module
        docstring)."""
        if self.is_identity:
            return block
        samples = self.undo_amplitudes(block.samples, block.channels)
        delay_ns = int(round(self.delay_s * 1e9))
        if -delay_ns >= 1e9 / block.rate_hz:
            raise ValueError(f"a sensor lead of {-self.delay_s:g} s is a sample period or more "
                             f"at {block.rate_hz:g} Hz; it cannot be undone by re-stamping")
        t0 = block.t0_ns - delay_ns
        if t0 < 0:
            times = block.times_ns() - delay_ns
            first = int(np.searchsorted(times, 0))
            samples = samples[first:]
            t0 = int(times[first]) if first < times.size else 0
        return AccelBlock(t0_ns=int(t0), rate_hz=block.rate_hz, channels=block.channels,
                          samples=samples, seq=block.seq)
