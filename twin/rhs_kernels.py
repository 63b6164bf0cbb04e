"""The pieces of the equations of motion, each a small compiled kernel (inlined into ``rhs``).

Each kernel is one physical law in closed form, testable alone (tests/unit/twin/
test_model_kernels.py): the inputs of a segment, the mesh geometry of the classic and of the
dynamic model (Eq. 1-3, 25-27), the time-varying mesh stiffness (Eq. 7-13), the mesh force
with backlash and its generalised forces (Appendix B), the pinion's support (Eq. 20-23 or
Eq. 30), the mass-eccentricity terms (Eq. 28-29) and the solution of the arrowhead mass matrix.
``twin.model.rhs`` composes them; see twin/model.py for the coordinates and the choices.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import numba_cache  # noqa: F401  (first: see twin/numba_cache.py)
from .bearing import ball_bearing_force_cs
from .layout import (
    ACOEF,
    ALPHA0,
    B0,
    BCOEF,
    BCOS,
    BSIN,
    CAGE,
    CLASSIC,
    CXG,
    CXP,
    CYG,
    CYP,
    DFORM,
    EA,
    FLANK_BACK,
    FLANK_DRIVE,
    FLANK_NONE,
    FORM_MID_BACKLASH,
    GTIP,
    GX,
    GY,
    HERTZC,
    IDUG,
    IDUP,
    IMG,
    IMP,
    INV0,
    IRBG,
    IRBP,
    KB,
    KIND,
    KXG,
    KXPL,
    KYG,
    KYPL,
    L0,
    MG,
    MP,
    NB,
    RBG,
    RBP,
    RHOG,
    RHOP,
    SEG_H,
    SEG_PHI0,
    SEG_TIN0,
    SEG_TIN1,
    SEG_TL0,
    SEG_TL1,
    SEG_W0,
    SEG_W1,
    UEND,
    UGMIN,
    UPMIN,
    ZG,
    ZP,
)
from .meshing import pair_stiffness

AUTO_FLANK = 2
"""``flank`` argument of ``rhs`` and :func:`mesh_force`: choose the flank from the state."""


@njit(cache=True, error_model="numpy")
def segment_inputs(tau: float, seg: np.ndarray) -> tuple[float, float, float, float, float]:
    """phi, omega, omega', T_in, T_load at time tau into the segment (linear interpolation)."""
    h = seg[SEG_H]
    if h > 0.0:
        r = tau / h
        wdot = (seg[SEG_W1] - seg[SEG_W0]) / h
    else:
        r = 0.0
        wdot = 0.0
    w = seg[SEG_W0] + (seg[SEG_W1] - seg[SEG_W0]) * r
    phi = seg[SEG_PHI0] + seg[SEG_W0] * tau + 0.5 * wdot * tau * tau
    t_in = seg[SEG_TIN0] + (seg[SEG_TIN1] - seg[SEG_TIN0]) * r
    t_load = seg[SEG_TL0] + (seg[SEG_TL1] - seg[SEG_TL0]) * r
    return phi, w, wdot, t_in, t_load


@njit(cache=True, inline="always", error_model="numpy")
def small_atan2(y: float, x: float) -> float:
    """atan2(y, x), by its odd series while |y/x| < 0.01 (the centre line turns by
    milliradians): the first neglected term, t^11 / 11, is below 1e-22 of the result, so
    this is atan2 to the last bit that matters, at a fraction of its cost."""
    if x > 0.0:
        t = y / x
        if -0.01 < t < 0.01:
            t2 = t * t
            return t * (1.0 - t2 * (1.0 / 3.0 - t2 * (0.2 - t2 * (1.0 / 7.0 - t2 / 9.0))))
    return math.atan2(y, x)


MAX_PAIRS_IN_CONTACT = 4
"""More tooth pairs than a spur mesh can have in contact at once (contact ratio < 2.5)."""
PAIR_INDEX_BOUND = 2.0**50
"""Largest |pair index| taken from a phase; a float beyond it (or NaN) is no phase at all."""


