"""``twin study identifiability``: run the conditions, write PNG figures, REPORT.md and
summary.json (the keys are in :mod:`twin.study.identifiability_summary`)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from twin.json_values import jsonable
from twin.params import SystemParams

from .identifiability import (
    COMBINATIONS,
    CONDITIONS,
    PARAMETERS,
    StudySettings,
    run_condition,
)
from .identifiability_summary import (
    FD_TOLERANCE,
    NAMES,
    REFERENCE_CONDITION,
    SUMMARY_KEYS,
    judge,
)

__all__ = ["QUICK", "run_identifiability_study"]

QUICK = StudySettings(window_s=0.06, settle_s=0.1)
"""Short windows for tests (a few seconds in all)."""


def _nominal(params: SystemParams) -> dict:
    out = {}
    for p in PARAMETERS:
        if p.path is None:
            out[p.name] = 0.0 if not p.log else 1.0
        else:
            group, _, name = p.path.partition(".")
            out[p.name] = float(getattr(getattr(params, group), name))
    return out


def _parameters_table(nominal: dict) -> dict:
    return {p.name: {"label": p.label, "path": p.path,
                     "coordinate": "log" if p.log else "linear", "nominal": nominal[p.name],
                     "unit": p.unit, "unit_per_si": p.unit_per_si, "tolerance": p.tolerance,
                     "tolerance_in_unit": (p.tolerance * (100.0 if p.unit == "%" else
                                                          nominal[p.name] * p.unit_per_si))
                     if p.log else p.tolerance * p.unit_per_si}
            for p in PARAMETERS}


def run_identifiability_study(out_dir: str | Path, params: SystemParams, *,
                              quick: bool = False,
                              progress: Callable[[float], None] | None = None) -> dict:
    """Every condition, the combinations, figures, REPORT.md, summary.json; returns the
    summary."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = QUICK if quick else StudySettings()
    nominal = _nominal(params)
    results, conditions = {}, {}
    for k, cond in enumerate(CONDITIONS):
        def part(f: float, k: int = k) -> None:
            if progress is not None:
                progress((k + f) / len(CONDITIONS))
        r = run_condition(params, cond, settings, part)
        results[cond.name] = r
        fim = r.fim(settings.noise_rms_m_per_s2)
        conditions[cond.name] = {"label": cond.label, "window_s": r.window_s,
                                 "n_samples": int(r.acc.shape[0]),
                                 **judge(fim, r.jacobian, r.step_disagreement, nominal,
                                         r.wide_disagreement)}
    combos = dict(COMBINATIONS)
    smooth = [n for n, r in results.items()
              if np.max(r.step_disagreement[:len(NAMES)]) < FD_TOLERANCE]
    combos["all_smooth"] = tuple(smooth)
    combined = {}
    for name, members in combos.items():
        if not members:
            continue
        fim = sum(results[m].fim(settings.noise_rms_m_per_s2) for m in members)
        jac = np.vstack([results[m].jacobian for m in members])
        dis = np.max([results[m].step_disagreement for m in members], axis=0)
        wide = np.max([results[m].wide_disagreement for m in members], axis=0)
        combined[name] = {"members": list(members), **judge(fim, jac, dis, nominal, wide)}
    from .identifiability_figures import write_figures

    figures = write_figures(out, results, conditions, settings)
    ref = conditions[REFERENCE_CONDITION]
    summary = {
        "schema": "gear-twin identifiability study v1",
        "run_time_s": 0.0,
        "settings": {"window_s": settings.window_s, "settle_s": settings.settle_s,
                     "sample_rate_hz": settings.sample_rate_hz,
                     "noise_rms_m_per_s2": settings.noise_rms_m_per_s2,
                     "second_step_factor": settings.second_step_factor, "quick": quick,
                     "fd_tolerance": FD_TOLERANCE},
        "parameters": _parameters_table(nominal),
        "conditions": conditions,
        "combined": combined,
        "recommended": {"condition": REFERENCE_CONDITION, **ref["recommended"],
                        "clearance_bias_um_per_unit_of_carried": {
                            n: ref["clearance_bias_um"]["with_augmented"].get(n)
                            for n in ref["recommended"]["carry_as_uncertainty"]
                            if n != "clearance"}},
        "findings": _findings(conditions, combined),
        "figures": figures,
    }
    summary["run_time_s"] = time.perf_counter() - t0
    with open(out / "summary.json", "w", encoding="utf-8") as fh:
        json.dump(jsonable(summary), fh, indent=1, allow_nan=False)
    from .identifiability_text import write_report

    write_report(out / "REPORT.md", summary, SUMMARY_KEYS)
    return summary


def _findings(conditions: dict, combined: dict) -> dict:
    def row(d: dict) -> dict:
        ch = d["clearance_vs_hertz"]
        return {"crb_clearance_um": d["crb"]["clearance"]["all_free"],
                "crb_hertz_pct": d["crb"]["hertz_constant"]["all_free"],
                "correlation_pair": ch["correlation_pair"],
                "clearance_bias_um_per_pct_hertz": ch["clearance_bias_um_per_pct_hertz_alone"],
                "reliable": d["verdict"]["clearance"] != "unreliable"}
    table = {n: row(d) for n, d in conditions.items()}
    table.update({f"combined:{n}": row(d) for n, d in combined.items()})
    reliable = {n: r for n, r in table.items() if r["reliable"]}
    best = min(reliable, key=lambda n: abs(reliable[n]["correlation_pair"])) if reliable else None
    sensor = [n for n in NAMES if n.startswith(("gain", "turn", "delay"))]
    return {
        "clearance_and_hertz": table,
        "least_confounded": best,
        "unreliable_conditions": [n for n, d in conditions.items()
                                  if d["verdict"]["clearance"] == "unreliable"],
        "sensor_faults_identifiable_at_reference": {
            n: conditions[REFERENCE_CONDITION]["verdict"][n] for n in sensor},
    }
