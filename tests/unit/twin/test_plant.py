"""The accelerometer model and the simulated plant: noise, clock, order, truth, determinism."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from twin.drives import Drive
from twin.meshing import mesh_state
from twin.model import build_model
from twin.params import song2025
from twin.plant import Plant
from twin.sensors import Accelerometer
from twin.signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TorqueSample, TruthState
from twin.simulation import simulate

SETTLE_S = 0.1
DURATION_S = 0.1


# -- accelerometer ---------------------------------------------------------------------------


def test_noise_has_the_set_rms_and_is_white_and_independent():
    acc = Accelerometer(noise_rms_m_per_s2=0.25, seed=7)
    truth = np.tile([1.0, -2.0, 3.0, -4.0], (50000, 1))
    noise = acc.measure(truth) - truth
    # RMS of 200000 normal draws: relative standard error 1/sqrt(2N) ~ 0.16 %
    assert np.sqrt(np.mean(noise**2)) == pytest.approx(0.25, rel=0.01)
    assert np.abs(noise.mean(axis=0)).max() < 5 * 0.25 / np.sqrt(50000)
    corr = np.corrcoef(noise.T)
    assert np.abs(corr - np.eye(4)).max() < 0.02  # channels independent
    lag1 = np.mean(noise[1:] * noise[:-1]) / np.mean(noise**2)
    assert abs(lag1) < 0.02  # white: no correlation between consecutive samples


def test_noise_is_seeded_and_independent_of_how_samples_are_pushed():
    truth = np.zeros((1000, 4))
    a = Accelerometer(seed=3).push(truth)
    b_sensor = Accelerometer(seed=3)
    b = []
    for lo, hi in ((0, 1), (1, 250), (250, 251), (251, 1000)):
        b += b_sensor.push(truth[lo:hi])
    c = Accelerometer(seed=4).push(truth)
    assert len(a) == len(b) == 10
    for x, y in zip(a, b, strict=True):
        assert x.t0_ns == y.t0_ns
        np.testing.assert_array_equal(x.samples, y.samples)
    assert not np.array_equal(a[0].samples, c[0].samples)


def test_blocks_are_on_an_exact_nanosecond_grid():
    acc = Accelerometer(rate_hz=20000.0, block_s=0.005, noise_rms_m_per_s2=0.0, t0_ns=7)
    truth = np.arange(1050 * 4, dtype=float).reshape(1050, 4)
    blocks = acc.push(truth)
    assert [b.n_samples for b in blocks] == [100] * 10 and acc.pending == 50
    assert [b.t0_ns for b in blocks] == [7 + 5_000_000 * j for j in range(10)]
    assert blocks[3].channels == ACCEL_CHANNELS
    np.testing.assert_array_equal(blocks[3].times_ns(), 7 + 50_000 * np.arange(300, 400))
    np.testing.assert_array_equal(blocks[3].samples, truth[300:400])  # zero noise: exact


@pytest.mark.parametrize("kwargs, message", [
    ({"rate_hz": 3000.0}, "whole number of"),
    ({"rate_hz": -1.0}, "rate_hz"),
    ({"block_s": 0.00015}, "whole number of samples"),
    ({"block_s": 0.0}, "block_s"),
    ({"noise_rms_m_per_s2": -0.1}, "noise_rms"),
    ({"noise_rms_m_per_s2": float("nan")}, "noise_rms"),
    ({"seed": -1}, "seed"),
    ({"t0_ns": -5}, "t0_ns"),
])
def test_accelerometer_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Accelerometer(**kwargs)


def test_accelerometer_rejects_bad_input():
    acc = Accelerometer()
    with pytest.raises(ValueError, match="shape"):
        acc.push(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        acc.push(np.full((10, 4), np.nan))


# -- plant -----------------------------------------------------------------------------------


def _plant(**kwargs) -> Plant:
    params = kwargs.pop("params", song2025().replace(**{"bearing.clearance_m": 20e-6}))
    drive = kwargs.pop("drive", None)
    if drive is None:
        drive = Drive.from_params(params, 3500.0)
    kwargs.setdefault("settle_s", SETTLE_S)
    return Plant(params, drive, **kwargs)


@pytest.fixture(scope="module")
def clean_run():
    """A noise-free plant (20 um clearance, 3500 rpm) over DURATION_S, with its observer."""
    observed = []
    plant = _plant(accel_noise_rms_m_per_s2=0.0,
                   observer=lambda t, y, aux, phi: observed.append((t, y.copy())))
    samples = list(plant.samples(DURATION_S))
    return plant, samples, observed


def _accel(samples) -> np.ndarray:
    return np.vstack([s.samples for s in samples if isinstance(s, AccelBlock)])


def test_stream_is_time_ordered_on_exact_grids(clean_run):
    plant, samples, _ = clean_run
    speed = [s.t_ns for s in samples if isinstance(s, SpeedSample)]
    torque = [s.t_ns for s in samples if isinstance(s, TorqueSample)]
    truth = [s.t_ns for s in samples if isinstance(s, TruthState)]
    blocks = [s for s in samples if isinstance(s, AccelBlock)]
    n = int(round(DURATION_S * 1000))
    assert speed == torque == truth == [1_000_000 * k for k in range(n + 1)]
    # blocks cover (t, t + 10 ms]: first row 0.1 ms after the grid, last row on it
    assert [b.t0_ns for b in blocks] == [100_000 + 10_000_000 * j for j in range(n // 10)]
    assert [int(b.times_ns()[-1]) for b in blocks] == [10_000_000 * (j + 1)
                                                        for j in range(n // 10)]
    assert all(b.n_samples == 100 and b.rate_hz == 10000.0 for b in blocks)
    assert all(type(b.t0_ns) is int for b in blocks) and all(type(t) is int for t in speed)
    # merged by data time, a block keyed by its last row
    keys = [int(s.times_ns()[-1]) if isinstance(s, AccelBlock) else s.t_ns for s in samples]
    assert keys == sorted(keys)
    assert plant.duration == pytest.approx(DURATION_S)
    assert plant.t_end_ns == int(round(DURATION_S * 1e9))


def test_every_block_comes_after_the_inputs_that_cover_it(clean_run):
    _, samples, _ = clean_run
    last_speed = last_torque = -1
    n_blocks = 0
    for s in samples:
        if isinstance(s, SpeedSample):
            last_speed = s.t_ns
        elif isinstance(s, TorqueSample):
            last_torque = s.t_ns
        elif isinstance(s, AccelBlock):
            n_blocks += 1
            last_sample_ns = int(s.times_ns()[-1])
            # inputs up to and including the block's last row are already out, and that row
            # is on their grid (the twin's estimate there meets a truth sample)
            assert min(last_speed, last_torque) >= last_sample_ns
            assert last_sample_ns % 1_000_000 == 0
    assert n_blocks == int(round(DURATION_S / 0.01))


def test_truth_meshing_quantities_follow_from_its_center_distance(clean_run):
    """Eq. 3 (pressure angle), 11 (contact ratio), 27 (half backlash) at the truth's L."""
    plant, samples, _ = clean_run
    gears = plant.true_params.gears
    truths = [s for s in samples if isinstance(s, TruthState)]
    for t in truths[::7]:
        ms = mesh_state(gears, center_distance_m=t.center_distance_m)
        assert t.pressure_angle_rad == pytest.approx(ms.pressure_angle_rad, rel=1e-12)
        assert t.contact_ratio == pytest.approx(ms.contact_ratio, rel=1e-12)
        assert t.half_backlash_m == pytest.approx(ms.half_backlash_m, rel=1e-12)
        assert t.bearing_clearance_m == 20e-6
    # and the centre distance moves (the dynamic model, not the standard value)
    distances = np.array([t.center_distance_m for t in truths])
    assert np.ptp(distances) > 1e-6


