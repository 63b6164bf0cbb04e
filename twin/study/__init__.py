"""Reproduction of Song et al. 2025, Section 5: figures, REPORT.md and summary.json.

``run_paper_study(out_dir)`` runs Section 5.1 (kinematic eccentricity, Fig. 6), Section 5.2
(1000 and 3500 rpm, dynamic against classic model, Figs. 9-12) and Section 5.3 (bearing
clearance 10/20/30 um at 3500 rpm, Figs. 13-14), the tooth stiffness of Fig. 3, the paper's
own numbers under Eq. 3, 11 and 27, and the sensitivity of the mean centre distance to the
stiffnesses the paper leaves open.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from twin.params import SystemParams

from . import analysis as an
from .analysis import (
    CENTRE_QUANTITIES,
    CLEARANCES_M,
    PAPER_CENTRES,
    SPEEDS_RPM,
    Runner,
    StudyConfig,
)

__all__ = ["FIGURES", "SUMMARY_KEYS", "StudyConfig", "run_paper_study"]

FIGURES = ("fig03", "fig06", "fig09", "fig10", "fig11", "fig12", "fig13", "fig14",
           "sensitivity", "consistency")
"""Figure ids accepted by ``only``."""

SUMMARY_KEYS: dict[str, tuple[str, str]] = {
    "schema": ("always", "format name and version of this file"),
    "run_time_s": ("always", "wall time of the study (s)"),
    "figures": ("always", "figure id -> PNG file name in the output directory"),
    "config": ("always", "sample rate (Hz), settle time (s), kept revolutions per speed, "
               "eccentricity (m)"),
    "parameters": ("always", "the full parameter set used (SI, as SystemParams.to_dict)"),
    "paper_centres": ("always", "Section 5.2's reported fluctuation centres per speed (SI: m, "
                      "rad, -)"),
    "paper_consistency": ("always", "what the paper's centre distances imply under Eq. 3, "
                          "8-11, 27 (implied_by_center_distance), the centre distance each "
                          "reported centre implies (center_distance_implied_by, m), slopes "
                          "d/dL at L0 (per m), and the 1000->3500 rpm changes"),
    "model_checks": ("always", "static-equilibrium force balance of the driving bearing "
                     "against the line-of-action mesh force (N) and their ratios, for the "
                     "default and the as-printed mesh-deflection form"),
    "tooth_stiffness": ("fig03", "single-tooth stiffness range (N/m), table vs direct "
                        "integration (largest relative difference), pair stiffness range"),
    "eccentric": ("fig06", "Section 5.1: L range (m), b_t range (m) and share of the "
                  "revolution with b_t < 0, contact-ratio range, correlations of the per-mesh-"
                  "cycle TVMS mean/peak-to-peak/double-contact share with L, spectral lines "
                  "(N/m) of both TVMS, resolution (Hz)"),
    "static_tvms_vs_center_distance": ("fig06", "static TVMS mean and peak-to-peak (N/m) and "
                                       "contact ratio at fixed centre distances (m)"),
    "cases": ("fig09-fig14", "per trajectory (model_speed_clearance): centres, peak_to_peak, "
              "means, spectral lines of k_m (N/m), x_p, y_p, dte (m) at f_rot, mesh harmonics "
              "and their first sidebands, resolution (Hz), wall time (s), real-time factor"),
    "centres_table": ("fig09-fig12", "per speed: paper, dynamic (default mid-backlash "
                      "deflection), dynamic_eq25_as_printed and classic centres, and dynamic "
                      "minus paper (SI)"),
    "speed_trend": ("fig09-fig12", "per quantity: model and paper change of the centre from "
                    "1000 to 3500 rpm, and the model's peak-to-peak at both speeds"),
    "clearance_trend": ("fig13-fig14", "per clearance (m) at 3500 rpm: centres, x_p line "
                        "amplitudes at f_rot and f_mesh (m), DTE and x_p peak-to-peak (m)"),
    "sensitivity": ("sensitivity", "static centres against K_b (N/m^1.5) and the driven support "
                    "stiffness (N/m); the K_b that reproduces each speed's paper L "
                    "(calibrated_hertz), also with a 10x stiffer support; the rigid-support "
                    "limit of L (m); dynamic-run centres at the calibrated K_b"),
    "conclusions": ("always", "the paper's conclusions 1-3: claim, verdict (reproduced / "
                    "partly / not reproduced / not run) and the evidence"),
    "modelling_choices": ("always", "every choice the paper leaves open: name, value (SI), "
                          "reason"),
}
"""Top-level keys of summary.json: (which run produces it, meaning)."""

ProgressFn = Callable[[float], None]


class _Plan:
    """Weighted progress over the study's steps."""

    def __init__(self, weights: dict[str, float], progress: ProgressFn | None, n_plots: int):
        self.weights = weights
        self.total = sum(weights.values()) or 1.0
        # one "plot" step per figure
        self.total += weights.get("plot", 0.0) * (n_plots - 1)
        self.done = 0.0
        self.progress = progress

    def sub(self, name: str) -> ProgressFn:
        w = self.weights.get(name, 0.0)
        base = self.done

        def report(frac: float) -> None:
            if self.progress is not None:
                self.progress(min((base + w * frac) / self.total, 0.999))
        return report

    def finish(self, name: str) -> None:
        self.done += self.weights.get(name, 0.0)
        if self.progress is not None:
            self.progress(min(self.done / self.total, 0.999))


