"""Equations of motion: force balance, energy, bearing law, and the spectra of the paper."""

import dataclasses
import math

import numpy as np
import pytest

from twin.bearing import ball_bearing_energy, ball_bearing_force, static_deflection_m
from twin.drives import Drive
from twin.integrate import chain_angles, run_segments
from twin.model import (
    A_B,
    A_DTE,
    A_F,
    A_K,
    ACOEF,
    BCOEF,
    GX,
    GY,
    KB,
    KXPL,
    N_AUX,
    N_STATE,
    NB,
    build_model,
)
from twin.params import song2025
from twin.simulation import amplitude_spectrum, simulate, static_equilibrium

P0 = song2025()


def run(model, y, seg, n, h, phi0=0.0):
    segs = chain_angles(np.tile(seg, (n, 1)), phi0)
    oa, os_, oc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
    run_segments(y, segs, model.P, model.comp_p, model.comp_g, model.clearance_m, h, oa, os_, oc)
    return oa, os_, oc


def test_ball_bearing_force_is_the_gradient_of_its_energy_and_has_a_clearance():
    args = (10e-6, 2e8, 10, 0.3)
    x, y = -1.2e-4, -2.1e-4
    h = 1e-10
    fx, fy = ball_bearing_force(x, y, *args)
    ex = (ball_bearing_energy(x + h, y, *args) - ball_bearing_energy(x - h, y, *args)) / (2 * h)
    ey = (ball_bearing_energy(x, y + h, *args) - ball_bearing_energy(x, y - h, *args)) / (2 * h)
    assert fx == pytest.approx(-ex, rel=1e-6)
    assert fy == pytest.approx(-ey, rel=1e-6)
    # inside the clearance no ball is loaded (Eq. 23's Heaviside)
    assert ball_bearing_force(6e-6, -7e-6, *args) == (0.0, 0.0)
    # one ball exactly on the load line: F = K_b (d - delta_0)^1.5 in the far field of others
    f = -ball_bearing_force(20e-6, 0.0, 10e-6, 2e8, 10, 0.0)[0]
    loaded = [math.cos(2 * math.pi * k / 10) for k in range(10)]
    expect = sum(2e8 * max(20e-6 * c - 10e-6, 0) ** 1.5 * c for c in loaded)
    assert f == pytest.approx(expect, rel=1e-12)


def test_static_equilibrium_is_a_force_balance():
    model = build_model(P0)
    g = P0.gears
    y = static_equilibrium(model, 300.0, 300.0)
    seg = model.constant_segment(1.0, speed_rad_s=0.0)
    dy, aux = model.derivative(0.0, y, seg)
    assert np.max(np.abs(dy[5:])) < 1e-6
    # the mesh carries the torque: F = (J_g r_bp T_1 + J_p r_bg T_2) / D (the s equation)
    r_b = g.base_radius_m("pinion")
    assert aux[A_F] == pytest.approx(600.0 / (2 * r_b), rel=1e-9)
    # the pinion's bearing reacts the mesh force plus its weight (Newton 3), in x and y
    fb = ball_bearing_force(y[0], y[1], P0.bearing.clearance_m, 2e8, 10, 0.0)
    alpha, beta = aux[2], aux[1]
    n = np.array([math.sin(alpha - beta), math.cos(alpha - beta)])
    f_mesh_on_pinion = -aux[A_F] * n
    weight = g.mass_pinion_kg * np.array([0.0, -9.81])
    assert np.allclose(np.array(fb) + f_mesh_on_pinion + weight, 0.0, atol=2e-2)


def test_damped_motion_settles_on_the_static_equilibrium():
    model = build_model(P0)
    y_eq = static_equilibrium(model, 300.0, 300.0)
    y = y_eq.copy()
    y[:5] += np.array([3e-5, -2e-5, 1e-5, 1e-5, 5e-6])
    seg = model.constant_segment(1e-3, speed_rad_s=0.0)
    run(model, y, seg, 800, 20e-6)
    assert np.max(np.abs(y[:5] - y_eq[:5])) < 1e-8