def test_plant_agrees_with_independent_simulations(clean_run):
    """simulate() of the same true parameters, drive time shifted by the plant's settling:
    plant sample k (data time k dt) is simulate's sample at settle + k dt. At the plant's own
    5 us step the two agree to rounding (clock, settling and angle bookkeeping); against a
    finer 2.5 us run they differ by the plant's integration error only."""
    plant, samples, observed = clean_run
    model = build_model(plant.true_params)
    acc = _accel(samples)  # samples k = 1 .. n (simulate's rows 0 .. n-1)
    n = acc.shape[0]
    same = simulate(model, plant.drive, DURATION_S, settle_s=SETTLE_S, sample_rate_hz=10000.0,
                    max_step_s=plant.max_step_s)
    rms = np.sqrt(np.mean(same.acc**2))
    np.testing.assert_allclose(acc, same.acc[:n], rtol=0, atol=1e-8 * rms)
    # a one-sample shift would be far off: the check can tell the clock apart
    shifted = np.abs(acc[1:] - same.acc[:n - 1])
    assert np.sqrt(np.mean(shifted**2)) > 0.1 * rms
    finer = simulate(model, plant.drive, DURATION_S, settle_s=SETTLE_S,
                     sample_rate_hz=10000.0, max_step_s=2.5e-6)
    # The accelerations jump where tooth pairs enter or leave contact, so right at such an
    # instant a small difference in state moves a sample across the jump: compare the RMS
    # and the 99th percentile, not the maximum.
    err = np.abs(acc - finer.acc[:n])
    assert np.sqrt(np.mean(err**2)) < 1e-3 * rms, f"RMS error {np.sqrt(np.mean(err**2)):g}"
    assert np.quantile(err, 0.99) < 5e-3 * rms
    truth_l = np.array([s.center_distance_m for s in samples if isinstance(s, TruthState)])
    ref_l = finer["center_distance_m"][9::10]  # data times 1 ms, 2 ms, ...
    np.testing.assert_allclose(truth_l[1:], ref_l[:truth_l.size - 1], rtol=0, atol=5e-9)
    # the observer sees the state at every accelerometer instant
    t_obs = np.concatenate([t for t, _ in observed])
    y_obs = np.concatenate([y for _, y in observed])
    np.testing.assert_array_equal(t_obs[:n], 100_000 * np.arange(n))
    np.testing.assert_allclose(y_obs[1:n, :4], same.state[:n - 1, :4], rtol=0, atol=1e-14)


