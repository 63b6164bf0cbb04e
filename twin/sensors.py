"""Accelerometer model: true gear-centre accelerations -> noisy samples in blocks.

Four channels (``ACCEL_CHANNELS``): the accelerations of the pinion and gear centres in x and
y, i.e. the second derivatives of the paper's translational coordinates x_p, y_p, x_g, y_g
(Eq. 24, 28). A measurement is the true value at the sample instant plus white Gaussian noise
of a given RMS, independent per channel and sample, from a seeded ``numpy.random.Generator``.
Samples are sent in blocks (``AccelBlock``) of ``block_s`` each, never one message per sample.

Sample k is taken at ``t0_ns + k * period_ns``; the period must be a whole number of
nanoseconds so that every time is an exact integer.

A real sensor differs from that ideal: :class:`SensorModel` describes how (gain, bias, axis
misalignment, delay, anti-alias low-pass, ADC quantisation and range, housing mounting). The
continuous-time part of it runs in :mod:`twin.sensor_chain` on the plant's fine time grid; the
ADC (quantisation, then clipping at the range) acts here, after the noise. With the default
``SensorModel()`` every sample is what the ideal sensor gives, to the bit, with the same
random draws.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .signals import ACCEL_CHANNELS, AccelBlock

__all__ = ["Accelerometer", "HousingMount", "SensorModel", "exact_period_ns"]


def exact_period_ns(rate_hz: float, name: str = "rate_hz") -> int:
    """1e9 / rate_hz as an integer, or ValueError if that is not a whole number of ns."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)):
        raise ValueError(f"{name} must be a number, got {rate_hz!r}")
    if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 1e9):
        raise ValueError(f"{name} must be in (0, 1e9] Hz, got {rate_hz!r}")
    period = 1e9 / rate_hz
    period_ns = int(round(period))
    if period_ns < 1 or abs(period - period_ns) > 1e-6:
        raise ValueError(
            f"{name} = {rate_hz!r} Hz has a period of {period!r} ns, not a whole number of "
            "nanoseconds; choose a rate that divides 1e9 (e.g. 10000, 20000, 25000)"
        )
    return period_ns


