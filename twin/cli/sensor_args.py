"""The plant's sensor-model flags, shared by ``twin record`` and ``twin plant``.

Each flag sets one field of :class:`twin.sensors.SensorModel`; ``--sensor-model FILE.json``
gives a whole model (``SensorModel.to_dict`` form) that the flags then override. Nothing given:
the ideal sensor.
"""

from __future__ import annotations

import argparse
import json
import math

from twin.sensors import HousingMount, SensorModel

from . import CliError
from .common import non_negative_float, positive_float


def _floats(n_max: int, what: str):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        if len(values) not in (1, n_max) or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(
                f"expected one {what} or {n_max} comma-separated, got {text!r}")
        return values * n_max if len(values) == 1 else values
    return parse


def _housing(text: str) -> HousingMount:
    try:
        mass, freq, zeta = (float(v) for v in text.split(":"))
        return HousingMount(mass_kg=mass, natural_frequency_hz=freq, damping_ratio=zeta)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected MASS_KG:FREQ_HZ:DAMPING_RATIO such as 5:3000:0.05, got {text!r} "
            f"({exc})") from None


SENSOR_FLAGS = ("sensor_model_file", "accel_gain", "accel_bias", "accel_misalignment_deg",
                "accel_delay_us", "accel_lowpass_hz", "accel_lowpass_order", "accel_adc_lsb",
                "accel_adc_range", "accel_housing")
"""Argument names of the sensor model (recorded only when given)."""


def add_sensor_model_args(p: argparse.ArgumentParser) -> None:
    """The plant's sensor model flags (twin.sensors.SensorModel); all default to ideal."""
    g = p.add_argument_group("sensor model", "how the plant's accelerometers differ from "
                             "ideal gear-centre sensors (default: ideal)")
    g.add_argument("--sensor-model", dest="sensor_model_file", metavar="FILE.json",
                   help="a whole SensorModel as JSON (its fields; the flags below override)")
    g.add_argument("--accel-gain", type=_floats(4, "gain"), metavar="G[,G,G,G]",
                   help="gain of a_xp, a_yp, a_xg, a_yg (one value: all four)")
    g.add_argument("--accel-bias", type=_floats(4, "bias"), metavar="B[,B,B,B]",
                   help="bias of the four channels, m/s^2")
    g.add_argument("--accel-misalignment-deg", type=_floats(2, "angle"),
                   metavar="THETA_P[,THETA_G]",
                   help="sensor axes of the pinion's and the gear's x-y pair turned by this "
                        "(counter-clockwise), deg")
    g.add_argument("--accel-delay-us", type=non_negative_float, metavar="US",
                   help="time delay of all channels, us (fractions of a sample allowed)")
    g.add_argument("--accel-lowpass-hz", type=positive_float, metavar="HZ",
                   help="anti-alias Butterworth low-pass -3 dB frequency, applied causally on "
                        "the plant's fine grid before sampling")
    g.add_argument("--accel-lowpass-order", type=int, metavar="N",
                   help="order of that low-pass (default 4)")
    g.add_argument("--accel-adc-lsb", type=positive_float, metavar="M_PER_S2",
                   help="ADC quantisation step, m/s^2")
    g.add_argument("--accel-adc-range", type=positive_float, metavar="M_PER_S2",
                   help="ADC full scale: readings clipped to +/- this, m/s^2")
    g.add_argument("--accel-housing", type=_housing, metavar="MASS_KG:FREQ_HZ:ZETA",
                   help="sensors on the bearing housings: a housing mass on a mounting spring "
                        "(natural frequency, damping ratio) driven by the support force")


def sensor_model_from_args(args: argparse.Namespace) -> SensorModel:
    """The SensorModel the flags describe (a file first, then the flags over it)."""
    base: dict = {}
    path = getattr(args, "sensor_model_file", None)
    if path:
        try:
            with open(path, encoding="utf-8") as f:
                base = SensorModel.from_dict(json.load(f)).to_dict()
        except (OSError, ValueError, TypeError) as exc:
            raise CliError(f"--sensor-model {path}: {exc}") from None
    flags = {"accel_gain": "gain", "accel_bias": "bias_m_per_s2",
             "accel_misalignment_deg": "misalignment_deg", "accel_lowpass_hz":
             "lowpass_cutoff_hz", "accel_lowpass_order": "lowpass_order",
             "accel_adc_lsb": "adc_lsb_m_per_s2", "accel_adc_range": "adc_range_m_per_s2"}
    for flag, name in flags.items():
        if getattr(args, flag, None) is not None:
            base[name] = getattr(args, flag)
    if getattr(args, "accel_delay_us", None) is not None:
        base["delay_s"] = args.accel_delay_us * 1e-6
    if getattr(args, "accel_housing", None) is not None:
        base["housing"] = args.accel_housing
    if isinstance(base.get("housing"), dict):
        base["housing"] = HousingMount(**base["housing"])
    try:
        return SensorModel(**base)
    except (ValueError, TypeError) as exc:
        raise CliError(f"sensor model: {exc}") from None


