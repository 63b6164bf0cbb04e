"""The acquisition's anti-alias low-pass in the twin's measurement model (``twin.antialias``),
judged against the simulated plant, whose sensor chain filters its fine-grid accelerations
with the Butterworth before it samples them (``twin.sensor_chain``)."""

from __future__ import annotations

import numpy as np
import pytest
from test_estimator import plant_stream  # the same plant stream as the estimator's tests

from twin.antialias import AntiAliasFilter, moment_filter_taps
from twin.estimator import VirtualSensor
from twin.estimator_kernels import propagate_points
from twin.model import N_STATE, SEG_H, build_model
from twin.params import song2025
from twin.sensors import SensorModel
from twin.simulation import static_equilibrium

DT = 1e-4


def _plant(rpm: float, duration_s: float, sensor: SensorModel | None, noise: float = 0.1,
           states: list | None = None):
    """The plant's stream (``test_estimator.plant_stream``) at 17 um; ``states`` receives its
    states at the sample instants."""
    observer = None if states is None else (lambda t, s, a, ph: states.append(s.copy()))
    return plant_stream(17e-6, rpm, duration_s, seed=4, noise_m_per_s2=noise, sensor=sensor,
                        settle_s=0.1, observer=observer)


def test_the_kernels_moments_are_the_states_changes():
    """Columns 4-11 of a 12-column output: per sample, the velocity's change and h v - the
    position's change; summed over a cycle they telescope to the cycle's own ends."""
    p = song2025()
    model = build_model(p)
    segs, *_ = _plant(3500.0, 0.01, None, noise=0.0)
    y0 = static_equilibrium(model, p.loads.input_torque_mean_Nm, p.loads.load_torque_mean_Nm)
    out = {}
    for cols in (4, 12):
        ys = y0[None].copy()
        acc = np.empty((1, segs.shape[0], cols))
        propagate_points(ys, model.P[None].copy(), np.array([p.bearing.clearance_m]), segs,
                         model.comp_p, model.comp_g, 100e-6, ys[0].copy(), model.P, 0.0, 0.0,
                         acc)
        out[cols] = ys[0], acc[0]
    (y4, a4), (y12, a12) = out[4], out[12]
    assert np.array_equal(y4, y12) and np.array_equal(a4, a12[:, :4])  # the same steps
    h = segs[:, SEG_H]
    np.testing.assert_allclose(a12[:, 4:8].sum(axis=0), y12[5:9] - y0[5:9], rtol=1e-9,
                               atol=1e-12)
    # sum of h v_k less the position's whole change (v_k: the velocity at each sample's end)
    assert N_STATE == 10
    v_end = np.cumsum(a12[:, 4:8], axis=0) + y0[5:9]
    np.testing.assert_allclose(a12[:, 8:12].sum(axis=0),
                               (h[:, None] * v_end).sum(axis=0) - (y12[0:4] - y0[0:4]),
                               rtol=1e-6, atol=1e-15)


@pytest.mark.parametrize("rpm", [1000.0, 3500.0])
def test_the_filter_reproduces_the_low_passed_plant_from_its_states(rpm):
    """From the plant's own states at the samples, the moments' filter gives its low-passed
    samples within 3 % RMS, where its unfiltered samples are off by more than their RMS."""
    states: list = []
    _, _, clean, _, _ = _plant(rpm, 0.3, None, noise=0.0, states=states)
    _, _, low, _, _ = _plant(rpm, 0.3, SensorModel(lowpass_cutoff_hz=4000.0), noise=0.0)
    st = np.concatenate(states)[-clean.shape[0]:]
    feats = np.zeros((clean.shape[0], 12))
    feats[:, :4] = clean
    feats[1:, 4:8] = np.diff(st[:, 5:9], axis=0)
    feats[1:, 8:12] = DT * st[1:, 5:9] - np.diff(st[:, 0:4], axis=0)
    aa = AntiAliasFilter(4000.0, 4, 1e4)
    y = np.concatenate([aa.apply(feats[None, i:i + 100], np.array([1.0]))[0]
                        for i in range(0, feats.shape[0] - 99, 100)])
    rms = np.sqrt(np.mean(low[300:y.shape[0]] ** 2, axis=0))
    err = np.sqrt(np.mean((y - low[:y.shape[0]])[300:] ** 2, axis=0))
    raw = np.sqrt(np.mean((clean - low)[300:] ** 2, axis=0))
    assert np.all(err < 0.03 * rms), (err, rms)
    assert np.all(raw > rms), (raw, rms)


def test_a_filter_beyond_nyquist_or_of_no_order_is_refused():
    with pytest.raises(ValueError, match="Nyquist|within"):
        moment_filter_taps(5000.0, 4, 1e4)
    with pytest.raises(ValueError, match="order"):
        moment_filter_taps(4000.0, 0, 1e4)


@pytest.mark.timeout(300)
def test_the_twin_told_of_the_filter_follows_a_low_passed_plant():
    """3500 rpm, a 4 kHz Butterworth of order 4 on the plant's sensors: the twin without its
    model of the filter holds the clearance's prior (bench_mismatch: centre distance 11.8 um
    RMS off); told of it, it tracks."""
    model = build_model(song2025())
    segs, t_ns, acc, truth, torques = _plant(3500.0, 2.0, SensorModel(lowpass_cutoff_hz=4000.0))
    est = VirtualSensor.from_params(song2025(), *torques, model=model, antialias=(4000.0, 4))
    ests = []
    for i in range(0, t_ns.size, 100):
        est.process(segs[i:i + 100], t_ns[i:i + 100], acc[i:i + 100])
        ests += est.cycle_estimates
    late = [e for e in ests if e.t_ns >= 1e9 and e.t_ns in truth]
    c = np.array([(e.bearing_clearance_m, e.bearing_clearance_std_m) for e in late])
    dl = np.array([(e.center_distance_m - truth[e.t_ns].center_distance_m,
                    e.center_distance_std_m) for e in late])
    assert abs(c[-1, 0] - 17e-6) < 1e-6, c[-1]
    assert np.mean(np.abs(c[:, 0] - 17e-6) <= 2 * c[:, 1]) >= 0.9
    assert np.sqrt(np.mean(dl[:, 0] ** 2)) < 0.3e-6
    assert np.mean(np.abs(dl[:, 0]) <= 2 * dl[:, 1]) >= 0.9
