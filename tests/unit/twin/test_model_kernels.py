"""Each kernel of the right-hand side alone, against its closed form or a second implementation."""

import math

import numpy as np
import pytest

from twin import meshing
from twin.bearing import ball_bearing_energy
from twin.layout import (
    ACOEF,
    ALPHA0,
    B0,
    BCOEF,
    CAGE,
    DFORM,
    FORM_EQ25,
    GX,
    GY,
    HERTZC,
    INV0,
    KB,
    KXPL,
    KYPL,
    L0,
    MG,
    MP,
    NB,
    RAG,
    RAP,
    RBG,
    RBP,
    RHOG,
    RHOP,
    UEND,
    ZG,
    ZP,
)
from twin.model import build_model
from twin.params import song2025
from twin.rhs_kernels import (
    AUTO_FLANK,
    eccentric_forces,
    eccentric_kinematics,
    gravity_torques,
    mesh_force,
    mesh_geometry_classic,
    mesh_geometry_dynamic,
    mesh_stiffness,
    pinion_support_force,
    solve_accelerations,
)

MODEL = build_model(song2025())
P = MODEL.P
RSUM = P[RBP] + P[RBG]
# a displaced state: both centres moved by tens of um, the mesh coordinate and all rates set
Y = np.array([-31e-6, -52e-6, 12e-6, 9e-6, 71e-6, 0.013, -0.021, 0.004, 0.017, 0.09])
PHI, W = 0.37, 250.0


def cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


def geometry(y, phi, w, e, params=P):
    return mesh_geometry_dynamic(np.ascontiguousarray(y), phi, w, e, params)


def test_dynamic_geometry_matches_the_closed_forms_of_eq_1_to_3_and_27():
    l, beta, alpha, l_sin_al, b_t, delta, big_u = geometry(Y, PHI, W, 3e-6)[:7]
    xp, yp, xg, yg, s = Y[:5]
    assert l == pytest.approx(meshing.center_distance(xp, yp, xg, yg, P[L0]), rel=1e-15)
    assert beta == pytest.approx(math.atan2(yg - yp, P[L0] + xg - xp), rel=1e-14)
    assert alpha == pytest.approx(meshing.operating_pressure_angle(l, RSUM), rel=1e-14)
    assert l_sin_al == pytest.approx(l * math.sin(alpha), rel=1e-14)
    assert b_t == pytest.approx(meshing.half_backlash(alpha, P[ALPHA0], RSUM, P[B0]), rel=1e-12)
    # mid-backlash deflection: the turn of the centre line only
    assert delta == pytest.approx(s - RSUM * beta - 3e-6, rel=1e-14)
    assert big_u == pytest.approx(PHI + P[ACOEF] * s + alpha - beta + P[INV0], rel=1e-14)


@pytest.mark.parametrize("form", ["mid_backlash", "eq25_as_printed"])
def test_dynamic_geometry_gradients_are_the_derivatives_of_delta_and_b_t(form):
    params = P.copy()
    params[DFORM] = 0.0 if form == "mid_backlash" else FORM_EQ25
    out = geometry(Y, PHI, W, 0.0, params)
    dd, db = np.array(out[7:11]), np.array(out[11:15])
    h = 1e-9
    for i in range(4):
        yp, ym = Y.copy(), Y.copy()
        yp[i] += h
        ym[i] -= h
        gp, gm = geometry(yp, PHI, W, 0.0, params), geometry(ym, PHI, W, 0.0, params)
        assert dd[i] == pytest.approx((gp[5] - gm[5]) / (2 * h), rel=1e-5, abs=1e-9)
        assert db[i] == pytest.approx((gp[4] - gm[4]) / (2 * h), rel=1e-5, abs=1e-12)


def test_dynamic_geometry_phase_rates_are_the_time_derivatives_of_the_contact_phases():
    """rate_out = dU/dt and rate_in = d(U - u_start)/dt along the motion (FD in time)."""
    out = geometry(Y, PHI, W, 0.0)
    rate_in, rate_out = out[15], out[16]
    h = 1e-7
    ydot = np.concatenate([Y[5:], np.zeros(5)])
    gp, gm = geometry(Y + h * ydot, PHI + h * W, W, 0.0), geometry(Y - h * ydot, PHI - h * W, W,
                                                                     0.0)
    u_start = [(g[3] - math.sqrt(P[RAG] ** 2 - P[RBG] ** 2)) / P[RBP] for g in (gp, gm)]
    assert rate_out == pytest.approx((gp[6] - gm[6]) / (2 * h), rel=1e-7)
    assert rate_in == pytest.approx(((gp[6] - u_start[0]) - (gm[6] - u_start[1])) / (2 * h),
                                    rel=1e-7)