@njit(cache=True, inline="always", error_model="numpy")
def pair_range(a_lo: float, a_hi: float) -> tuple[int, int]:
    """The pairs j_lo..j_hi whose indices lie in [a_lo, a_hi], at most
    ``MAX_PAIRS_IN_CONTACT``; none, (0, -1), for a NaN or an index beyond
    ``PAIR_INDEX_BOUND``. The bounds are checked on the floats: converting one beyond the
    integers is undefined in LLVM, and a state thrown metres off by an unstable step (a lighter
    gearbox at the twin's 100 us) made the pair loop run for 2^63 iterations, hanging the
    twin where no signal reaches it."""
    if not (-PAIR_INDEX_BOUND < a_lo < PAIR_INDEX_BOUND
            and -PAIR_INDEX_BOUND < a_hi < PAIR_INDEX_BOUND):
        return 0, -1
    j_lo = int(math.ceil(a_lo))
    j_hi = int(math.floor(a_hi))
    if j_hi - j_lo >= MAX_PAIRS_IN_CONTACT:
        j_hi = j_lo + MAX_PAIRS_IN_CONTACT - 1
    return j_lo, j_hi


@njit(cache=True, error_model="numpy")
def contact_set(v_in: float, v_out: float, z_p: float) -> tuple[int, int]:
    """Indices j_lo..j_hi of the tooth pairs in contact for the phases of ``contact_phases``."""
    pitch = 2.0 * math.pi / z_p
    return pair_range(v_out / pitch, v_in / pitch)


@njit(cache=True, inline="always", error_model="numpy")
def static_transmission_error(phi: float, w: float, P: np.ndarray) -> tuple[float, float]:
    """e = e_a sin(z_p phi) and its rate (Eq. 26, on the nominal angle z_p omega t)."""
    zp = P[ZP]
    return P[EA] * math.sin(zp * phi), P[EA] * zp * w * math.cos(zp * phi)


@njit(cache=True, inline="always", error_model="numpy")
def mesh_geometry_classic(y: np.ndarray, phi: float, w: float, e: float, P: np.ndarray):
    """The classic model's mesh (Eq. 30): alpha_0, beta = 0, L_0 and b_0 held fixed.

    Returns
    -------
    tuple
        (L, beta, alpha, L sin(alpha), b_t, delta, U, d delta/dq (4), d b_t/dq (4),
        phase-in rate, phase-out rate) with q = (x_p, y_p, x_g, y_g); U is the roll angle of
        pair 0, here from the nominal rotation only.
    """
    alpha0 = P[ALPHA0]
    l = P[L0]
    sg = math.sin(alpha0)
    cg = math.cos(alpha0)
    delta = (y[0] - y[2]) * sg + (y[1] - y[3]) * cg - e + y[4]
    big_u = phi + alpha0 + P[INV0]
    return (l, 0.0, alpha0, l * math.sin(alpha0), P[B0], delta, big_u,
            sg, cg, -sg, -cg, 0.0, 0.0, 0.0, 0.0, w, w)


@njit(cache=True, inline="always", error_model="numpy")
def centre_line(xp: float, yp: float, xg: float, yg: float, l0: float):
    """The line from the pinion's to the gear's centre (Eq. 1-2).

    Returns (L, 1/L, beta, cos beta, sin beta, X, Y) with X = L_0 + x_g - x_p, Y = y_g - y_p.
    """
    big_x = l0 + xg - xp
    big_y = yg - yp
    l = math.sqrt(big_x * big_x + big_y * big_y)
    inv_l = 1.0 / l
    return l, inv_l, small_atan2(big_y, big_x), big_x * inv_l, big_y * inv_l, big_x, big_y


@njit(cache=True, inline="always", error_model="numpy")
def operating_pressure_angle(inv_l: float, base_radius_sum: float):
    """alpha from cos(alpha) = (r_bp + r_bg) / L (Eq. 3): (alpha, cos, sin, tan, d alpha/dL)."""
    c_al = min(base_radius_sum * inv_l, 1.0)
    s_al = math.sqrt(1.0 - c_al * c_al)
    tan_al = s_al / c_al
    dal_dl = inv_l / tan_al if s_al > 0.0 else 0.0
    return math.acos(c_al), c_al, s_al, tan_al, dal_dl