def test_noise_is_the_only_difference_between_noisy_and_clean_plants(clean_run):
    _, clean, _ = clean_run
    noisy = list(_plant(accel_noise_rms_m_per_s2=0.1, seed=5).samples(DURATION_S))
    diff = _accel(noisy) - _accel(clean)
    assert np.sqrt(np.mean(diff**2)) == pytest.approx(0.1, rel=0.05)
    assert [s for s in noisy if isinstance(s, TruthState)] == [
        s for s in clean if isinstance(s, TruthState)]


def test_same_seed_same_samples_and_continuation_equals_one_call():
    a = _plant(seed=11)
    first = list(a.samples(0.05)) + list(a.samples(0.05))
    b = _plant(seed=11)
    whole = list(b.samples(0.1))
    c = list(_plant(seed=12).samples(0.1))
    assert len(first) == len(whole)
    for x, y, z in zip(first, whole, c, strict=True):
        assert type(x) is type(y) and x == y  # dataclass equality (times, values)
        if isinstance(x, AccelBlock):
            np.testing.assert_array_equal(x.samples, y.samples)
            assert not np.array_equal(x.samples, z.samples)  # another seed, other noise


def test_drive_inputs_are_reported_as_the_plant_applies_them():
    params = song2025()
    drive = Drive.from_params(params, 1000.0, fluctuating=False, to_speed_rpm=3000.0,
                              ramp_start_s=0.02, ramp_end_s=0.08, load_steps=((0.05, 100.0),))
    samples = list(_plant(params=params, drive=drive, settle_s=0.02).samples(0.1))
    speeds = [s for s in samples if isinstance(s, SpeedSample)]
    t_s = np.array([s.t_ns for s in speeds]) * 1e-9
    rpm = np.array([s.speed_rpm for s in speeds])
    np.testing.assert_allclose(rpm, 1000.0 + 2000.0 * np.clip((t_s - 0.02) / 0.06, 0, 1),
                               rtol=1e-12)
    loads = {s.t_ns: s.load_torque_Nm for s in samples if isinstance(s, TorqueSample)}
    assert loads[49_000_000] == pytest.approx(300.0) and loads[51_000_000] == pytest.approx(400.0)


def test_a_long_drive_is_generated_lazily():
    plant = _plant(settle_s=0.0, chunk_s=0.05)
    stream = plant.samples(600.0)  # ten minutes
    head = list(itertools.islice(stream, 20))
    assert head[0].t_ns == 0
    assert plant.simulated_s <= 0.05 + 1e-12  # one chunk integrated, not ten minutes
    assert len(plant._pending) < 1000
    stream.close()
    with pytest.raises(RuntimeError, match="already producing"):
        it1 = plant.samples(0.01)
        next(it1)
        next(plant.samples(0.01))


@pytest.mark.parametrize("kwargs, error, message", [
    ({"drive_rate_hz": 3000.0}, ValueError, "whole number of"),
    ({"truth_rate_hz": 4000.0}, ValueError, "multiple"),
    ({"accel_rate_hz": 7000.0}, ValueError, "whole number of"),
    ({"settle_s": -1.0}, ValueError, "settle_s"),
    ({"max_step_s": 0.0}, ValueError, "max_step_s"),
    ({"seed": -3}, ValueError, "seed"),
    ({"model_kind": "quantum"}, ValueError, "model kind"),
    ({"drive": "3500 rpm"}, TypeError, "Drive"),
    ({"params": {"bearing": {}}, "drive": Drive()}, TypeError, "SystemParams"),
])
def test_plant_rejects_bad_arguments(kwargs, error, message):
    with pytest.raises(error, match=message):
        _plant(**kwargs)


def test_duration_must_be_whole_blocks():
    plant = _plant(settle_s=0.0)
    for bad in (0.015, 0.0, -0.01, float("inf")):
        with pytest.raises(ValueError, match="duration_s"):
            plant.samples(bad)
