"""Figures of the identifiability study (PNG, matplotlib's Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .identifiability import PARAMETERS, StudySettings  # noqa: E402
from .identifiability_summary import I_C, I_K, NAMES  # noqa: E402

DPI = 110


def write_figures(out: Path, results: dict, conditions: dict,
                  settings: StudySettings) -> dict[str, str]:
    files = {"crb": "crb.png", "clearance_hertz": "clearance_hertz.png",
             "eigen": "eigen.png", "sensitivity_traces": "sensitivity_traces.png"}
    _crb(out / files["crb"], conditions)
    _confounding(out / files["clearance_hertz"], conditions)
    _eigen(out / files["eigen"], conditions)
    _traces(out / files["sensitivity_traces"], results, settings)
    return files


def _crb(path: Path, conditions: dict) -> None:
    fig, ax = plt.subplots(figsize=(12, 5))
    names = list(conditions)
    width = 0.8 / len(names)
    x = np.arange(len(NAMES))
    for j, c in enumerate(names):
        rel = [conditions[c]["crb"][n]["relative_all_free"] for n in NAMES]
        rel = [r if r is not None and np.isfinite(r) else 1e6 for r in rel]
        unreliable = [conditions[c]["verdict"][n] == "unreliable" for n in NAMES]
        bars = ax.bar(x + j * width, rel, width, label=c)
        for b, u in zip(bars, unreliable, strict=True):
            if u:
                b.set_hatch("//")
                b.set_alpha(0.35)
    ax.axhline(1.0, color="k", lw=1)
    ax.set_yscale("log")
    ax.set_xticks(x + 0.4, NAMES, rotation=45, ha="right")
    ax.set_ylabel("CRB (all free) / tolerance")
    ax.set_title("Cramer-Rao bounds at the sensor noise (hatched: sensitivities unreliable)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _confounding(path: Path, conditions: dict) -> None:
    names = list(conditions)
    ch = [conditions[c]["clearance_vs_hertz"] for c in names]
    ok = [conditions[c]["verdict"]["clearance"] != "unreliable" for c in names]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    colours = ["C0" if o else "0.7" for o in ok]
    axes[0].bar(names, [abs(d["correlation_pair"]) for d in ch], color=colours)
    axes[0].set_ylabel("|correlation| of the clearance and K_b bounds")
    axes[0].set_ylim(0, 1)
    axes[1].bar(names, [d["clearance_bias_um_per_pct_hertz_alone"] for d in ch],
                color=colours)
    axes[1].set_ylabel("clearance error per 1 % K_b error (um)")
    for ax in axes:
        ax.tick_params(axis="x", rotation=45)
    fig.suptitle("Clearance against the bearing Hertz constant (grey: chaotic, unreliable)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _eigen(path: Path, conditions: dict) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for c, d in conditions.items():
        if d["verdict"]["clearance"] == "unreliable":
            continue
        bounds = [e["bound_in_tolerances"] for e in d["eigen"]]
        ax.semilogy(range(1, len(bounds) + 1), bounds, "o-", label=c)
    ax.axhline(1.0, color="k", lw=1)
    ax.set_xlabel("direction (weakest first)")
    ax.set_ylabel("1 / sqrt(eigenvalue), tolerance units")
    ax.set_title("Eigen-directions of the scaled Fisher information")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _traces(path: Path, results: dict, settings: StudySettings) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=False)
    for ax, name in zip(axes, ("3500_steady", "3500_loadstep"), strict=True):
        if name not in results:
            continue
        r = results[name]
        n = r.acc.shape[0]
        jc = r.jacobian[:, I_C].reshape(n, 4)[:, 1]
        jk = r.jacobian[:, I_K].reshape(n, 4)[:, 1]
        scale = -np.dot(jc, jk) / max(np.dot(jk, jk), 1e-300)
        ax.plot(r.t_s, jc, lw=0.8, label="d a_yp / d ln(clearance)")
        ax.plot(r.t_s, -scale * jk, lw=0.8, alpha=0.8,
                label=f"{-scale:.2f} x d a_yp / d ln(K_b) (least-squares match)")
        ax.set_title(name)
        ax.set_ylabel("m/s^2 per unit ln")
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


__all__ = ["PARAMETERS", "write_figures"]
