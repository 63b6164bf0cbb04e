"""Verdicts on the paper's three conclusions (Section 6), from the numbers of the study's summary.

Each verdict is ``reproduced``, ``partly reproduced``, ``not reproduced`` or ``not run`` (the
part of the study it needs was not selected), with the claim and the evidence in words.
"""

from __future__ import annotations

import math

import numpy as np

from .analysis import CENTRE_QUANTITIES


def conclusions(s: dict) -> dict:
    """Verdicts on the paper's three conclusions, from the numbers in the summary."""
    return {"1": _eccentricity_conclusion(s), "2": _speed_conclusion(s),
            "3": _clearance_conclusion(s)}


def _eccentricity_conclusion(s: dict) -> dict:
    """Conclusion (1): the eccentric mesh of Section 5.1 (fig06)."""
    c1 = {"claim": "(1) As the relative position of the gears grows, the centre distance "
          "increases while the contact ratio decreases; the TVMS amplitude diminishes and the "
          "frequency of the TVMS increases."}
    if "eccentric" in s:
        e, st = s["eccentric"], s["static_tvms_vs_center_distance"]
        mean_falls = _trend(st["mean_N_per_m"]) == "decreases"
        ptp_falls = _trend(st["peak_to_peak_N_per_m"]) == "decreases"
        eps_falls = _trend(st["contact_ratio"]) == "decreases"
        ld, lsd = e["lines_dynamic"], e["lines_standard"]
        side = ld["1f_mesh+f_rot"] / ld["1f_mesh"]
        f_mesh_kin = s["config"]["kinematic_rpm"] / 60 * s["parameters"]["gears"]["teeth_pinion"]
        side_std = lsd["1f_mesh+f_rot"] / lsd["1f_mesh"]
        ok = mean_falls and ptp_falls and eps_falls and e["corr_cycle_mean_k_vs_L"] < -0.9
        c1["verdict"] = "partly reproduced" if ok else "not reproduced"
        c1["evidence"] = (
            f"static TVMS mean {_trend(st['mean_N_per_m'])} and peak-to-peak "
            f"{_trend(st['peak_to_peak_N_per_m'])} as L goes from "
            f"{st['center_distance_m'][0] * 1e3:.2f} to "
            f"{st['center_distance_m'][-1] * 1e3:.2f} mm; "
            f"contact ratio {_trend(st['contact_ratio'])} ({st['contact_ratio'][0]:.4f} -> "
            f"{st['contact_ratio'][-1]:.4f}); over the eccentric revolution the per-mesh-cycle "
            f"mean TVMS correlates with L at r = {e['corr_cycle_mean_k_vs_L']:.3f} and the "
            f"double-contact share at r = {e['corr_double_contact_share_vs_L']:.3f}. The mesh "
            f"frequency itself does not change (it is z_p times the shaft speed, the lines stay "
            f"at {f_mesh_kin:.2f} "
            f"Hz and harmonics); what appears is "
            f"rotation-frequency sidebands (f_m + f_r at {side:.3g} of the f_m line, against "
            f"{side_std:.1e} at the standard centre distance). 'Frequency increases' is read as "
            f"the sidebands; a literal higher mesh frequency is not reproduced.")
    else:
        c1["verdict"] = "not run"
        c1["evidence"] = "run fig06"
    return c1


def _speed_conclusion(s: dict) -> dict:
    """Conclusion (2): the centres from 1000 to 3500 rpm (fig09-fig12)."""
    c2 = {"claim": "(2) As the speed increases, the centre distance, pressure angle, deflection "
          "angle, contact ratio and tooth side clearance increase as a whole."}
    if "speed_trend" in s:
        tr = s["speed_trend"]
        parts = []
        grows_mean = []
        for q in CENTRE_QUANTITIES:
            t = tr[q]
            unit, scale = _unit(q)
            parts.append(f"{q}: centre changes by {t['model_change'] * scale:+.4g} {unit} "
                         f"(paper {t['paper_change'] * scale:+.4g} {unit}); peak-to-peak "
                         f"{t['model_peak_to_peak_1000'] * scale:.4g} -> "
                         f"{t['model_peak_to_peak_3500'] * scale:.4g} {unit}")
            # a centre 'grows as a whole' only if it moves by more than a tenth of the paper's
            grows_mean.append(t["model_change"] * np.sign(t["paper_change"] or 1.0)
                              > 0.1 * abs(t["paper_change"]))
        ranges_grow = all(tr[q]["model_peak_to_peak_3500"] > tr[q]["model_peak_to_peak_1000"]
                          for q in CENTRE_QUANTITIES + ("dte_m",))
        c2["verdict"] = ("reproduced" if all(grows_mean) else
                         "not reproduced for the centres" + ("; the fluctuation ranges do grow"
                                                             if ranges_grow else ""))
        c2["evidence"] = "; ".join(parts) + (
            f"; DTE peak-to-peak {tr['dte_m']['model_peak_to_peak_1000'] * 1e6:.2f} -> "
            f"{tr['dte_m']['model_peak_to_peak_3500'] * 1e6:.2f} um.")
    else:
        c2["verdict"] = "not run"
        c2["evidence"] = "run fig09-fig12"
    return c2


