"""A commissioning drive read through an anti-alias low-pass: ``twin calibrate`` says so.

The twin compares its model's accelerations at the sample instants with the samples, and the
model puts much of its power near and above Nyquist; an acquisition's anti-alias filter takes
that out, which no fitted constant can stand for (docs/known-limits.md, "Anti-aliased
accelerometers"). The fit's report measures the samples' power near Nyquist against the
fitted model's and warns when it is missing, instead of leaving a bad fit unexplained."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from twin.calibration_quality import LOWPASS_SUSPECT_RATIO, high_band_power_ratio
from twin.cli import main
from twin.drives import Drive
from twin.params import song2025
from twin.plant import Plant
from twin.sensors import SensorModel
from twin.signals import AccelBlock


def _samples(sensor_model: SensorModel | None, noise: float = 0.1) -> np.ndarray:
    p = song2025()
    plant = Plant(p, Drive.from_params(p, speed_rpm=3500.0), settle_s=0.1, seed=3,
                  accel_noise_rms_m_per_s2=noise, sensor_model=sensor_model)
    return np.concatenate([b.samples for b in plant.samples(0.4)
                           if isinstance(b, AccelBlock)])[1000:]


def test_the_ratio_sees_a_low_pass_and_not_a_gain_or_noise():
    clean = _samples(None, noise=0.0)
    for model, lo, hi in ((SensorModel(lowpass_cutoff_hz=3000.0), 0.0, 0.3),
                          (SensorModel(lowpass_cutoff_hz=4000.0), 0.0, LOWPASS_SUSPECT_RATIO),
                          (SensorModel(gain=(0.9, 1.1, 1.0, 1.0)), 0.99, 1.01),
                          (None, 0.99, 1.01)):
        ratios = high_band_power_ratio(_samples(model), clean, 1e4)
        assert all(lo <= r <= hi for r in ratios.values()), (model, ratios)
    holes = _samples(None)
    holes[:, 2] = np.nan  # a channel not recorded: no verdict on it
    assert np.isnan(high_band_power_ratio(holes, clean, 1e4)["a_xg"])


def _calibrate(tmp, name: str, flags: list[str]) -> tuple[str, dict]:
    drive = tmp / f"{name}.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s",
                 "1.0", "--bearing-clearance-um", "10", "--seed", "5", "--accel-noise-rms",
                 "0.1", *flags, "--out", str(drive), "--no-progress"]) == 0
    out = tmp / f"{name}_params.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["calibrate", str(drive), "--known-clearance-um", "10", "--out", str(out),
              "--fit", "sensor.delay", "--no-figure", "--no-check"])
    record = json.loads(out.with_suffix(".calibration.json").read_text())
    return buf.getvalue(), record


@pytest.mark.timeout(600)
def test_calibrate_warns_of_a_low_passed_drive_only(tmp_path):
    text, record = _calibrate(tmp_path, "lowpass", ["--accel-lowpass-hz", "4000"])
    assert max(record["high_band_power_ratio"].values()) < LOWPASS_SUSPECT_RATIO
    assert "look low-passed" in text, text
    text, record = _calibrate(tmp_path, "clean", [])
    assert all(abs(r - 1.0) < 0.05 for r in record["high_band_power_ratio"].values())
    assert "low-passed" not in text, text
