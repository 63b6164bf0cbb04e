"""Potential-energy tooth stiffness against closed forms, ISO 6336-1 and basic physics."""

import dataclasses
import math
import time

import numpy as np
import pytest
from scipy.integrate import quad

from twin import stiffness as st
from twin.geometry import involute_xy, tooth_profile
from twin.params import GearPair

GP = GearPair()
CONTACT_RATIO = 1.5568


def test_hertz_stiffness_formula():
    # pi * 206e9 * 0.03 / (4 * (1 - 0.09)), by hand
    assert st.hertz_stiffness_N_per_m(GP) == pytest.approx(5.333803e9, rel=1e-6)


def test_load_angle_at_pitch_point():
    u_pitch = math.tan(GP.pressure_angle0_rad)
    a1 = float(st.load_angle(GP, "pinion", u_pitch))
    # at the pitch circle theta = pi/(2z), so alpha1 = 20 deg - 4.5 deg, positive (compressive)
    assert a1 == pytest.approx(math.radians(20.0 - 4.5), rel=1e-12)
    # same from the geometry of the normal: the load line crosses the centre line below
    # the contact point, at d - h tan(alpha1)
    h, d, _, _ = involute_xy(GP, "pinion", u_pitch)
    r = math.hypot(h, d)
    theta = math.atan2(h, d)
    a_c = math.acos(GP.base_radius_m("pinion") / r)
    assert a1 == pytest.approx(a_c - theta, rel=1e-12)


@pytest.mark.parametrize("which", ["pinion", "gear"])
def test_quadrature_converged(which):
    p = tooth_profile(GP, which)
    u = np.linspace(p.roll_form + 1e-3, p.roll_tip, 23)
    for a, b in zip(st.beam_compliances(GP, which, u, 160), st.beam_compliances(GP, which, u, 640),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    np.testing.assert_allclose(st.tooth_compliance(GP, which, u, 160),
                               st.tooth_compliance(GP, which, u, 640), rtol=1e-6)


def _tian_closed_forms(gp, which, a1):
    """Yang/Tian closed-form integrands (second terms of Eq. 15-17) for an involute tooth from
    the base circle; alpha runs from -alpha1 (contact) to alpha2 (base circle)."""
    e, nu, b = gp.youngs_modulus_Pa, gp.poisson_ratio, gp.face_width_m
    a2 = math.pi / (2 * gp.teeth(which)) + math.tan(gp.pressure_angle0_rad) \
        - gp.pressure_angle0_rad

    def den(a):
        return math.sin(a) + (a2 - a) * math.cos(a)

    def fb(a):
        return 3 * (1 + math.cos(a1) * ((a2 - a) * math.sin(a) - math.cos(a))) ** 2 \
            * (a2 - a) * math.cos(a) / (2 * e * b * den(a) ** 3)

    def fs(a):
        return 1.2 * (1 + nu) * (a2 - a) * math.cos(a) * math.cos(a1) ** 2 / (e * b * den(a))

    def fa(a):
        return (a2 - a) * math.cos(a) * math.sin(a1) ** 2 / (2 * e * b * den(a))

    opts = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 200}
    return tuple(quad(f, -a1, a2, **opts)[0] for f in (fb, fs, fa))


@pytest.mark.parametrize("which", ["pinion", "gear"])
def test_involute_only_matches_tian_closed_forms(which):
    gp = GearPair(teeth_pinion=20, teeth_gear=45, center_distance0_m=0.325)
    rb, ra = gp.base_radius_m(which), gp.addendum_radius_m(which)
    for u in (0.1, math.tan(gp.pressure_angle0_rad), math.sqrt((ra / rb) ** 2 - 1)):
        num = st.beam_compliances(gp, which, np.array([u]), 160, involute_only=True)
        ref = _tian_closed_forms(gp, which, float(st.load_angle(gp, which, u)))
        for n, r in zip(num, ref, strict=True):
            assert float(n[0]) == pytest.approx(r, rel=1e-9)


