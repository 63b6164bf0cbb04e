"""The stages of the paper study: each runs its part, adds it to the summary, draws its figures.

:func:`twin.study.run_paper_study` runs them in order: the tooth stiffness (Fig. 3), the
kinematic eccentric mesh (Section 5.1, Fig. 6), the trajectories of Sections 5.2-5.3 (once each,
shared by the figures), the speed and clearance comparisons (Figs. 9-14), the stiffness
sensitivity and the paper's own consistency.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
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

ProgressFn = Callable[[float], None]


class Plan:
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


def case_key(kind: str, rpm: float, clearance: float, form: str | None = None) -> str:
    """The name of a trajectory in the summary's ``cases``, e.g. ``dynamic_1000rpm_10um``."""
    tag = "" if form is None else f"_{form}"
    return f"{kind}{tag}_{int(rpm)}rpm_{clearance * 1e6:.0f}um"


SPEED_FIGURES = ("fig09", "fig10", "fig11", "fig12")
"""Section 5.2's figures: they need the 1000 and 3500 rpm trajectories of the three models."""
CLEARANCE_FIGURES = ("fig13", "fig14")
"""Section 5.3's figures: they need the 3500 rpm trajectories at the three clearances."""

Case = tuple[str, float, float, str | None]
"""A trajectory of the study: model kind, speed (rpm), bearing clearance (m), deflection form."""


@dataclass
class Study:
    """What the stages of one study share: the selection, the runs, progress and output."""

    sel: list[str]
    runner: Runner
    plan: Plan
    out: Path
    summary: dict

    def save(self, fid: str, path: Path) -> None:
        """Record the figure ``fid`` as drawn to ``path``."""
        self.summary["figures"][fid] = path.name


def cases_needed(sel: list[str], c10: float) -> list[Case]:
    """The trajectories the selected figures need, each once, in run order."""
    cases: list[Case] = []
    if any(f in sel for f in SPEED_FIGURES):
        cases += [(k, rpm, c10, f) for rpm in SPEEDS_RPM
                  for k, f in (("dynamic", None), ("classic", None), ("dynamic", PRINTED))]
    if any(f in sel for f in CLEARANCE_FIGURES):
        cases += [("dynamic", 3500.0, c, None) for c in CLEARANCES_M]
    return list(dict.fromkeys((k, float(r), float(c), f) for k, r, c, f in cases))


def progress_plan(sel: list[str], cfg: StudyConfig, cases: list[Case],
                  progress: ProgressFn | None) -> Plan:
    """Progress weights: the trajectories by data time integrated, the rest by experience."""
    rev_s = {rpm: cfg.duration_s(rpm) + cfg.settle_s for rpm in SPEEDS_RPM}
    weights: dict[str, float] = {"fig03": 0.5 if "fig03" in sel else 0.0,
                                 "fig06": 3.0 if "fig06" in sel else 0.0,
                                 "sensitivity": 4.0 if "sensitivity" in sel else 0.0,
                                 "plot": 0.6}
    for k, r, c, f in cases:
        weights[case_key(k, r, c, f)] = rev_s[int(r)] * (0.6 if k == "classic" else 1.0)
    return Plan(weights, progress, len(sel))


def base_summary(runner: Runner) -> dict:
    """The summary's parts that every run has: configuration, parameters, paper checks."""
    p, cfg = runner.params, runner.config
    return {"schema": "twin-study-paper/1", "figures": {},
            "config": {"sample_rate_hz": cfg.sample_rate_hz, "settle_s": cfg.settle_s,
                       "revolutions": {str(k): v for k, v in cfg.revolutions.items()},
                       "eccentricity_m": cfg.eccentricity_m,
                       "kinematic_rpm": cfg.kinematic_rpm,
                       "kinematic_revolutions": cfg.kinematic_revolutions},
            "parameters": p.to_dict(),
            "paper_centres": {str(k): v for k, v in PAPER_CENTRES.items()},
            "paper_consistency": an.paper_consistency(p.gears),
            "model_checks": {
                "bearing_load": an.bearing_load_check(runner.model("dynamic")),
                "bearing_load_eq25_as_printed": an.bearing_load_check(
                    runner.model("dynamic", form=PRINTED))}}


def tooth_stiffness_stage(st: Study) -> None:
    """Fig. 3: the tooth stiffness tables against the integrals they tabulate."""
    from . import figures as fg

    p = st.runner.params
    st.summary["tooth_stiffness"] = _tooth_stiffness_summary(p)
    st.save("fig03", fg.fig03(p, st.out / "fig03_tooth_stiffness.png"))
    st.plan.finish("fig03")


def eccentric_stage(st: Study) -> None:
    """Section 5.1 (Fig. 6): the kinematic eccentric mesh."""
    from . import figures as fg

    runner = st.runner
    p, cfg = runner.params, runner.config
    kin = an.kinematic_eccentric(runner.model("dynamic"), cfg)
    st.plan.sub("fig06")(0.8)
    st.summary["eccentric"] = an.kinematic_summary(kin, p.gears, cfg)
    st.summary["static_tvms_vs_center_distance"] = _static_tvms_table(runner)
    st.save("fig06", fg.fig06(kin, p, cfg, st.out / "fig06_eccentric_tvms.png"))
    st.plan.finish("fig06")


