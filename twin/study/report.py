"""REPORT.md of the paper study: tables, consistency, sensitivity, conclusions, open choices.

All numbers come from the summary (SI); units are converted here for reading.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from twin.params import SystemParams

from .analysis import CENTRE_QUANTITIES, PAPER_CENTRES, StudyConfig

DEG = 180.0 / math.pi
SHOW = {  # quantity: (label, scale, unit, format)
    "center_distance_m": ("centre distance L", 1e3, "mm", "{:.4f}"),
    "contact_ratio": ("contact ratio eps", 1.0, "-", "{:.4f}"),
    "pressure_angle_rad": ("pressure angle alpha", DEG, "deg", "{:.3f}"),
    "deflection_angle_rad": ("deflection angle beta", DEG, "deg", "{:.4f}"),
    "half_backlash_m": ("half backlash b_t", 1e6, "um", "{:.2f}"),
}
CAPTIONS = {
    "fig03": "Fig. 3 counterpart: single-tooth and tooth-pair stiffness against the contact "
             "point's pressure angle; lines are the tables the model interpolates, markers the "
             "potential-energy integrals evaluated directly.",
    "fig06": "Fig. 6 counterpart (Section 5.1, kinematic): TVMS at the standard and the dynamic "
             "centre distance, spectra (40 revolutions, Hann), centre distance, contact ratio and "
             "the dynamic half backlash, which is negative where the red band is.",
    "fig09": "Fig. 9 counterpart: 1000 rpm, 10 um clearance, dynamic against classic model.",
    "fig10": "Fig. 10 counterpart: 1000 rpm, driving gear displacement, half backlash, DTE.",
    "fig11": "Fig. 11 counterpart: 3500 rpm, 10 um clearance, dynamic against classic model.",
    "fig12": "Fig. 12 counterpart: 3500 rpm, driving gear displacement, half backlash, DTE.",
    "fig13": "Fig. 13 counterpart: 3500 rpm, initial bearing clearance 10, 20, 30 um.",
    "fig14": "Fig. 14 counterpart: 3500 rpm, driving gear response for 10, 20, 30 um.",
    "sensitivity": "Mean (static) centre distance against the bearing's Hertz constant K_b and "
                   "the driven support's stiffness.",
    "consistency": "The centre distance each of the paper's reported centres implies.",
}


def modelling_choices(p: SystemParams, cfg: StudyConfig) -> list[dict]:
    """Every choice the paper leaves open, with the value used (SI) and the reason."""
    g, b, s, lo = p.gears, p.bearing, p.driven_support, p.loads
    return [
        {"name": "gears.poisson_ratio", "value": g.poisson_ratio,
         "note": "not given; usual value for steel (Hertz and shear terms, Eq. 14, 16)"},
        {"name": "gears.cutter_tip_radius_coef", "value": g.cutter_tip_radius_coef,
         "note": "rack tip round rho/m not given; largest round that fits, c*/(1 - sin a0)"},
        {"name": "gears.bore_radius_m", "value": g.bore_radius_m,
         "note": "bore of the blank for the fillet foundation (Eq. 18) not given; bearing outer "
                 "ring radius of Table 2; a solid 6.57 kg blank would mean ~33 mm and change "
                 "the stiffness by tens of percent"},
        {"name": "bearing.hertz_constant_N_per_m1p5", "value": b.hertz_constant_N_per_m1p5,
         "note": "Table 2 prints 2e8 with unit N/m; read as N/m^1.5 (Eq. 23). It makes the "
                 "bearing deflect ~0.4 mm; see the sensitivity section"},
        {"name": "driven_support.stiffness_x/y_N_per_m", "value": s.stiffness_x_N_per_m,
         "note": "the driven gear's linear support is not given; 1e8 N/m chosen"},
        {"name": "driven_support.damping_x/y_Ns_per_m", "value": s.damping_x_Ns_per_m,
         "note": "not given; the driving bearing's c_b of Table 2"},
        {"name": "bearing.damping_Ns_per_m as c_xp = c_yp", "value": b.damping_Ns_per_m,
         "note": "Table 2's c_b used as the driving gear's support damping"},
        {"name": "loads.gravity_direction_deg", "value": lo.gravity_direction_deg,
         "note": "not given; -90 deg (the -m g on the y lines of Eq. 28)"},
        {"name": "mass eccentricities", "value": g.mass_eccentricity_pinion_m,
         "note": "Section 5.2 sets them to zero"},
        {"name": "mesh damping c_m", "value": g.mesh_damping_ratio,
         "note": "2 xi_m sqrt(k_mean m_e) with the mean static TVMS at L0 (Appendix B), kept "
                 "constant"},
        {"name": "torques Eq. 31-32", "value": None,
         "note": "phrased on the rotation angle (T_a sin phi), identical to sin(omega t) at "
                 "constant speed; Eq. 32's z_g/z_p is 1 for the 20/20 pair"},
        {"name": "rigid-body rotation", "value": None,
         "note": "the nominal rotation follows the prescribed speed and only the mesh-line "
                 "torsion s is integrated (no drift from torque imbalance)"},
        {"name": "static transmission error e(t)", "value": g.ste_amplitude_m,
         "note": "Eq. 26 on the nominal angle, e_a sin(z_p phi)"},
        {"name": "cage speed", "value": b.cage_speed_ratio,
         "note": "Eq. 22 as printed, omega_c = omega_p r_i/(r_i + r_o), on the shaft angle"},
        {"name": "classic model's bearing", "value": None,
         "note": "Eq. 30 needs a linear bearing stiffness; the secant stiffness of the ball "
                 "bearing (no clearance) at the static mesh load"},
        {"name": "classic model's TVMS", "value": None,
         "note": "evaluated at L0, alpha0, beta = 0 from the nominal rotation only"},
        {"name": "start of every run", "value": cfg.settle_s,
         "note": "static equilibrium under the mean torques, then settle_s seconds discarded"},
        {"name": "Section 5.1 orbit", "value": cfg.eccentricity_m,
         "note": "the driven gear's centre turns with the gear (clockwise), starting towards "
                 "the pinion so that L is smallest at t = 0, as the paper states"},
        {"name": "fluctuation centre", "value": None,
         "note": "the paper does not define it; time mean over a whole number of revolutions"},
        {"name": "sample rate of the study", "value": cfg.sample_rate_hz,
         "note": "40 kHz so that the TVMS jumps' harmonics stay below Nyquist"},
    ]


def _fmt(q: str, v: float | None, diff: bool = False) -> str:
    if v is None:
        return "n/a"
    _, scale, unit, f = SHOW[q]
    txt = f.format(v * scale)
    if diff and not txt.startswith("-"):
        txt = "+" + txt
    return txt


def _header(s: dict, w: Callable[[str], None]) -> None:
    """The title and how the study was run."""
    w("# Reproduction of Song et al. 2025, Section 5\n")
    w(f"Generated by `twin study paper` in {s['run_time_s']:.1f} s. Figures: "
      f"{', '.join(s['figures']) or 'none'}. All internal values are SI; tables convert to "
      "mm, um and deg. Output sample rate "
      f"{s['config']['sample_rate_hz'] / 1e3:.0f} kHz, settle {s['config']['settle_s']} s, kept "
      f"windows of {s['config']['revolutions']['1000']} revolutions at 1000 rpm and "
      f"{s['config']['revolutions']['3500']} at 3500 rpm (whole revolutions, so that the "
      "rotation and mesh lines fall on FFT bins).\n")


def _centres(s: dict, w: Callable[[str], None]) -> None:
    """Fluctuation centres: the model against the paper (Section 5.2)."""
    w("## Fluctuation centres: model against the paper (Section 5.2, 10 um clearance)\n")
    if "centres_table" in s:
        w("| quantity | rpm | paper | dynamic model | dynamic - paper | dynamic, Eq. 25 as "
          "printed | classic model |")
        w("|---|---|---|---|---|---|---|")
        for q in CENTRE_QUANTITIES:
            for rpm in ("1000", "3500"):
                t = s["centres_table"][rpm]
                lab, _, unit, _ = SHOW[q]
                w(f"| {lab} ({unit}) | {rpm} | {_fmt(q, t['paper'][q])} | "
                  f"{_fmt(q, t['dynamic'][q])} | {_fmt(q, t['dynamic_minus_paper'][q], True)} "
                  f"| {_fmt(q, t['dynamic_eq25_as_printed'][q])} | {_fmt(q, t['classic'][q])} |")
        w("")
        w("'dynamic model' uses the default mesh deflection measured from mid-backlash "
          "(GearPair.mesh_deflection_form = mid_backlash); 'Eq. 25 as printed' adds the full "
          "projection of the centre displacement to Eq. 27's b_t, which counts a radial "
          "separation twice (see Model checks).\n")
        w("The centres are time means; the mean of alpha(L) and alpha of the mean L differ by "
          "a few 1e-5 relative, so the table can be compared through Eq. 3, 11 and 27 below.\n")
    else:
        w("Not run (needs fig09-fig12).\n")


def _consistency(s: dict, w: Callable[[str], None]) -> None:
    """Whether the paper's own numbers agree under Eq. 3, 8-11, 27."""
    c = s["paper_consistency"]
    w("## Are the paper's own numbers consistent? (Eq. 3, 8-11, 27)\n")
    w("Through Eq. 3 (alpha = acos((r_bp + r_bg)/L)), Eq. 8-11 (contact ratio) and Eq. 27 "
      "(b_t = b_0 + (r_bp + r_bg)(inv alpha - inv alpha_0)) every meshing parameter is a "
      "function of the centre distance alone. So each reported centre implies a centre "
      "distance:\n")
    w("| rpm | reported L (mm) | eps implied by L | reported eps | alpha implied (deg) | "
      "reported alpha | b_t implied (um) | reported b_t |")
    w("|---|---|---|---|---|---|---|---|")
    for rpm in ("1000", "3500"):
        im = c["implied_by_center_distance"][rpm]
        pp = PAPER_CENTRES[int(rpm)]
        w(f"| {rpm} | {pp['center_distance_m'] * 1e3:.3f} | {im['contact_ratio']:.4f} | "
          f"{pp['contact_ratio']:.4f} | {im['pressure_angle_rad'] * DEG:.3f} | "
          f"{pp['pressure_angle_rad'] * DEG:.3f} | {im['half_backlash_m'] * 1e6:.2f} | "
          f"{pp['half_backlash_m'] * 1e6:.2f} |")
    w("")
    w("| rpm | L implied by reported eps (mm) | by reported alpha (mm) | by reported b_t (mm) |")
    w("|---|---|---|---|")
    for rpm in ("1000", "3500"):
        im = c["center_distance_implied_by"][rpm]
        vals = [f"{im[q] * 1e3:.4f}" if im[q] is not None else "none"
                for q in ("contact_ratio", "pressure_angle_rad", "half_backlash_m")]
        w(f"| {rpm} | " + " | ".join(vals) + " |")
    w("")
    sl, sc = c["slopes_per_m"], c["speed_change"]
    dl = sc["center_distance_m"]["paper"]
    w(f"Slopes at L0: d(eps)/dL = {sl['contact_ratio'] * 1e-3:.4f} per mm, d(alpha)/dL = "
      f"{sl['pressure_angle_rad'] * DEG * 1e-3:.3f} deg per mm, d(b_t)/dL = "
      f"{sl['half_backlash_m']:.4f} (= sin alpha). From 1000 to 3500 rpm the paper's L grows by "
      f"{dl * 1e6:.1f} um, which implies eps "
      f"{sc['contact_ratio']['implied_by_center_distance_change']:+.5f} (paper "
      f"{sc['contact_ratio']['paper']:+.5f}), alpha "
      f"{sc['pressure_angle_rad']['implied_by_center_distance_change'] * DEG:+.4f} deg (paper "
      f"{sc['pressure_angle_rad']['paper'] * DEG:+.4f} deg), b_t "
      f"{sc['half_backlash_m']['implied_by_center_distance_change'] * 1e6:+.2f} um (paper "
      f"{sc['half_backlash_m']['paper'] * 1e6:+.2f} um).\n")
    i1 = c["center_distance_implied_by"]["1000"]
    i3 = c["center_distance_implied_by"]["3500"]
    w("What holds together and what cannot:\n")
    w(f"- At 1000 rpm, L = 200.06 mm, eps = 1.551 and b_t = 70.13 um agree with each other "
      f"(they imply L = {i1['contact_ratio'] * 1e3:.4f} and {i1['half_backlash_m'] * 1e3:.4f} mm)"
      f"; the pressure angle 20.03 deg does not: it implies L = "
      f"{i1['pressure_angle_rad'] * 1e3:.4f} mm, while 200.06 mm gives "
      f"{c['implied_by_center_distance']['1000']['pressure_angle_rad'] * DEG:.3f} deg.")
    w(f"- At 3500 rpm, L = 200.065 mm, alpha = 20.052 deg and b_t = 72.65 um roughly agree "
      f"(alpha implies {i3['pressure_angle_rad'] * 1e3:.4f} mm, b_t "
      f"{i3['half_backlash_m'] * 1e3:.4f} mm); the contact ratio 1.5513 does not: it implies "
      f"L = {i3['contact_ratio'] * 1e3:.4f} mm, and 200.065 mm gives "
      f"{c['implied_by_center_distance']['3500']['contact_ratio']:.4f}.")
    w("- The contact ratio must fall as L grows (the path of contact shortens), so a larger L "
      "at 3500 rpm with a larger eps (1.5513 > 1.551), as the paper reports and as its "
      "conclusion (2) states ('overlap increases'), is impossible under Eq. 8-11. The reported "
      "pressure-angle increase (+0.022 deg) is also five times what a 5 um larger L allows.")
    w(f"- A deflection angle of 0.025 deg means the centres are offset by "
      f"{c['deflection_offset_m']['1000'] * 1e6:.1f} um across the centre line.\n")


