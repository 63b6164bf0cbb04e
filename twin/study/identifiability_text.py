"""REPORT.md of the identifiability study, written from its summary."""

from __future__ import annotations

from pathlib import Path

from .identifiability_summary import NAMES

SHORT = {"identifiable": "I", "identifiable_if_others_known": "k", "not_identifiable": "-",
         "unreliable": "U"}


def _g(v, fmt: str = ".3g") -> str:
    return "n/a" if v is None else format(v, fmt)


def write_report(path: Path, s: dict, keys: dict[str, str]) -> None:
    """Write REPORT.md from the summary; ``keys`` are summary.json's keys and meanings."""
    L = (_method(s) + _clearance_table(s) + _verdicts(s) + _reference_bounds(s)
         + _recommendation(s) + ["## summary.json", ""])
    L += [f"- `{k}`: {v}" for k, v in keys.items()]
    L += ["", "Figures: " + ", ".join(f"`{v}`" for v in s["figures"].values()), ""]
    path.write_text("\n".join(L), encoding="utf-8")


def _method(s: dict) -> list[str]:
    """The title, the settings of the run and the method (Fisher information, bias)."""
    st, par = s["settings"], s["parameters"]
    return ["# Identifiability of the gear-bearing parameters from the accelerometers", "",
            f"Windows of {st['window_s']:g} s of whole shaft turns per condition (run-ups "
            f"{st['window_s'] * 5 / 3:g} s) after {st['settle_s']:g} s of settling, "
            f"{st['sample_rate_hz']:g} Hz, white noise {st['noise_rms_m_per_s2']:g} m/s^2 per "
            f"channel (the plant's default){'; quick mode' if st['quick'] else ''}. "
            f"Run time {s['run_time_s']:.1f} s.", "",
            "Method: central finite differences of the simulated channels a_xp, a_yp, a_xg, "
            "a_yg (forward for the eccentricities; steps 1e-4 in ln p, 0.1 um, 0.1 deg) in "
            "log-parameters (relative) or, for "
            "eccentricities, gravity direction, sensor turns and delay, in the value itself; "
            "exact derivatives for the sensor gains, turns and delay; Fisher information "
            "F = J^T J / sigma^2; Cramer-Rao bound sqrt((F^-1)_ii) with all parameters free, "
            "1/sqrt(F_ii) with the others known. Sensitivities recomputed with "
            f"{st['second_step_factor']:g}x the steps; a parameter whose sensitivity moves by "
            f"more than {st['fd_tolerance']:.0%} is *unreliable* there (non-smooth, chaotic "
            "response: its local bound means nothing). A parameter is *identifiable* when its "
            "all-free bound is below its tolerance (10 % for log-parameters; "
            + ", ".join(f"{n} {par[n]['tolerance_in_unit']:g} {par[n]['unit']}" for n in NAMES
                        if par[n]["coordinate"] == "linear") + ").", "",
            "Bias: with the clearance (and the set S) fitted and K_b fixed 1 % wrong, the "
            "linearised fit moves by -(J_S^T J_S)^-1 J_S^T J_k dk. Sign: a model K_b 1 % above "
            "the true one gives a clearance estimate that much above the truth (a stiffer "
            "bearing in the model needs a wider clearance to deflect as much). The states are "
            "the model's own here (a batch fit); a filter that also moves the states sees a "
            "similar figure: the issue's replays at 3500 rpm moved the clearance by +10.8 / "
            "-8.9 um for a plant K_b x0.95 / x1.05, about 2 um per 1 %.", ""]


def _clearance_table(s: dict) -> list[str]:
    """The clearance against K_b per condition, and what separates the two."""
    cond, comb = s["conditions"], s["combined"]
    L = ["## Clearance against K_b", "",
         "| condition | CRB clearance all free (um) | CRB clearance, K_b known (um) | CRB K_b "
         "(%) | corr(clearance, K_b) | clearance error per 1 % K_b (um), clearance alone / "
         "with the augmented set | sensitivities |",
         "|---|---|---|---|---|---|---|"]
    for name, d in list(cond.items()) + [(f"{k} (combined)", v) for k, v in comb.items()]:
        ch = d["clearance_vs_hertz"]
        L.append(f"| {name} | {_g(d['crb']['clearance']['all_free'])} | "
                 f"{_g(ch['crb_clearance_um_hertz_known'])} | "
                 f"{_g(d['crb']['hertz_constant']['all_free'])} | "
                 f"{ch['correlation_pair']:+.3f} | "
                 f"{ch['clearance_bias_um_per_pct_hertz_alone']:+.2f} / "
                 f"{ch['clearance_bias_um_per_pct_hertz_with_augmented']:+.2f} | "
                 f"{'unreliable' if d['verdict']['clearance'] == 'unreliable' else 'smooth'} |")
    return L + ["", _separation_text(cond, comb, s["findings"]), ""]


def _mark(d: dict, n: str) -> str:
    """The verdict's letter, starred where the response is not smooth over real errors."""
    rough = d["verdict"][n] != "unreliable" and not d.get(
        "smooth_over_real_errors", {}).get(n, True)
    return SHORT[d["verdict"][n]] + ("*" if rough else "")


