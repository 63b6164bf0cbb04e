"""The twin's own sample types: what flows between sources, the loop and sinks.

Every sample carries its data time as integer nanoseconds (``t_ns``, or ``t0_ns`` for a block
of evenly spaced samples). Units are SI and named in the field names. The wire codec
(``bridges/codec.py``) derives its JSON Schemas from these definitions, so this module is the
single source of truth for field names, types and units.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

ACCEL_CHANNELS = ("a_xp", "a_yp", "a_xg", "a_yg")
"""Accelerometer channels: gear-centre accelerations of pinion and gear in x and y (m/s^2)."""


@dataclass(frozen=True)
class SpeedSample:
    """Driving-gear speed."""

    TOPIC: ClassVar[str] = "drive/speed"
    t_ns: int
    speed_rpm: float
    angle_rad: float | None = None
    """Accumulated rotation angle of the driving gear at t_ns (an encoder count or a
    once-per-revolution reference carried on): the model's tooth, torque and cage phases
    depend on it. When omitted, the twin integrates speed_rpm from data time 0."""


@dataclass(frozen=True)
class TorqueSample:
    """Input (driving) and load (driven) torques, Eq. 31-32."""

    TOPIC: ClassVar[str] = "drive/torque"
    t_ns: int
    input_torque_Nm: float
    load_torque_Nm: float


@dataclass(frozen=True)
class AccelBlock:
    """A block of accelerometer samples taken at ``t0_ns + i * 1e9 / rate_hz``."""

    TOPIC: ClassVar[str] = "sensors/accel"
    t0_ns: int
    rate_hz: float
    channels: tuple[str, ...]
    samples: np.ndarray = field(compare=False)
    """Shape (n_samples, n_channels), m/s^2."""

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    def times_ns(self) -> np.ndarray:
        """Sample times; exact integer ns for rates that divide 1e9."""
        i = np.arange(self.n_samples, dtype=np.int64)
        period_ns = 1e9 / self.rate_hz
        return self.t0_ns + np.round(i * period_ns).astype(np.int64)

    @property
    def t_end_ns(self) -> int:
        """Time of the first sample after this block."""
        return self.t0_ns + int(round(self.n_samples * 1e9 / self.rate_hz))


@dataclass(frozen=True)
class TwinState:
    """The twin's derived quantities at one instant (decimated output)."""

    TOPIC: ClassVar[str] = "twin/state"
    t_ns: int
    center_distance_m: float
    deflection_angle_rad: float
    pressure_angle_rad: float
    contact_ratio: float
    half_backlash_m: float
    dte_m: float
    mesh_stiffness_N_per_m: float
    mesh_force_N: float
    x_p_m: float
    y_p_m: float
    x_g_m: float
    y_g_m: float
    bearing_clearance_m: float


@dataclass(frozen=True)
class Estimate:
    """The virtual sensor's estimate with one-sigma uncertainties and filter health."""

    TOPIC: ClassVar[str] = "twin/estimate"
    t_ns: int
    center_distance_m: float
    center_distance_std_m: float
    bearing_clearance_m: float
    bearing_clearance_std_m: float
    pressure_angle_rad: float
    pressure_angle_std_rad: float
    contact_ratio: float
    contact_ratio_std: float
    half_backlash_m: float
    half_backlash_std_m: float
    mesh_force_N: float
    mesh_force_std_N: float
    nis: float
    """Normalised innovation squared over its degrees of freedom (1 when the filter is
    consistent), averaged over the last window; never NaN (0 before the first update)."""
    health: str
    """``ok``, ``degraded`` (innovations inconsistent), ``recovering`` (covariance re-inflated)."""
    hertz_constant_N_per_m1p5: float | None = None
    """Estimated Hertz constant K_b of the driving bearing (when the filter estimates it)."""
    hertz_constant_std_N_per_m1p5: float | None = None
    """Its one-sigma uncertainty."""
    support_stiffness_N_per_m: float | None = None
    """Estimated stiffness of the driven gear's support, x (y scales with it)."""
    support_stiffness_std_N_per_m: float | None = None
    """Its one-sigma uncertainty."""
    accel_noise_std_m_per_s2: float | None = None
    """The sensor noise std the filter estimates (rms over the channels)."""


@dataclass(frozen=True)
class Status:
    """The loop's own health: pace, lag and counts of what it accepted and rejected."""

    TOPIC: ClassVar[str] = "twin/status"
    t_ns: int
    state: str
    """``waiting``, ``running``, ``stale_input`` or ``stopped``."""
    realtime_factor: float
    lag_s: float
    accepted: int
    rejected: int
    rejected_by_reason: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class TruthState:
    """The plant's true values (simulation only), for scoring the estimator."""

    TOPIC: ClassVar[str] = "truth/state"
    t_ns: int
    center_distance_m: float
    bearing_clearance_m: float
    pressure_angle_rad: float
    contact_ratio: float
    half_backlash_m: float
    dte_m: float
    mesh_stiffness_N_per_m: float


SIGNAL_TYPES = (SpeedSample, TorqueSample, AccelBlock, TwinState, Estimate, Status, TruthState)
"""All sample types, in wire-protocol order."""


def field_names(kind: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(kind))


def sample_time_ns(sample: object) -> int:
    """The data time of any sample (the block's first sample for accelerometer blocks)."""
    return sample.t0_ns if isinstance(sample, AccelBlock) else sample.t_ns  # type: ignore[attr-defined]
