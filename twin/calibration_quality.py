"""How well a calibration's fitted model explains its drive: the share of each channel's
power it explains, and whether its samples look low-passed (for ``twin.calibrate``)."""

from __future__ import annotations

import math

import numpy as np

from .signals import ACCEL_CHANNELS
from .simulation import amplitude_spectrum

__all__ = ["MIN_EXPLAINED_SHARE", "HIGH_BAND_SHARE", "LOWPASS_SUSPECT_RATIO", "channel_rms",
           "explained_share", "model_follows", "high_band_power_ratio"]

MIN_EXPLAINED_SHARE = 0.5
"""Below this share of a channel's power (about its mean) explained, the open-loop model does
not follow the drive, and the delta method's std says nothing: the residual's sensitivity to
the parameters is that of a chaotic trajectory. Measured with ``twin calibrate`` (default
knobs) on 2 s drives at 10 um, seed 2, of plants with K_b x0.8: 5000 rpm explained -0.80 to
-0.73; a song2025 plant at 6000 rpm (1.5 s, seed 3) -0.71 to -0.65 (the residual above the
signal itself), where the fit had reported K_b +/- 1e-19 %; good fits explain 0.99999-1.0
(1000, 3500 and 4500 rpm, and K_b x0.64 at 3500 rpm)."""


def explained_share(residual_rms: dict[str, float], measured_rms: dict[str, float]
                    ) -> dict[str, float]:
    """Per channel, 1 - (residual RMS / measured RMS)^2 (NaN for a channel without signal)."""
    return {c: 1.0 - (r / measured_rms[c]) ** 2 if measured_rms.get(c, 0.0) > 0.0
            else math.nan for c, r in residual_rms.items()}


def model_follows(residual_rms: dict[str, float], measured_rms: dict[str, float]) -> bool:
    """Whether the fitted model explains at least ``MIN_EXPLAINED_SHARE`` of every channel."""
    return all(not v < MIN_EXPLAINED_SHARE  # a channel without signal (NaN) judges nothing
               for v in explained_share(residual_rms, measured_rms).values())


HIGH_BAND_SHARE = 0.4
"""Lower edge, as a share of the sample rate, of the band up to Nyquist in which
``high_band_power_ratio`` compares the samples with the fitted model."""
LOWPASS_SUSPECT_RATIO = 0.9
"""Below this ratio on any channel ``twin calibrate`` warns that the samples look low-passed.
Measured on the simulated plant (1 s at 1000, 2000 and 3500 rpm, against its own unfiltered
samples): a fourth-order Butterworth at 3 kHz reads 0.03-0.14, at 4 kHz 0.20-0.51, at
4.9 kHz 0.51-0.81; white noise of 0.1 and 1 m/s^2, a gain of 0.9 or a 100 us delay
0.998-1.002."""


def high_band_power_ratio(measured: np.ndarray, model: np.ndarray, sample_rate_hz: float
                          ) -> dict[str, float]:
    """Per channel, the power of ``measured`` above ``HIGH_BAND_SHARE`` times the sample rate
    over that of ``model`` (both (m, 4)), divided by the ratio of their whole powers (so
    that a gain cancels); NaN for a channel without samples. 1 when the samples are read as
    the twin reads its model, below 1 behind an anti-alias low-pass, which takes out what the
    model puts near Nyquist (docs/known-limits.md, "Anti-aliased accelerometers")."""
    out = {}
    for j, ch in enumerate(ACCEL_CHANNELS):
        ok = np.isfinite(measured[:, j]) & np.isfinite(model[:, j])
        if ok.mean() < 0.9:
            out[ch] = float("nan")
            continue
        powers = []
        for x in (measured[ok, j], model[ok, j]):
            f, a = amplitude_spectrum(x, sample_rate_hz)
            top = f >= HIGH_BAND_SHARE * sample_rate_hz
            powers.append((float(a[top] @ a[top]), float(a @ a)))
        (mt, ma), (dt, da) = powers
        out[ch] = (mt / dt) / (ma / da) if min(mt, ma, dt, da) > 0.0 else float("nan")
    return out


def channel_rms(x: np.ndarray) -> dict[str, float]:
    """Per channel, the RMS of the columns of ``x`` (m, 4), NaNs left out."""
    return {ch: float(np.sqrt(np.nanmean(x[:, j] ** 2))) for j, ch in enumerate(ACCEL_CHANNELS)}