def test_classic_geometry_keeps_the_nominal_mesh():
    cls = build_model(song2025(), "classic").P
    l, beta, alpha, l_sin_al, b_t, delta, big_u, *rest = mesh_geometry_classic(
        Y, PHI, W, 2e-6, cls)
    a0 = song2025().gears.pressure_angle0_rad
    assert (l, beta, alpha, b_t) == (cls[L0], 0.0, a0, cls[B0])
    xp, yp, xg, yg, s = Y[:5]
    assert delta == pytest.approx((xp - xg) * math.sin(a0) + (yp - yg) * math.cos(a0) - 2e-6 + s,
                                  rel=1e-14)
    assert big_u == pytest.approx(PHI + a0 + meshing.involute(a0), rel=1e-15)
    assert rest[:4] == pytest.approx([math.sin(a0), math.cos(a0), -math.sin(a0), -math.cos(a0)])
    assert rest[4:8] == [0.0] * 4 and rest[8:] == [W, W]


def test_mesh_stiffness_adds_the_pairs_in_contact_in_parallel():
    """Constant compliance tables: every pair has 1 / (c_H + c_p + c_g), Eq. 12-13, and the
    number of pairs averages to the contact ratio of Eq. 11 over a mesh cycle."""
    c_p, c_g = 2e-10, 3e-10
    comp_p, comp_g = np.full(16, c_p), np.full(16, c_g)
    k_pair = 1.0 / (P[HERTZC] + c_p + c_g)
    l, alpha = P[L0], math.acos(RSUM / P[L0])
    l_sin_al = l * math.sin(alpha)
    pitch = 2 * math.pi / P[ZP]
    u_lo_expect = meshing.roll_start(l, alpha, P[RBP], P[RBG], P[RAG])
    pairs = []
    for big_u in np.linspace(0.0, pitch, 401, endpoint=False) + 0.3:
        k_m, j_lo, j_hi, u_lo = mesh_stiffness(big_u, l_sin_al, P, comp_p, comp_g, 0, -1, True)
        n = sum(1 for j in range(-5, 6) if u_lo_expect <= big_u - j * pitch <= P[UEND])
        assert j_hi - j_lo + 1 == n
        assert k_m == pytest.approx(n * k_pair, rel=1e-14)
        pairs.append(n)
    assert u_lo == pytest.approx(u_lo_expect, rel=1e-12)
    eps = meshing.contact_ratio(l, alpha, P[RBP], P[RBG], P[RAP], P[RAG], P[ZP])
    assert np.mean(pairs) == pytest.approx(eps, abs=2.0 / 401)
    # a frozen pair set is used as given
    k_m, j_lo, j_hi, _ = mesh_stiffness(0.3, l_sin_al, P, comp_p, comp_g, 2, 4, False)
    assert (j_lo, j_hi, k_m) == (2, 4, pytest.approx(3 * k_pair, rel=1e-14))


@pytest.mark.parametrize("delta, rate, flank", [
    (80e-6, 0.0, 1),       # drive flank
    (80e-6, 0.01, 1),
    (-70e-6, -0.01, -1),   # back flank
    (20e-6, 0.3, 0),       # inside the backlash
])
def test_mesh_force_is_appendix_b_piecewise_law(delta, rate, flank):
    k, c, b, b_dot = 1e8, 500.0, 50e-6, 0.002
    f, fl = mesh_force(delta, rate, b, b_dot, k, c, AUTO_FLANK)
    assert fl == flank
    expect = {1: k * (delta - b) + c * (rate - b_dot), -1: k * (delta + b) + c * (rate + b_dot),
              0: 0.0}[flank]
    assert f == pytest.approx(expect, rel=1e-12, abs=1e-9)
    # a given flank is kept, whatever the state says
    f_frozen, fl_frozen = mesh_force(20e-6, 0.0, 50e-6, 0.0, 1e8, 0.0, 1)
    assert fl_frozen == 1 and f_frozen == pytest.approx(-3e3)


def test_support_forces_are_the_spring_and_the_gradient_of_the_bearing_energy():
    cls = build_model(song2025(), "classic").P
    assert pinion_support_force(3e-6, -4e-6, PHI, 0.0, cls, True) == pytest.approx(
        (-cls[KXPL] * 3e-6, -cls[KYPL] * -4e-6), rel=1e-15)
    x, y, c = -2.1e-5, -3.3e-5, 1e-5
    fx, fy = pinion_support_force(x, y, PHI, c, P, False)
    args = (c, P[KB], int(P[NB]), P[CAGE] * PHI)
    h = 1e-11
    ex = (ball_bearing_energy(x + h, y, *args) - ball_bearing_energy(x - h, y, *args)) / (2 * h)
    ey = (ball_bearing_energy(x, y + h, *args) - ball_bearing_energy(x, y - h, *args)) / (2 * h)
    assert (fx, fy) == pytest.approx((-ex, -ey), rel=1e-6)
    assert pinion_support_force(4e-6, 5e-6, PHI, c, P, False) == (0.0, 0.0)  # in the clearance


