"""summary.json of ``twin study identifiability``: bounds, verdicts and recommendations.

Keys (``SUMMARY_KEYS`` says the same, and REPORT.md lists them):

* ``conditions.<name>`` and ``combined.<name>`` (a sum of Fisher matrices over conditions):
  ``crb`` {parameter: {``all_free``, ``others_known`` (in the parameter's ``unit``),
  ``relative_all_free`` (bound / tolerance)}}, ``identifiable`` {parameter: bool},
  ``verdict`` {parameter: "identifiable" | "identifiable_if_others_known" |
  "not_identifiable" | "unreliable"}, ``fd_disagreement`` {parameter: float},
  ``smooth_over_real_errors`` {parameter: bool} and ``wide_step_disagreement`` (1 % steps),
  ``clearance_vs_hertz`` {...}, ``clearance_bias_um`` {``clearance_alone``,
  ``with_augmented``: {parameter: clearance error in um per 1 % (log-parameters) or per 1
  unit of that parameter fixed wrong}}, ``eigen`` [weakest direction first], ``recommended``
  {``augment``, ``calibrate``, ``carry_as_uncertainty``: [parameter names]}.
* ``recommended``: the reference condition's lists (what ``twin calibrate`` and the UKF
  augmentation read): ``augment`` (estimate jointly with an unknown clearance),
  ``calibrate`` (fit on a drive with the clearance known), ``carry_as_uncertainty`` (the rest).
"""

from __future__ import annotations

import numpy as np

from .identifiability import PARAMETERS, analyse_fim, bias_of_fixed, greedy_set

NAMES = [p.name for p in PARAMETERS]
I_C, I_K = NAMES.index("clearance"), NAMES.index("hertz_constant")
FD_TOLERANCE = 0.1
"""Sensitivities that move by more than this between the two step sizes are unreliable."""
REFERENCE_CONDITION = "3500_fluct"
"""The song2025 drive (3500 rpm, Eq. 31-32 torques): the recommendation's condition."""

SUMMARY_KEYS: dict[str, str] = {
    "schema": "format name and version of this file",
    "run_time_s": "wall time of the study (s)",
    "settings": "window, settling, sample rate, noise RMS, second-step factor, quick flag",
    "parameters": "per parameter: label, SystemParams path (null for sensor ones), "
                  "coordinate (log or linear), nominal value (SI), unit, unit_per_si, "
                  "tolerance (coordinate units) and tolerance_in_unit",
    "conditions": "per operating condition: label, window_s, n_samples; crb {parameter: "
                  "{all_free, others_known (in the parameter's unit), relative_all_free "
                  "(bound / tolerance)}}; identifiable {parameter: bool}; verdict {parameter: "
                  "identifiable | identifiable_if_others_known | not_identifiable | "
                  "unreliable}; fd_disagreement {parameter: relative change of the "
                  "sensitivity with the second step}; smooth_over_real_errors {parameter: "
                  "bool: the sensitivity at a 1 % (or 10x) step is within 10 %} and "
                  "wide_step_disagreement; clearance_vs_hertz {correlation_pair, "
                  "correlation_all_free, crb_clearance_um_pair, crb_hertz_pct_pair, "
                  "crb_clearance_um_hertz_known, clearance_bias_um_per_pct_hertz_alone, "
                  "clearance_bias_um_per_pct_hertz_with_augmented, "
                  "augmented_set_for_that_bias}; clearance_bias_um {per, clearance_alone, "
                  "with_augmented: {parameter: um per 1 % or per unit}}; eigen [{"
                  "bound_in_tolerances, components: {parameter: weight}}, weakest first]; "
                  "recommended {augment, calibrate, carry_as_uncertainty}",
    "combined": "the same for sums of Fisher matrices over several conditions",
    "recommended": "condition (the reference, 3500_fluct), augment (estimate with the "
                   "clearance unknown), calibrate (fit with the clearance known), "
                   "carry_as_uncertainty (lists of parameter names), "
                   "clearance_bias_um_per_unit_of_carried {parameter: clearance error in um "
                   "per 1 % or per unit of it, with the augment set fitted}",
    "findings": "the report's conclusions in numbers",
    "figures": "figure id -> PNG file name",
}


def _in_unit(value: float, i: int, nominal: dict) -> float:
    p = PARAMETERS[i]
    if p.log:
        # a relative bound; in the parameter's unit for those with a physical unit
        return value * (nominal[p.name] * p.unit_per_si if p.unit not in ("%",) else 100.0)
    return value * p.unit_per_si


