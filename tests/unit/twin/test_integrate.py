"""The compiled stepper: order of convergence against scipy, switching cuts, batch = single."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin.drives import Drive
from twin.integrate import advance_batch, advance_segment, run_segments
from twin.model import A_DTE, N_AUX, N_STATE, build_model
from twin.params import song2025
from twin.simulation import segment_table, static_equilibrium

P0 = song2025()


@pytest.fixture(scope="module")
def model():
    return build_model(P0)


def _start(model, rpm):
    y = static_equilibrium(model, 300.0, 300.0)
    y[5:] += np.array([0.01, -0.01, 0.005, 0.0, 0.02])  # a transient to follow
    return y


def test_rk4_converges_at_fourth_order_against_a_tight_scipy_solution(model):
    """Steady torque, 1500 rpm, 8 ms: about 8 tooth-contact switches, no separation."""
    rpm, t_end = 1500.0, 8e-3
    w = rpm * math.pi / 30.0
    seg = model.constant_segment(t_end, speed_rad_s=w)
    y0 = _start(model, rpm)

    def f(t, y):
        return model.derivative(t, y, seg)[0]

    # DOP853 crosses the stiffness jumps by step rejection; a tight tolerance makes it the
    # reference (checked against a looser one below)
    ref = solve_ivp(f, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-15)
    loose = solve_ivp(f, (0.0, t_end), y0, method="DOP853", rtol=1e-10, atol=1e-13)
    assert ref.success
    y_ref = ref.y[:, -1]
    scale = np.abs(ref.y[4]).max()  # the mesh-line coordinate s
    # the looser solution's distance from the tight one bounds the reference's own error
    ref_err = np.abs(loose.y[4, -1] - y_ref[4]) / scale

    errors = []
    for h in (40e-6, 20e-6, 10e-6):
        y = y0.copy()
        advance_segment(y, seg, model.P, model.comp_p, model.comp_g, model.clearance_m, h)
        errors.append(np.abs(y[4] - y_ref[4]) / scale)
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert ref_err < 0.05 * errors[-1], (ref_err, errors)  # the reference does not blur them
    assert errors[-1] < 1e-6
    assert min(orders) > 3.5, (errors, orders)


def test_rk4_keeps_its_order_through_many_contact_switches(model):
    """3500 rpm on the 10 kHz sample clock: ~47 switches in 20 ms, each cut and frozen."""
    drive = Drive.from_params(P0, 3500.0, fluctuating=False)
    segs, _ = segment_table(drive, 0.0, 200, 1e-4, 0.0)
    y0 = static_equilibrium(model, 300.0, 300.0)

    def final_dte(h):
        y = y0.copy()
        n = segs.shape[0]
        oa, os_, oc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
        run_segments(y, segs, model.P, model.comp_p, model.comp_g, model.clearance_m, h,
                     oa, os_, oc)
        return oa[:, A_DTE]

    ref = final_dte(1e-6)
    peak = np.abs(ref).max()
    err_25 = np.abs(final_dte(25e-6) - ref).max() / peak
    err_12 = np.abs(final_dte(12.5e-6) - ref).max() / peak
    assert err_25 < 1e-3  # the accuracy the real-time loop runs at
    assert err_25 / err_12 > 8  # near fourth order through ~47 contact switches


def test_batch_propagation_equals_one_by_one(model):
    drive = Drive.from_params(P0, 3500.0)
    segs, _ = segment_table(drive, 0.0, 5, 1e-4, 0.3)
    rng = np.random.default_rng(1)
    base = _start(model, 3500.0)
    ys = base + rng.normal(scale=1e-6, size=(7, N_STATE)) * np.r_[np.ones(5), 1e3 * np.ones(5)]
    clearances = np.linspace(5e-6, 30e-6, 7)
    batch = ys.copy()
    for seg in segs:
        advance_batch(batch, clearances, seg, model.P, model.comp_p, model.comp_g, 25e-6)
    for i in range(7):
        y = ys[i].copy()
        for seg in segs:
            advance_segment(y, seg, model.P, model.comp_p, model.comp_g, clearances[i], 25e-6)
        np.testing.assert_array_equal(batch[i], y)
    # the clearance argument matters: different clearances give different states
    assert np.abs(batch[0, :2] - batch[-1, :2]).max() > 1e-7
