"""The plant's sensor model against closed forms: gain and bias, axis rotation, delay, the
anti-alias low-pass, ADC quantisation and range, the housing mass-spring."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from twin.drives import Drive
from twin.params import song2025
from twin.plant import Plant
from twin.sensor_chain import SensorChain
from twin.sensors import Accelerometer, HousingMount, SensorModel
from twin.signals import AccelBlock

FS = 10000.0
M = 20  # fine points per sample: 200 kHz, the plant's 5 us grid


def _fine_sine(freq_hz: float, n_samples: int, phase: float = 0.0) -> tuple[np.ndarray, ...]:
    """A sinusoid on the fine grid (4 channels, phases apart) and the fine times."""
    t = np.arange(1, n_samples * M + 1) / (FS * M)
    x = np.column_stack([np.sin(2 * np.pi * freq_hz * t + phase + j) for j in range(4)])
    return t, x


def _amplitude_phase(t: np.ndarray, y: np.ndarray, freq_hz: float) -> tuple[float, float]:
    """Least-squares fit y = A sin(w t + p)."""
    w = 2 * np.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t)])
    (a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(a, b)), float(np.arctan2(b, a))


def test_the_ideal_model_is_the_identity_and_needs_no_fine_grid():
    model = SensorModel()
    assert model.is_ideal and not model.needs_fine_grid
    x = np.random.default_rng(0).normal(size=(50, 4))
    assert SensorChain(model, FS).process(x) is x


def test_gain_and_bias_are_exact():
    model = SensorModel(gain=(1.05, 0.9, 1.0, 2.0), bias_m_per_s2=(0.3, -1.0, 0.0, 5.0))
    x = np.random.default_rng(1).normal(0.0, 100.0, size=(1000, 4))
    y = SensorChain(model, FS).process(x)
    np.testing.assert_allclose(y, x * model.gain + model.bias_m_per_s2, rtol=1e-15, atol=1e-13)


def test_misalignment_keeps_each_pairs_magnitude_and_turns_it_by_minus_the_angle():
    theta = (2.0, -7.5)
    x = np.random.default_rng(2).normal(0.0, 50.0, size=(500, 4))
    y = SensorChain(SensorModel(misalignment_deg=theta), FS).process(x)
    for j, deg in enumerate(theta):
        true, meas = x[:, 2 * j:2 * j + 2], y[:, 2 * j:2 * j + 2]
        np.testing.assert_allclose(np.hypot(*meas.T), np.hypot(*true.T), rtol=1e-13)
        turn = np.angle((meas[:, 0] + 1j * meas[:, 1]) / (true[:, 0] + 1j * true[:, 1]))
        np.testing.assert_allclose(np.degrees(turn), -deg, atol=1e-9)


@pytest.mark.parametrize("delay_samples", [0.37, 1.0, 2.6])
def test_delay_shifts_a_sinusoids_phase_by_omega_tau(delay_samples):
    f = 1166.7  # the 3500 rpm mesh frequency
    tau = delay_samples / FS
    t, x = _fine_sine(f, 2000)
    chain = SensorChain(SensorModel(delay_s=tau), FS, M)
    y = np.vstack([chain.process(x[i:i + 400 * M]) for i in range(0, x.shape[0], 400 * M)])
    ts = t[M - 1::M]
    keep = ts > 0.01
    for ch in range(4):
        a_in, p_in = _amplitude_phase(ts[keep], x[M - 1::M][keep, ch], f)
        a_out, p_out = _amplitude_phase(ts[keep], y[keep, ch], f)
        lag = (p_in - p_out) % (2 * np.pi)
        assert lag == pytest.approx(2 * np.pi * f * tau, abs=2e-4)
        assert a_out == pytest.approx(a_in, rel=2e-4)  # linear interpolation at 5 us


def test_lowpass_gain_is_minus_3_db_at_the_cutoff_and_one_well_below():
    fc = 3000.0
    for f, expected in ((fc, 1 / math.sqrt(2)), (0.05 * fc, 1.0)):
        t, x = _fine_sine(f, 4000)
        y = SensorChain(SensorModel(lowpass_cutoff_hz=fc, lowpass_order=4), FS, M).process(x)
        ts = t[M - 1::M]
        keep = ts > 0.1  # past the start transient
        amp, _ = _amplitude_phase(ts[keep], y[keep, 0], f)
        assert amp == pytest.approx(expected, rel=2e-3)
    assert 20 * math.log10(1 / math.sqrt(2)) == pytest.approx(-3.0103, abs=1e-4)


def test_the_chain_is_the_same_however_its_input_is_cut():
    model = SensorModel(lowpass_cutoff_hz=4000.0, delay_s=1.7e-4, gain=(1.1, 1, 1, 0.9),
                        housing=HousingMount(5.0, 2500.0, 0.04))
    x = np.random.default_rng(3).normal(size=(300 * M, 4))
    whole = SensorChain(model, FS, M).process(x)
    chain = SensorChain(model, FS, M)
    parts = np.vstack([chain.process(x[a:b]) for a, b in ((0, 7 * M), (7 * M, 150 * M),
                                                           (150 * M, 300 * M))])
    np.testing.assert_allclose(parts, whole, rtol=1e-12, atol=1e-12)


def test_housing_answers_a_harmonic_force_as_a_mass_spring_damper():
    h = HousingMount(mass_kg=4.0, natural_frequency_hz=2000.0, damping_ratio=0.05)
    k, c, m = h.stiffness_N_per_m, h.damping_N_s_per_m, h.mass_kg
    for f in (500.0, 2000.0, 4000.0):
        w = 2 * np.pi * f
        t, force = _fine_sine(f, 6000)
        y = SensorChain(SensorModel(housing=h), FS, M).process(100.0 * force + 3000.0)
        ts = t[M - 1::M]
        keep = ts > 0.3  # 1 / (zeta w_n) = 1.6 ms decay: long past
        amp, _ = _amplitude_phase(ts[keep], y[keep, 1], f)
        exact = 100.0 * w**2 / math.hypot(k - m * w**2, c * w)
        assert amp == pytest.approx(exact, rel=5e-3)  # bilinear warping at 200 kHz


def test_quantisation_error_is_uniform_within_one_lsb():
    lsb = 0.05
    acc = Accelerometer(FS, 0.0, 0.01, 0, adc_lsb_m_per_s2=lsb)
    x = np.random.default_rng(4).uniform(-50.0, 50.0, size=(20000, 4))
    err = (acc.measure(x) - x).ravel()
    assert np.max(np.abs(err)) <= lsb / 2 * (1 + 1e-9)
    assert np.var(err) == pytest.approx(lsb**2 / 12, rel=0.03)
    assert stats.kstest(err, stats.uniform(-lsb / 2, lsb).cdf).pvalue > 1e-3
    q = acc.measure(x) / lsb
    np.testing.assert_allclose(q, np.round(q), atol=1e-9)  # on the LSB grid


def test_readings_clip_at_the_range_and_are_counted():
    acc = Accelerometer(FS, 0.0, 0.01, 0, adc_range_m_per_s2=100.0)
    x = np.array([[50.0, 150.0, -100.0, -250.0]])
    np.testing.assert_array_equal(acc.measure(x), [[50.0, 100.0, -100.0, -100.0]])
    assert acc.clipped == 2


def test_the_adc_takes_the_same_noise_draws():
    x = np.zeros((100, 4))
    plain = Accelerometer(FS, 0.2, 0.01, 7).measure(x)
    coarse = Accelerometer(FS, 0.2, 0.01, 7, adc_lsb_m_per_s2=0.01).measure(x)
    np.testing.assert_allclose(coarse, plain, atol=0.005 + 1e-12)


def _accel(plant: Plant, duration_s: float) -> np.ndarray:
    return np.vstack([s.samples for s in plant.samples(duration_s) if isinstance(s, AccelBlock)])


@pytest.fixture(scope="module")
def drive_and_params():
    params = song2025()
    return Drive.from_params(params, 3500.0), params


def test_plant_with_gain_and_bias_is_the_ideal_plant_scaled(drive_and_params):
    drive, params = drive_and_params
    model = SensorModel(gain=(1.05, 1.0, 0.95, 1.0), bias_m_per_s2=(0.0, 0.5, 0.0, 0.0))
    kw = dict(seed=3, settle_s=0.05, accel_noise_rms_m_per_s2=0.2)
    ideal = _accel(Plant(params, drive, **kw), 0.05)
    real = _accel(Plant(params, drive, sensor_model=model, **kw), 0.05)
    clean = _accel(Plant(params, drive, **{**kw, "accel_noise_rms_m_per_s2": 0.0}), 0.05)
    noise = ideal - clean  # the same draws: the sensor model leaves the RNG order alone
    np.testing.assert_allclose(real, clean * model.gain + model.bias_m_per_s2 + noise,
                               rtol=1e-12, atol=1e-9)


def test_plant_one_sample_delay_is_the_accelerations_one_sample_earlier(drive_and_params):
    drive, params = drive_and_params
    kw = dict(seed=0, settle_s=0.05, accel_noise_rms_m_per_s2=0.0)
    late = Plant(params, drive, sensor_model=SensorModel(delay_s=1.0 / FS), **kw)
    assert late.fine_steps == 20
    delayed = _accel(late, 0.05)
    # the same fine-grid plant with a delay of 1e-15 s (2e-10 of a fine step)
    now = _accel(Plant(params, drive, sensor_model=SensorModel(delay_s=1e-15), **kw), 0.05)
    scale = np.sqrt(np.mean(now**2))
    np.testing.assert_allclose(delayed[1:], now[:-1], rtol=0, atol=1e-8 * scale)
    # the fine grid samples the drive's torque every 5 us instead of interpolating it over
    # 100 us: the same plant to a few 1e-4 of the vibration
    ideal = _accel(Plant(params, drive, **kw), 0.05)
    assert np.max(np.abs(now - ideal)) < 1e-3 * scale


def test_sensor_model_round_trips_and_rejects_bad_values():
    model = SensorModel(gain=(1.0, 1.1, 1.0, 1.0), delay_s=1e-4, lowpass_cutoff_hz=4e3,
                        housing=HousingMount(3.0, 1500.0, 0.1))
    assert SensorModel.from_dict(model.to_dict()) == model
    assert not model.is_ideal
    with pytest.raises(ValueError, match="gain must have 4 values"):
        SensorModel(gain=(1.0, 1.0))
    with pytest.raises(ValueError, match="delay_s"):
        SensorModel(delay_s=-1e-6)
    with pytest.raises(ValueError, match="unknown sensor model field"):
        SensorModel.from_dict({"gains": [1, 1, 1, 1]})
    with pytest.raises(ValueError, match="fine grid"):
        SensorChain(SensorModel(delay_s=1e-5), FS, 1)
    with pytest.raises(ValueError, match="0.45 x"):
        SensorChain(SensorModel(lowpass_cutoff_hz=1e5), FS, M)


def test_housings_carry_the_total_weight_at_static_equilibrium():
    """At rest the mesh force is internal: both housings together carry the gears' weight."""
    from twin.model import build_model
    from twin.sensor_chain import housing_forces
    from twin.simulation import static_equilibrium

    params = song2025()
    model = build_model(params)
    y = static_equilibrium(model, 300.0, 300.0, params.bearing.clearance_m)
    f = housing_forces(model, y[None], np.zeros(1), params.bearing.clearance_m)[0]
    g = params.gears
    weight = (g.mass_pinion_kg + g.mass_gear_kg) * params.loads.gravity_m_per_s2
    np.testing.assert_allclose(f[:2] + f[2:], [0.0, -weight], atol=1e-9 * weight)
    assert np.hypot(*f[:2]) > 10 * weight  # each housing also carries the mesh force


