"""The twin's own sample types: what flows between sources, the loop and sinks.

Every sample carries its data time as integer nanoseconds (``t_ns``, or ``t0_ns`` for a block
of evenly spaced samples). Units are SI and named in the field names. The wire codec
(``bridges/codec.py``) derives its JSON Schemas from these definitions, so this module is the
single source of truth for field names, types and units.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import ClassVar

import numpy as np

ACCEL_CHANNELS = ("a_xp", "a_yp", "a_xg", "a_yg")
"""Accelerometer channels: gear-centre accelerations of pinion and gear in x and y (m/s^2)."""
_WIRE_OPTIONAL = {"optional": True}
"""Field metadata: the field was added later and may be omitted on the wire (its default)."""
MAX_TIME_NS = 2**63 - 1
"""Largest data time on the wire (int64 ns); block ends beyond it are saturated here."""


class LoopState(StrEnum):
    """States of the twin's loop, as written in ``twin/status`` (the values are the wire
    strings)."""

    WAITING = "waiting"
    """No block processed yet in this epoch (no speed, torque or accelerometer data)."""
    RUNNING = "running"
    """Keeping up with the input."""
    BEHIND = "behind"
    """The model lags the newest input by more than the loop's threshold; load may be shed."""
    STALE = "stale_input"
    """The plant left or the input fell silent."""
    STOPPED = "stopped"
    """The last status before the twin exits."""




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
    seq: int | None = None
    """Sequence number of the message on its stream (0, 1, 2, ... per topic from the
    sender's start): a gap tells the twin how many messages were lost. May be omitted."""


@dataclass(frozen=True)
class TorqueSample:
    """Input (driving) and load (driven) torques, Eq. 31-32."""

    TOPIC: ClassVar[str] = "drive/torque"
    t_ns: int
    input_torque_Nm: float
    load_torque_Nm: float
    seq: int | None = None
    """Sequence number of the message on its stream (see ``drive/speed``)."""