def test_foundation_uses_load_line_crossing():
    """u_f is measured to where the load line crosses the centre line (d - h tan a1)."""
    u = math.tan(GP.pressure_angle0_rad)
    prof = tooth_profile(GP, "pinion")
    a1 = float(st.load_angle(GP, "pinion", u))
    r_c = GP.base_radius_m("pinion") * math.sqrt(1 + u * u)
    th = math.pi / 40  # half angle at the pitch circle
    u_f = r_c * math.cos(th) - r_c * math.sin(th) * math.tan(a1) - GP.root_radius_m("pinion")
    s_f = 2 * GP.root_radius_m("pinion") * prof.theta_f_rad
    hf = GP.root_radius_m("pinion") / GP.bore_radius_m
    t = prof.theta_f_rad
    coef = {}
    for k, (a, b, c, d, e, f) in {
        "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
        "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
        "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
        "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
    }.items():
        coef[k] = a / t**2 + b * hf**2 + c * hf / t + d / t + e * hf + f
    q = u_f / s_f
    ref = math.cos(a1) ** 2 / (GP.youngs_modulus_Pa * GP.face_width_m) * (
        coef["L"] * q**2 + coef["M"] * q + coef["P"] * (1 + coef["Q"] * math.tan(a1) ** 2))
    assert float(st.foundation_compliance(GP, "pinion", u)) == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("which", ["pinion", "gear"])
def test_compliance_grows_towards_tip(which):
    curve = st.tooth_compliance_curve(GP, which)
    assert np.all(np.diff(curve.compliance_m_per_N) > 0)
    # bending alone grows only once alpha1 >= 0: below that the force pulls the tooth
    # outward and its h sin(alpha1) moment adds to the lever arm's, shrinking as u grows
    u = curve.u
    grow = u >= math.pi / 40 + float(np.tan(GP.pressure_angle0_rad) - GP.pressure_angle0_rad)
    assert np.all(np.diff(curve.bending_m_per_N[grow]) > 0)
    for arr in (curve.bending_m_per_N, curve.shear_m_per_N, curve.axial_m_per_N,
                curve.foundation_m_per_N):
        assert np.all(arr > 0)
    np.testing.assert_allclose(
        curve.bending_m_per_N + curve.shear_m_per_N + curve.axial_m_per_N
        + curve.foundation_m_per_N, curve.compliance_m_per_N, rtol=1e-14)


def test_curve_layout_and_interpolation():
    curve = st.tooth_compliance_curve(GP, "pinion")
    prof = tooth_profile(GP, "pinion")
    assert curve.compliance_m_per_N.shape == (401,)
    assert curve.u_min == pytest.approx(prof.roll_form) and curve.u_max == pytest.approx(
        prof.roll_tip)
    u = np.linspace(curve.u_min, curve.u_max, 401)
    np.testing.assert_allclose(curve(u), st.tooth_compliance(GP, "pinion", u), rtol=1e-12)
    # between grid points: linear interpolation is close to the exact value
    mid = 0.5 * (u[:-1] + u[1:])
    np.testing.assert_allclose(curve(mid), st.tooth_compliance(GP, "pinion", mid), rtol=1e-4)
    # clamped outside
    assert curve(curve.u_min - 1.0) == curve.compliance_m_per_N[0]
    assert curve(curve.u_max + 1.0) == curve.compliance_m_per_N[-1]
    assert st.tooth_compliance_curve(GP, "pinion") is curve


def test_curves_build_fast():
    gp = dataclasses.replace(GP, bore_radius_m=24.1e-3)  # not cached yet
    t0 = time.perf_counter()
    st.tooth_compliance_curve(gp, "pinion")
    st.tooth_compliance_curve(gp, "gear")
    assert time.perf_counter() - t0 < 0.5


def test_iso6336_method_b_values():
    iso = st.iso6336_stiffness(GP, CONTACT_RATIO)
    q = 0.04723 + 0.15551 / 20 + 0.25791 / 20
    assert iso["q_prime_mm_um_per_N"] == pytest.approx(q, rel=1e-12)
    assert iso["q_prime_m2_per_N"] == pytest.approx(q * 1e-9, rel=1e-12)
    assert iso["c_prime_th_N_per_m_per_m"] == pytest.approx(1e9 / q, rel=1e-12)
    c_prime = (1 / q) * 0.8 * 1.0 * (1 + 0.5 * (1.2 - 1.25))
    assert iso["c_prime_N_per_m_per_m"] == pytest.approx(c_prime * 1e9, rel=1e-12)
    assert iso["c_gamma_alpha_N_per_m_per_m"] == pytest.approx(
        c_prime * (0.75 * CONTACT_RATIO + 0.25) * 1e9, rel=1e-12)
    # about 16.3 N/(mm um) per mm, times 30 mm
    assert iso["mesh_stiffness_N_per_m"] == pytest.approx(4.885e8, rel=1e-3)


