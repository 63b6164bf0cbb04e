"""The packed records of the compiled model: each layout declared once, as a tuple of names.

numba wants flat float64 arrays, so the model's constants (``P``), an input segment and the
right-hand side's derived outputs (``aux``) travel as arrays. Each is declared here, once, as
an ordered tuple of names; the integer indices the kernels use are looked up from that tuple
by name, so that reordering or inserting a field cannot silently shift another, and a name
that is not declared fails at import. Segments are built by :func:`make_segments` alone.
"""

from __future__ import annotations

import numpy as np


class Layout:
    """An ordered record of named float64 fields (one packed array row).

    Parameters
    ----------
    record : str
        What the record is (for error messages).
    names : tuple of str
        The fields, in storage order.
    """

    def __init__(self, record: str, names: tuple[str, ...]) -> None:
        if len(set(names)) != len(names):
            raise ValueError(f"{record}: duplicate field names")
        self.record = record
        self.names = names
        self.size = len(names)
        self._index = {n: i for i, n in enumerate(names)}
        self.bound: set[str] = set()
        """Names handed out by :meth:`indices`: a test checks that every field is used."""

    def indices(self, *names: str) -> tuple[int, ...] | int:
        """The positions of ``names`` (one int for one name)."""
        try:
            out = tuple(self._index[n] for n in names)
        except KeyError as exc:
            raise KeyError(f"{self.record} has no field {exc.args[0]!r}") from None
        self.bound.update(names)
        return out[0] if len(out) == 1 else out

    def __len__(self) -> int:
        return self.size


# --- an input segment: inputs over one sample period, interpolated linearly inside it ---------
SEGMENT = Layout("segment", (
    "duration_s", "phi0_rad", "speed0_rad_s", "speed1_rad_s", "input_torque0_Nm",
    "input_torque1_Nm", "load_torque0_Nm", "load_torque1_Nm",
))
"""Duration H, the nominal pinion angle at its start, and speed, T_1 and T_2 at both ends."""
SEG_H, SEG_PHI0, SEG_W0, SEG_W1 = SEGMENT.indices(
    "duration_s", "phi0_rad", "speed0_rad_s", "speed1_rad_s")
SEG_TIN0, SEG_TIN1, SEG_TL0, SEG_TL1 = SEGMENT.indices(
    "input_torque0_Nm", "input_torque1_Nm", "load_torque0_Nm", "load_torque1_Nm")
NSEG = SEGMENT.size


def make_segments(duration_s, phi0_rad, speed0_rad_s, speed1_rad_s, input_torque0_Nm,
                  input_torque1_Nm, load_torque0_Nm, load_torque1_Nm) -> np.ndarray:
    """The segment table (n, NSEG) from its fields; scalars and arrays broadcast.

    Parameters
    ----------
    duration_s, phi0_rad : float or array_like
        Duration of each segment and the nominal pinion angle at its start.
    speed0_rad_s, speed1_rad_s : float or array_like
        Pinion speed at the segment's start and end (linear inside).
    input_torque0_Nm, input_torque1_Nm, load_torque0_Nm, load_torque1_Nm : float or array_like
        T_1 and T_2 at the segment's start and end (linear inside).

    Returns
    -------
    numpy.ndarray
        Shape (n, NSEG), C-contiguous float64; n is the broadcast length (1 for scalars).

    Examples
    --------
    >>> make_segments(1e-4, 0.0, 100.0, 100.0, 300.0, 300.0, 300.0, 300.0).shape
    (1, 8)
    """
    cols = np.broadcast_arrays(*(np.atleast_1d(np.asarray(c, dtype=np.float64)) for c in (
        duration_s, phi0_rad, speed0_rad_s, speed1_rad_s, input_torque0_Nm, input_torque1_Nm,
        load_torque0_Nm, load_torque1_Nm)))
    if cols[0].ndim != 1:
        raise ValueError("segment fields must be scalars or 1-D arrays")
    segs = np.empty((cols[0].shape[0], NSEG))
    for i, c in zip((SEG_H, SEG_PHI0, SEG_W0, SEG_W1, SEG_TIN0, SEG_TIN1, SEG_TL0, SEG_TL1),
                    cols, strict=True):
        segs[:, i] = c
    return segs


