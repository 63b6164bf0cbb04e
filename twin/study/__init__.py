"""Reproduction of Song et al. 2025, Section 5: figures, REPORT.md and summary.json.

``run_paper_study(out_dir)`` runs Section 5.1 (kinematic eccentricity, Fig. 6), Section 5.2
(1000 and 3500 rpm, dynamic against classic model, Figs. 9-12) and Section 5.3 (bearing
clearance 10/20/30 um at 3500 rpm, Figs. 13-14), the tooth stiffness of Fig. 3, the paper's
own numbers under Eq. 3, 11 and 27, and the sensitivity of the mean centre distance to the
stiffnesses the paper leaves open.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path

from twin.json_values import jsonable
from twin.params import SystemParams

from .analysis import Runner, StudyConfig
from .conclusions import conclusions
from .stages import (
    CLEARANCE_FIGURES,
    SPEED_FIGURES,
    ProgressFn,
    Study,
    base_summary,
    cases_needed,
    clearance_stage,
    consistency_stage,
    eccentric_stage,
    progress_plan,
    run_cases,
    sensitivity_stage,
    speed_stage,
    tooth_stiffness_stage,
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


def run_paper_study(out_dir: str | Path, only: Iterable[str] | None = None,
                    params: SystemParams | None = None, config: StudyConfig | None = None,
                    progress: ProgressFn | None = None) -> dict:
    """Run the selected parts, write the PNGs, REPORT.md and summary.json; return the summary."""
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
    cases = cases_needed(sel, p.bearing.clearance_m)
    st = Study(sel, runner, progress_plan(sel, cfg, cases, progress), out, base_summary(runner))
    if "fig03" in sel:
        tooth_stiffness_stage(st)
    if "fig06" in sel:
        eccentric_stage(st)
    results = run_cases(st, cases)
    if any(f in sel for f in SPEED_FIGURES):
        speed_stage(st, results)
    if any(f in sel for f in CLEARANCE_FIGURES):
        clearance_stage(st, results)
    if "sensitivity" in sel:
        sensitivity_stage(st)
    if "consistency" in sel:
        consistency_stage(st)

    summary = st.summary
    summary["conclusions"] = conclusions(summary)
    summary["modelling_choices"] = modelling_choices(p, cfg)
    summary["run_time_s"] = time.perf_counter() - t_start
    # keep the documented order
    summary = {k: summary[k] for k in SUMMARY_KEYS if k in summary}
    write_report(summary, out / "REPORT.md")
    with open(out / "summary.json", "w", encoding="utf-8") as fh:
        json.dump(jsonable(summary), fh, indent=2, allow_nan=False)
    if progress is not None:
        progress(1.0)
    return summary