def mesh_cycle(gp, n=4000):
    """TVMS over one mesh cycle at L0: the sum over the tooth pairs in contact."""
    rbp, rbg = gp.base_radius_m("pinion"), gp.base_radius_m("gear")
    rap, rag = gp.addendum_radius_m("pinion"), gp.addendum_radius_m("gear")
    l0, a0 = gp.center_distance0_m, gp.pressure_angle0_rad
    u_start = (l0 * math.sin(a0) - math.sqrt(rag**2 - rbg**2)) / rbp
    u_end = math.sqrt(rap**2 - rbp**2) / rbp
    step = 2 * math.pi / gp.teeth_pinion
    u_p = u_start + step * (np.arange(n) + 0.5) / n
    k = np.zeros(n)
    n_pairs = np.zeros(n, dtype=int)
    for j in range(-3, 4):
        u = u_p + j * step
        on = (u >= u_start) & (u <= u_end)
        u_g = (l0 * math.sin(a0) - rbp * u) / rbg
        k += np.where(on, st.pair_stiffness_N_per_m(gp, u, u_g), 0.0)
        n_pairs += on
    return (u_end - u_start) / step, k, n_pairs


def test_tvms_mean_close_to_iso6336():
    eps, k, n_pairs = mesh_cycle(GP)
    assert eps == pytest.approx(CONTACT_RATIO, abs=1e-4)
    assert set(np.unique(n_pairs)) == {1, 2}
    assert np.mean(n_pairs == 2) == pytest.approx(eps - 1, abs=1e-3)
    iso = st.iso6336_stiffness(GP, eps)["mesh_stiffness_N_per_m"]
    assert abs(k.mean() / iso - 1) < 0.15
    # the double-contact zone is stiffer than the single-contact zone everywhere
    assert k[n_pairs == 2].min() > k[n_pairs == 1].max()


def test_pair_contact_inside_both_active_profiles():
    # the start of active profile on the pinion lies above its form radius, so the table
    # covers every contact without clamping
    rbp, rbg = GP.base_radius_m("pinion"), GP.base_radius_m("gear")
    l0, a0 = GP.center_distance0_m, GP.pressure_angle0_rad
    u_start = (l0 * math.sin(a0) - math.sqrt(GP.addendum_radius_m("gear") ** 2 - rbg**2)) / rbp
    assert u_start > tooth_profile(GP, "pinion").roll_form


def test_bore_radius_moves_foundation_only():
    gp33 = dataclasses.replace(GP, bore_radius_m=33e-3)
    u = np.linspace(0.2, 0.5, 5)
    np.testing.assert_allclose(st.beam_compliances(GP, "pinion", u)[0],
                               st.beam_compliances(gp33, "pinion", u)[0], rtol=1e-14)
    assert not np.allclose(st.foundation_compliance(GP, "pinion", u),
                           st.foundation_compliance(gp33, "pinion", u), rtol=0.1, atol=0)


def test_pair_stiffness_symmetric_for_equal_gears_and_below_hertz():
    u1 = np.linspace(0.2, 0.5, 7)
    u2 = u1[::-1] + 0.01
    k12 = st.pair_stiffness_N_per_m(GP, u1, u2)
    np.testing.assert_allclose(k12, st.pair_stiffness_N_per_m(GP, u2, u1), rtol=1e-14)
    assert np.all(k12 < st.hertz_stiffness_N_per_m(GP))
    c = st.tooth_compliance(GP, "pinion", u1) + st.tooth_compliance(GP, "gear", u2)
    np.testing.assert_allclose(k12, 1 / (1 / st.hertz_stiffness_N_per_m(GP) + c), rtol=1e-4)