def test_eccentric_terms_are_the_centrifugal_and_tangential_forces_and_gravity_torques():
    p = P.copy()
    p[RHOP], p[RHOG] = 1e-4, 2e-4
    wdot, s, vs = 40.0, 3e-5, 0.02
    sp, cp, sgg, cgg, w_p, w_g, wdot_g = eccentric_kinematics(PHI, W, wdot, s, vs, p)
    phi_p, phi_g = PHI + p[ACOEF] * s, PHI * p[ZP] / p[ZG] + p[BCOEF] * s
    assert (sp, cp, sgg, cgg) == pytest.approx((math.sin(phi_p), math.cos(phi_p),
                                                math.sin(phi_g), math.cos(phi_g)), rel=1e-14)
    assert (w_p, w_g) == pytest.approx((W + p[ACOEF] * vs, W * p[ZP] / p[ZG] + p[BCOEF] * vs))
    f = np.array(eccentric_forces(sp, cp, sgg, cgg, w_p, w_g, wdot, wdot_g, p))
    # the pinion's offset at rho (cos, sin): centripetal reaction outwards plus the tangential
    r_p = np.array([cp, sp])
    t_p = np.array([-sp, cp])
    assert f[:2] == pytest.approx(p[MP] * p[RHOP] * (w_p**2 * r_p - wdot * t_p), rel=1e-13)
    # the gear turns the other way: its offset at rho (cos, -sin)
    r_g = np.array([cgg, -sgg])
    assert np.dot(f[2:], r_g) == pytest.approx(p[MG] * p[RHOG] * w_g**2, rel=1e-13)
    assert abs(cross(r_g, f[2:])) == pytest.approx(p[MG] * p[RHOG] * abs(wdot_g), rel=1e-12)
    tau_p, tau_g = gravity_torques(sp, cp, sgg, cgg, p)
    weight_p, weight_g = p[MP] * np.array([p[GX], p[GY]]), p[MG] * np.array([p[GX], p[GY]])
    assert tau_p == pytest.approx(cross(p[RHOP] * r_p, weight_p), rel=1e-13)
    assert tau_g == pytest.approx(-cross(p[RHOG] * r_g, weight_g), rel=1e-13)
    # without eccentricity all of it vanishes
    assert eccentric_forces(0.0, 1.0, 0.0, 1.0, w_p, w_g, wdot, wdot_g, P) == (0.0,) * 4


@pytest.mark.parametrize("rho", [(0.0, 0.0), (1e-3, 5e-4)])
def test_accelerations_solve_the_full_mass_matrix(rho):
    p = P.copy()
    p[RHOP], p[RHOG] = rho
    sp, cp, sgg, cgg = math.sin(0.7), math.cos(0.7), math.sin(-1.1), math.cos(-1.1)
    f = np.array([120.0, -340.0, 55.0, 210.0, 37.0])
    a, b, mp, mg = p[ACOEF], p[BCOEF], p[MP], p[MG]
    d_s = a * a * (0.0365 + mp * rho[0] ** 2) + b * b * (0.0365 + mg * rho[1] ** 2)
    dy = np.zeros(10)
    solve_accelerations(*f[:5], d_s, sp, cp, sgg, cgg, p, dy)
    c = [-mp * rho[0] * a * sp, mp * rho[0] * a * cp, -mg * rho[1] * b * sgg,
         -mg * rho[1] * b * cgg]
    m = np.diag([mp, mp, mg, mg, d_s])
    m[:4, 4] = m[4, :4] = c
    assert dy[5:] == pytest.approx(np.linalg.solve(m, f), rel=1e-12)


FAR_OFF_STATES = r"""
import sys
import numpy as np
from twin.integrate import advance_segment
from twin.layout import A_NPAIRS, make_segments
from twin.model import AUTO_FLANK, N_AUX, N_STATE, build_model, rhs
from twin.params import song2025
m = build_model(song2025())
seg = make_segments(np.array([1e-4]), np.array([52.36]), 104.7, 104.7, 293.0, 293.0, 477.0,
                    477.0)[0]
rng = np.random.default_rng(7)
dy, aux = np.empty(N_STATE), np.empty(N_AUX)
for n in range(3000):
    y = rng.normal(size=N_STATE) * 10.0 ** rng.uniform(-6.0, 300.0)
    if n % 7 == 0:
        y[rng.integers(N_STATE)] = (np.nan, np.inf, -np.inf)[n % 3]
    rhs(0.0, y, seg, m.P, m.comp_p, m.comp_g, 1e-5, 0, -1, True, AUTO_FLANK, dy, aux)
    assert aux[A_NPAIRS] <= 4.0  # never more pairs than a mesh can have
    if n % 10 == 0:
        advance_segment(y.copy(), seg, m.P, m.comp_p, m.comp_g, 1e-5, 1e-4)
print("bounded")
"""


def test_far_off_states_cost_one_evaluation_each_however_far():
    """A state metres off (an unstable step on a lighter gearbox threw the twin's start state
    there) or NaN: the right-hand side and a step return at once. The phases of such states
    used to turn into integers beyond int64, undefined in LLVM, and the tooth-pair loop then
    ran for about 2^63 iterations (``rhs_kernels.pair_range``). Run apart, so that a
    regression fails on the timeout instead of hanging the suite."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", FAR_OFF_STATES], capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0 and "bounded" in res.stdout, res.stderr[-2000:]