def _sensitivity(s: dict, w: Callable[[str], None]) -> None:
    """The mean centre distance against K_b and the driven support."""
    w("## Sensitivity of the mean centre distance to K_b and to the driven support\n")
    if "sensitivity" in s:
        sv = s["sensitivity"]
        h = sv["hertz"]
        kb0 = s["parameters"]["bearing"]["hertz_constant_N_per_m1p5"]
        w("Static equilibrium of the dynamic model under the mean torques (the dynamic means "
          "differ from it by a few micrometres, see the calibrated runs):\n")
        w("| K_b (N/m^1.5) | L (mm) | eps | alpha (deg) | b_t (um) | x_p (um) | y_p (um) |")
        w("|---|---|---|---|---|---|---|")
        for i, v in enumerate(h["values"]):
            if i % 3 and abs(v - kb0) > 1:
                continue
            w(f"| {v:.3g} | {h['center_distance_m'][i] * 1e3:.4f} | "
              f"{h['contact_ratio'][i]:.4f} | {h['pressure_angle_rad'][i] * DEG:.3f} | "
              f"{h['half_backlash_m'][i] * 1e6:.2f} | {h['x_p_m'][i] * 1e6:.1f} | "
              f"{h['y_p_m'][i] * 1e6:.1f} |")
        w("")
        sup = sv["support"]
        w("| driven support (N/m) | L (mm) |")
        w("|---|---|")
        for i, v in enumerate(sup["values"]):
            if i % 2:
                continue
            w(f"| {v:.3g} | {sup['center_distance_m'][i] * 1e3:.4f} |")
        w("")
        lim = sv["rigid_support_limit"]["center_distance_m"]
        ch, ch10 = sv["calibrated_hertz"], sv["calibrated_hertz_stiffer_support"]

        def kb_txt(v):
            if v is None:
                return "none in [1e7, 1e11]"
            return f"{v:.3e} N/m^1.5 ({v / kb0:.1f} x Table 2)"
        w(f"- K_b that reproduces L = 200.06 mm (1000 rpm): **{kb_txt(ch['1000'])}**; "
          f"200.065 mm (3500 rpm): {kb_txt(ch['3500'])} (driven support "
          f"{s['parameters']['driven_support']['stiffness_x_N_per_m']:.0e} N/m). With a 10x "
          f"stiffer support ({ch10['support_N_per_m']:.0e} N/m): {kb_txt(ch10['1000'])} and "
          f"{kb_txt(ch10['3500'])}.")
        w(f"- No driven-support stiffness reproduces the paper with Table 2's K_b: even a rigid "
          f"support leaves L = {lim * 1e3:.4f} mm, because the driving bearing alone deflects "
          f"by several tenths of a millimetre.")
        if sv["calibrated_dynamic"]:
            w("- Dynamic runs at the calibrated K_b (10 um clearance):\n")
            w("| rpm | K_b | L (mm) | eps | alpha (deg) | beta (deg) | b_t (um) |")
            w("|---|---|---|---|---|---|---|")
            for rpm, d in sv["calibrated_dynamic"].items():
                cc = d["centres"]
                w(f"| {rpm} | {d['hertz_constant_N_per_m1p5']:.3e} | "
                  + " | ".join(_fmt(q, cc[q]) for q in CENTRE_QUANTITIES) + " |")
            w("")
            w("With the calibrated K_b the model lands on the paper's L, eps and b_t together "
              "(they are tied by Eq. 3, 11, 27) but still cannot give the paper's alpha at "
              "1000 rpm or its eps at 3500 rpm, for the reason above.\n")
    else:
        w("Not run (needs `sensitivity`).\n")


