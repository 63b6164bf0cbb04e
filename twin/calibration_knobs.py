"""The parameters ``twin calibrate`` can fit, and how a fit coordinate maps onto the twin.

Each knob is one fit coordinate. Positive physical constants (stiffnesses, damping, the STE
amplitude) are fitted as ln(value / nominal), so that the fit stays positive and its step is
relative; offsets (mass eccentricities in um, the gravity direction in degrees) are fitted
additively. Sensor knobs do not touch the model: they map the model's gear-centre
accelerations onto what the accelerometers report (gain per channel, rotation of each gear's
x-y pair, a common delay), the inverse of the sensor faults a real installation has.

Names are ``GROUP.NAME`` as in the parameter file, without the unit suffix, e.g.
``bearing.hertz_constant`` for ``bearing.hertz_constant_N_per_m1p5``; ``sensor.gain`` and
``sensor.rotation`` stand for all their channels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import SystemParams
from .signals import ACCEL_CHANNELS


@dataclass(frozen=True)
class Knob:
    """One fit coordinate."""

    name: str
    kind: str
    """``log``: coordinate = ln(value / nominal) of every field; ``add``: value = nominal +
    coordinate * unit_scale; ``sensor``: an output-side coordinate (see SensorMap)."""
    fields: tuple[str, ...]
    """Dotted SystemParams fields it sets (``log``/``add``), all by the same coordinate."""
    unit: str
    """Unit of the reported value."""
    unit_scale: float = 1.0
    """SI value of one reported unit (1e-6 for um)."""
    lower: float = -math.inf
    upper: float = math.inf
    """Bounds of the coordinate."""
    start: float = 0.0
    """Start of the coordinate relative to the nominal (``add``) or ln factor (``log``)."""
    doc: str = ""
    starts: tuple[float, ...] = ()
    """Start coordinates the multi-start screens (twin.calibrate), ``start`` among them; empty:
    ``start`` only. For knobs whose fit from the nominal is known to stop in a wrong basin."""
    period: float | None = None
    """Of a periodic knob (an angle): values are reported wrapped into [-period/2, period/2)."""

    @property
    def start_coordinates(self) -> tuple[float, ...]:
        return self.starts or (self.start,)


_LOG_BOUNDS = (math.log(0.2), math.log(5.0))
"""A factor of five either way covers every catalogue uncertainty the issue names."""


_RATIO_STARTS = tuple(k * math.log(1.25) for k in (0, -1, 1, -2, 2))
"""Starts a factor 1.25 apart, x0.64 to x1.56: every factor between lies within 12 % of one."""


def _log(name: str, fields: tuple[str, ...], unit: str, doc: str,
         starts: tuple[float, ...] = ()) -> Knob:
    return Knob(name, "log", fields, unit, 1.0, *_LOG_BOUNDS, 0.0, doc, starts)

PHYSICAL_KNOBS: tuple[Knob, ...] = (
    # K_b trades against the gravity direction (both set the pinion's static offset in the
    # bearing): from the nominal K_b a plant at x0.8 fitted gravity 141 deg off with a
    # residual 8-20 times the noise; from the x0.8 start, K_b to 0.002 % and the noise level
    _log("bearing.hertz_constant", ("bearing.hertz_constant_N_per_m1p5",), "N/m^1.5",
         "K_b of the driving ball bearing (Eq. 23)", _RATIO_STARTS),
    _log("bearing.damping", ("bearing.damping_Ns_per_m",), "N s/m",
         "c_b of the driving bearing"),
    _log("driven_support.stiffness",
         ("driven_support.stiffness_x_N_per_m", "driven_support.stiffness_y_N_per_m"), "N/m",
         "both stiffnesses of the driven gear's support, by one factor"),
    _log("driven_support.stiffness_x", ("driven_support.stiffness_x_N_per_m",), "N/m",
         "the driven support's x stiffness"),
    _log("driven_support.stiffness_y", ("driven_support.stiffness_y_N_per_m",), "N/m",
         "the driven support's y stiffness"),
    _log("driven_support.damping",
         ("driven_support.damping_x_Ns_per_m", "driven_support.damping_y_Ns_per_m"), "N s/m",
         "both dampings of the driven support, by one factor"),
    _log("gears.mesh_damping_ratio", ("gears.mesh_damping_ratio",), "1",
         "xi_m (Appendix B)"),
    _log("gears.ste_amplitude", ("gears.ste_amplitude_m",), "m",
         "e_a, the static transmission error amplitude (Eq. 26)", _RATIO_STARTS),
    Knob("gears.bore_radius", "log", ("gears.bore_radius_m",), "m", 1.0, math.log(0.5),
         math.log(1.6), 0.0, "r_int of the fillet-foundation term: sets the mesh stiffness "
         "(each new value recomputes the tooth-compliance tables, ~1 s)"),
    Knob("gears.mass_eccentricity_pinion", "add", ("gears.mass_eccentricity_pinion_m",), "m",
         1e-6, 0.0, 1000.0, 1.0, "rho_p in um (fitted from 1 um: zero is a bound)"),
    Knob("gears.mass_eccentricity_gear", "add", ("gears.mass_eccentricity_gear_m",), "m",
         1e-6, 0.0, 1000.0, 1.0, "rho_g in um (fitted from 1 um: zero is a bound)"),
    # a period and a half of room, so that no start sits on a bound; starts a quarter turn
    # apart (the fit from the nominal alone can stop tens of degrees off, traded against K_b)
    Knob("loads.gravity_direction", "add", ("loads.gravity_direction_deg",), "deg",
         1.0, -270.0, 270.0, 0.0, "direction of gravity in the x-y plane, degrees",
         starts=(0.0, 90.0, 180.0, -90.0), period=360.0),
)

SENSOR_KNOBS: tuple[Knob, ...] = (
    tuple(Knob(f"sensor.gain.{ch}", "sensor", (), "1", 1.0, math.log(0.5), math.log(2.0), 0.0,
               f"gain of channel {ch} (fitted as its log)") for ch in ACCEL_CHANNELS)
    + tuple(Knob(f"sensor.rotation.{gear}", "sensor", (), "deg", 1.0, -45.0, 45.0, 0.0,
                 f"rotation of the {gear}'s x-y sensor pair") for gear in ("pinion", "gear"))
    + tuple(Knob(f"sensor.bias.{ch}", "sensor", (), "m/s^2", 1.0, -1e3, 1e3, 0.0,
                 f"bias of channel {ch}") for ch in ACCEL_CHANNELS)
    # a lead (negative delay) of up to half a sample: drive stamps a little late; more than
    # that is a clock fault, and the twin can only undo leads below one sample period
    # (twin.sensor_correction)
    + (Knob("sensor.delay", "sensor", (), "s", 1.0, -0.5, 5.0, 0.0,
            "delay of the accelerometer samples, fitted in sample periods"),)
)

KNOBS = {k.name: k for k in PHYSICAL_KNOBS + SENSOR_KNOBS}
GROUPS = {"sensor.gain": tuple(f"sensor.gain.{ch}" for ch in ACCEL_CHANNELS),
          "sensor.bias": tuple(f"sensor.bias.{ch}" for ch in ACCEL_CHANNELS),
          "sensor.rotation": ("sensor.rotation.pinion", "sensor.rotation.gear")}
ALIASES = {f: k.name for k in PHYSICAL_KNOBS if len(k.fields) == 1 for f in k.fields}
"""The full field names are accepted too (``bearing.hertz_constant_N_per_m1p5``)."""
STUDY_NAMES = {
    "hertz_constant": "bearing.hertz_constant", "support_kx": "driven_support.stiffness_x",
    "support_ky": "driven_support.stiffness_y", "mesh_damping": "gears.mesh_damping_ratio",
    "ste_amplitude": "gears.ste_amplitude", "bearing_damping": "bearing.damping",
    "support_damping_x": "driven_support.damping", "support_damping_y": "driven_support.damping",
    "eccentricity_pinion": "gears.mass_eccentricity_pinion",
    "eccentricity_gear": "gears.mass_eccentricity_gear",
    "gravity_direction": "loads.gravity_direction", "turn_pinion": "sensor.rotation.pinion",
    "turn_gear": "sensor.rotation.gear", "delay": "sensor.delay",
    **{f"gain_{ch}": f"sensor.gain.{ch}" for ch in ACCEL_CHANNELS},
}
"""Parameter names of ``twin study identifiability`` (twin/study/identifiability.py) -> knobs;
its ``clearance`` is known during commissioning and not fitted; the driven support's two
dampings are fitted by one factor."""


def from_study(names: list[str]) -> list[str]:
    """Knob names for the study's recommended list (unknown names kept, so resolve() names
    them in its error)."""
    return [STUDY_NAMES.get(n, n) for n in names if n != "clearance"]

DEFAULT_FIT = ("bearing.hertz_constant", "driven_support.stiffness", "sensor.bias")
"""Fitted when neither ``--fit`` nor an identifiability summary says otherwise: the two
constants the paper leaves most uncertain (Table 2's K_b, an unstated driven support), which
move the bearing's static deflection and the mesh-bearing modes, and each channel's offset
(every real accelerometer has one, and a DC-coupled one reads gravity; without it a
commissioning drive with 0.5 m/s^2 on every channel failed its check; the offsets cost no
model run)."""


def resolve(names: list[str] | tuple[str, ...]) -> list[Knob]:
    """Knobs of the given names (groups expanded, duplicates dropped); ValueError names the
    unknown one and the valid choices."""
    out: list[Knob] = []
    for raw in names:
        name = ALIASES.get(raw, raw)
        expanded = GROUPS.get(name, (name,))
        for n in expanded:
            if n not in KNOBS:
                choices = ", ".join(sorted(set(KNOBS) | set(GROUPS)))
                raise ValueError(f"unknown parameter to fit {raw!r}: choose from {choices}")
            if KNOBS[n] not in out:
                out.append(KNOBS[n])
    if not out:
        raise ValueError("nothing to fit")
    return out


def _get(params: SystemParams, dotted: str) -> float:
    group, name = dotted.split(".", 1)
    return float(getattr(getattr(params, group), name))


def _wrapped(knob: Knob, value: float) -> float:
    if knob.period is None:
        return value
    half = 0.5 * knob.period
    return (value + half) % knob.period - half


def apply_physical(base: SystemParams, knobs: list[Knob], coords: np.ndarray) -> SystemParams:
    """``base`` with the physical knobs set to ``coords`` (sensor knobs are skipped)."""
    changes: dict[str, float] = {}
    for knob, x in zip(knobs, coords, strict=True):
        for f in knob.fields:
            nominal = _get(base, f)
            if knob.kind == "log":
                changes[f] = nominal * math.exp(float(x))
            elif knob.kind == "add":
                changes[f] = _wrapped(knob, nominal + float(x) * knob.unit_scale)
    return base.replace(**changes) if changes else base


def reported_value(base: SystemParams, knob: Knob, x: float, std_x: float
                   ) -> tuple[float, float]:
    """(value, std) in the knob's unit (SI, or deg and s as named), std by the delta method."""
    if knob.kind == "log":
        v = _get(base, knob.fields[0]) * math.exp(x)
        return v, v * std_x
    if knob.kind == "add":
        return (_wrapped(knob, _get(base, knob.fields[0]) + x * knob.unit_scale),
                std_x * knob.unit_scale)
    if knob.name.startswith("sensor.gain"):
        return math.exp(x), math.exp(x) * std_x
    return x, std_x  # bias, rotation in deg, delay in sample periods (converted by the caller)


class SensorMap:
    """Model accelerations -> what the accelerometers report, for given sensor coordinates.

    a_meas = gain_ch * (R(-theta_gear) a_model)(t - delay) + bias_ch: theta turns each gear's
    x-y sensor pair counter-clockwise, so a fixed vector reads turned by -theta (the plant's
    convention, twin.sensors.SensorModel). The delay is applied as a phase shift in the
    frequency domain (exact for a band-limited signal, smooth in the delay); it wraps at the
    start of the record, which the fit discards as start-up.
    """

    def __init__(self, knobs: list[Knob], coords: np.ndarray) -> None:
        self.gain = np.ones(len(ACCEL_CHANNELS))
        self.rotation_rad = [0.0, 0.0]
        self.delay_samples = 0.0
        self.bias = np.zeros(len(ACCEL_CHANNELS))
        for knob, x in zip(knobs, coords, strict=True):
            if knob.name.startswith("sensor.gain."):
                self.gain[ACCEL_CHANNELS.index(knob.name.rsplit(".", 1)[1])] = math.exp(x)
            elif knob.name.startswith("sensor.bias."):
                self.bias[ACCEL_CHANNELS.index(knob.name.rsplit(".", 1)[1])] = float(x)
            elif knob.name.startswith("sensor.rotation."):
                self.rotation_rad[0 if knob.name.endswith("pinion") else 1] = math.radians(x)
            elif knob.name == "sensor.delay":
                self.delay_samples = float(x)

    def __call__(self, acc: np.ndarray) -> np.ndarray:
        out = np.array(acc, dtype=np.float64, copy=True)
        for pair, th in enumerate(self.rotation_rad):
            if th:
                c, s = math.cos(th), math.sin(th)
                x, y = out[:, 2 * pair].copy(), out[:, 2 * pair + 1].copy()
                out[:, 2 * pair], out[:, 2 * pair + 1] = c * x + s * y, -s * x + c * y
        if self.delay_samples:
            n = out.shape[0]
            f = np.fft.rfftfreq(n)  # cycles per sample
            shift = np.exp(-2j * math.pi * f * self.delay_samples)
            out = np.fft.irfft(np.fft.rfft(out, axis=0) * shift[:, None], n=n, axis=0)
        return out * self.gain + self.bias
