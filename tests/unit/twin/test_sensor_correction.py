"""Undoing a calibrated sensor map: the plant's sensor model (and the fit's SensorMap) followed
by the correction is the identity, the loop integrates at the re-stamped times, bad values are
one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from twin.calibrate import sensor_corrections
from twin.calibration_knobs import SensorMap, resolve
from twin.loop import TwinLoop
from twin.model import SEG_H, SEG_PHI0, SEG_W0, SEG_W1, build_model
from twin.params import song2025
from twin.ports import IterSource
from twin.sensor_chain import SensorChain
from twin.sensor_correction import SensorCorrection
from twin.sensors import SensorModel
from twin.signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TorqueSample
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

FS = 10_000.0
PERIOD_NS = 100_000
M = 20  # fine points per sample, the plant's 5 us grid
F_MESH = 1166.7  # Hz, the 3500 rpm mesh frequency


def _truth(t_s: np.ndarray) -> np.ndarray:
    """Four smooth channels with different phases and offsets (gravity-like constants)."""
    w = 2 * math.pi * F_MESH
    return np.column_stack([3.0 * np.sin(w * t_s + j) + 0.5 * j + 1.0 * np.cos(0.2 * w * t_s)
                            for j in range(4)])


def test_the_plants_sensor_model_then_the_correction_is_the_identity():
    model = SensorModel(gain=(1.05, 0.97, 1.02, 0.9), bias_m_per_s2=(0.3, -0.2, 0.0, 1.5),
                        misalignment_deg=(2.0, -3.5), delay_s=37e-6)  # 0.37 samples
    n = 2000
    t_fine = np.arange(1, n * M + 1) / (FS * M)
    measured = SensorChain(model, FS, M).process(_truth(t_fine))
    t0_ns = PERIOD_NS  # sample k at (k + 1) periods, as on the fine grid's sample points
    block = AccelBlock(t0_ns, FS, ACCEL_CHANNELS, measured)
    fixed = SensorCorrection(gain=model.gain, bias_m_per_s2=model.bias_m_per_s2,
                             rotation_deg=model.misalignment_deg,
                             delay_s=model.delay_s).apply(block)
    assert fixed.t0_ns == t0_ns - 37_000 and fixed.rate_hz == FS
    np.testing.assert_array_equal(fixed.times_ns(), block.times_ns() - 37_000)
    keep = slice(10, None)  # the chain holds its first value before the start
    expect = _truth(fixed.times_ns() * 1e-9)
    # the plant's delay interpolates linearly on its 5 us grid: (w h)^2 / 8 of 3 m/s^2
    tol = 3.0 * (2 * math.pi * F_MESH * 5e-6) ** 2 / 8 * 1.5
    np.testing.assert_allclose(fixed.samples[keep], expect[keep], rtol=0, atol=tol)
    # without the correction the same comparison is far off (the test can fail)
    assert np.abs(block.samples[keep] - _truth(block.times_ns() * 1e-9)[keep]).max() > 100 * tol


def test_the_fits_sensor_map_then_the_written_corrections_is_the_identity():
    """What ``twin calibrate`` writes from its fit coordinates undoes its own SensorMap."""
    knobs = resolve(["sensor.gain", "sensor.rotation", "sensor.bias", "sensor.delay"])
    coords = np.array([math.log(1.05), math.log(0.95), 0.0, math.log(1.1),  # gains
                       2.0, -1.0,  # rotations, deg
                       0.3, 0.0, -0.5, 0.1,  # biases, m/s^2
                       1.0])  # delay, sample periods
    n = 1000
    k = np.arange(n)
    f = 37.0 / n  # whole cycles: the fit's frequency-domain delay is exact
    model_acc = np.column_stack([np.sin(2 * math.pi * f * k + j) for j in range(4)])
    measured = SensorMap(knobs, coords)(model_acc)
    corr = SensorCorrection.from_corrections(sensor_corrections(knobs, coords, 1.0 / FS))
    assert corr.delay_s == pytest.approx(1e-4) and corr.gain[0] == pytest.approx(1.05)
    fixed = corr.apply(AccelBlock(10 * PERIOD_NS, FS, ACCEL_CHANNELS, measured))
    # re-stamped one period earlier, so sample i now stands for model sample i - 1
    assert fixed.t0_ns == 9 * PERIOD_NS
    np.testing.assert_allclose(fixed.samples[1:], model_acc[:-1], atol=1e-12)


def test_the_correction_works_on_any_channel_order_and_marks_a_half_pair_missing():
    corr = SensorCorrection(gain=(2.0, 1.0, 1.0, 4.0), rotation_deg=(0.0, 90.0))
    # the gear's pair read in axes turned +90 deg: a vector along +x reads along -y
    full = AccelBlock(0, FS, ("a_yg", "a_xp", "a_xg", "a_yp"), np.array([[-4.0, 2.0, 0.0, 0.0]]))
    np.testing.assert_allclose(corr.apply(full).samples, [[0.0, 1.0, 1.0, 0.0]], atol=1e-15)
    # without its partner a turned axis cannot be undone: missing, not wrong
    half = corr.apply(AccelBlock(0, FS, ("a_yg", "a_xp"), np.array([[-4.0, 2.0]]))).samples
    assert np.isnan(half[0, 0]) and half[0, 1] == pytest.approx(1.0)


def test_samples_before_time_zero_are_dropped_and_a_whole_sample_lead_is_refused():
    block = AccelBlock(0, FS, ACCEL_CHANNELS, np.arange(20.0).reshape(5, 4))
    late = SensorCorrection(delay_s=250e-6).apply(block)  # 2.5 samples
    assert late.t0_ns == 50_000 and late.n_samples == 2
    np.testing.assert_array_equal(late.samples, block.samples[3:])
    assert SensorCorrection(delay_s=1e-3).apply(block).n_samples == 0
    lead = SensorCorrection(delay_s=-30e-6).apply(block)
    assert lead.t0_ns == 30_000
    with pytest.raises(ValueError, match="a sample period or more"):
        SensorCorrection(delay_s=-100e-6).apply(block)


@pytest.mark.parametrize("corrections, message", [
    ({"sensor.gain.a_zz": 1.0}, "unknown sensor correction 'sensor.gain.a_zz'"),
    ({"sensor.gian.a_xp": 1.0}, "unknown sensor correction"),
    ({"sensor.gain.a_xp": 0.0}, "sensor.gain.a_xp = 0.0 is out of range"),
    ({"sensor.gain.a_xp": "1.05"}, "out of range"),
    ({"sensor.bias.a_yg": math.inf}, "out of range"),
    ({"sensor.rotation.gear": 400.0}, "out of range"),
    ({"sensor.delay": 2.0}, "sensor.delay = 2.0 is out of range"),
    ({"sensor.delay": True}, "out of range"),
    ([1.05], "must be a JSON object"),
])
def test_bad_corrections_are_one_line_value_errors(corrections, message):
    with pytest.raises(ValueError, match=message) as info:
        SensorCorrection.from_corrections(corrections)
    assert "\n" not in str(info.value)


class _Keeper(OpenLoopTracker):
    """The open-loop tracker, also keeping the segments and times the loop gave it."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.segs: list[np.ndarray] = []
        self.times: list[np.ndarray] = []
        self.accel: list[np.ndarray] = []

    def process(self, segs, t_ns, accel):
        self.segs.append(segs.copy())
        self.times.append(np.array(t_ns))
        self.accel.append(np.array(accel))
        return super().process(segs, t_ns, accel)