@njit(cache=True, inline="always", error_model="numpy")
def dynamic_half_backlash(alpha: float, tan_al: float, dal_dl: float, b0: float,
                          base_radius_sum: float, inv_alpha0: float) -> tuple[float, float]:
    """b_t = b_0 + (r_bp + r_bg)(inv alpha - inv alpha_0) and d b_t/dL (Eq. 27)."""
    b_t = b0 + base_radius_sum * (tan_al - alpha - inv_alpha0)
    return b_t, base_radius_sum * tan_al * tan_al * dal_dl


@njit(cache=True, inline="always", error_model="numpy")
def mesh_geometry_dynamic(y: np.ndarray, phi: float, w: float, e: float, P: np.ndarray):
    """The dynamic model's mesh: centre line, alpha, b_t and delta from the state.

    Returns the tuple of :func:`mesh_geometry_classic`. The deflection is measured from mid
    backlash (delta = s - (r_bp + r_bg) beta - e) or, with ``deflection_form`` = eq25, as
    Eq. 25 prints it; d delta/dq includes Appendix B's dependence of alpha and beta on the
    centres, so that the mesh force is conservative for a frozen stiffness.
    """
    xp, yp, xg, yg, s = y[0], y[1], y[2], y[3], y[4]
    rbp = P[RBP]
    rsum = rbp + P[RBG]
    l, inv_l, beta, c_be, s_be, big_x, big_y = centre_line(xp, yp, xg, yg, P[L0])
    alpha, c_al, s_al, tan_al, dal_dl = operating_pressure_angle(inv_l, rsum)
    sg = s_al * c_be - c_al * s_be  # gamma = alpha - beta
    cg = c_al * c_be + s_al * s_be
    inv_l2 = inv_l * inv_l
    # dL/dq and dbeta/dq for q = x_p, y_p, x_g, y_g (Eq. 1-2)
    db_xp, db_yp = big_y * inv_l2, -big_x * inv_l2
    db_xg, db_yg = -big_y * inv_l2, big_x * inv_l2
    if P[DFORM] == FORM_MID_BACKLASH:
        # only the turn of the centre line enters (a pure separation opens both flanks
        # through b_t instead)
        delta = s - rsum * beta - e
        ddx_p, ddy_p = -rsum * db_xp, -rsum * db_yp
        ddx_g, ddy_g = -rsum * db_xg, -rsum * db_yg
    else:
        dxp_ = xp - xg
        dyp_ = yp - yg
        delta = dxp_ * sg + dyp_ * cg - e + s
        g_trans = dxp_ * cg - dyp_ * sg  # d(delta)/d(gamma), Appendix B
        ddx_p = sg + g_trans * (dal_dl * -c_be - db_xp)
        ddy_p = cg + g_trans * (dal_dl * -s_be - db_yp)
        ddx_g = -sg + g_trans * (dal_dl * c_be - db_xg)
        ddy_g = -cg + g_trans * (dal_dl * s_be - db_yg)
    b_t, dbt = dynamic_half_backlash(alpha, tan_al, dal_dl, P[B0], rsum, P[INV0])
    big_u = phi + P[ACOEF] * s + alpha - beta + P[INV0]
    # rates of the contact phases U - u_end and U - u_start (the stepper's switching times)
    rel_vx = y[7] - y[5]
    rel_vy = y[8] - y[6]
    ldot = c_be * rel_vx + s_be * rel_vy
    betadot = (c_be * rel_vy - s_be * rel_vx) * inv_l
    udot = w + P[ACOEF] * y[9] + ldot * dal_dl - betadot
    rate_in = udot - ldot / (rbp * s_al) if s_al > 0.0 else udot
    return (l, beta, alpha, l * s_al, b_t, delta, big_u, ddx_p, ddy_p, ddx_g, ddy_g,
            -dbt * c_be, -dbt * s_be, dbt * c_be, dbt * s_be, rate_in, udot)


