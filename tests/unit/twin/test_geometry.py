"""Tooth geometry against closed forms and against an independent envelope construction."""

import math

import numpy as np
import pytest

from twin import geometry as geo
from twin.params import GearPair

GP = GearPair()


@pytest.mark.parametrize("which", ["pinion", "gear"])
def test_closed_form_radii(which):
    p = geo.tooth_profile(GP, which)
    # Table 1: z = 20, m = 10 mm, alpha0 = 20 deg
    assert p.pitch_radius_m == pytest.approx(0.100, abs=1e-12)
    assert p.base_radius_m == pytest.approx(0.093969, abs=5e-7)  # 100 mm cos 20 deg
    assert p.addendum_radius_m == pytest.approx(0.110, abs=1e-12)
    assert p.root_radius_m == pytest.approx(0.0875, abs=1e-12)
    assert p.form_radius_m == pytest.approx(0.09410, abs=1e-5)
    assert p.roll_tip == pytest.approx(math.sqrt(0.110**2 - 0.093969262**2) / 0.093969262,
                                       rel=1e-8)


def test_involute_function():
    assert geo.involute(math.radians(20.0)) == pytest.approx(0.014904384, rel=1e-7)


def test_half_thickness_at_pitch_circle_is_quarter_pitch():
    # arc half thickness r_p theta(r_p) of an unshifted tooth = pi m / 4 exactly
    r_p = GP.pitch_radius_m("pinion")
    arc = r_p * geo.involute_half_angle(GP, "pinion", r_p)
    assert arc == pytest.approx(math.pi * GP.module_m / 4.0, rel=1e-13)
    x, y, _, _ = geo.involute_xy(GP, "pinion", math.tan(GP.pressure_angle0_rad))
    assert math.hypot(x, y) == pytest.approx(r_p, rel=1e-13)
    assert math.atan2(x, y) == pytest.approx(arc / r_p, rel=1e-12)