def judge(fim: np.ndarray, jac: np.ndarray | None, disagreement: np.ndarray,
          nominal: dict, wide: np.ndarray | None = None) -> dict:
    """Bounds, verdicts, the clearance-K_b confounding, eigenvectors and recommendations."""
    tol = np.array([p.tolerance for p in PARAMETERS])
    fd_ok = disagreement < FD_TOLERANCE
    a = _analyse_reliable(fim, fd_ok)
    out: dict = {"crb": {}, "identifiable": {}, "verdict": {}, "fd_disagreement": {}}
    for i, name in enumerate(NAMES):
        out["crb"][name] = {"all_free": _in_unit(a["crb_all"][i], i, nominal),
                            "others_known": _in_unit(a["crb_alone"][i], i, nominal),
                            "relative_all_free": float(a["crb_all"][i] / tol[i])}
        ident = bool(fd_ok[i] and a["crb_all"][i] < tol[i])
        out["identifiable"][name] = ident
        if not fd_ok[i]:
            verdict = "unreliable"
        elif ident:
            verdict = "identifiable"
        elif a["crb_alone"][i] < tol[i]:
            verdict = "identifiable_if_others_known"
        else:
            verdict = "not_identifiable"
        out["verdict"][name] = verdict
        out["fd_disagreement"][name] = float(disagreement[i])
    if wide is not None:
        out["smooth_over_real_errors"] = {n: bool(wide[i] < FD_TOLERANCE)
                                          for i, n in enumerate(NAMES)}
        out["wide_step_disagreement"] = {n: float(wide[i]) for i, n in enumerate(NAMES)}
    usable = [i for i in range(len(NAMES)) if fd_ok[i]]
    others = [i for i in usable if i != I_C]
    augment = greedy_set(fim, tol, [I_C], others) if fd_ok[I_C] else []
    calibrate = greedy_set(fim, tol, [], others)
    rest = [n for i, n in enumerate(NAMES) if i not in augment]
    out["recommended"] = {"augment": [NAMES[i] for i in augment],
                          "calibrate": [NAMES[i] for i in calibrate],
                          "carry_as_uncertainty": rest}
    out["clearance_vs_hertz"] = _confounding(fim, jac, a, augment, nominal)
    out["clearance_bias_um"] = _clearance_biases(fim, augment, nominal)
    order = np.argsort(-a["eig_bound"])
    out["eigen"] = [{"bound_in_tolerances": float(a["eig_bound"][j]),
                     "components": {NAMES[i]: float(a["eig_vectors"][i, j])
                                    for i in np.argsort(-np.abs(a["eig_vectors"][:, j]))[:4]}}
                    for j in order]
    return out


def _clearance_biases(fim: np.ndarray, augment: list[int], nominal: dict) -> dict:
    """Clearance error (um) per unit error of each other parameter held fixed (per 1 % for a
    log-parameter, per 1 unit otherwise), with the clearance fitted alone and with the
    augmented set: -(F_SS^-1 F_Sk)_c dk, the normal equations' answer."""
    c_um = nominal["clearance"] * 1e6
    alone, joint = {}, {}
    for k, p in enumerate(PARAMETERS):
        if k == I_C:
            continue
        dk = np.log(1.01) if p.log else 1.0 / p.unit_per_si
        alone[p.name] = float(-fim[I_C, k] / fim[I_C, I_C] * dk * c_um)
        fitted = [i for i in augment if i != k] or [I_C]
        sol = np.linalg.lstsq(fim[np.ix_(fitted, fitted)], fim[fitted, k], rcond=None)[0]
        joint[p.name] = float(-sol[fitted.index(I_C)] * dk * c_um)
    return {"per": "1 % of a log-parameter, 1 unit of the others", "clearance_alone": alone,
            "with_augmented": joint}


def _analyse_reliable(fim: np.ndarray, fd_ok: np.ndarray) -> dict:
    """analyse_fim over the parameters with reliable sensitivities only (an unreliable
    column would lend the others information that is not there); the rest get inf/NaN."""
    idx = np.nonzero(fd_ok)[0]
    n = fim.shape[0]
    full = {"crb_all": np.full(n, np.inf), "crb_alone": np.full(n, np.inf),
            "correlation": np.full((n, n), np.nan), "eig_bound": np.array([]),
            "eig_vectors": np.zeros((n, 0))}
    if idx.size == 0:
        return full
    sub = analyse_fim(fim[np.ix_(idx, idx)], idx)
    full["crb_all"][idx] = sub["crb_all"]
    full["crb_alone"][idx] = sub["crb_alone"]
    full["correlation"][np.ix_(idx, idx)] = sub["correlation"]
    full["eig_bound"] = sub["eig_bound"]
    full["eig_vectors"] = np.zeros((n, idx.size))
    full["eig_vectors"][idx] = sub["eig_vectors"]
    return full


def _confounding(fim: np.ndarray, jac: np.ndarray | None, a: dict, augment: list[int],
                 nominal: dict) -> dict:
    pair = [I_C, I_K]
    sub = fim[np.ix_(pair, pair)]
    cov = np.linalg.pinv(sub, hermitian=True)
    corr_pair = float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]))
    c_um = nominal["clearance"] * 1e6
    out = {"correlation_all_free": float(a["correlation"][I_C, I_K]),
           "correlation_pair": corr_pair,
           "crb_clearance_um_pair": float(np.sqrt(cov[0, 0]) * c_um),
           "crb_hertz_pct_pair": float(np.sqrt(cov[1, 1]) * 100.0),
           "crb_clearance_um_hertz_known": float(c_um / np.sqrt(fim[I_C, I_C]))}
    # bias per 1 % of K_b fixed wrong, from the normal equations (needs only the FIM)
    dk = np.log(1.01)
    out["clearance_bias_um_per_pct_hertz_alone"] = float(-fim[I_C, I_K] / fim[I_C, I_C] * dk
                                                         * c_um)
    fitted = [i for i in augment if i != I_K] or [I_C]
    if jac is not None:
        bias = bias_of_fixed(jac, fitted, I_K, dk)
    else:
        f_ss = fim[np.ix_(fitted, fitted)]
        bias = -np.linalg.lstsq(f_ss, fim[fitted, I_K], rcond=None)[0] * dk
    out["clearance_bias_um_per_pct_hertz_with_augmented"] = float(bias[fitted.index(I_C)]
                                                                  * c_um)
    out["augmented_set_for_that_bias"] = [NAMES[i] for i in fitted]
    return out