def segments_between(t_s, speed_rad_s, phi_rad, input_torque_Nm, load_torque_Nm) -> np.ndarray:
    """The n segments between n + 1 consecutive samples of the inputs.

    Parameters
    ----------
    t_s, speed_rad_s, phi_rad, input_torque_Nm, load_torque_Nm : array_like
        Times, speed, nominal angle and both torques at n + 1 instants.

    Returns
    -------
    numpy.ndarray
        Shape (n, NSEG); segment i runs from sample i to sample i + 1.
    """
    t = np.asarray(t_s, dtype=np.float64)
    w, phi = np.asarray(speed_rad_s, np.float64), np.asarray(phi_rad, np.float64)
    t_in, t_l = np.asarray(input_torque_Nm, np.float64), np.asarray(load_torque_Nm, np.float64)
    return make_segments(np.diff(t), phi[:-1], w[:-1], w[1:], t_in[:-1], t_in[1:], t_l[:-1],
                         t_l[1:])


# --- the packed constants P of the compiled right-hand side ------------------------------------
PARAMS = Layout("P", (
    "model_kind", "center_distance0_m", "base_radius_pinion_m", "base_radius_gear_m",
    "addendum_radius_pinion_m", "addendum_radius_gear_m", "teeth_pinion", "teeth_gear",
    "pressure_angle0_rad", "half_backlash0_m", "ste_amplitude_m",
    "mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2", "inertia_gear_kgm2",
    "eccentricity_pinion_m", "eccentricity_gear_m", "coef_a", "coef_b", "mesh_damping_Ns_per_m",
    "hertz_compliance_m_per_N",
    "roll_min_pinion_rad", "roll_max_pinion_rad", "roll_min_gear_rad", "roll_max_gear_rad",
    "n_balls", "bearing_hertz_N_per_m1p5", "cage_ratio", "damping_x_pinion_Ns_per_m",
    "damping_y_pinion_Ns_per_m", "linear_kx_pinion_N_per_m", "linear_ky_pinion_N_per_m",
    "stiffness_x_gear_N_per_m", "stiffness_y_gear_N_per_m", "damping_x_gear_Ns_per_m",
    "damping_y_gear_Ns_per_m", "gravity_x_m_per_s2", "gravity_y_m_per_s2", "involute_alpha0",
    "deflection_form", "cos_ball_pitch", "sin_ball_pitch", "gear_tip_roll_length_m",
    "roll_end_pinion_rad", "inv_spacing_pinion", "inv_spacing_gear", "inv_mass_pinion",
    "inv_mass_gear", "inv_base_radius_pinion", "inv_base_radius_gear",
))
"""What each constant is: see ``twin.model.build_model``, which fills every one."""
KIND, L0, RBP, RBG, RAP, RAG, ZP, ZG, ALPHA0, B0, EA = PARAMS.indices(
    "model_kind", "center_distance0_m", "base_radius_pinion_m", "base_radius_gear_m",
    "addendum_radius_pinion_m", "addendum_radius_gear_m", "teeth_pinion", "teeth_gear",
    "pressure_angle0_rad", "half_backlash0_m", "ste_amplitude_m")
MP, MG, JP, JG, RHOP, RHOG, ACOEF, BCOEF, CM, HERTZC = PARAMS.indices(
    "mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2", "inertia_gear_kgm2",
    "eccentricity_pinion_m", "eccentricity_gear_m", "coef_a", "coef_b", "mesh_damping_Ns_per_m",
    "hertz_compliance_m_per_N")
UPMIN, UPMAX, UGMIN, UGMAX = PARAMS.indices(
    "roll_min_pinion_rad", "roll_max_pinion_rad", "roll_min_gear_rad", "roll_max_gear_rad")
NB, KB, CAGE, CXP, CYP, KXPL, KYPL = PARAMS.indices(
    "n_balls", "bearing_hertz_N_per_m1p5", "cage_ratio", "damping_x_pinion_Ns_per_m",
    "damping_y_pinion_Ns_per_m", "linear_kx_pinion_N_per_m", "linear_ky_pinion_N_per_m")
