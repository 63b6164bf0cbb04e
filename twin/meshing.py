"""Dynamic meshing parameters from the gear centres (Song et al. 2025, Eq. 1-11, 25-27).

Conventions (see README "Modelling choices"): the pinion sits at the origin and turns
counter-clockwise; the gear sits at (L0, 0) and turns clockwise; both rotation angles are
positive in their own direction of rotation. The drive-side line of action then has the unit
normal n = (sin(alpha - beta), cos(alpha - beta)), which is the paper's Eq. 25.

The contact position of a tooth pair is described by the roll angle of the contact point on the
pinion's involute, u_p = tan(a_p) (a_p: pressure angle of the contact point). The tangent point
of the line of action on the pinion base circle sits at the polar angle beta - alpha, so a
pinion tooth whose base point is at polar angle psi touches at u_p = psi + alpha - beta
(the paper's Eq. 4-5, derived from the geometry). Adjacent pairs differ by the base-pitch angle
2 pi / z_p (Eq. 6); the gear's roll angle at the same point follows from
r_bp u_p + r_bg u_g = L sin(alpha) (Eq. 7).

All kernels here are numba-compiled scalar functions, callable from Python and from the
compiled model alike, so that the model and the tools share one implementation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)
from .params import GearPair


@njit(cache=True, inline="always", error_model="numpy")
def involute(a: float) -> float:
    """inv(a) = tan(a) - a."""
    return math.tan(a) - a


@njit(cache=True, inline="always", error_model="numpy")
def center_distance(x_p: float, y_p: float, x_g: float, y_g: float, l0: float) -> float:
    """L, Eq. 1."""
    dx = l0 + x_g - x_p
    dy = y_g - y_p
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, inline="always", error_model="numpy")
def deflection_angle(x_p: float, y_p: float, x_g: float, y_g: float, l0: float) -> float:
    """beta, Eq. 2: the angle of the centre line from its initial direction."""
    return math.atan2(y_g - y_p, l0 + x_g - x_p)


@njit(cache=True, inline="always", error_model="numpy")
def operating_pressure_angle(l: float, base_radius_sum: float) -> float:
    """alpha = acos((r_bp + r_bg) / L), Eq. 3."""
    c = base_radius_sum / l
    if c >= 1.0:
        return 0.0
    return math.acos(c)


@njit(cache=True, inline="always", error_model="numpy")
def roll_start(l: float, alpha: float, r_bp: float, r_bg: float, r_ag: float) -> float:
    """Pinion roll angle where contact starts (the gear's tip circle cuts the line of action).

    Eq. 8: tan(alpha_a) = (L sin(alpha) - sqrt(r_ag^2 - r_bg^2)) / r_bp.
    """
    return (l * math.sin(alpha) - math.sqrt(r_ag * r_ag - r_bg * r_bg)) / r_bp


@njit(cache=True, inline="always", error_model="numpy")
def roll_end(r_bp: float, r_ap: float) -> float:
    """Pinion roll angle where contact ends at the pinion tip, Eq. 10: cos(alpha_d) = r_bp/r_ap."""
    return math.sqrt(r_ap * r_ap - r_bp * r_bp) / r_bp


@njit(cache=True, inline="always", error_model="numpy")
def contact_ratio(l: float, alpha: float, r_bp: float, r_bg: float, r_ap: float, r_ag: float,
                  z_p: float) -> float:
    """epsilon = roll-angle span of contact over the base-pitch angle 2 pi / z_p, Eq. 11."""
    span = roll_end(r_bp, r_ap) - roll_start(l, alpha, r_bp, r_bg, r_ag)
    return span * z_p / (2.0 * math.pi)


@njit(cache=True, inline="always", error_model="numpy")
def half_backlash(alpha: float, alpha0: float, base_radius_sum: float, b0: float) -> float:
    """b_t = b_0 + (r_bp + r_bg)(inv(alpha) - inv(alpha0)), Eq. 27."""
    return b0 + base_radius_sum * (involute(alpha) - involute(alpha0))


@njit(cache=True, inline="always", error_model="numpy")
def gear_roll(l: float, alpha: float, u_p: float, r_bp: float, r_bg: float) -> float:
    """Gear roll angle of the contact point whose pinion roll angle is u_p (Eq. 7)."""
    return (l * math.sin(alpha) - r_bp * u_p) / r_bg


@njit(cache=True, inline="always", error_model="numpy")
def table_lookup(table: np.ndarray, u_min: float, inv_spacing: float, u: float) -> float:
    """Linear interpolation in a table sampled uniformly from u_min, clamped at both ends.

    ``inv_spacing`` = (n - 1) / (u_max - u_min): a multiplication instead of a division in
    the hot path.
    """
    n = table.shape[0]
    f = (u - u_min) * inv_spacing
    if not f > 0.0:  # also NaN, which int() would turn into an index far outside the table
        return table[0]
    if f >= n - 1:
        return table[n - 1]
    i = int(f)
    w = f - i
    return table[i] * (1.0 - w) + table[i + 1] * w


def inverse_spacing(n: int, u_min: float, u_max: float) -> float:
    """The ``inv_spacing`` of ``table_lookup`` for n samples on [u_min, u_max]."""
    return (n - 1) / (u_max - u_min)


@njit(cache=True, inline="always", error_model="numpy")
def pair_stiffness(u_p: float, u_g: float, hertz_compliance: float, comp_p: np.ndarray,
                   up_min: float, inv_dup: float, comp_g: np.ndarray, ug_min: float,
                   inv_dug: float) -> float:
    """One tooth pair: Hertz contact in series with both teeth, Eq. 12."""
    c = (hertz_compliance + table_lookup(comp_p, up_min, inv_dup, u_p)
         + table_lookup(comp_g, ug_min, inv_dug, u_g))
    return 1.0 / c


@njit(cache=True, error_model="numpy")
def static_tvms(phi: np.ndarray, l: float, beta: float, r_bp: float, r_bg: float, r_ap: float,
                r_ag: float, z_p: float, alpha0: float, hertz_compliance: float,
                comp_p: np.ndarray, up_min: float, up_max: float, comp_g: np.ndarray,
                ug_min: float, ug_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Mesh stiffness (Eq. 13: pairs in parallel) and pairs in contact over pinion angles phi.

    phi = 0 puts pair 0 at the pitch point of the standard centre distance.
    """
    alpha = operating_pressure_angle(l, r_bp + r_bg)
    u_lo = roll_start(l, alpha, r_bp, r_bg, r_ag)
    u_hi = roll_end(r_bp, r_ap)
    pitch = 2.0 * math.pi / z_p
    inv_dup = (comp_p.shape[0] - 1) / (up_max - up_min)
    inv_dug = (comp_g.shape[0] - 1) / (ug_max - ug_min)
    k = np.zeros(phi.shape[0])
    npairs = np.zeros(phi.shape[0], dtype=np.int64)
    for i in range(phi.shape[0]):
        big_u = phi[i] + alpha - beta + involute(alpha0)
        j_lo = math.ceil((big_u - u_hi) / pitch)
        j_hi = math.floor((big_u - u_lo) / pitch)
        for j in range(j_lo, j_hi + 1):
            u_p = big_u - j * pitch
            u_g = gear_roll(l, alpha, u_p, r_bp, r_bg)
            k[i] += pair_stiffness(u_p, u_g, hertz_compliance, comp_p, up_min, inv_dup,
                                   comp_g, ug_min, inv_dug)
            npairs[i] += 1
    return k, npairs


@dataclass(frozen=True)
class MeshState:
    """Meshing parameters at one configuration (SI units)."""

    center_distance_m: float
    deflection_angle_rad: float
    pressure_angle_rad: float
    contact_ratio: float
    half_backlash_m: float
    roll_start: float
    roll_end: float


def mesh_state(gears: GearPair, x_p: float = 0.0, y_p: float = 0.0, x_g: float = 0.0,
               y_g: float = 0.0, center_distance_m: float | None = None) -> MeshState:
    """Eq. 1-3, 8-11 and 27 for given gear-centre displacements (or a given centre distance)."""
    r_bp, r_bg = gears.base_radius_m("pinion"), gears.base_radius_m("gear")
    r_ap, r_ag = gears.addendum_radius_m("pinion"), gears.addendum_radius_m("gear")
    l0 = gears.center_distance0_m
    if center_distance_m is not None:
        l0 = center_distance_m
    big_l = center_distance(x_p, y_p, x_g, y_g, l0)
    beta = deflection_angle(x_p, y_p, x_g, y_g, l0)
    if big_l <= r_bp + r_bg:
        raise ValueError(
            f"centre distance {big_l!r} m is not above the sum of base radii {r_bp + r_bg!r} m"
        )
    alpha = operating_pressure_angle(big_l, r_bp + r_bg)
    return MeshState(
        center_distance_m=big_l,
        deflection_angle_rad=beta,
        pressure_angle_rad=alpha,
        contact_ratio=contact_ratio(big_l, alpha, r_bp, r_bg, r_ap, r_ag, gears.teeth_pinion),
        half_backlash_m=half_backlash(alpha, gears.pressure_angle0_rad, r_bp + r_bg,
                                      gears.half_backlash0_m),
        roll_start=roll_start(big_l, alpha, r_bp, r_bg, r_ag),
        roll_end=roll_end(r_bp, r_ap),
    )