def run_cases(st: Study, cases: list[Case]) -> dict:
    """Run the trajectories; their summaries go to ``cases``, the results are returned."""
    results = {}
    for k, r, c, f in cases:
        key = case_key(k, r, c, f)
        results[key] = st.runner.run(k, r, c, form=f, progress=st.plan.sub(key))
        st.plan.finish(key)
    if results:
        g = st.runner.params.gears
        st.summary["cases"] = {key: an.case_summary(res, g) for key, res in results.items()}
    return results


def speed_stage(st: Study, results: dict) -> None:
    """Section 5.2 (Figs. 9-12): dynamic against classic model at 1000 and 3500 rpm."""
    from . import figures as fg

    p, summary, out = st.runner.params, st.summary, st.out
    c10 = p.bearing.clearance_m
    table = _centres_table(summary, c10)
    summary["centres_table"] = table
    summary["speed_trend"] = _speed_trend(summary, c10)
    for rpm, (fa, fb) in zip(SPEEDS_RPM, (("fig09", "fig10"), ("fig11", "fig12")),
                             strict=True):
        dyn = results[case_key("dynamic", rpm, c10)]
        cls = results[case_key("classic", rpm, c10)]
        runs = [("dynamic model", dyn, fg.DYN, 0.9), ("classic model (Eq. 30)", cls,
                                                      fg.CLS, 0.9)]
        rows = [table[str(rpm)]["dynamic"], table[str(rpm)]["classic"], PAPER_CENTRES[rpm]]
        head = ("dynamic", "classic", "paper")
        tag = f"{rpm} rpm, bearing clearance {c10 * 1e6:.0f} \u00b5m"
        if fa in st.sel:
            st.save(fa, fg.meshing_figure(
                runs, p, rpm, f"Fig. {fa[3:].lstrip('0')} counterpart: meshing parameters, "
                f"{tag}", out / f"{fa}_meshing_{rpm}rpm.png", rows, head, paper_rpm=rpm))
            st.plan.finish("plot")
        if fb in st.sel:
            st.save(fb, fg.response_figure(
                runs, p, rpm, f"Fig. {fb[3:]} counterpart: driving gear response, half "
                f"backlash and DTE, {tag}", out / f"{fb}_response_{rpm}rpm.png",
                paper_rpm=rpm))
            st.plan.finish("plot")


def clearance_stage(st: Study, results: dict) -> None:
    """Section 5.3 (Figs. 13-14): bearing clearance 10, 20, 30 um at 3500 rpm."""
    from . import figures as fg

    p, summary, out = st.runner.params, st.summary, st.out
    keys = [case_key("dynamic", 3500.0, c) for c in CLEARANCES_M]
    summary["clearance_trend"] = _clearance_trend(summary, keys)
    runs = [(f"clearance {c * 1e6:.0f} \u00b5m", results[k], col, 0.9)
            for c, k, col in zip(CLEARANCES_M, keys, fg.CLEAR_COLORS, strict=True)]
    rows = [summary["cases"][k]["centres"] for k in keys]
    head = tuple(f"{c * 1e6:.0f} \u00b5m" for c in CLEARANCES_M)
    if "fig13" in st.sel:
        st.save("fig13", fg.meshing_figure(
            runs, p, 3500.0, "Fig. 13 counterpart: meshing parameters at 3500 rpm for "
            "initial bearing clearances 10, 20, 30 \u00b5m",
            out / "fig13_clearance_meshing.png", rows, head))
        st.plan.finish("plot")
    if "fig14" in st.sel:
        st.save("fig14", fg.response_figure(
            runs, p, 3500.0, "Fig. 14 counterpart: driving gear response at 3500 rpm for "
            "initial bearing clearances 10, 20, 30 \u00b5m",
            out / "fig14_clearance_response.png"))
        st.plan.finish("plot")


def sensitivity_stage(st: Study) -> None:
    """The mean centre distance against the stiffnesses the paper leaves open."""
    from . import figures as fg

    runner = st.runner
    p, cfg = runner.params, runner.config
    c10 = p.bearing.clearance_m
    sub = st.plan.sub("sensitivity")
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
    st.summary["sensitivity"] = sens
    st.save("sensitivity", fg.sensitivity_figure(sens, p,
                                                 st.out / "sensitivity_center_distance.png"))
    st.plan.finish("sensitivity")
    st.plan.finish("plot")


def consistency_stage(st: Study) -> None:
    """What the paper's own numbers imply under Eq. 3, 8-11 and 27 (a figure only)."""
    from . import figures as fg

    st.save("consistency", fg.consistency_figure(st.summary["paper_consistency"],
                                                 st.out / "consistency_paper_numbers.png"))
    st.plan.finish("plot")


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


def _centres_table(summary: dict, c10: float) -> dict:
    """Per speed: the paper's centres, the three models' and the dynamic minus the paper."""
    table = {}
    for rpm in SPEEDS_RPM:
        dyn = summary["cases"][case_key("dynamic", rpm, c10)]["centres"]
        cls = summary["cases"][case_key("classic", rpm, c10)]["centres"]
        pap = PAPER_CENTRES[rpm]
        printed = summary["cases"][case_key("dynamic", rpm, c10, PRINTED)]["centres"]
        table[str(rpm)] = {"paper": pap, "dynamic": dyn, "classic": cls,
                           "dynamic_eq25_as_printed": printed,
                           "dynamic_minus_paper": {q: dyn[q] - pap[q]
                                                   for q in CENTRE_QUANTITIES}}
    return table


def _speed_trend(summary: dict, c10: float) -> dict:
    a = summary["cases"][case_key("dynamic", 1000, c10)]
    b = summary["cases"][case_key("dynamic", 3500, c10)]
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