def test_plant_with_housing_sensors_reads_the_housing_not_the_gear(drive_and_params):
    drive, params = drive_and_params
    kw = dict(seed=0, settle_s=0.05, accel_noise_rms_m_per_s2=0.0)
    centre = _accel(Plant(params, drive, **kw), 0.05)
    soft = HousingMount(mass_kg=50.0, natural_frequency_hz=200.0, damping_ratio=0.05)
    housing = _accel(Plant(params, drive, sensor_model=SensorModel(housing=soft), **kw), 0.05)
    assert np.isfinite(housing).all()
    # far above its 200 Hz resonance a housing answers a force F as F / m (a mass line)
    ratio = np.std(housing, axis=0) / np.std(centre, axis=0)
    assert np.all(ratio < 0.5) and np.all(ratio > 1e-3)


def test_twin_plant_takes_the_sensor_flags():
    from twin.cli import build_parser
    from twin.cli.plant import _simulated

    def first_block(extra):
        args = build_parser().parse_args(["plant", "--speed-rpm", "3500", "--duration-s",
                                          "0.02", *extra])
        stream, _ = _simulated(args)
        return next(s for s in stream if isinstance(s, AccelBlock)).samples

    ideal = first_block([])
    biased = first_block(["--accel-bias", "0.5,0,0,-2"])
    np.testing.assert_allclose(biased - ideal, np.tile([0.5, 0.0, 0.0, -2.0], (100, 1)),
                               atol=1e-9)


def test_the_filters_sensor_states_read_as_the_plants_sensor_chain():
    """twin.estimator_sensor (compiled, per sigma point) turns and scales the predicted
    samples as the plant's SensorChain does with the same misalignment and a common gain: two
    implementations of one sensor model."""
    from twin.estimator_sensor import apply_sensor_states

    theta_deg, gain = (2.0, -7.5), 1.03
    x = np.random.default_rng(3).normal(0.0, 50.0, size=(200, 4))
    plant = SensorChain(SensorModel(misalignment_deg=theta_deg, gain=(gain,) * 4), FS)
    index = {"sensor_gain": 2, "sensor_turn_pinion": 0, "sensor_turn_gear": 1}
    sigmas = np.zeros((3, 3))
    sigmas[1, 0], sigmas[1, 1], sigmas[1, 2] = np.radians(theta_deg[0]), np.radians(
        theta_deg[1]), math.log(gain)
    acc = np.repeat(x[None, :, :], 3, axis=0)
    apply_sensor_states(acc, sigmas, index, 1.5)
    np.testing.assert_array_equal(acc[0], x)  # the nominal point reads the model
    np.testing.assert_allclose(acc[1], plant.process(x), rtol=0, atol=1e-12 * np.abs(x).max())