def test_involute_xy_matches_polar_definition():
    u = np.linspace(0.0, 0.6, 7)
    x, y, dx, dy = geo.involute_xy(GP, "gear", u)
    r = GP.base_radius_m("gear") * np.sqrt(1 + u**2)
    th = geo.involute_half_angle(GP, "gear", r)
    np.testing.assert_allclose(x, r * np.sin(th), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(y, r * np.cos(th), rtol=1e-12)
    eps = 1e-6
    xp, yp, _, _ = geo.involute_xy(GP, "gear", u + eps)
    xm, ym, _, _ = geo.involute_xy(GP, "gear", u - eps)
    np.testing.assert_allclose(dx, (xp - xm) / (2 * eps), atol=1e-9)
    np.testing.assert_allclose(dy, (yp - ym) / (2 * eps), atol=1e-9)


def test_fillet_derivatives_match_finite_differences():
    g = np.linspace(GP.pressure_angle0_rad, 0.5 * math.pi, 9)
    _, _, dx, dy = geo.fillet_xy(GP, "pinion", g)
    eps = 1e-6
    xp, yp, _, _ = geo.fillet_xy(GP, "pinion", g + eps)
    xm, ym, _, _ = geo.fillet_xy(GP, "pinion", g - eps)
    np.testing.assert_allclose(dx, (xp - xm) / (2 * eps), atol=1e-9)
    np.testing.assert_allclose(dy, (yp - ym) / (2 * eps), atol=1e-9)


@pytest.mark.parametrize("rho_coef", [None, 0.2])
def test_fillet_meets_involute_in_position_and_tangent(rho_coef):
    gp = GP if rho_coef is None else GearPair(cutter_tip_radius_coef=rho_coef)
    p = geo.tooth_profile(gp, "pinion")
    xf, yf, dxf, dyf = geo.fillet_xy(gp, "pinion", gp.pressure_angle0_rad)
    xi, yi, dxi, dyi = geo.involute_xy(gp, "pinion", p.roll_form)
    assert xf == pytest.approx(xi, abs=1e-12)
    assert yf == pytest.approx(yi, abs=1e-12)
    assert math.hypot(xf, yf) == pytest.approx(p.form_radius_m, rel=1e-12)
    # tangent directions: cross product of unit tangents vanishes, same orientation
    # (gamma falls while u grows, hence the sign)
    tf = -np.array([dxf, dyf]) / math.hypot(dxf, dyf)
    ti = np.array([dxi, dyi]) / math.hypot(dxi, dyi)
    assert tf[0] * ti[1] - tf[1] * ti[0] == pytest.approx(0.0, abs=1e-10)
    assert float(tf @ ti) > 0.999


def test_fillet_ends_tangent_on_root_circle():
    p = geo.tooth_profile(GP, "gear")
    x, y, dx, dy = geo.fillet_xy(GP, "gear", 0.5 * math.pi)
    assert math.hypot(x, y) == pytest.approx(GP.root_radius_m("gear"), rel=1e-13)
    assert math.atan2(x, y) == pytest.approx(p.theta_f_rad, rel=1e-12)
    # tangent to the root circle there (the rack's tip line rolls on it)
    assert (x * dx + y * dy) / (math.hypot(x, y) * math.hypot(dx, dy)) == pytest.approx(
        0.0, abs=1e-12)
    # the fillet never dips below the root circle and stays on one side of the centre line
    g = np.linspace(GP.pressure_angle0_rad, 0.5 * math.pi, 400)
    xs, ys, _, dys = geo.fillet_xy(GP, "gear", g)
    assert np.all(np.hypot(xs, ys) >= GP.root_radius_m("gear") * (1 - 1e-12))
    assert np.all(xs > 0)
    # axial position is monotonic along the fillet (needed by the cantilever integral)
    assert np.all(dys[:-1] < 0)


@pytest.mark.parametrize("rho_coef", [None, 0.2])
def test_fillet_is_envelope_of_cutter_tip_round(rho_coef):
    """Independent check: every fillet point lies at exactly rho from the path of the round's
    centre (rack rolling on the pitch circle), and no position of the round cuts deeper."""
    gp = GP if rho_coef is None else GearPair(cutter_tip_radius_coef=rho_coef)
    m, a0 = gp.module_m, gp.pressure_angle0_rad
    rho = gp.cutter_tip_radius_coef * m
    r_p = gp.pitch_radius_m("pinion")
    depth_c = 1.25 * m - rho
    # centre of the round: rho from the tip line and from the straight flank
    # (flank at pi m/4 + depth tan(alpha0) from the tooth's centre line at the pitch line)
    lateral_c = math.pi * m / 4 + depth_c * math.tan(a0) + rho / math.cos(a0)
    phi = np.linspace(0.0, 0.6, 200001)
    # rack shifted by -r_p phi while the gear turns by phi; seen from the gear
    sx, sy = lateral_c - r_p * phi, r_p - depth_c
    cx = sx * np.cos(phi) + sy * np.sin(phi)
    cy = -sx * np.sin(phi) + sy * np.cos(phi)
    g = np.linspace(a0, 0.5 * math.pi, 25)
    x, y, _, _ = geo.fillet_xy(gp, "pinion", g)
    dmin = np.min(np.hypot(x[:, None] - cx[None, :], y[:, None] - cy[None, :]), axis=1)
    np.testing.assert_allclose(dmin, rho, rtol=1e-6)


def test_profile_samples_are_ordered_root_to_tip():
    p = geo.tooth_profile(GP, "pinion")
    for name in ("fillet", "involute"):
        x, y = p.segment_xy(name)
        assert np.all(np.diff(y) > 0)
        assert np.all(x > 0)
    r = np.hypot(p.half_thickness_m, p.axial_m)
    assert r.min() == pytest.approx(p.root_radius_m, rel=1e-12)
    assert r.max() == pytest.approx(p.addendum_radius_m, rel=1e-12)
    assert geo.tooth_profile(GP, "pinion") is p  # cached


def test_tooth_profile_rejects_unknown_gear():
    with pytest.raises(ValueError):
        geo.tooth_profile(GP, "rack")


def test_gear_outline_closed_symmetric_and_bounded():
    gp = GearPair(teeth_pinion=23, teeth_gear=31, center_distance0_m=0.27)
    for which in ("pinion", "gear"):
        z = gp.teeth(which)
        xy = geo.gear_outline_xy(gp, which, points_per_flank=30)
        assert xy.ndim == 2 and xy.shape[1] == 2
        np.testing.assert_array_equal(xy[0], xy[-1])
        pts = xy[:-1]
        assert pts.shape[0] % z == 0
        r = np.hypot(pts[:, 0], pts[:, 1])
        assert r.min() >= gp.root_radius_m(which) * (1 - 1e-12)
        assert r.max() <= gp.addendum_radius_m(which) * (1 + 1e-12)
        assert r.min() == pytest.approx(gp.root_radius_m(which), rel=1e-12)
        assert r.max() == pytest.approx(gp.addendum_radius_m(which), rel=1e-12)
        # z-fold symmetry: rotating by one pitch maps the polygon onto itself, shifted
        k = pts.shape[0] // z
        c, s = math.cos(2 * math.pi / z), math.sin(2 * math.pi / z)
        rot = pts @ np.array([[c, s], [-s, c]])
        np.testing.assert_allclose(rot, np.roll(pts, -k, axis=0), atol=1e-12)
        # tooth 0 is centred on +x: the outline is symmetric about the x axis
        mirrored = pts * np.array([1.0, -1.0])
        d = np.min(np.hypot(*(mirrored[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)),
                   axis=1)
        assert d.max() < 1e-12
        # the tip land of tooth 0 straddles +x, the middle of a space sits at angle pi/z
        ang = np.arctan2(pts[:, 1], pts[:, 0])
        assert r[np.argmin(np.abs(ang))] == pytest.approx(gp.addendum_radius_m(which))
        assert r[np.argmin(np.abs(ang - math.pi / z))] == pytest.approx(gp.root_radius_m(which))
        # counter-clockwise, non-self-overlapping: positive signed area below the tip circle's
        area = 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])
        assert math.pi * gp.root_radius_m(which) ** 2 < area < math.pi * gp.addendum_radius_m(
            which) ** 2
