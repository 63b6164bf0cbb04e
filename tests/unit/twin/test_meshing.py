"""Dynamic meshing parameters (Eq. 1-3, 8-11, 27) against independent closed forms."""

import math

import numpy as np
import pytest

from twin.geometry import involute_half_angle
from twin.meshing import center_distance, deflection_angle, mesh_state
from twin.params import song2025

G = song2025().gears


def contact_ratio_textbook(l_m: float) -> float:
    """epsilon = (sqrt(ra1^2 - rb1^2) + sqrt(ra2^2 - rb2^2) - L sin alpha_w) / p_b."""
    rb1, rb2 = G.base_radius_m("pinion"), G.base_radius_m("gear")
    ra1, ra2 = G.addendum_radius_m("pinion"), G.addendum_radius_m("gear")
    alpha_w = math.acos((rb1 + rb2) / l_m)
    p_b = math.pi * G.module_m * math.cos(G.pressure_angle0_rad)
    return (math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - l_m * math.sin(alpha_w)) / p_b


def half_backlash_from_tooth_thickness(l_m: float) -> float:
    """Half the normal backlash from the tooth thickness at the operating pitch circles.

    Independent of Eq. 27: it measures the involute profiles of twin.geometry at the operating
    pitch radius r_w = r_b / cos(alpha_w), s_w = 2 r_w theta(r_w), j_t = p_w - s_w1 - s_w2,
    j_n = j_t cos(alpha_w); the initial half backlash b_0 adds on top.
    """
    rb1, rb2 = G.base_radius_m("pinion"), G.base_radius_m("gear")
    alpha_w = math.acos((rb1 + rb2) / l_m)
    rw1, rw2 = rb1 / math.cos(alpha_w), rb2 / math.cos(alpha_w)
    s1 = 2 * rw1 * involute_half_angle(G, "pinion", rw1)
    s2 = 2 * rw2 * involute_half_angle(G, "gear", rw2)
    p_w = 2 * math.pi * rw1 / G.teeth_pinion
    return 0.5 * (p_w - s1 - s2) * math.cos(alpha_w) + G.half_backlash0_m


def test_table1_reference_geometry():
    assert G.base_radius_m("pinion") == pytest.approx(93.969262e-3, rel=1e-7)
    assert G.addendum_radius_m("pinion") == pytest.approx(110e-3, rel=1e-12)
    ms = mesh_state(G)
    assert ms.contact_ratio == pytest.approx(1.5568, abs=1e-4)
    assert ms.contact_ratio == pytest.approx(contact_ratio_textbook(0.2), rel=1e-9)
    assert ms.pressure_angle_rad == pytest.approx(G.pressure_angle0_rad, rel=1e-12)
    assert ms.half_backlash_m == pytest.approx(G.half_backlash0_m, rel=1e-12)


@pytest.mark.parametrize("l_mm", [199.8, 200.06, 200.065, 200.3, 201.0])
def test_geometry_at_other_center_distances(l_mm):
    l = l_mm * 1e-3
    ms = mesh_state(G, center_distance_m=l)
    # Eq. 3 against L cos(alpha) = L0 cos(alpha0) for standard gears
    assert l * math.cos(ms.pressure_angle_rad) == pytest.approx(
        G.center_distance0_m * math.cos(G.pressure_angle0_rad), rel=1e-12)
    assert ms.contact_ratio == pytest.approx(contact_ratio_textbook(l), rel=1e-9)
    assert ms.half_backlash_m == pytest.approx(half_backlash_from_tooth_thickness(l), rel=1e-6)


def test_contact_ratio_falls_and_backlash_grows_with_center_distance():
    ls = np.linspace(199.9e-3, 200.5e-3, 13)
    eps = [mesh_state(G, center_distance_m=x).contact_ratio for x in ls]
    b = [mesh_state(G, center_distance_m=x).half_backlash_m for x in ls]
    assert np.all(np.diff(eps) < 0)
    assert np.all(np.diff(b) > 0)


def test_center_distance_and_deflection_from_centres():
    # Eq. 1-2: the gear centre moved by (dx, dy) relative to the pinion centre
    x_p, y_p, x_g, y_g = -2e-4, -3e-4, 5e-5, 1e-4
    l = center_distance(x_p, y_p, x_g, y_g, 0.2)
    assert l == pytest.approx(math.hypot(0.2 + x_g - x_p, y_g - y_p), rel=1e-15)
    beta = deflection_angle(x_p, y_p, x_g, y_g, 0.2)
    assert math.tan(beta) == pytest.approx((y_g - y_p) / (0.2 + x_g - x_p), rel=1e-12)
    ms = mesh_state(G, x_p, y_p, x_g, y_g)
    assert ms.center_distance_m == pytest.approx(l, rel=1e-15)
    assert ms.deflection_angle_rad == pytest.approx(beta, rel=1e-15)


def test_rejects_center_distance_below_base_circles():
    with pytest.raises(ValueError, match="base radii"):
        mesh_state(G, center_distance_m=0.18)


def test_small_angle_atan2_matches_the_library_to_rounding():
    from twin.model import small_atan2

    rng = np.random.default_rng(0)
    x = 0.2 + rng.normal(scale=1e-3, size=2000)
    for scale in (1e-7, 1e-5, 1e-3, 2e-3, 5e-3):  # |y/x| up to 0.025: series and fallback
        y = rng.normal(scale=scale, size=2000)
        got = np.array([small_atan2(a, b) for a, b in zip(y, x, strict=True)])
        np.testing.assert_allclose(got, np.arctan2(y, x), rtol=4e-16, atol=0)
    assert small_atan2(1.0, -1.0) == math.atan2(1.0, -1.0)