def _conservative(params):
    return params.replace(**{
        "gears.mesh_damping_ratio": 0.0, "gears.ste_amplitude_m": 0.0,
        "bearing.damping_Ns_per_m": 0.0, "driven_support.damping_x_Ns_per_m": 0.0,
        "driven_support.damping_y_Ns_per_m": 0.0,
    })


def _energy(model, y, aux, t_in, t_load):
    g, P, sup = model.params.gears, model.P, model.params.driven_support
    kinetic = (0.5 * g.mass_pinion_kg * (y[5] ** 2 + y[6] ** 2)
               + 0.5 * g.mass_gear_kg * (y[7] ** 2 + y[8] ** 2)
               + 0.5 * g.equivalent_mass_kg * y[9] ** 2)
    d, b = aux[A_DTE], aux[A_B]
    pen = d - b if d > b else (d + b if d < -b else 0.0)
    pot = 0.5 * aux[A_K] * pen**2
    if model.kind == "classic":
        pot += 0.5 * P[KXPL] * (y[0] ** 2 + y[1] ** 2)
    else:
        pot += ball_bearing_energy(y[0], y[1], model.clearance_m, P[KB], int(P[NB]), 0.0)
    pot += 0.5 * sup.stiffness_x_N_per_m * y[2] ** 2 + 0.5 * sup.stiffness_y_N_per_m * y[3] ** 2
    pot -= (P[ACOEF] * t_in - P[BCOEF] * t_load) * y[4]
    pot -= g.mass_pinion_kg * (P[GX] * y[0] + P[GY] * y[1])
    pot -= g.mass_gear_kg * (P[GX] * y[2] + P[GY] * y[3])
    return kinetic + pot, kinetic


@pytest.mark.parametrize("kind", ["classic", "dynamic"])
def test_energy_is_conserved_without_damping_and_excitation(kind):
    """With damping, STE and rotation off, the system is conservative.

    The dynamic model's stiffness depends on the contact position and so on the coordinates;
    the paper's mesh force leaves out -p^2/2 dk/dq, so energy is exact only for a frozen
    stiffness curve: flat tooth-compliance tables keep every geometric term (alpha, beta and
    b_t moving with the centres, the Hertz bearing) and make the check exact.
    """
    model = build_model(_conservative(P0), kind)
    if kind == "dynamic":
        model = dataclasses.replace(model, comp_p=np.full_like(model.comp_p, model.comp_p.mean()),
                                    comp_g=np.full_like(model.comp_g, model.comp_g.mean()))
    y = static_equilibrium(model, 300.0, 300.0)
    y[5:] += np.array([0.02, -0.01, 0.005, 0.01, 0.01])
    seg = model.constant_segment(1e-4, speed_rad_s=0.0)
    _, aux0 = model.derivative(0.0, y, seg)
    e0, k0 = _energy(model, y, aux0, 300.0, 300.0)
    drift = []
    for h in (10e-6, 5e-6):
        yy = y.copy()
        oa, os_, _ = run(model, yy, seg, 1000, h)
        e = np.array([_energy(model, os_[i], oa[i], 300.0, 300.0)[0] for i in range(0, 1000, 5)])
        drift.append(np.max(np.abs(e - e0)) / k0)
    assert drift[1] < 1e-5
    assert drift[0] / drift[1] > 10  # RK4: the energy error falls with the step's 4th power


def test_mesh_force_loses_contact_inside_the_backlash():
    model = build_model(P0)
    y = static_equilibrium(model, 300.0, 300.0)
    seg = model.constant_segment(1.0, speed_rad_s=0.0)
    _, aux = model.derivative(0.0, y, seg)
    b = aux[A_B]
    y2 = y.copy()
    y2[4] -= aux[A_DTE]  # DTE = 0: middle of the backlash
    _, aux2 = model.derivative(0.0, y2, seg)
    assert aux2[A_F] == 0.0
    y3 = y.copy()
    y3[4] -= aux[A_DTE] + b + 1e-6  # back side contact, 1 um into the flank
    _, aux3 = model.derivative(0.0, y3, seg)
    assert aux3[A_F] == pytest.approx(-aux3[A_K] * 1e-6, rel=1e-6)