@dataclass(frozen=True)
class AccelBlock:
    """A block of accelerometer samples taken at ``t0_ns + i * 1e9 / rate_hz``."""

    TOPIC: ClassVar[str] = "sensors/accel"
    t0_ns: int
    rate_hz: float
    channels: tuple[str, ...]
    samples: np.ndarray = field(compare=False)
    """Shape (n_samples, n_channels), m/s^2."""
    seq: int | None = None
    """Sequence number of the message on its stream (see ``drive/speed``)."""

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def duration_ns(self) -> int:
        """n_samples / rate_hz in ns, saturated at :data:`MAX_TIME_NS` (an absurd rate such
        as 5e-324 Hz must not overflow)."""
        d = self.n_samples * 1e9 / self.rate_hz
        return int(round(d)) if d < MAX_TIME_NS else MAX_TIME_NS

    @property
    def t_end_ns(self) -> int:
        """Time of the first sample after this block (a Python int: it may exceed int64 for
        a block the twin will reject)."""
        return self.t0_ns + self.duration_ns

    @property
    def t_last_ns(self) -> int:
        """Time of the block's last row (saturated as :attr:`duration_ns`)."""
        d = (self.n_samples - 1) * (1e9 / self.rate_hz)  # as times_ns computes it
        return self.t0_ns + (int(round(d)) if d < MAX_TIME_NS else MAX_TIME_NS)

    def times_ns(self) -> np.ndarray:
        """Sample times; exact integer ns for rates that divide 1e9.

        Raises ValueError when they do not fit int64 (check :attr:`t_end_ns` first)."""
        if self.t_end_ns > MAX_TIME_NS:
            raise ValueError(f"block times beyond int64: t0 {self.t0_ns}, {self.rate_hz!r} Hz")
        i = np.arange(self.n_samples, dtype=np.int64)
        period_ns = 1e9 / self.rate_hz
        return self.t0_ns + np.round(i * period_ns).astype(np.int64)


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
    """``ok``, ``degraded`` (innovations inconsistent, or the model's prediction unsettled or
    lost), ``recovering`` (covariance re-inflated, the filter still starting, or its
    clearance and parameters moving further than their uncertainty allows). In tooth
    rattle, and while the evidence has read not ``ok`` for half of the last 0.5 s (a model
    that misses a force of the plant), the clearance published is its prior, 16.5 +- 21.7 um,
    and the centre distance's std includes a 120 um model error: no data bounds them."""
    hertz_constant_N_per_m1p5: float | None = None
    """Estimated Hertz constant K_b of the driving bearing (when the filter estimates it)."""
    hertz_constant_std_N_per_m1p5: float | None = None
    """Its one-sigma uncertainty."""
    support_stiffness_N_per_m: float | None = None
    """Estimated stiffness of the driven gear's support, y (x is k_y times the estimated
    anisotropy, ``support_anisotropy`` in the twin's parameter estimates)."""
    support_stiffness_std_N_per_m: float | None = None
    """Its one-sigma uncertainty."""
    accel_noise_std_m_per_s2: float | None = None
    """The sensor noise std the filter estimates (rms over the channels)."""
    accel_offset_a_xp_m_per_s2: float | None = None
    """The constant offset the filter finds on channel ``a_xp`` (pinion x: a bias, or gravity on a
    DC-coupled sensor), taken off before the model is compared with it."""
    accel_offset_a_xp_std_m_per_s2: float | None = None
    """Its one-sigma uncertainty (10 m/s^2, the prior, until the data bound it)."""
    accel_offset_a_yp_m_per_s2: float | None = None
    """The constant offset the filter finds on channel ``a_yp`` (pinion y: a bias, or gravity on a
    DC-coupled sensor), taken off before the model is compared with it."""
    accel_offset_a_yp_std_m_per_s2: float | None = None
    """Its one-sigma uncertainty (10 m/s^2, the prior, until the data bound it)."""
    accel_offset_a_xg_m_per_s2: float | None = None
    """The constant offset the filter finds on channel ``a_xg`` (gear x: a bias, or gravity on a
    DC-coupled sensor), taken off before the model is compared with it."""
    accel_offset_a_xg_std_m_per_s2: float | None = None
    """Its one-sigma uncertainty (10 m/s^2, the prior, until the data bound it)."""
    accel_offset_a_yg_m_per_s2: float | None = None
    """The constant offset the filter finds on channel ``a_yg`` (gear y: a bias, or gravity on a
    DC-coupled sensor), taken off before the model is compared with it."""
    accel_offset_a_yg_std_m_per_s2: float | None = None
    """Its one-sigma uncertainty (10 m/s^2, the prior, until the data bound it)."""


@dataclass(frozen=True)
class Status:
    """The loop's own health: pace, lag and counts of what it accepted and rejected."""

    TOPIC: ClassVar[str] = "twin/status"
    t_ns: int
    state: str
    """``waiting``, ``running``, ``behind``, ``stale_input`` or ``stopped``
    (:class:`LoopState`)."""
    realtime_factor: float
    lag_s: float
    accepted: int
    rejected: int
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    shed_by_reason: dict[str, int] = field(default_factory=dict, metadata=_WIRE_OPTIONAL)
    """Accelerometer blocks received but skipped to catch up (overload), by reason."""
    lost_by_stream: dict[str, int] = field(default_factory=dict, metadata=_WIRE_OPTIONAL)
    """Messages never received (gaps in the sequence numbers), by topic."""
    latency_ms_p50: float = field(default=0.0, metadata=_WIRE_OPTIONAL)
    """Median wall time from an accelerometer block's arrival to the outputs computed from
    it being handed to the sinks, over the recent blocks (0 before the first)."""
    latency_ms_p99: float = field(default=0.0, metadata=_WIRE_OPTIONAL)
    """99th percentile of the same latency."""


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
    seq: int | None = None
    """Sequence number of the message on its stream (see ``drive/speed``)."""


SIGNAL_TYPES = (SpeedSample, TorqueSample, AccelBlock, TwinState, Estimate, Status, TruthState)
"""All sample types, in wire-protocol order."""


def field_names(kind: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(kind))


def sample_time_ns(sample: object) -> int:
    """The data time of any sample (the block's first sample for accelerometer blocks)."""
    return sample.t0_ns if isinstance(sample, AccelBlock) else sample.t_ns  # type: ignore[attr-defined]