@njit(cache=True, inline="always", error_model="numpy")
def contact_accelerations(y: np.ndarray, dy: np.ndarray, phi: float, w: float, wdot: float,
                          P: np.ndarray) -> tuple[float, float, float, float]:
    """Second time derivatives of the contact phases and flank penetrations (the rates of
    the rates ``mesh_geometry_*`` report), from the state and its rate ``dy``.

    They let the stepper predict a switching instant to second order: linearly, its error
    is half the phase's acceleration times the step squared, and over that miss the
    step integrates the wrong mesh stiffness; a velocity error of order h^2 at every switch
    made the whole stepper second order only. Kept: the speed's rate, the mesh coordinate's
    acceleration (the mesh vibration), the static transmission error's (z_p omega)^2 e and
    the centre line's stretch and turn (polar accelerations of the relative centre
    position). Neglected: terms in the square of the centre line's stretch rate (a few
    micrometres per second squared against 1e3-1e4 rad/s^2) and the speed's rate in e''.
    Returns (phase_in'', phase_out'', drive penetration'', back penetration'').
    """
    zp = P[ZP]
    e_dd = -P[EA] * (zp * w) ** 2 * math.sin(zp * phi)
    s_dd = dy[9]
    ax = dy[7] - dy[5]
    ay = dy[8] - dy[6]
    if P[KIND] == CLASSIC:
        alpha0 = P[ALPHA0]
        d_dd = -ax * math.sin(alpha0) - ay * math.cos(alpha0) - e_dd + s_dd
        return wdot, wdot, d_dd, -d_dd
    l, inv_l, _, c_be, s_be, _, _ = centre_line(y[0], y[1], y[2], y[3], P[L0])
    vx, vy = y[7] - y[5], y[8] - y[6]
    ldot = c_be * vx + s_be * vy
    betadot = (c_be * vy - s_be * vx) * inv_l
    l_dd = c_be * ax + s_be * ay + l * betadot * betadot
    beta_dd = (c_be * ay - s_be * ax - 2.0 * ldot * betadot) * inv_l
    rsum = P[RBP] + P[RBG]
    c_al = min(rsum * inv_l, 1.0)
    s_al = math.sqrt(1.0 - c_al * c_al)
    if s_al <= 0.0:
        return wdot, wdot, 0.0, 0.0
    dal_dl = inv_l * c_al / s_al
    u_dd = wdot + P[ACOEF] * s_dd + dal_dl * l_dd - beta_dd
    if P[DFORM] == FORM_MID_BACKLASH:
        d_dd = s_dd - rsum * beta_dd - e_dd
    else:
        sg = s_al * c_be - c_al * s_be
        cg = c_al * c_be + s_al * s_be
        d_dd = -ax * sg - ay * cg - e_dd + s_dd
    b_dd = rsum * (s_al / c_al) ** 2 * dal_dl * l_dd
    return u_dd - l_dd / (P[RBP] * s_al), u_dd, d_dd - b_dd, -(d_dd + b_dd)


@njit(cache=True, inline="always", error_model="numpy")
def mesh_stiffness(big_u: float, l_sin_al: float, P: np.ndarray, comp_p: np.ndarray,
                   comp_g: np.ndarray, j_lo: int, j_hi: int, auto_set: bool):
    """Time-varying mesh stiffness: the pairs in contact in parallel (Eq. 13).

    Contact runs on the pinion's roll angle from the gear's tip circle (Eq. 8, with the
    constant sqrt(r_ag^2 - r_bg^2)) to the pinion's tip (Eq. 10); pair j has the roll angle
    U - 2 pi j / z_p and the gear's follows from Eq. 7. With ``auto_set`` the pairs follow
    from U, otherwise j_lo..j_hi are used. Returns (k_m, j_lo, j_hi, u_start).
    """
    rbp = P[RBP]
    u_lo = (l_sin_al - P[GTIP]) * P[IRBP]
    pitch = 2.0 * math.pi / P[ZP]
    if auto_set:
        j_lo, j_hi = pair_range((big_u - P[UEND]) / pitch, (big_u - u_lo) / pitch)
    elif j_hi - j_lo >= MAX_PAIRS_IN_CONTACT:
        j_hi = j_lo + MAX_PAIRS_IN_CONTACT - 1
    k_m = 0.0
    for j in range(j_lo, j_hi + 1):
        u_p = big_u - j * pitch
        u_g = (l_sin_al - rbp * u_p) * P[IRBG]  # Eq. 7
        k_m += pair_stiffness(u_p, u_g, P[HERTZC], comp_p, P[UPMIN], P[IDUP], comp_g,
                              P[UGMIN], P[IDUG])
    return k_m, j_lo, j_hi, u_lo


