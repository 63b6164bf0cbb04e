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


def _segments(k, rpm, rate_rad_s2=0.0, rate_from=0):
    """k segments of 100 us at 300 N m: constant speed, then a ramp of ``rate_rad_s2`` from
    segment ``rate_from`` on (a jump of the speed's rate there)."""
    from twin.integrate import chain_angles
    from twin.model import NSEG, SEG_H, SEG_TIN0, SEG_TIN1, SEG_TL0, SEG_TL1, SEG_W0, SEG_W1

    h = 1e-4
    t = np.arange(k + 1) * h
    w = rpm * math.pi / 30.0 + rate_rad_s2 * np.clip(t - rate_from * h, 0.0, None)
    segs = np.zeros((k, NSEG))
    segs[:, SEG_H] = h
    segs[:, SEG_W0], segs[:, SEG_W1] = w[:-1], w[1:]
    segs[:, SEG_TIN0] = segs[:, SEG_TIN1] = 300.0
    segs[:, SEG_TL0] = segs[:, SEG_TL1] = 300.0
    return chain_angles(segs)


def test_inputs_join_only_where_speed_rate_torques_and_angle_continue():
    from twin.integrate import inputs_join
    from twin.model import SEG_PHI0, SEG_TIN0, SEG_TL1

    const = _segments(4, 3500.0)
    ramp = _segments(4, 3500.0, 2000.0)
    kink = _segments(4, 3500.0, 2000.0, rate_from=2)
    assert inputs_join(const[0], const[1]) and inputs_join(ramp[1], ramp[2])
    assert inputs_join(kink[0], kink[1]) and not inputs_join(kink[1], kink[2])
    for col, dv in ((SEG_TIN0, 1e-9), (SEG_PHI0, 1e-6)):
        nxt = const[1].copy()
        nxt[col] += dv
        assert not inputs_join(const[0], nxt), col
    prev = const[0].copy()
    prev[SEG_TL1] += 1.0
    assert not inputs_join(prev, const[1])


@pytest.mark.parametrize("rate_from", [None, 0, 37])
def test_points_reuse_a_segments_end_as_the_next_first_stage_to_rounding(model, rate_from):
    """advance_points takes the right-hand side at a segment's end (its accelerations) as
    the next segment's first stage where the inputs join: it equals stepping each segment
    afresh to rounding, at constant speed, on a ramp and across a jump of the speed's rate
    (segment 37), where it steps afresh."""
    from twin.estimator_kernels import _accelerations, advance_points

    segs = _segments(60, 3500.0, 0.0 if rate_from is None else 3000.0, rate_from or 0)
    y0 = _start(model, 3500.0)
    ys = np.ascontiguousarray(y0[None, :] + np.outer([0.0, 1.0, -1.0], np.r_[
        np.full(5, 2e-7), np.full(5, 2e-4)]))
    ps = np.repeat(model.P[None, :], 3, axis=0)
    cl = np.full(3, model.clearance_m)
    acc = np.empty((3, segs.shape[0], 4))
    fresh_y, fresh_acc = ys.copy(), np.empty_like(acc)
    advance_points(ys, ps, cl, segs, model.comp_p, model.comp_g, 100e-6, acc, 0, 3)
    dy, aux = np.empty(N_STATE), np.empty(N_AUX)
    for n in range(3):
        for i in range(segs.shape[0]):
            advance_segment(fresh_y[n], segs[i], model.P, model.comp_p, model.comp_g,
                            cl[n], 100e-6)
            _accelerations(fresh_y[n], segs[i], model.P, model.comp_p, model.comp_g, cl[n],
                           dy, aux)
            fresh_acc[n, i] = dy[5:9]
    # compiled floats round differently in another build: tolerances of the arrays' scale
    assert np.abs(acc - fresh_acc).max() <= 1e-9 * np.abs(fresh_acc).max()
    for j in range(N_STATE):
        assert np.abs(ys[:, j] - fresh_y[:, j]).max() <= 1e-9 * np.abs(fresh_y[:, j]).max()


def _accelerations(model, y0, segs, h):
    y = y0.copy()
    n = segs.shape[0]
    acc = np.empty((n, 4))
    run_segments(y, segs, model.P, model.comp_p, model.comp_g, model.clearance_m, h,
                 np.empty((n, N_AUX)), np.empty((n, N_STATE)), acc)
    return acc


@pytest.mark.parametrize("rpm, min_ratio", [(3500.0, 10.0), (4500.0, 5.0)])
def test_switching_instants_are_predicted_to_second_order_in_a_settled_vibration(
        model, rpm, min_ratio):
    """Settled mesh vibration (the mesh mode near 2.55 kHz, excited at twice the mesh
    frequency): the contact phases accelerate at 1e3-1e4 rad/s^2, so a linear prediction of a
    switching instant misses it by half that times the step squared, and the wrong stiffness
    over the miss made the sampled accelerations converge at second order only (halving
    10 -> 5 us: 5.3x at 3500 rpm, 3.1x at 4500). With the phases' accelerations the cut is
    third order or better."""
    drive = Drive.from_params(P0, rpm)
    y0 = static_equilibrium(model, drive.input_torque_mean_Nm, drive.load_torque_mean_Nm)
    settle, phi = segment_table(drive, 0.0, 1000, 1e-4, 0.0)
    y_set = y0.copy()
    n = settle.shape[0]
    run_segments(y_set, settle, model.P, model.comp_p, model.comp_g, model.clearance_m, 5e-6,
                 np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4)))
    segs, _ = segment_table(drive, 0.1, 200, 1e-4, phi)
    ref = _accelerations(model, y_set, segs, 0.625e-6)
    err = [np.sqrt(np.mean((_accelerations(model, y_set, segs, h) - ref) ** 2))
           for h in (10e-6, 5e-6)]
    assert err[1] < 0.01  # m/s^2: far below any accelerometer's noise
    assert err[0] / err[1] > min_ratio, err


def test_contact_accelerations_are_the_rates_of_the_reported_rates(model):
    """Against central differences of ``rhs``'s own phase and penetration rates along the
    motion (settled at 4500 rpm), with the contact held between the two points."""
    from twin.model import A_FLANK, A_JLO, A_NPAIRS, A_PBR, A_PDR, A_RIN, A_ROUT
    from twin.rhs_kernels import contact_accelerations, segment_inputs

    w = 4500.0 * math.pi / 30.0
    y = static_equilibrium(model, 300.0, 300.0)
    phi = 0.0
    checked = 0
    for k in range(40):
        seg = model.constant_segment(1e-4, phi0=phi, speed_rad_s=w)
        if k >= 30:
            tau, eps = 3e-5, 2e-8
            dy, aux = model.derivative(tau, y, seg)
            (_, a_p), (_, a_m) = (model.derivative(tau + s * eps, y + s * eps * dy, seg)
                                  for s in (1.0, -1.0))
            if all(a_p[c] == a_m[c] == aux[c] for c in (A_JLO, A_NPAIRS, A_FLANK)):
                phi_t, w_t, wdot, _, _ = segment_inputs(tau, seg)
                q = contact_accelerations(y, dy, phi_t, w_t, wdot, model.P)
                for j, col in enumerate((A_RIN, A_ROUT, A_PDR, A_PBR)):
                    fd = (a_p[col] - a_m[col]) / (2 * eps)
                    assert q[j] == pytest.approx(fd, rel=2e-3), (j, q[j], fd)
                checked += 1
        advance_segment(y, seg, model.P, model.comp_p, model.comp_g, model.clearance_m, 5e-6)
        phi += w * 1e-4
    assert checked >= 6