def test_the_loop_integrates_at_the_re_stamped_fractional_times():
    model = build_model(song2025())
    y0 = static_equilibrium(model, 300.0, 300.0)

    def speed_rpm(t_s: float) -> float:
        return 1000.0 + 2e4 * t_s  # a ramp: the interpolated speed must lie on it

    items: list = []
    t_drive = 0
    for k in range(1, 5):
        t0 = k * 100 * PERIOD_NS
        while t_drive <= t0 + 100 * PERIOD_NS:
            items += [SpeedSample(t_drive, speed_rpm(t_drive * 1e-9)),
                      TorqueSample(t_drive, 300.0, 300.0)]
            t_drive += 1_000_000
        items.append(AccelBlock(t0, FS, ACCEL_CHANNELS, np.full((100, 4), 2.0)))
    corr = SensorCorrection(gain=(2.0, 2.0, 2.0, 2.0), delay_s=37.5e-6)
    keeper = _Keeper(model, y0)
    s = TwinLoop(keeper, accel_correction=corr).run(IterSource(items))
    assert s.blocks == 4 and s.rejected == 0
    times = np.concatenate(keeper.times)
    expect = np.concatenate([k * 100 * PERIOD_NS + np.arange(100) * PERIOD_NS
                             for k in range(1, 5)]) - 37_500
    np.testing.assert_array_equal(times, expect)
    np.testing.assert_allclose(np.vstack(keeper.accel), 1.0)
    segs = np.vstack(keeper.segs)
    np.testing.assert_allclose(segs[:, SEG_W1], speed_rpm(times * 1e-9) * math.pi / 30,
                               rtol=1e-12)
    np.testing.assert_allclose(segs[:, SEG_H], 1e-4, rtol=1e-9)
    # the shaft angle is the trapezoid of the ramp from the first segment's start
    t_start = (times - PERIOD_NS) * 1e-9
    w0, slope = 1000.0 * math.pi / 30, 2e4 * math.pi / 30
    phi = w0 * (t_start - t_start[0]) + 0.5 * slope * (t_start**2 - t_start[0] ** 2)
    np.testing.assert_allclose(segs[:, SEG_PHI0], phi, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(segs[:, SEG_W0], w0 + slope * t_start, rtol=1e-12)


def test_the_corrections_beside_a_parameter_file_are_found_and_bad_ones_named(tmp_path):
    params = tmp_path / "calibrated.json"
    params.write_text(song2025().to_json())
    assert SensorCorrection.for_parameters(str(params)) is None  # no record beside it
    assert SensorCorrection.for_parameters("song2025") is None
    record = tmp_path / "calibrated.calibration.json"
    record.write_text(json.dumps({"sensor_corrections": {"sensor.rotation.gear": 2.0}}))
    corr = SensorCorrection.for_parameters(str(params))
    assert corr is not None and corr.rotation_deg == (0.0, 2.0)
    assert corr.describe() == "rotation gear 2 deg"
    record.write_text(json.dumps({"sensor_corrections": {}}))  # corrects nothing
    assert SensorCorrection.for_parameters(str(params)) is None
    record.write_text(json.dumps({"sensor_corrections": [2.0]}))
    with pytest.raises(ValueError, match="sensor_corrections object"):
        SensorCorrection.for_parameters(str(params))


def test_a_correction_the_fit_cannot_tell_from_none_is_not_applied():
    """Within 2 of its stds of the nominal a fitted sensor knob is no correction (its
    correction would act on every sample); beyond, it is applied as fitted."""
    knobs = resolve(["sensor.gain", "sensor.rotation"])
    coords = np.array([math.log(1.0175), math.log(1.05), 0.0, 0.0, -0.357, 2.0])
    std = np.array([0.017, 0.001, 0.001, 0.001, 0.338, 0.01])
    out = sensor_corrections(knobs, coords, 1.0 / FS, std)
    assert out["sensor.gain.a_xp"] == 1.0 and out["sensor.rotation.pinion"] == 0.0
    assert out["sensor.gain.a_yp"] == pytest.approx(1.05)
    assert out["sensor.rotation.gear"] == pytest.approx(2.0)
    assert sensor_corrections(knobs, coords, 1.0 / FS)["sensor.gain.a_xp"] == \
        pytest.approx(1.0175)