def _conclusions(s: dict, w: Callable[[str], None]) -> None:
    """The verdicts on the paper's conclusions, with the trend tables."""
    w("## The paper's conclusions\n")
    for k, v in s["conclusions"].items():
        w(f"### Conclusion {k}: {v['verdict']}\n")
        w(f"Claim: {v['claim']}\n")
        w(f"Evidence: {v['evidence']}\n")
    if "speed_trend" in s:
        w("Speed (1000 -> 3500 rpm, dynamic model): the mean meshing parameters are set by the "
          "static mesh load, which does not depend on speed (the torques of Eq. 31-32 have the "
          "same means at both speeds), so the centres stay put to well under a micrometre; the "
          "fluctuations around them grow with speed.\n")
        w("| quantity | model change of centre | paper change | model p-p 1000 | "
          "model p-p 3500 |")
        w("|---|---|---|---|---|")
        for q in CENTRE_QUANTITIES:
            t = s["speed_trend"][q]
            w(f"| {SHOW[q][0]} ({SHOW[q][2]}) | {_fmt(q, t['model_change'], True)} | "
              f"{_fmt(q, t['paper_change'], True)} | {_fmt(q, t['model_peak_to_peak_1000'])} | "
              f"{_fmt(q, t['model_peak_to_peak_3500'])} |")
        w("")
    if "clearance_trend" in s:
        ct = s["clearance_trend"]
        w("Initial bearing clearance at 3500 rpm (dynamic model):\n")
        w("| clearance (um) | L (mm) | eps | alpha (deg) | beta (deg) | b_t (um) | "
          "x_p at f_r (um) | x_p at f_m (um) | DTE p-p (um) |")
        w("|---|---|---|---|---|---|---|---|---|")
        for i, cl in enumerate(ct["clearance_m"]):
            w(f"| {cl * 1e6:.0f} | " + " | ".join(_fmt(q, ct[q][i]) for q in CENTRE_QUANTITIES)
              + f" | {ct['x_p_line_f_rot_m'][i] * 1e6:.3f} | {ct['x_p_line_f_mesh_m'][i] * 1e6:.3f}"
              f" | {ct['dte_peak_to_peak_m'][i] * 1e6:.2f} |")
        w("")
        w("A larger clearance lets the loaded ring travel further before the balls take the "
          "load, so the driving gear's centre sits further out along the load direction: L, "
          "alpha, b_t and beta grow and eps falls, as Section 5.3 says. Conclusion (3)'s list "
          "of quantities that 'decrease' contradicts Section 5.3 and the model.\n")


