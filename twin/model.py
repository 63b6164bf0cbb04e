"""Equations of motion of the gear-bearing system (Song et al. 2025, Eq. 24-30, Appendix B).

Coordinates. The paper's six coordinates are q = (x_p, y_p, theta_p, x_g, y_g, theta_g)
(Eq. 24). With the nominal rotation prescribed by the speed stream, the free rigid-body
rotation is not integrated: any mean imbalance of the incoming torques would otherwise make the
angles drift without bound. The two angles are split (mass-orthogonally) into the rigid mode psi
and the mesh-line coordinate s = r_bp theta_p - r_bg theta_g:

    theta_p = a s + r_bg psi,   theta_g = b s + r_bp psi,
    a = J_g r_bp / D,  b = -J_p r_bg / D,  D = J_g r_bp^2 + J_p r_bg^2,

so that a r_bp - b r_bg = 1 and the kinetic energy has no s-psi cross term; psi follows the
nominal rotation phi(t) (psi = phi / r_bg) and the vibration angles are theta_p = a s,
theta_g = b s. Without mass eccentricity the s equation is exactly the classic relative
torsional equation m_e s'' = a T_p - b T_g - F_m with m_e the equivalent mass of Appendix B.

State vector y (10): x_p, y_p, x_g, y_g, s and their rates (m, m/s).

Inputs over a segment of duration H (``seg``): the nominal pinion angle phi at its start,
speed (rad/s) and both torques at its start and end, interpolated linearly inside it (speed
linear, angle its integral).

Mesh force (Appendix B): with the dynamic transmission error delta and the dynamic half
backlash b_t (Eq. 27), the penetration is delta - b_t on the drive side and -(delta + b_t) on
the back side; F = k_m p + c_m p' there and 0 in the gap. The generalised forces are -F dp/dq,
including the dependence of alpha, beta and b_t on the centres (Appendix B's delta_d,q and
b_t,q terms), so that the mesh force is conservative for a frozen stiffness.

Which delta: Eq. 25 projects the whole relative displacement of the centres on the line of
action, (x_p - x_g) sin(alpha - beta) + (y_p - y_g) cos(alpha - beta) + s - e. Its radial
part is the same separation that Eq. 27 turns into backlash, so Eq. 25 and Eq. 27 together
count it twice on the drive flank (the separating force becomes 2 F sin(alpha), and Newton's
third law fails for the contact force) and cancel it on the back flank. For rigid involutes
the deflection measured from the middle of the backlash is exactly
delta = s - (r_bp + r_bg) beta - e: the rotation of the gears relative to the turning centre
line; a pure separation opens both flanks through b_t alone. That is the default
(``GearPair.mesh_deflection_form = "mid_backlash"``); the printed form is kept as
``"eq25_as_printed"``. To first order both agree on the drive flank at the standard centre
distance, which is the classic model's linearisation.

The classic model (Eq. 30) keeps alpha = alpha_0, beta = 0, L = L_0 and b = b_0, evaluates the
TVMS at the standard centre distance from the nominal rotation only, and replaces the ball
bearing with a linear spring: the ball bearing's secant stiffness at the static mesh load with
zero clearance, so that the classic pinion sits where a clearance-free ball bearing would.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import (
    meshing,
    numba_cache,  # noqa: F401  (first: see twin/numba_cache.py)
)
from .bearing import static_deflection_m
from .layout import (  # noqa: F401  (re-exported: the packed layouts' indices)
    A_ALPHA,
    A_B,
    A_BETA,
    A_DTE,
    A_EPS,
    A_F,
    A_FLANK,
    A_JLO,
    A_K,
    A_L,
    A_NPAIRS,
    A_PB,
    A_PBR,
    A_PD,
    A_PDR,
    A_RIN,
    A_ROUT,
    A_VIN,
    A_VOUT,
    ACC_NAMES,
    ACOEF,
    ALPHA0,
    AUX_NAMES,
    B0,
    BCOEF,
    BCOS,
    BSIN,
    CAGE,
    CLASSIC,
    CM,
    CXG,
    CXP,
    CYG,
    CYP,
    DEFLECTION_FORM_CODES,
    DFORM,
    DYNAMIC,
    EA,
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
    JG,
    JP,
    KB,
    KIND,
    KXG,
    KXPL,
    KYG,
    KYPL,
    L0,
    MG,
    MODEL_KINDS,
    MP,
    N_AUX,
    N_STATE,
    NB,
    NPARAM,
    NSEG,
    RAG,
    RAP,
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
    STATE_NAMES,
    UEND,
    UGMAX,
    UGMIN,
    UPMAX,
    UPMIN,
    ZG,
    ZP,
    make_segments,
)
from .meshing import involute, roll_end
from .params import ModelKind, Solver, SystemParams
from .rhs_kernels import (  # noqa: F401  (contact_set, segment_inputs, small_atan2: re-exported)
    AUTO_FLANK,
    contact_set,
    eccentric_forces,
    eccentric_kinematics,
    frame_forces,
    gravity_torques,
    mesh_force,
    mesh_geometry_classic,
    mesh_geometry_dynamic,
    mesh_stiffness,
    pinion_support_force,
    segment_inputs,
    small_atan2,
    solve_accelerations,
    static_transmission_error,
)
from .stiffness import hertz_stiffness_N_per_m, tooth_compliance_curve


@njit(cache=True, error_model="numpy")
def rhs(tau: float, y: np.ndarray, seg: np.ndarray, P: np.ndarray, comp_p: np.ndarray,
        comp_g: np.ndarray, clearance: float, j_lo: int, j_hi: int, auto_set: bool,
        flank: int, dy: np.ndarray, aux: np.ndarray) -> None:
    """dy/dt of the reduced 6-DOF equations (Eq. 28 / Eq. 30); derived outputs into ``aux``.

    With ``auto_set`` the tooth pairs in contact follow from the state; otherwise pairs
    j_lo..j_hi are used. With ``flank`` = AUTO_FLANK the flank in contact (Appendix B's three
    cases) follows from the state; otherwise 1, 0 or -1 is used. The stepper freezes both
    inside a step so that the right-hand side is smooth there, and cuts steps where they
    change. The physics is in twin/rhs_kernels.py; this composes it.
    """
    phi, w, wdot, t_in, t_load = segment_inputs(tau, seg)
    classic = P[KIND] == CLASSIC
    e, edot = static_transmission_error(phi, w, P)
    if classic:
        (l, beta, alpha, l_sin_al, b_t, delta, big_u, ddx_p, ddy_p, ddx_g, ddy_g, dbx_p, dby_p,
         dbx_g, dby_g, rate_in, rate_out) = mesh_geometry_classic(y, phi, w, e, P)
    else:
        (l, beta, alpha, l_sin_al, b_t, delta, big_u, ddx_p, ddy_p, ddx_g, ddy_g, dbx_p, dby_p,
         dbx_g, dby_g, rate_in, rate_out) = mesh_geometry_dynamic(y, phi, w, e, P)
    delta_dot = ddx_p * y[5] + ddy_p * y[6] + ddx_g * y[7] + ddy_g * y[8] - edot + y[9]
    b_dot = dbx_p * y[5] + dby_p * y[6] + dbx_g * y[7] + dby_g * y[8]

    k_m, j_lo, j_hi, u_lo = mesh_stiffness(big_u, l_sin_al, P, comp_p, comp_g, j_lo, j_hi,
                                           auto_set)
    f_m, flank = mesh_force(delta, delta_dot, b_t, b_dot, k_m, P[CM], flank)
    # generalised forces -F dp/dq of the penetration p = +-(delta -+ b_t)
    side = float(flank)
    q_xp = -f_m * (ddx_p - side * dbx_p)
    q_yp = -f_m * (ddy_p - side * dby_p)
    q_xg = -f_m * (ddx_g - side * dbx_g)
    q_yg = -f_m * (ddy_g - side * dby_g)
    fbx, fby = pinion_support_force(y[0], y[1], phi, clearance, P, classic)

    sp, cp, sgg, cgg, w_p, w_g, wdot_g = eccentric_kinematics(phi, w, wdot, y[4], y[9], P)
    ecc = eccentric_forces(sp, cp, sgg, cgg, w_p, w_g, wdot, wdot_g, P)
    tau_gp, tau_gg = gravity_torques(sp, cp, sgg, cgg, P)
    f0, f1, f2, f3 = frame_forces(y, q_xp, q_yp, q_xg, q_yg, fbx, fby, ecc, P)
    # the s equation: torques through a and b, minus the mesh force and the nominal inertia
    a, b = P[ACOEF], P[BCOEF]
    jp_e = P[JP] + P[MP] * P[RHOP] * P[RHOP]
    jg_e = P[JG] + P[MG] * P[RHOG] * P[RHOG]
    f_s = (a * (t_in + tau_gp) + b * (-t_load + tau_gg) - f_m
           - a * jp_e * wdot - b * jg_e * wdot_g)
    d_s = a * a * jp_e + b * b * jg_e
    dy[0] = y[5]
    dy[1] = y[6]
    dy[2] = y[7]
    dy[3] = y[8]
    dy[4] = y[9]
    solve_accelerations(f0, f1, f2, f3, f_s, d_s, sp, cp, sgg, cgg, P, dy)

    if aux.shape[0] >= N_AUX:
        zp = P[ZP]
        aux[A_L] = l
        aux[A_BETA] = beta
        aux[A_ALPHA] = alpha
        aux[A_EPS] = (P[UEND] - u_lo) * zp / (2.0 * math.pi)
        aux[A_B] = b_t
        aux[A_DTE] = delta
        aux[A_K] = k_m
        aux[A_F] = f_m
        aux[A_NPAIRS] = j_hi - j_lo + 1
        aux[A_JLO] = j_lo
        aux[A_VIN] = big_u - u_lo
        aux[A_VOUT] = big_u - P[UEND]
        aux[A_RIN] = rate_in
        aux[A_ROUT] = rate_out
        aux[A_FLANK] = flank
        aux[A_PD] = delta - b_t
        aux[A_PDR] = delta_dot - b_dot
        aux[A_PB] = -(delta + b_t)
        aux[A_PBR] = -(delta_dot + b_dot)


@dataclass(frozen=True)
class Model:
    """A compiled gear-bearing model: packed constants and the two tooth-compliance tables.

    Built by :func:`build_model`; ``P`` follows ``twin.layout.PARAMS``.
    """

    params: SystemParams
    kind: str
    P: np.ndarray = field(repr=False)
    comp_p: np.ndarray = field(repr=False)
    comp_g: np.ndarray = field(repr=False)
    mean_mesh_stiffness_N_per_m: float
    pinion_linear_stiffness_N_per_m: float
    solver: Solver = field(default_factory=Solver)
    """The numerics it was built with (tables, quadrature) and steps by default."""

    @property
    def clearance_m(self) -> float:
        return self.params.bearing.clearance_m

    def derivative(self, tau: float, y: np.ndarray, seg: np.ndarray,
                   clearance_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """dy/dt and the derived outputs at one instant (contact from the state).

        Parameters
        ----------
        tau : float
            Time into the segment, s.
        y : array_like
            The state (N_STATE,).
        seg : numpy.ndarray
            The input segment (NSEG,), e.g. from :meth:`constant_segment`.
        clearance_m : float, optional
            Bearing clearance instead of the model's.

        Returns
        -------
        dy : numpy.ndarray
            The state's rate (N_STATE,); dy[5:9] are the gear-centre accelerations.
        aux : numpy.ndarray
            The derived outputs (N_AUX,), named by ``AUX_NAMES``.
        """
        dy = np.empty(N_STATE)
        aux = np.empty(N_AUX)
        c = self.clearance_m if clearance_m is None else clearance_m
        rhs(tau, np.ascontiguousarray(y, dtype=np.float64), seg, self.P, self.comp_p,
            self.comp_g, c, 0, -1, True, AUTO_FLANK, dy, aux)
        return dy, aux

    def constant_segment(self, duration_s: float, phi0: float = 0.0,
                         speed_rad_s: float | None = None, input_torque_Nm: float | None = None,
                         load_torque_Nm: float | None = None) -> np.ndarray:
        """A segment with constant speed and torques (defaults: the parameter set's means)."""
        loads = self.params.loads
        w = loads.speed_rpm * math.pi / 30.0 if speed_rad_s is None else speed_rad_s
        tin = loads.input_torque_mean_Nm if input_torque_Nm is None else input_torque_Nm
        tl = loads.load_torque_mean_Nm if load_torque_Nm is None else load_torque_Nm
        return make_segments(duration_s, phi0, w, w, tin, tin, tl, tl)[0]


def mean_static_mesh_stiffness(params: SystemParams, comp_p: np.ndarray, comp_g: np.ndarray,
                               u_range: tuple[float, float, float, float],
                               center_distance_m: float | None = None,
                               n: int = 2000) -> tuple[float, np.ndarray, np.ndarray]:
    """Mean TVMS over one mesh cycle at a fixed centre distance; also the curve itself."""
    g = params.gears
    l = g.center_distance0_m if center_distance_m is None else center_distance_m
    phi = np.linspace(0.0, 2.0 * math.pi / g.teeth_pinion, n, endpoint=False)
    k, npairs = meshing.static_tvms(
        phi, l, 0.0, g.base_radius_m("pinion"), g.base_radius_m("gear"),
        g.addendum_radius_m("pinion"), g.addendum_radius_m("gear"), float(g.teeth_pinion),
        g.pressure_angle0_rad, 1.0 / hertz_stiffness_N_per_m(g), comp_p, u_range[0],
        u_range[1], comp_g, u_range[2], u_range[3])
    return float(k.mean()), k, npairs


def classic_bearing_stiffness(params: SystemParams) -> float:
    """The classic model's linear bearing (Eq. 30): the ball bearing's secant stiffness under
    the static mesh load of the set's mean torques, with zero clearance (N/m)."""
    g, brg, loads = params.gears, params.bearing, params.loads
    r_bp, r_bg = g.base_radius_m("pinion"), g.base_radius_m("gear")
    jp, jg = g.inertia_pinion_kgm2, g.inertia_gear_kgm2
    d = jg * r_bp**2 + jp * r_bg**2
    f_static = (jg * r_bp * loads.input_torque_mean_Nm
                + jp * r_bg * loads.load_torque_mean_Nm) / d
    # the mesh pushes the pinion along -n = -(sin alpha_0, cos alpha_0)
    load_dir = math.atan2(-math.cos(g.pressure_angle0_rad), -math.sin(g.pressure_angle0_rad))
    defl = static_deflection_m(dataclasses.replace(brg, clearance_m=0.0), abs(f_static),
                               load_dir)
    return abs(f_static) / defl if defl > 0 else brg.hertz_constant_N_per_m1p5 * 1e-3


def build_model(params: SystemParams, kind: ModelKind = "dynamic", *,
                solver: Solver | None = None) -> Model:
    """Pack the parameters and the stiffness tables for the compiled right-hand side.

    Parameters
    ----------
    params : SystemParams
        The physical parameter set (e.g. :func:`twin.parameter_sets.song2025`).
    kind : {"dynamic", "classic"}
        The paper's dynamic model (Eq. 28) or the classic one (Eq. 30).
    solver : Solver, optional
        Numerics: stiffness-table points, quadrature nodes and the default RK4 step.

    Returns
    -------
    Model
    """
    if kind not in MODEL_KINDS:
        raise ValueError(f"model kind {kind!r} is not one of {sorted(MODEL_KINDS)}")
    solver = Solver() if solver is None else solver
    g, brg, sup, loads = params.gears, params.bearing, params.driven_support, params.loads
    n_tab, n_quad = solver.stiffness_table_points, solver.quadrature_nodes
    curve_p = tooth_compliance_curve(g, "pinion", n_tab, n_quad)
    curve_g = tooth_compliance_curve(g, "gear", n_tab, n_quad)
    comp_p = np.ascontiguousarray(curve_p.compliance_m_per_N, dtype=np.float64)
    comp_g = np.ascontiguousarray(curve_g.compliance_m_per_N, dtype=np.float64)
    u_range = (curve_p.u_min, curve_p.u_max, curve_g.u_min, curve_g.u_max)
    k_mean, _, _ = mean_static_mesh_stiffness(params, comp_p, comp_g, u_range)

    r_bp, r_bg = g.base_radius_m("pinion"), g.base_radius_m("gear")
    jp, jg = g.inertia_pinion_kgm2, g.inertia_gear_kgm2
    d = jg * r_bp**2 + jp * r_bg**2
    grav_dir = math.radians(loads.gravity_direction_deg)

    k_lin = classic_bearing_stiffness(params)

    P = np.zeros(NPARAM)
    P[KIND] = MODEL_KINDS[kind]
    P[L0] = g.center_distance0_m
    P[RBP], P[RBG] = r_bp, r_bg
    P[RAP], P[RAG] = g.addendum_radius_m("pinion"), g.addendum_radius_m("gear")
    P[ZP], P[ZG] = g.teeth_pinion, g.teeth_gear
    P[ALPHA0] = g.pressure_angle0_rad
    P[B0] = g.half_backlash0_m
    P[INV0] = involute(g.pressure_angle0_rad)
    r_ag = g.addendum_radius_m("gear")
    P[GTIP] = math.sqrt(r_ag**2 - r_bg**2)
    P[UEND] = roll_end(r_bp, g.addendum_radius_m("pinion"))
    P[DFORM] = DEFLECTION_FORM_CODES[g.mesh_deflection_form]
    P[EA] = g.ste_amplitude_m
    P[MP], P[MG] = g.mass_pinion_kg, g.mass_gear_kg
    P[JP], P[JG] = jp, jg
    P[RHOP], P[RHOG] = g.mass_eccentricity_pinion_m, g.mass_eccentricity_gear_m
    P[ACOEF] = jg * r_bp / d
    P[BCOEF] = -jp * r_bg / d
    P[CM] = 2.0 * g.mesh_damping_ratio * math.sqrt(k_mean * g.equivalent_mass_kg)
    P[HERTZC] = 1.0 / hertz_stiffness_N_per_m(g)
    P[UPMIN], P[UPMAX], P[UGMIN], P[UGMAX] = u_range
    P[IMP], P[IMG] = 1.0 / g.mass_pinion_kg, 1.0 / g.mass_gear_kg
    P[IRBP], P[IRBG] = 1.0 / r_bp, 1.0 / r_bg
    P[IDUP] = meshing.inverse_spacing(comp_p.shape[0], u_range[0], u_range[1])
    P[IDUG] = meshing.inverse_spacing(comp_g.shape[0], u_range[2], u_range[3])
    P[NB] = brg.n_balls
    P[BCOS] = math.cos(2.0 * math.pi / brg.n_balls)
    P[BSIN] = math.sin(2.0 * math.pi / brg.n_balls)
    P[KB] = brg.hertz_constant_N_per_m1p5
    P[CAGE] = brg.cage_speed_ratio
    P[CXP] = P[CYP] = brg.damping_Ns_per_m
    P[KXPL] = P[KYPL] = k_lin
    P[KXG], P[KYG] = sup.stiffness_x_N_per_m, sup.stiffness_y_N_per_m
    P[CXG], P[CYG] = sup.damping_x_Ns_per_m, sup.damping_y_Ns_per_m
    P[GX] = loads.gravity_m_per_s2 * math.cos(grav_dir)
    P[GY] = loads.gravity_m_per_s2 * math.sin(grav_dir)
    return Model(params=params, kind=kind, P=P, comp_p=comp_p, comp_g=comp_g,
                 mean_mesh_stiffness_N_per_m=k_mean, pinion_linear_stiffness_N_per_m=k_lin,
                 solver=solver)