@njit(cache=True, inline="always", error_model="numpy")
def mesh_force(delta: float, delta_dot: float, b_t: float, b_dot: float, k_m: float,
               c_m: float, flank: int) -> tuple[float, int]:
    """Mesh force with backlash (Appendix B's three cases) and the flank in contact.

    Drive flank (1): k_m (delta - b_t) + c_m (delta' - b_t'); back flank (-1):
    k_m (delta + b_t) + c_m (delta' + b_t'); in the backlash (0): none. ``flank`` =
    AUTO_FLANK chooses the flank from delta and b_t.
    """
    if flank == AUTO_FLANK:
        if delta > b_t:
            flank = FLANK_DRIVE
        elif delta < -b_t:
            flank = FLANK_BACK
        else:
            flank = FLANK_NONE
    if flank == FLANK_DRIVE:
        return k_m * (delta - b_t) + c_m * (delta_dot - b_dot), flank
    if flank == FLANK_BACK:
        return k_m * (delta + b_t) + c_m * (delta_dot + b_dot), flank
    return 0.0, flank


@njit(cache=True, inline="always", error_model="numpy")
def linear_support_force(x: float, y: float, kx: float, ky: float) -> tuple[float, float]:
    """Restoring force of a linear spring support (Eq. 30)."""
    return -kx * x, -ky * y


@njit(cache=True, inline="always", error_model="numpy")
def pinion_support_force(xp: float, yp: float, phi: float, clearance: float, P: np.ndarray,
                         classic: bool) -> tuple[float, float]:
    """The driving bearing: ball bearing with clearance (Eq. 20-23) or, classic, a spring."""
    if classic:
        return linear_support_force(xp, yp, P[KXPL], P[KYPL])
    return ball_bearing_force_cs(xp, yp, clearance, P[KB], int(P[NB]), P[CAGE] * phi,
                                 P[BCOS], P[BSIN])


@njit(cache=True, inline="always", error_model="numpy")
def eccentric_kinematics(phi: float, w: float, wdot: float, s: float, vs: float,
                         P: np.ndarray):
    """Total angles' sines and cosines, and rates, of both gears (Eq. 28-29).

    Returns (sin phi_p, cos phi_p, sin phi_g, cos phi_g, w_p, w_g, w_g'), with
    phi_p = phi + a s and phi_g = phi z_p / z_g + b s; the trigonometry is skipped for a gear
    without eccentricity (its terms vanish).
    """
    ratio = P[ZP] / P[ZG]
    w_p = w + P[ACOEF] * vs
    w_g = w * ratio + P[BCOEF] * vs
    if P[RHOP] != 0.0:
        phi_p = phi + P[ACOEF] * s
        sp, cp = math.sin(phi_p), math.cos(phi_p)
    else:
        sp, cp = 0.0, 1.0
    if P[RHOG] != 0.0:
        phi_g = phi * ratio + P[BCOEF] * s
        sgg, cgg = math.sin(phi_g), math.cos(phi_g)
    else:
        sgg, cgg = 0.0, 1.0
    return sp, cp, sgg, cgg, w_p, w_g, wdot * ratio