def _figures(s: dict, w: Callable[[str], None]) -> None:
    """The figures with their captions, and Section 5.1's numbers."""
    w("## Figures\n")
    for fid, name in s["figures"].items():
        w(f"![{fid}]({name})\n")
        w(f"*{CAPTIONS.get(fid, fid)}*\n")
    if "eccentric" in s:
        e = s["eccentric"]
        w(f"Section 5.1: L runs from {e['center_distance_min_m'] * 1e3:.3f} mm (at t = 0: "
          f"{e['center_distance_at_t0_m'] * 1e3:.3f} mm) to {e['center_distance_max_m'] * 1e3:.3f}"
          f" mm; the dynamic half backlash of Eq. 27 runs from {e['half_backlash_min_m'] * 1e6:.1f}"
          f" to {e['half_backlash_max_m'] * 1e6:.1f} um and is **negative over "
          f"{100 * e['negative_backlash_fraction']:.0f}% of the revolution**: there the teeth "
          "would interfere, the gears could not be assembled at that centre distance, and the "
          "paper (and this figure) computes the stiffness anyway. Spectrum resolution "
          f"{e['spectrum_resolution_hz']:.3f} Hz.\n")


def _model_checks(s: dict, w: Callable[[str], None]) -> None:
    """The static bearing-load check and the doubt about Eq. 25."""
    w("## Model checks and doubts\n")
    for key, name in (("bearing_load", "default (mid-backlash) form"),
                      ("bearing_load_eq25_as_printed", "Eq. 25 as printed")):
        bl = s["model_checks"][key]
        w(f"- {name}: at the static equilibrium the driving bearing carries "
          f"({bl['bearing_force_x_N']:.0f}, {bl['bearing_force_y_N']:.0f}) N; a tooth force of "
          f"{bl['mesh_force_N']:.0f} N along the line of action plus the weight needs "
          f"({bl['line_of_action_x_N']:.0f}, {bl['line_of_action_y_N']:.0f}) N: ratio "
          f"{bl['x_ratio']:.3f} along the centre line, {bl['y_ratio']:.3f} across it.")
    w("")
    w("With Eq. 25 as printed the penetration delta - b_t counts a radial separation dL "
      "twice: once through the projection of the centre displacement on the line of action "
      "(-sin alpha dL) and again through Eq. 27 (db_t/dL = sin alpha), so the separating force "
      "is doubled and the mean centre distance inflated. For rigid involutes the flank gap "
      "depends on L only through (r_bp + r_bg) inv(alpha). The model's default form fixes "
      "this; the printed form is kept as a column of the centres table.\n")