def test_classic_pinion_spring_matches_the_bearing_static_deflection():
    model = build_model(P0, "classic")
    g = P0.gears
    f = 600.0 / (2 * g.base_radius_m("pinion"))
    brg = dataclasses.replace(P0.bearing, clearance_m=0.0)
    d = static_deflection_m(brg, f, math.atan2(-math.cos(g.pressure_angle0_rad),
                                               -math.sin(g.pressure_angle0_rad)))
    assert model.pinion_linear_stiffness_N_per_m == pytest.approx(f / d, rel=1e-12)


def _line(freqs, amp, f0, half_width=1.5):
    sel = np.abs(freqs - f0) <= half_width
    return amp[sel].max()


def test_spectra_at_1000_rpm_hold_rotation_mesh_and_combinations():
    f_rot, f_mesh = 1000 / 60, 1000 / 60 * 20
    dyn = simulate(build_model(P0), Drive.from_params(P0, 1000.0), 1.0, settle_s=0.3)
    cls = simulate(build_model(P0, "classic"), Drive.from_params(P0, 1000.0), 1.0, settle_s=0.3)
    fd, ad = amplitude_spectrum(dyn["mesh_stiffness_N_per_m"], dyn.sample_rate_hz)
    fc, ac = amplitude_spectrum(cls["mesh_stiffness_N_per_m"], cls.sample_rate_hz)
    for spec_f, spec_a in ((fd, ad), (fc, ac)):
        assert _line(spec_f, spec_a, f_mesh) > 0.5e8
    floor_d = np.median(ad)
    # the classic TVMS is periodic in the mesh: nothing at the rotation sidebands, which the
    # moving centre distance puts into the dynamic model's TVMS
    for f in (f_rot, f_mesh - f_rot, f_mesh + f_rot, 2 * f_mesh - f_rot, 2 * f_mesh + f_rot):
        assert _line(fc, ac, f) < 1e-4 * _line(fc, ac, f_mesh)
        assert _line(fd, ad, f) > 5 * _line(fc, ac, f)
        assert _line(fd, ad, f) > 30 * floor_d
    fx, ax = amplitude_spectrum(dyn["x_p_m"], dyn.sample_rate_hz)
    peak_rot = _line(fx, ax, f_rot)
    assert peak_rot > 10 * np.median(ax) and _line(fx, ax, f_mesh) > 10 * np.median(ax)
    assert _line(fx, ax, f_rot) == ax[(fx > 5) & (fx < 100)].max()  # 1x dominates, torque Eq. 31


def test_unbalanced_torques_do_not_make_the_rotation_drift():
    """The rigid-body mode follows the speed input; only the mesh-line coordinate is
    integrated, so a torque imbalance (T_1 r_bg / r_bp != T_2) settles at a new mesh load
    instead of winding the vibration angles up without bound."""
    model = build_model(P0)
    w = 1111 * math.pi / 30  # a mesh period incommensurate with the 10 kHz output clock
    seg = model.constant_segment(1e-4, speed_rad_s=w, input_torque_Nm=400.0,
                                 load_torque_Nm=200.0)
    y = static_equilibrium(model, 300.0, 300.0)
    tail_s, tail_f = [], []
    for k in range(4):  # 4 x 0.1 s, the angle carried on
        oa, os_, _ = run(model, y, seg, 1000, 25e-6, phi0=k * 0.1 * w)
        tail_s.append(os_[:, 4])
        tail_f.append(oa[:, A_F])
    s_last = np.concatenate(tail_s[-2:])
    # bounded, and the mean mesh force is what the s equation's balance demands:
    # (J_g r_bp T_1 + J_p r_bg T_2) / D = (T_1 + T_2) / (2 r_b) for this symmetric pair
    assert np.ptp(s_last) < 50e-6
    # an integrated rigid mode would drift by (dT / J) t^2 / 2 r_b, metres within 0.1 s
    assert abs(tail_s[-1].mean() - tail_s[-2].mean()) < 1e-6
    expected_force = 600.0 / (2 * P0.gears.base_radius_m("pinion"))
    assert np.concatenate(tail_f[-2:]).mean() == pytest.approx(expected_force, rel=0.01)