def _clearance_conclusion(s: dict) -> dict:
    """Conclusion (3): the bearing clearance at 3500 rpm (fig13-fig14)."""
    c3 = {"claim": "(3) As the initial bearing clearance increases, the rotation- and mesh-"
          "frequency amplitudes increase, DTE varies more; the conclusions list centre "
          "distance, pressure angle, deflection angle, lateral displacement, half backlash and "
          "contact ratio as decreasing, whereas Section 5.3 says centre distance, pressure "
          "angle and deflection angle increase and the contact ratio decreases."}
    if "clearance_trend" in s:
        ct = s["clearance_trend"]
        t = {q: _trend(ct[q]) for q in CENTRE_QUANTITIES}
        # line amplitudes that move by under 2 % are within the run-length scatter
        t["x_p_line_f_rot_m"] = _trend(ct["x_p_line_f_rot_m"], 0.02)
        t["x_p_line_f_mesh_m"] = _trend(ct["x_p_line_f_mesh_m"], 0.02)
        t["x_p_peak_to_peak_m"] = _trend(ct["x_p_peak_to_peak_m"])
        t["dte_peak_to_peak_m"] = _trend(ct["dte_peak_to_peak_m"])
        t["x_p_mean_magnitude"] = _trend(np.abs(ct["x_p_mean_m"]))
        sec53 = (t["center_distance_m"] == "increases" and t["pressure_angle_rad"] == "increases"
                 and t["deflection_angle_rad"] == "increases"
                 and t["contact_ratio"] == "decreases")
        rot = t["x_p_line_f_rot_m"] == "increases"
        c3["verdict"] = ("Section 5.3's trends reproduced" if sec53 else
                         "Section 5.3's trends not all reproduced") + (
            "; conclusion (3) as printed (all decrease) is not")
        c3["trends"] = t
        cl_txt = ", ".join(f"{c * 1e6:.0f}" for c in ct["clearance_m"])
        c3["evidence"] = (", ".join(f"{k} {v}" for k, v in t.items())
                          + f" with clearance {cl_txt} um at 3500 rpm"
                          + ("" if rot else "; the rotation- and mesh-frequency lines of x_p "
                             "do not grow (the loaded balls' deflection beyond the clearance, "
                             "and so the bearing's tangent stiffness, is set by the load), "
                             "unlike the paper's Fig. 14b"))
    else:
        c3["verdict"] = "not run"
        c3["evidence"] = "run fig13-fig14"
    return c3


def _trend(values, rel_tol: float = 0.0) -> str:
    """Monotonic trend; a total change below ``rel_tol`` of the first value is 'unchanged'."""
    v = np.asarray(values, dtype=float)
    d = np.diff(v)
    if rel_tol > 0 and abs(v[-1] - v[0]) < rel_tol * abs(v[0]):
        return f"unchanged (within {100 * rel_tol:.0f}%)"
    if np.all(d > 0):
        return "increases"
    if np.all(d < 0):
        return "decreases"
    return "not monotonic"


def _unit(q: str) -> tuple[str, float]:
    return {"center_distance_m": ("um", 1e6), "contact_ratio": ("", 1.0),
            "pressure_angle_rad": ("deg", 180.0 / math.pi),
            "deflection_angle_rad": ("deg", 180.0 / math.pi),
            "half_backlash_m": ("um", 1e6)}[q]