def _modelling_choices(s: dict, w: Callable[[str], None]) -> None:
    """Every choice the paper leaves open."""
    w("## Modelling choices the paper leaves open\n")
    w("| choice | value (SI) | why |")
    w("|---|---|---|")
    for m in s["modelling_choices"]:
        v = "" if m["value"] is None else f"{m['value']:.6g}"
        w(f"| {m['name']} | {v} | {m['note']} |")
    w("")


def _summary_keys(s: dict, w: Callable[[str], None]) -> None:
    """The keys of summary.json."""
    from . import SUMMARY_KEYS
    w("## summary.json keys\n")
    w("| key | produced by | meaning |")
    w("|---|---|---|")
    for k, (by, meaning) in SUMMARY_KEYS.items():
        present = "" if k in s else " (absent in this run)"
        w(f"| `{k}` | {by}{present} | {meaning} |")
    w("")


_SECTIONS = (_header, _centres, _consistency, _sensitivity, _conclusions, _figures, _model_checks,
             _modelling_choices, _summary_keys)
"""The sections of REPORT.md, in order."""


def write_report(s: dict, path: Path) -> None:
    """Write REPORT.md from the summary, one section after another."""
    lines: list[str] = []
    for section in _SECTIONS:
        section(s, lines.append)
    path.write_text("\n".join(lines), encoding="utf-8")