def _verdicts(s: dict) -> list[str]:
    """Every parameter's verdict in every condition and combination."""
    cond, comb = s["conditions"], s["combined"]
    L = ["## Verdicts per condition", "",
         "I identifiable with all others free, k only with the others known, - not, "
         "U unreliable (chaotic: the sensitivity depends on the step); * the response is not "
         "smooth over a 1 % (or 10x) error (a tooth impact comes or goes), so the bound holds "
         "only for smaller errors.", "",
         "| parameter | " + " | ".join(cond) + " | " + " | ".join(comb) + " |",
         "|---|" + "---|" * (len(cond) + len(comb))]
    for n in NAMES:
        L.append(f"| {n} | " + " | ".join(_mark(d, n) for d in cond.values())
                 + " | " + " | ".join(_mark(d, n) for d in comb.values()) + " |")
    return L


def _reference_bounds(s: dict) -> list[str]:
    """Bounds, eigen-directions and clearance biases at the reference condition."""
    par, rec = s["parameters"], s["recommended"]
    ref = s["conditions"][rec["condition"]]
    L = ["", f"## Bounds at the reference condition ({rec['condition']})", "",
         "| parameter | nominal | CRB all free | CRB others known | unit | verdict |",
         "|---|---|---|---|---|---|"]
    for n in NAMES:
        c = ref["crb"][n]
        L.append(f"| {n} | {par[n]['nominal']:g} | {_g(c['all_free'])} | "
                 f"{_g(c['others_known'])} | {par[n]['unit']} | {ref['verdict'][n]} |")
    L += ["", "Eigen-directions of the Fisher information in tolerance units (bound along the "
          "direction; above 1 it is not identifiable). Weakest four and strongest:", ""]
    for e in ref["eigen"][:4] + ref["eigen"][-1:]:
        comp = ", ".join(f"{v:+.2f} {k}" for k, v in e["components"].items())
        L.append(f"- {e['bound_in_tolerances']:.3g}: {comp}")
    cb = ref["clearance_bias_um"]
    L += ["", f"Clearance error (um) when one parameter is fixed wrong by 1 % (log-parameters) "
          f"or by 1 unit (the others), at {rec['condition']}: the clearance fitted alone, and "
          "with the augmented set fitted. This is what a parameter carried as uncertainty "
          "adds to the clearance's sigma (times its prior, in those units).", "",
          "| parameter | unit of error | clearance alone (um) | with the augmented set (um) |",
          "|---|---|---|---|"]
    for n in NAMES[1:]:
        unit = "1 %" if par[n]["coordinate"] == "log" else f"1 {par[n]['unit']}"
        L.append(f"| {n} | {unit} | {cb['clearance_alone'][n]:+.3g} | "
                 f"{cb['with_augmented'][n]:+.3g} |")
    return L


def _recommendation(s: dict) -> list[str]:
    """The recommended sets (augment, calibrate, carry) and what the bounds do not say."""
    rec, f = s["recommended"], s["findings"]
    return ["", "## Recommended parameters", "",
            f"At {rec['condition']} (summary.json `recommended`): greedy, best conditioned "
            "first, a parameter joins while every bound of the set stays below its tolerance "
            "and within 10x its others-known value, and its sensitivity is reliable.", "",
            f"- augment (estimate with the clearance unknown): {', '.join(rec['augment'])}",
            f"- calibrate (fit with the clearance known): {', '.join(rec['calibrate'])}",
            f"- carry as uncertainty: {', '.join(rec['carry_as_uncertainty']) or 'none'}", "",
            "Sensor faults at the reference condition: " + ", ".join(
                f"{k} {v}" for k, v in f["sensor_faults_identifiable_at_reference"].items())
            + ". Biases are DC only (the mean of each channel; the vibration has none), so they "
            "are not in the matrix: their bound is sigma / sqrt(n).", "",
            "## What the bounds do not say", "",
            "The bounds are the noise-limited precision of a model that is exactly right. They "
            "are micrometre fractions: the accelerometers carry far more information than the "
            "noise hides. What limits the virtual sensor is model error, which the bias column "
            "above measures: a K_b 1 % off moves a clearance fitted alone by the tabulated "
            "micrometres, nearly independent of the noise. At 6000 rpm (and in a run-up that "
            "reaches it) the response is chaotic (tooth separation): sensitivities over a "
            "window depend on the step, so no local bound holds there; "
            + (", ".join(f["unreliable_conditions"]) or "none") + " were judged unreliable.", ""]


def _separation_text(cond: dict, comb: dict, f: dict) -> str:
    def corr(d: dict) -> float:
        return d["clearance_vs_hertz"]["correlation_pair"]
    parts = []
    for a, b, what in (("3500_steady", "3500_fluct", "the Eq. 31-32 torque fluctuation"),
                       ("3500_steady", "3500_loadstep", "a load step (+150 N m)"),
                       ("1000_steady", "runup_1000_3500", "a run-up 1000 -> 3500 rpm")):
        if a in cond and b in cond:
            parts.append(f"{what}: {corr(cond[a]):+.3f} -> {corr(cond[b]):+.3f}")
    for k, d in comb.items():
        parts.append(f"combined {k}: {corr(d):+.3f}")
    return ("What separates them (correlation of the clearance and K_b bounds, steady torque "
            "first): " + "; ".join(parts) + f". Least confounded: {f['least_confounded']}. "
            "A correlation near 1 means the accelerometers see only a combination (the static "
            "deflection of the bearing, which the clearance and K_b both set); a change of the "
            "bearing load moves the deflection by an amount that depends on K_b alone.")