def _finite(name: str, value: object, lo: float, hi: float, lo_open: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise ValueError(f"{name} = {value!r} is out of range: allowed {bracket}{lo:g}, {hi:g}]")
    return float(value)


@dataclass(frozen=True)
class HousingMount:
    """Accelerometers on the bearing housings instead of the gear centres.

    Each housing (driving bearing, driven support) is a mass ``mass_kg`` on a mounting spring
    and damper to ground, driven by the force its shaft puts on it (the ball-bearing force of
    Eq. 20-23 plus the support damping for the pinion, the linear support force for the gear).
    The sensor reads the housing's acceleration: a_h = s^2 / (m s^2 + c s + k) applied to that
    force, per axis. One-way coupling: the housing's motion does not act back on the shafts
    (the gear model keeps its supports to ground), which holds while the housing moves much
    less than the shafts.
    """

    mass_kg: float = 5.0
    natural_frequency_hz: float = 3000.0
    """Of the housing mass on its mounting spring, sqrt(k / m) / 2 pi."""
    damping_ratio: float = 0.05

    def __post_init__(self) -> None:
        _finite("housing mass_kg", self.mass_kg, 0.0, 1e5, lo_open=True)
        _finite("housing natural_frequency_hz", self.natural_frequency_hz, 0.0, 1e6,
                lo_open=True)
        _finite("housing damping_ratio", self.damping_ratio, 0.0, 10.0)

    @property
    def stiffness_N_per_m(self) -> float:
        return self.mass_kg * (2.0 * math.pi * self.natural_frequency_hz) ** 2

    @property
    def damping_N_s_per_m(self) -> float:
        return 2.0 * self.damping_ratio * math.sqrt(self.stiffness_N_per_m * self.mass_kg)


def _four(name: str, value: object, lo: float, hi: float, n: int = 4) -> tuple[float, ...]:
    if not isinstance(value, (tuple, list)) or len(value) != n:
        raise ValueError(f"{name} must have {n} values, got {value!r}")
    return tuple(_finite(name, v, lo, hi) for v in value)


@dataclass(frozen=True)
class SensorModel:
    """How the plant's accelerometers differ from ideal gear-centre sensors.

    The measured channel i (``a_xp, a_yp, a_xg, a_yg``) at sample instant t_k is

        m_i(t_k) = ADC( g_i [R(theta) LP(a)](t_k - tau)_i + b_i + n_i(t_k) )

    where a is the true acceleration (gear centre, or housing with ``housing``), LP the causal
    anti-alias Butterworth low-pass, tau the delay (any fraction of a sample), R(theta) the
    misalignment of each gear's x-y pair (sensor axes turned by theta counter-clockwise, so a
    fixed vector reads turned by -theta), g and b gain and bias, n the white noise of
    :class:`Accelerometer`, and ADC the rounding to the LSB followed by clipping at the range.
    The defaults are the ideal sensor.
    """

    gain: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    bias_m_per_s2: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    misalignment_deg: tuple[float, float] = (0.0, 0.0)
    """Rotation of the pinion's and of the gear's x-y sensor pair."""
    delay_s: float = 0.0
    lowpass_cutoff_hz: float | None = None
    """-3 dB frequency of the anti-alias Butterworth filter (None: no filter)."""
    lowpass_order: int = 4
    adc_lsb_m_per_s2: float | None = None
    """Quantisation step (None: no quantisation)."""
    adc_range_m_per_s2: float | None = None
    """Full scale: readings are clipped to +/- this (None: unlimited)."""
    housing: HousingMount | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", _four("gain", self.gain, -1e3, 1e3))
        object.__setattr__(self, "bias_m_per_s2",
                           _four("bias_m_per_s2", self.bias_m_per_s2, -1e6, 1e6))
        object.__setattr__(self, "misalignment_deg",
                           _four("misalignment_deg", self.misalignment_deg, -180.0, 180.0, 2))
        _finite("delay_s", self.delay_s, 0.0, 1.0)
        if self.lowpass_cutoff_hz is not None:
            _finite("lowpass_cutoff_hz", self.lowpass_cutoff_hz, 0.0, 1e8, lo_open=True)
        order = self.lowpass_order
        if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 12:
            raise ValueError(f"lowpass_order must be an integer in [1, 12], got {order!r}")
        for name in ("adc_lsb_m_per_s2", "adc_range_m_per_s2"):
            if getattr(self, name) is not None:
                _finite(name, getattr(self, name), 0.0, 1e8, lo_open=True)
        if self.housing is not None and not isinstance(self.housing, HousingMount):
            raise ValueError(f"housing must be a HousingMount or None, got {self.housing!r}")

    @property
    def is_ideal(self) -> bool:
        return self == SensorModel()

    @property
    def needs_fine_grid(self) -> bool:
        """The continuous-time effects (filter, delay, housing) run on the plant's fine grid."""
        return (self.lowpass_cutoff_hz is not None or self.delay_s > 0.0
                or self.housing is not None)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SensorModel:
        d = dict(data)
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown sensor model field(s): {', '.join(sorted(unknown))}")
        if d.get("housing") is not None:
            d["housing"] = HousingMount(**d["housing"])
        for name in ("gain", "bias_m_per_s2", "misalignment_deg"):
            if name in d:
                d[name] = tuple(d[name])
        return cls(**d)


def _generator(seed: int | np.random.SeedSequence | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer or a numpy Generator, got {seed!r}")
    return np.random.default_rng(int(seed))


class Accelerometer:
    """Gear-centre accelerometers: noise, rate and blocking.

    Feed the true accelerations at consecutive sample instants with :meth:`push`; it returns
    every block completed by them (noise added). The sensor keeps its own sample counter, so
    block times follow from ``t0_ns`` and the number of samples pushed so far.
    """

    def __init__(self, rate_hz: float = 10000.0, noise_rms_m_per_s2: float = 0.1,
                 block_s: float = 0.01,
                 seed: int | np.random.SeedSequence | np.random.Generator = 0,
                 t0_ns: int = 0, channels: tuple[str, ...] = ACCEL_CHANNELS,
                 adc_lsb_m_per_s2: float | None = None,
                 adc_range_m_per_s2: float | None = None) -> None:
        self.period_ns = exact_period_ns(rate_hz, "accel rate_hz")
        self.rate_hz = float(rate_hz)
        noise = noise_rms_m_per_s2
        if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not (
                math.isfinite(noise) and 0.0 <= noise <= 1e4):
            raise ValueError(f"noise_rms_m_per_s2 must be in [0, 1e4] m/s^2, got {noise!r}")
        self.noise_rms_m_per_s2 = float(noise)
        if isinstance(block_s, bool) or not isinstance(block_s, (int, float)) or not (
                math.isfinite(block_s) and block_s > 0.0):
            raise ValueError(f"block_s must be a positive number of seconds, got {block_s!r}")
        n_block = block_s * self.rate_hz
        self.samples_per_block = int(round(n_block))
        if self.samples_per_block < 1 or abs(n_block - self.samples_per_block) > 1e-6:
            raise ValueError(
                f"block_s = {block_s!r} s is not a whole number of samples at {rate_hz!r} Hz"
            )
        if self.samples_per_block > 10000:
            raise ValueError(
                f"block_s = {block_s!r} s holds {self.samples_per_block} samples; at most "
                "10000 per block fit one message"
            )
        if isinstance(t0_ns, bool) or not isinstance(t0_ns, (int, np.integer)) or t0_ns < 0:
            raise ValueError(f"t0_ns must be a non-negative integer, got {t0_ns!r}")
        self.t0_ns = int(t0_ns)
        self.channels = tuple(channels)
        if not self.channels or len(set(self.channels)) != len(self.channels):
            raise ValueError(f"channels must be distinct names, got {channels!r}")
        self._rng = _generator(seed)
        for name, v in (("adc_lsb_m_per_s2", adc_lsb_m_per_s2),
                        ("adc_range_m_per_s2", adc_range_m_per_s2)):
            if v is not None:
                _finite(name, v, 0.0, 1e8, lo_open=True)
        self.adc_lsb_m_per_s2 = adc_lsb_m_per_s2
        self.adc_range_m_per_s2 = adc_range_m_per_s2
        self.clipped = 0
        """Readings clipped at the ADC range so far (samples x channels)."""
        self._buffer = np.empty((self.samples_per_block, len(self.channels)))
        self._filled = 0
        self.samples_taken = 0
        """Samples pushed so far (the index of the next sample)."""

    @property
    def block_ns(self) -> int:
        return self.samples_per_block * self.period_ns

    def sample_time_ns(self, k: int | np.ndarray) -> int | np.ndarray:
        """Time of sample k (exact integer ns)."""
        return self.t0_ns + self.period_ns * k

    def measure(self, true_acc_m_per_s2: np.ndarray) -> np.ndarray:
        """True accelerations (n, channels) plus white Gaussian noise of the set RMS, then
        the ADC: rounded to the nearest multiple of the LSB, clipped at +/- the range."""
        a = np.asarray(true_acc_m_per_s2, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != len(self.channels):
            raise ValueError(
                f"true accelerations must have shape (n, {len(self.channels)}), got {a.shape}"
            )
        if not np.isfinite(a).all():
            raise ValueError("true accelerations contain non-finite values")
        if self.noise_rms_m_per_s2 == 0.0:
            m = a.copy()
        else:
            m = a + self._rng.normal(0.0, self.noise_rms_m_per_s2, size=a.shape)
        if self.adc_lsb_m_per_s2 is not None:
            m = self.adc_lsb_m_per_s2 * np.round(m / self.adc_lsb_m_per_s2)
        if self.adc_range_m_per_s2 is not None:
            full = self.adc_range_m_per_s2
            self.clipped += int(np.count_nonzero(np.abs(m) > full))
            m = np.clip(m, -full, full)
        return m

    def push(self, true_acc_m_per_s2: np.ndarray) -> list[AccelBlock]:
        """Take the next samples (true values at consecutive instants); return full blocks."""
        measured = self.measure(true_acc_m_per_s2)
        blocks: list[AccelBlock] = []
        i = 0
        n = measured.shape[0]
        nb = self.samples_per_block
        while i < n:
            take = min(nb - self._filled, n - i)
            self._buffer[self._filled:self._filled + take] = measured[i:i + take]
            self._filled += take
            i += take
            if self._filled == nb:
                first = self.samples_taken + i - nb
                blocks.append(AccelBlock(t0_ns=int(self.sample_time_ns(first)),
                                         rate_hz=self.rate_hz, channels=self.channels,
                                         samples=self._buffer.copy()))
                self._filled = 0
        self.samples_taken += n
        return blocks

    @property
    def pending(self) -> int:
        """Samples taken but not yet sent (an incomplete block)."""
        return self._filled