KXG, KYG, CXG, CYG, GX, GY = PARAMS.indices(
    "stiffness_x_gear_N_per_m", "stiffness_y_gear_N_per_m", "damping_x_gear_Ns_per_m",
    "damping_y_gear_Ns_per_m", "gravity_x_m_per_s2", "gravity_y_m_per_s2")
INV0, DFORM, BCOS, BSIN, GTIP, UEND = PARAMS.indices(
    "involute_alpha0", "deflection_form", "cos_ball_pitch", "sin_ball_pitch",
    "gear_tip_roll_length_m", "roll_end_pinion_rad")
IDUP, IDUG, IMP, IMG, IRBP, IRBG = PARAMS.indices(
    "inv_spacing_pinion", "inv_spacing_gear", "inv_mass_pinion", "inv_mass_gear",
    "inv_base_radius_pinion", "inv_base_radius_gear")
NPARAM = PARAMS.size

# codes of the categorical constants (explicit: they must not follow the order of a tuple)
DYNAMIC, CLASSIC = 0, 1
MODEL_KINDS = {"dynamic": DYNAMIC, "classic": CLASSIC}
FORM_MID_BACKLASH, FORM_EQ25 = 0, 1
FLANK_DRIVE, FLANK_NONE, FLANK_BACK = 1, 0, -1
"""The flank in contact (aux ``flank``): drive side, in the backlash, back side."""
DEFLECTION_FORM_CODES = {"mid_backlash": FORM_MID_BACKLASH, "eq25_as_printed": FORM_EQ25}

# --- the right-hand side's derived outputs ------------------------------------------------------
AUX = Layout("aux", (
    "center_distance_m", "deflection_angle_rad", "pressure_angle_rad", "contact_ratio",
    "half_backlash_m", "dte_m", "mesh_stiffness_N_per_m", "mesh_force_N", "pairs_in_contact",
    "first_pair", "phase_in", "phase_out", "phase_in_rate", "phase_out_rate",
    "flank", "drive_penetration_m", "drive_penetration_rate", "back_penetration_m",
    "back_penetration_rate",
))
AUX_NAMES = AUX.names
"""Derived outputs of ``rhs``. The contact phases: pair j is in contact when
phase_out <= j (2 pi / z_p) <= phase_in, with phase_in = U - u_start and phase_out = U - u_end,
U = phi + a s + alpha - beta + inv(alpha_0) the pinion roll angle of pair 0 (rad); a pair
enters or leaves when a phase crosses a multiple of the base-pitch angle. The flank in contact
is 1 (drive), 0 (in the backlash) or -1 (back); the penetrations delta - b_t and
-(delta + b_t) and their rates tell the stepper when contact is lost or regained."""
A_L, A_BETA, A_ALPHA, A_EPS, A_B, A_DTE, A_K, A_F = AUX.indices(
    "center_distance_m", "deflection_angle_rad", "pressure_angle_rad", "contact_ratio",
    "half_backlash_m", "dte_m", "mesh_stiffness_N_per_m", "mesh_force_N")
A_NPAIRS, A_JLO, A_VIN, A_VOUT, A_RIN, A_ROUT = AUX.indices(
    "pairs_in_contact", "first_pair", "phase_in", "phase_out", "phase_in_rate",
    "phase_out_rate")
A_FLANK, A_PD, A_PDR, A_PB, A_PBR = AUX.indices(
    "flank", "drive_penetration_m", "drive_penetration_rate", "back_penetration_m",
    "back_penetration_rate")
N_AUX = AUX.size

# --- the state vector ---------------------------------------------------------------------------
STATE = Layout("state", ("x_p_m", "y_p_m", "x_g_m", "y_g_m", "s_m", "vx_p", "vy_p", "vx_g",
                         "vy_g", "vs"))
"""Centre displacements of pinion and gear, the mesh-line coordinate s, and their rates (SI)."""
STATE_NAMES = STATE.names
STATE.bound.update(STATE.names)  # the kernels index the state by position, in this order
N_STATE = STATE.size
ACC_NAMES = ("a_xp", "a_yp", "a_xg", "a_yg")
"""The gear-centre accelerations (m/s^2) the accelerometers see: dy[5:9] of the state rate."""