@njit(cache=True, inline="always", error_model="numpy")
def eccentric_forces(sp: float, cp: float, sgg: float, cgg: float, w_p: float, w_g: float,
                     wdot: float, wdot_g: float, P: np.ndarray):
    """Inertial forces of the offset centres of mass on x_p, y_p, x_g, y_g (Eq. 28).

    m rho (w^2 cos + sin w') along x and m rho (w^2 sin - cos w') along y for the pinion; the
    gear turns the other way, so its offset lies at (cos phi_g, -sin phi_g).
    """
    mrp = P[MP] * P[RHOP]
    mrg = P[MG] * P[RHOG]
    return (mrp * (w_p * w_p * cp + sp * wdot), mrp * (w_p * w_p * sp - cp * wdot),
            mrg * (w_g * w_g * cgg + sgg * wdot_g), mrg * (-w_g * w_g * sgg + cgg * wdot_g))


@njit(cache=True, inline="always", error_model="numpy")
def gravity_torques(sp: float, cp: float, sgg: float, cgg: float,
                    P: np.ndarray) -> tuple[float, float]:
    """Torques of gravity about each centre on the offset centres of mass (Eq. 28)."""
    gx, gy = P[GX], P[GY]
    return (P[MP] * P[RHOP] * (cp * gy - sp * gx), -P[MG] * P[RHOG] * (cgg * gy + sgg * gx))


@njit(cache=True, inline="always", error_model="numpy")
def solve_accelerations(f0: float, f1: float, f2: float, f3: float, f_s: float, d_s: float,
                        sp: float, cp: float, sgg: float, cgg: float, P: np.ndarray,
                        dy: np.ndarray) -> None:
    """Accelerations of the mass matrix into dy[5:10]: diagonal, or arrowhead (eccentricity).

    With eccentric gears the translations couple only with s; the Schur complement on s
    solves the system exactly.
    """
    inv_mp, inv_mg = P[IMP], P[IMG]
    rho_p, rho_g = P[RHOP], P[RHOG]
    if rho_p == 0.0 and rho_g == 0.0:
        s_acc = f_s / d_s
        dy[5] = f0 * inv_mp
        dy[6] = f1 * inv_mp
        dy[7] = f2 * inv_mg
        dy[8] = f3 * inv_mg
    else:
        mp, mg, a, b = P[MP], P[MG], P[ACOEF], P[BCOEF]
        c0 = -mp * rho_p * a * sp
        c1 = mp * rho_p * a * cp
        c2 = -mg * rho_g * b * sgg
        c3 = -mg * rho_g * b * cgg
        num = f_s - (c0 * f0 + c1 * f1) * inv_mp - (c2 * f2 + c3 * f3) * inv_mg
        den = d_s - (c0 * c0 + c1 * c1) * inv_mp - (c2 * c2 + c3 * c3) * inv_mg
        s_acc = num / den
        dy[5] = (f0 - c0 * s_acc) * inv_mp
        dy[6] = (f1 - c1 * s_acc) * inv_mp
        dy[7] = (f2 - c2 * s_acc) * inv_mg
        dy[8] = (f3 - c3 * s_acc) * inv_mg
    dy[9] = s_acc


@njit(cache=True, inline="always", error_model="numpy")
def frame_forces(y: np.ndarray, q_xp: float, q_yp: float, q_xg: float, q_yg: float,
                 fbx: float, fby: float, ecc: tuple, P: np.ndarray):
    """The translational forces: mesh, supports, damping, weight and eccentricity (Eq. 28)."""
    mp, mg = P[MP], P[MG]
    gx, gy = P[GX], P[GY]
    f0 = q_xp + fbx - P[CXP] * y[5] + mp * gx + ecc[0]
    f1 = q_yp + fby - P[CYP] * y[6] + mp * gy + ecc[1]
    f2 = q_xg - P[KXG] * y[2] - P[CXG] * y[7] + mg * gx + ecc[2]
    f3 = q_yg - P[KYG] * y[3] - P[CYG] * y[8] + mg * gy + ecc[3]
    return f0, f1, f2, f3