PRINTED = "eq25_as_printed"
"""The paper's mesh-deflection form as printed (GearPair.mesh_deflection_form)."""


def _case_key(kind: str, rpm: float, clearance: float, form: str | None = None) -> str:
    tag = "" if form is None else f"_{form}"
    return f"{kind}{tag}_{int(rpm)}rpm_{clearance * 1e6:.0f}um"


def run_paper_study(out_dir: str | Path, only: Iterable[str] | None = None,
                    params: SystemParams | None = None, config: StudyConfig | None = None,
                    progress: ProgressFn | None = None) -> dict:
    """Run the selected parts, write the PNGs, REPORT.md and summary.json; return the summary."""
    from . import figures as fg
    from .report import modelling_choices, write_report

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sel = list(FIGURES) if only is None else list(dict.fromkeys(only))
    unknown = [s for s in sel if s not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure id(s) {unknown}; choose from {list(FIGURES)}")
    runner = Runner(params, config)
    p, cfg = runner.params, runner.config
    g = p.gears
    c10 = p.bearing.clearance_m

    need_speed = any(f in sel for f in ("fig09", "fig10", "fig11", "fig12"))
    need_clear = any(f in sel for f in ("fig13", "fig14"))
    rev_s = {rpm: cfg.duration_s(rpm) + cfg.settle_s for rpm in SPEEDS_RPM}
    weights: dict[str, float] = {"fig03": 0.5 if "fig03" in sel else 0.0,
                                 "fig06": 3.0 if "fig06" in sel else 0.0,
                                 "sensitivity": 4.0 if "sensitivity" in sel else 0.0,
                                 "plot": 0.6}
    runs_needed: list[tuple[str, float, float, str | None]] = []
    if need_speed:
        runs_needed += [(k, rpm, c10, f) for rpm in SPEEDS_RPM
                        for k, f in (("dynamic", None), ("classic", None), ("dynamic", PRINTED))]
    if need_clear:
        runs_needed += [("dynamic", 3500.0, c, None) for c in CLEARANCES_M]
    runs_needed = list(dict.fromkeys((k, float(r), float(c), f) for k, r, c, f in runs_needed))
    for k, r, c, f in runs_needed:
        weights[_case_key(k, r, c, f)] = rev_s[int(r)] * (0.6 if k == "classic" else 1.0)
    plan = _Plan(weights, progress, len(sel))

    summary: dict = {"schema": "twin-study-paper/1", "figures": {},
                     "config": {"sample_rate_hz": cfg.sample_rate_hz, "settle_s": cfg.settle_s,
                                "revolutions": {str(k): v for k, v in cfg.revolutions.items()},
                                "eccentricity_m": cfg.eccentricity_m,
                                "kinematic_rpm": cfg.kinematic_rpm,
                                "kinematic_revolutions": cfg.kinematic_revolutions},
                     "parameters": p.to_dict(),
                     "paper_centres": {str(k): v for k, v in PAPER_CENTRES.items()},
                     "paper_consistency": an.paper_consistency(g),
                     "model_checks": {
                         "bearing_load": an.bearing_load_check(runner.model("dynamic")),
                         "bearing_load_eq25_as_printed": an.bearing_load_check(
                             runner.model("dynamic", form=PRINTED))}}

    def save(fid: str, path: Path) -> None:
        summary["figures"][fid] = path.name

    if "fig03" in sel:
        summary["tooth_stiffness"] = _tooth_stiffness_summary(p)
        save("fig03", fg.fig03(p, out / "fig03_tooth_stiffness.png"))
        plan.finish("fig03")

    if "fig06" in sel:
        model = runner.model("dynamic")
        kin = an.kinematic_eccentric(model, cfg)
        plan.sub("fig06")(0.8)
        summary["eccentric"] = an.kinematic_summary(kin, g, cfg)
        summary["static_tvms_vs_center_distance"] = _static_tvms_table(runner)
        save("fig06", fg.fig06(kin, p, cfg, out / "fig06_eccentric_tvms.png"))
        plan.finish("fig06")

    results = {}
    for k, r, c, f in runs_needed:
        key = _case_key(k, r, c, f)
        results[key] = runner.run(k, r, c, form=f, progress=plan.sub(key))
        plan.finish(key)
    if results:
        summary["cases"] = {key: an.case_summary(res, g) for key, res in results.items()}

    if need_speed:
        table = {}
        for rpm in SPEEDS_RPM:
            dyn = summary["cases"][_case_key("dynamic", rpm, c10)]["centres"]
            cls = summary["cases"][_case_key("classic", rpm, c10)]["centres"]
            pap = PAPER_CENTRES[rpm]
            printed = summary["cases"][_case_key("dynamic", rpm, c10, PRINTED)]["centres"]
            table[str(rpm)] = {"paper": pap, "dynamic": dyn, "classic": cls,
                               "dynamic_eq25_as_printed": printed,
                               "dynamic_minus_paper": {q: dyn[q] - pap[q]
                                                       for q in CENTRE_QUANTITIES}}
        summary["centres_table"] = table
        summary["speed_trend"] = _speed_trend(summary, c10)
        for rpm, (fa, fb) in zip(SPEEDS_RPM, (("fig09", "fig10"), ("fig11", "fig12")),
                                 strict=True):
            dyn = results[_case_key("dynamic", rpm, c10)]
            cls = results[_case_key("classic", rpm, c10)]
            runs = [("dynamic model", dyn, fg.DYN, 0.9), ("classic model (Eq. 30)", cls,
                                                          fg.CLS, 0.9)]
            rows = [table[str(rpm)]["dynamic"], table[str(rpm)]["classic"], PAPER_CENTRES[rpm]]
            head = ("dynamic", "classic", "paper")
            tag = f"{rpm} rpm, bearing clearance {c10 * 1e6:.0f} \u00b5m"
            if fa in sel:
                save(fa, fg.meshing_figure(
                    runs, p, rpm, f"Fig. {fa[3:].lstrip('0')} counterpart: meshing parameters, "
                    f"{tag}", out / f"{fa}_meshing_{rpm}rpm.png", rows, head, paper_rpm=rpm))
                plan.finish("plot")
            if fb in sel:
                save(fb, fg.response_figure(
                    runs, p, rpm, f"Fig. {fb[3:]} counterpart: driving gear response, half "
                    f"backlash and DTE, {tag}", out / f"{fb}_response_{rpm}rpm.png",
                    paper_rpm=rpm))
                plan.finish("plot")

    if need_clear:
        keys = [_case_key("dynamic", 3500.0, c) for c in CLEARANCES_M]
        summary["clearance_trend"] = _clearance_trend(summary, keys)
        runs = [(f"clearance {c * 1e6:.0f} \u00b5m", results[k], col, 0.9)
                for c, k, col in zip(CLEARANCES_M, keys, fg.CLEAR_COLORS, strict=True)]
        rows = [summary["cases"][k]["centres"] for k in keys]
        head = tuple(f"{c * 1e6:.0f} \u00b5m" for c in CLEARANCES_M)
        if "fig13" in sel:
            save("fig13", fg.meshing_figure(
                runs, p, 3500.0, "Fig. 13 counterpart: meshing parameters at 3500 rpm for "
                "initial bearing clearances 10, 20, 30 \u00b5m",
                out / "fig13_clearance_meshing.png", rows, head))
            plan.finish("plot")
        if "fig14" in sel:
            save("fig14", fg.response_figure(
                runs, p, 3500.0, "Fig. 14 counterpart: driving gear response at 3500 rpm for "
                "initial bearing clearances 10, 20, 30 \u00b5m",
                out / "fig14_clearance_response.png"))
            plan.finish("plot")

    if "sensitivity" in sel:
        sub = plan.sub("sensitivity")
        sens = {"hertz": an.sweep(runner, "hertz", cfg.sweep_hertz_N_per_m1p5,
                                  lambda f: sub(0.3 * f)),
                "support": an.sweep(runner, "support", cfg.sweep_support_N_per_m,
                                    lambda f: sub(0.3 + 0.2 * f))}
        sens["calibrated_hertz"] = {str(rpm): an.calibrate_hertz(
            runner, PAPER_CENTRES[rpm]["center_distance_m"]) for rpm in SPEEDS_RPM}
        ks10 = 10.0 * p.driven_support.stiffness_x_N_per_m
        sens["calibrated_hertz_stiffer_support"] = {
            "support_N_per_m": ks10,
            **{str(rpm): an.calibrate_hertz(runner, PAPER_CENTRES[rpm]["center_distance_m"],
                                            support_stiffness=ks10) for rpm in SPEEDS_RPM}}
        sens["rigid_support_limit"] = an.support_limit(runner)
        sub(0.6)
        cal = {}
        for i, rpm in enumerate(SPEEDS_RPM):
            kb = sens["calibrated_hertz"][str(rpm)]
            if kb is None:
                continue
            res = runner.run("dynamic", rpm, c10, hertz_constant=kb,
                             revolutions=cfg.calibration_revolutions[rpm])
            cal[str(rpm)] = {"hertz_constant_N_per_m1p5": kb, "centres": an.centres(res),
                             "peak_to_peak": an.ranges(res)}
            sub(0.6 + 0.2 * (i + 1))
        sens["calibrated_dynamic"] = cal
        summary["sensitivity"] = sens
        save("sensitivity", fg.sensitivity_figure(sens, p, out / "sensitivity_center_distance.png"))
        plan.finish("sensitivity")
        plan.finish("plot")

    if "consistency" in sel:
        save("consistency", fg.consistency_figure(summary["paper_consistency"],
                                                  out / "consistency_paper_numbers.png"))
        plan.finish("plot")

    summary["conclusions"] = _conclusions(summary)
    summary["modelling_choices"] = modelling_choices(p, cfg)
    summary["run_time_s"] = time.perf_counter() - t_start
    # keep the documented order
    summary = {k: summary[k] for k in SUMMARY_KEYS if k in summary}
    write_report(summary, out / "REPORT.md")
    with open(out / "summary.json", "w", encoding="utf-8") as fh:
        json.dump(_jsonable(summary), fh, indent=2, allow_nan=False)
    if progress is not None:
        progress(1.0)
    return summary


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# --- pieces of the summary -------------------------------------------------------------------
def _tooth_stiffness_summary(p: SystemParams) -> dict:
    from twin.stiffness import tooth_compliance, tooth_compliance_curve

    g = p.gears
    curve = tooth_compliance_curve(g, "pinion")  # the default numerics (twin.params.Solver)
    u = np.linspace(curve.u_min, curve.u_max, 9)
    direct = tooth_compliance(g, "pinion", u)
    k = 1.0 / curve.compliance_m_per_N
    return {"single_tooth_min_N_per_m": float(k.min()), "single_tooth_max_N_per_m": float(k.max()),
            "table_vs_direct_max_rel_diff": float(np.max(np.abs(curve(u) / direct - 1.0))),
            "roll_angle_range": [curve.u_min, curve.u_max]}


def _static_tvms_table(runner: Runner) -> dict:
    from twin.meshing import mesh_state

    m = runner.model("dynamic")
    l0 = m.params.gears.center_distance0_m
    ls = [l0 + d for d in (-0.5e-3, -0.25e-3, 0.0, 0.25e-3, 0.5e-3)]
    mean, ptp, eps = [], [], []
    for l in ls:
        k, curve, _ = an.static_tvms(m, l)
        mean.append(k)
        ptp.append(float(np.ptp(curve)))
        eps.append(mesh_state(m.params.gears, center_distance_m=l).contact_ratio)
    return {"center_distance_m": ls, "mean_N_per_m": mean, "peak_to_peak_N_per_m": ptp,
            "contact_ratio": eps}


def _speed_trend(summary: dict, c10: float) -> dict:
    a = summary["cases"][_case_key("dynamic", 1000, c10)]
    b = summary["cases"][_case_key("dynamic", 3500, c10)]
    out = {}
    for q in CENTRE_QUANTITIES:
        out[q] = {"model_change": b["centres"][q] - a["centres"][q],
                  "paper_change": PAPER_CENTRES[3500][q] - PAPER_CENTRES[1000][q],
                  "model_peak_to_peak_1000": a["peak_to_peak"][q],
                  "model_peak_to_peak_3500": b["peak_to_peak"][q]}
    out["dte_m"] = {"model_peak_to_peak_1000": a["peak_to_peak"]["dte_m"],
                    "model_peak_to_peak_3500": b["peak_to_peak"]["dte_m"]}
    return out


def _clearance_trend(summary: dict, keys: list[str]) -> dict:
    cases = [summary["cases"][k] for k in keys]
    out: dict = {"clearance_m": list(CLEARANCES_M)}
    for q in CENTRE_QUANTITIES:
        out[q] = [c["centres"][q] for c in cases]
    out["x_p_line_f_rot_m"] = [c["lines"]["x_p_m"]["f_rot"] for c in cases]
    out["x_p_line_f_mesh_m"] = [c["lines"]["x_p_m"]["1f_mesh"] for c in cases]
    out["y_p_line_f_rot_m"] = [c["lines"]["y_p_m"]["f_rot"] for c in cases]
    out["x_p_mean_m"] = [c["means"]["x_p_m"] for c in cases]
    out["dte_peak_to_peak_m"] = [c["peak_to_peak"]["dte_m"] for c in cases]
    out["x_p_peak_to_peak_m"] = [c["peak_to_peak"]["x_p_m"] for c in cases]
    out["k_m_peak_to_peak_N_per_m"] = [c["peak_to_peak"]["mesh_stiffness_N_per_m"]
                                       for c in cases]
    return out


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


def _conclusions(s: dict) -> dict:
    """Verdicts on the paper's three conclusions, from the numbers in the summary."""
    out = {}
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
    out["1"] = c1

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
    out["2"] = c2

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
    out["3"] = c3
    return out


def _unit(q: str) -> tuple[str, float]:
    return {"center_distance_m": ("um", 1e6), "contact_ratio": ("", 1.0),
            "pressure_angle_rad": ("deg", 180.0 / math.pi),
            "deflection_angle_rad": ("deg", 180.0 / math.pi),
            "half_backlash_m": ("um", 1e6)}[q]

