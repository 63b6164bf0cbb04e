"""Figures of the paper study, each the counterpart of a figure of Song et al. 2025.

Quantities arrive in SI and are converted here (mm, um, deg) for the axes only.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from twin.meshing import gear_roll, roll_end, roll_start  # noqa: E402
from twin.simulation import SimulationResult, amplitude_spectrum  # noqa: E402
from twin.stiffness import (  # noqa: E402
    hertz_stiffness_N_per_m,
    tooth_compliance,
    tooth_compliance_curve,
)

from .analysis import PAPER_CENTRES, mesh_hz, rotation_hz  # noqa: E402

DPI = 110
STYLE = {"axes.grid": True, "grid.alpha": 0.35, "font.size": 9, "axes.titlesize": 9.5,
         "legend.fontsize": 8, "axes.labelsize": 9, "figure.titlesize": 12}
DYN, CLS = "tab:blue", "tab:red"
CLEAR_COLORS = ("tab:blue", "tab:orange", "tab:green")

# (quantity, scale to display unit, axis label)
QUANT = {
    "center_distance_m": (1e3, "centre distance L (mm)"),
    "contact_ratio": (1.0, "contact ratio \u03b5 (-)"),
    "pressure_angle_rad": (180.0 / math.pi, "pressure angle \u03b1 (deg)"),
    "deflection_angle_rad": (180.0 / math.pi, "deflection angle \u03b2 (deg)"),
    "half_backlash_m": (1e6, "half backlash b\u209c (\u00b5m)"),
    "dte_m": (1e6, "dynamic transmission error \u03b4 (\u00b5m)"),
    "mesh_stiffness_N_per_m": (1e-8, "mesh stiffness k\u2098 (10\u2078 N/m)"),
    "x_p_m": (1e6, "driving gear x\u209a (\u00b5m)"),
    "y_p_m": (1e6, "driving gear y\u209a (\u00b5m)"),
}
SPEC_UNIT = {"mesh_stiffness_N_per_m": (1e-6, "amplitude (10\u2076 N/m)"),
             "x_p_m": (1e6, "amplitude (\u00b5m)"), "y_p_m": (1e6, "amplitude (\u00b5m)")}


def _fig(rows: int, cols: int, title: str, height: float | None = None):
    fig, axes = plt.subplots(rows, cols, figsize=(12.5, height or 3.0 * rows + 0.6),
                             squeeze=False)
    fig.suptitle(title, fontweight="bold")
    return fig, axes


def _save(fig, path: Path) -> Path:
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _label(ax, letter: str) -> None:
    ax.text(0.005, 1.01, f"({letter})", transform=ax.transAxes, fontweight="bold",
            va="bottom", ha="left")


def _spectrum(ax, series, fs: float, q: str, f_lo: float, f_hi: float, marks=(),
              title: str = "") -> float:
    """Amplitude spectra (Hann, amplitude-correct) of several signals on log axes."""
    scale, ylab = SPEC_UNIT[q]
    top = 0.0
    df = 0.0
    for label, x, color, lw in series:
        f, a = amplitude_spectrum(x, fs)
        df = f[1] - f[0]
        sel = (f >= f_lo) & (f <= f_hi)
        ax.semilogy(f[sel], a[sel] * scale, color=color, lw=lw, label=label)
        top = max(top, float(a[sel].max() * scale))
    ax.set_ylim(top * 1e-5, top * 3.0)
    ax.set_xlim(f_lo, f_hi)
    for fm, text in marks:
        ax.axvline(fm, color="0.4", lw=0.6, ls=":")
        ax.text(fm, top * 2.2, text, rotation=90, ha="right", va="top", fontsize=7,
                color="0.3")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(ylab)
    ax.set_title(title)
    ax.text(0.01, 0.02, f"Hann window, resolution \u0394f = {df:.3f} Hz, fs = {fs / 1e3:.0f} kHz",
            transform=ax.transAxes, fontsize=7.5, va="bottom",
            bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    ax.legend(loc="upper right", framealpha=0.9)
    return df


def _time(ax, series, q: str, t_end: float, paper: float | None = None,
          paper_label: str = "paper's centre") -> None:
    scale, ylab = QUANT[q]
    for label, t, x, color, lw in series:
        sel = t <= t[0] + t_end
        ax.plot((t[sel] - t[0]) * 1e3, x[sel] * scale, color=color, lw=lw, label=label)
    if paper is not None:
        ax.axhline(paper * scale, color="k", ls="--", lw=1.0, label=paper_label)
    ax.set_xlabel("time in the kept window (ms)")
    ax.set_ylabel(ylab)
    # room above the curves for the legend
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.35 * (hi - lo))
    ax.legend(loc="upper center", ncol=len(series) + (paper is not None), framealpha=0.9,
              fontsize=7.5)


def _centre_box(ax, rows, header) -> None:
    """A small table of fluctuation centres in display units."""
    ax.axis("off")
    names = ("center_distance_m", "contact_ratio", "pressure_angle_rad",
             "deflection_angle_rad", "half_backlash_m")
    fmt = {"center_distance_m": "{:.4f}", "contact_ratio": "{:.4f}",
           "pressure_angle_rad": "{:.3f}", "deflection_angle_rad": "{:.4f}",
           "half_backlash_m": "{:.2f}"}
    short = {"center_distance_m": "L (mm)", "contact_ratio": "\u03b5",
             "pressure_angle_rad": "\u03b1 (deg)", "deflection_angle_rad": "\u03b2 (deg)",
             "half_backlash_m": "b\u209c (\u00b5m)"}
    cells = [[short[n]] + [fmt[n].format(r[n] * QUANT[n][0]) for r in rows] for n in names]
    tab = ax.table(cellText=cells, colLabels=["centre"] + list(header), loc="center",
                   cellLoc="center")
    tab.auto_set_font_size(False)
    tab.set_fontsize(8.5)
    tab.scale(1.0, 1.5)
    ax.set_title("fluctuation centres (time means of the kept window)")


# --- Fig. 3 ---------------------------------------------------------------------------------
def fig03(params, path: Path) -> Path:
    """Single-tooth and tooth-pair stiffness against the contact point's pressure angle
    (Eq. 12-18): the tabulated curves the model interpolates, with points integrated anew."""
    g = params.gears
    with plt.rc_context(STYLE):
        fig, ax = _fig(1, 2, "Fig. 3 counterpart: tooth stiffness by the potential-energy "
                       "method (Eq. 12-18)", height=4.6)
        curve = tooth_compliance_curve(g, "pinion")  # default numerics (twin.params.Solver)
        curve_g = tooth_compliance_curve(g, "gear")
        u = curve.u
        deg = np.degrees(np.arctan(u))
        kh = hertz_stiffness_N_per_m(g)
        a = ax[0, 0]
        a.plot(deg, 1e-8 / curve.compliance_m_per_N, color=DYN,
               label="single tooth k\u209c = 1/(1/k_b+1/k_s+1/k_a+1/k_f), table")
        # tooth pair on the standard path of contact (L0, alpha0)
        l0, a0 = g.center_distance0_m, g.pressure_angle0_rad
        rbp, rbg = g.base_radius_m("pinion"), g.base_radius_m("gear")
        u_lo = roll_start(l0, a0, rbp, rbg, g.addendum_radius_m("gear"))
        u_hi = roll_end(rbp, g.addendum_radius_m("pinion"))
        up = np.linspace(u_lo, u_hi, 300)
        ug = np.array([gear_roll(l0, a0, x, rbp, rbg) for x in up])
        k_pair = 1.0 / (1.0 / kh + curve(up) + curve_g(ug))
        a.plot(np.degrees(np.arctan(up)), 1e-8 * k_pair, color=CLS,
               label="tooth pair k = 1/(1/k_h + 1/k\u209c,p + 1/k\u209c,g), table (L = L\u2080)")
        # independent points: the energy integrals evaluated directly at a few roll angles
        u_pts = np.linspace(u[0], u[-1], 9)
        a.plot(np.degrees(np.arctan(u_pts)), 1e-8 / tooth_compliance(g, "pinion", u_pts),
               "o", mfc="none", color="k", label="single tooth, integrated directly")
        up_pts = np.linspace(u_lo, u_hi, 7)
        ug_pts = np.array([gear_roll(l0, a0, x, rbp, rbg) for x in up_pts])
        kp_pts = 1.0 / (1.0 / kh + tooth_compliance(g, "pinion", up_pts)
                        + tooth_compliance(g, "gear", ug_pts))
        a.plot(np.degrees(np.arctan(up_pts)), 1e-8 * kp_pts, "s", mfc="none", color="k",
               label="tooth pair, integrated directly")
        a.axvline(math.degrees(a0), color="0.5", ls=":", lw=0.8)
        a.text(math.degrees(a0), a.get_ylim()[1] * 0.97, " pitch point", fontsize=7,
               va="top", color="0.3")
        a.set_xlabel("pressure angle of the contact point on the driving tooth (deg)")
        a.set_ylabel("stiffness (10\u2078 N/m)")
        a.set_title(f"driving tooth, form circle to tip; Hertz k_h = {kh / 1e9:.2f}e9 N/m "
                    "(Eq. 14, constant)")
        a.legend(loc="upper right")
        _label(a, "a")
        b = ax[0, 1]
        parts = (("bending 1/k_b (Eq. 15)", curve.bending_m_per_N),
                 ("shear 1/k_s (Eq. 16)", curve.shear_m_per_N),
                 ("axial 1/k_a (Eq. 17)", curve.axial_m_per_N),
                 ("fillet foundation 1/k_f (Eq. 18)", curve.foundation_m_per_N),
                 ("total", curve.compliance_m_per_N))
        for (name, c), col in zip(parts, ("C0", "C1", "C2", "C4", "k"), strict=True):
            b.plot(deg, c * 1e9, color=col, label=name, lw=1.6 if name == "total" else 1.1)
        b.axhline(1e9 / kh, color="C5", ls="--", lw=0.9, label="Hertz 1/k_h (Eq. 14)")
        b.set_xlabel("pressure angle of the contact point on the driving tooth (deg)")
        b.set_ylabel("compliance (\u00b5m/kN)")
        b.set_title("single-tooth compliance by energy term")
        b.legend(loc="upper left")
        _label(b, "b")
        return _save(fig, path)


# --- Fig. 6 ---------------------------------------------------------------------------------
def fig06(kin: dict, params, config, path: Path) -> Path:
    """Section 5.1 (Fig. 6): kinematic eccentric driven gear, TVMS at standard and dynamic
    centre distance, their spectra, the centre distance, contact ratio and half backlash."""
    g = params.gears
    fs = config.sample_rate_hz
    fr, fm = rotation_hz(config.kinematic_rpm), mesh_hz(g, config.kinematic_rpm)
    ang = np.degrees(kin["angle_rad"])
    one = ang <= 360.0
    with plt.rc_context(STYLE):
        fig, ax = _fig(3, 2, f"Fig. 6 counterpart: driven gear on a "
                       f"{config.eccentricity_m * 1e3:.1f} mm eccentric circle, driving gear at "
                       f"{config.kinematic_rpm:.0f} rpm (kinematic, Section 5.1)")
        a = ax[0, 0]
        a.plot(ang[one], kin["k_standard_N_per_m"][one] * 1e-8, color=CLS, lw=1.0,
               label="standard centre distance L\u2080")
        a.plot(ang[one], kin["mesh_stiffness_N_per_m"][one] * 1e-8, color=DYN, lw=1.0,
               label="dynamic centre distance L(t)")
        a.set_xlabel("driving gear rotation (deg)")
        a.set_ylabel(QUANT["mesh_stiffness_N_per_m"][1])
        a.set_xlim(0, 360)
        a.legend(loc="lower left")
        a.set_title("TVMS over one revolution")
        _label(a, "a")
        series = [("standard L\u2080", kin["k_standard_N_per_m"], CLS, 1.4),
                  ("dynamic L(t)", kin["mesh_stiffness_N_per_m"], DYN, 0.9)]
        _spectrum(ax[0, 1], series, fs, "mesh_stiffness_N_per_m", 0.0, 5.2 * fm,
                  marks=[(h * fm, f"{h}f\u2098") for h in range(1, 6)],
                  title="TVMS spectrum")
        _label(ax[0, 1], "b")
        _spectrum(ax[1, 1], series, fs, "mesh_stiffness_N_per_m", fm - 5.5 * fr,
                  fm + 5.5 * fr, marks=[(fm + k * fr, f"f\u2098{k:+d}f\u1d63" if k else "f\u2098")
                                        for k in range(-5, 6)],
                  title=f"zoom: f\u2098 = {fm:.2f} Hz \u00b1 k f\u1d63, f\u1d63 = {fr:.2f} Hz")
        _label(ax[1, 1], "d")
        a = ax[1, 0]
        a.plot(ang[one], kin["center_distance_m"][one] * 1e3, color=DYN)
        a.axhline(g.center_distance0_m * 1e3, color="0.4", ls="--", lw=0.9, label="L\u2080")
        a.set_xlabel("driving gear rotation (deg)")
        a.set_ylabel(QUANT["center_distance_m"][1])
        a.set_xlim(0, 360)
        a.legend(loc="lower right")
        a.set_title("centre distance (minimum at t = 0)")
        _label(a, "c")
        a = ax[2, 0]
        a.plot(ang[one], kin["contact_ratio"][one], color=DYN, label="dynamic L(t)")
        a.axhline(float(np.mean(_std_eps(params))), color=CLS, ls="--", lw=0.9,
                  label="standard L\u2080")
        a.set_xlabel("driving gear rotation (deg)")
        a.set_ylabel(QUANT["contact_ratio"][1])
        a.set_xlim(0, 360)
        a.legend(loc="upper right")
        a.set_title("contact ratio (Eq. 8-11)")
        _label(a, "e")
        a = ax[2, 1]
        b = kin["half_backlash_m"][one] * 1e6
        a.plot(ang[one], b, color=DYN, label="b\u209c (Eq. 27)")
        a.fill_between(ang[one], b, 0.0, where=b < 0, color="tab:red", alpha=0.25,
                       label="b\u209c < 0: the teeth would interfere")
        a.axhline(0.0, color="k", lw=0.7)
        a.axhline(g.half_backlash0_m * 1e6, color="0.4", ls="--", lw=0.9, label="b\u2080")
        a.set_xlabel("driving gear rotation (deg)")
        a.set_ylabel(QUANT["half_backlash_m"][1])
        a.set_xlim(0, 360)
        a.legend(loc="lower right")
        a.set_title("dynamic half backlash: negative over part of the revolution")
        _label(a, "f")
        return _save(fig, path)


def _std_eps(params) -> float:
    from twin.meshing import mesh_state
    return mesh_state(params.gears).contact_ratio


# --- Figs. 9-14 -----------------------------------------------------------------------------
def _window_s(rpm: float, revs: float) -> float:
    return revs * 60.0 / rpm


def meshing_figure(runs: list[tuple[str, SimulationResult, str, float]], params, rpm: float,
                   title: str, path: Path, centre_rows, centre_header,
                   paper_rpm: int | None = None) -> Path:
    """Figs. 9, 11 and 13: TVMS and its spectrum, L, epsilon, alpha, beta; several runs."""
    g = params.gears
    fr, fm = rotation_hz(rpm), mesh_hz(g, rpm)
    fs = runs[0][1].sample_rate_hz
    paper = PAPER_CENTRES.get(paper_rpm) if paper_rpm is not None else None
    t_win = _window_s(rpm, 3)
    with plt.rc_context(STYLE):
        fig, ax = _fig(4, 2, title)
        _time(ax[0, 0], [(lab, r.t_s, r["mesh_stiffness_N_per_m"], c, lw)
                         for lab, r, c, lw in runs], "mesh_stiffness_N_per_m",
              _window_s(rpm, 1))
        ax[0, 0].set_title("TVMS, one revolution")
        _label(ax[0, 0], "a")
        series = [(lab, r["mesh_stiffness_N_per_m"], c, lw) for lab, r, c, lw in runs]
        _spectrum(ax[0, 1], series, fs, "mesh_stiffness_N_per_m", 0.0, 6.3 * fm,
                  marks=[(h * fm, f"{h}f\u2098") for h in range(1, 7)], title="TVMS spectrum")
        _label(ax[0, 1], "b")
        _spectrum(ax[1, 0], series, fs, "mesh_stiffness_N_per_m", fm - 4.5 * fr,
                  fm + 4.5 * fr, marks=[(fm + k * fr, f"f\u2098{k:+d}f\u1d63" if k else "f\u2098")
                                        for k in range(-4, 5)],
                  title=f"zoom: f\u2098 = {fm:.2f} Hz \u00b1 k f\u1d63")
        _label(ax[1, 0], "c")
        for (q, letter), axx in zip((("center_distance_m", "d"), ("contact_ratio", "e"),
                                     ("pressure_angle_rad", "f"),
                                     ("deflection_angle_rad", "g")),
                                    (ax[1, 1], ax[2, 0], ax[2, 1], ax[3, 0]), strict=True):
            _time(axx, [(lab, r.t_s, r[q], c, lw) for lab, r, c, lw in runs], q, t_win,
                  paper=None if paper is None else paper[q],
                  paper_label=f"paper's centre ({paper_rpm} rpm)")
            axx.set_title(f"{QUANT[q][1].split(' (')[0]}, three revolutions")
            _label(axx, letter)
        _centre_box(ax[3, 1], centre_rows, centre_header)
        _label(ax[3, 1], "h")
        return _save(fig, path)


def response_figure(runs, params, rpm: float, title: str, path: Path,
                    paper_rpm: int | None = None) -> Path:
    """Figs. 10, 12 and 14: driving-gear displacements and spectra, half backlash, DTE."""
    g = params.gears
    fr, fm = rotation_hz(rpm), mesh_hz(g, rpm)
    fs = runs[0][1].sample_rate_hz
    paper = PAPER_CENTRES.get(paper_rpm) if paper_rpm is not None else None
    t_win = _window_s(rpm, 3)
    marks = [(fr, "f\u1d63"), (2 * fr, "2f\u1d63")] + [(h * fm, f"{h}f\u2098")
                                                     for h in (1, 2, 3)]
    with plt.rc_context(STYLE):
        fig, ax = _fig(3, 2, title)
        for row, q in enumerate(("x_p_m", "y_p_m")):
            _time(ax[row, 0], [(lab, r.t_s, r[q], c, lw) for lab, r, c, lw in runs], q, t_win)
            where = "along" if q == "x_p_m" else "across"
            ax[row, 0].set_title(f"driving gear centre {where} the centre line, "
                                 "three revolutions")
            _label(ax[row, 0], "ac"[row])
            _spectrum(ax[row, 1], [(lab, r[q], c, lw) for lab, r, c, lw in runs], fs, q,
                      0.0, 3.3 * fm, marks=marks, title=f"spectrum of {q[0]}\u209a")
            _label(ax[row, 1], "bd"[row])
        _time(ax[2, 0], [(lab, r.t_s, r["half_backlash_m"], c, lw) for lab, r, c, lw in runs],
              "half_backlash_m", t_win, paper=None if paper is None else paper["half_backlash_m"],
              paper_label=f"paper's centre ({paper_rpm} rpm)")
        lo, hi = ax[2, 0].get_ylim()
        if lo < g.half_backlash0_m * 1e6 < hi:  # b_0 only where it falls inside the axes
            ax[2, 0].axhline(g.half_backlash0_m * 1e6, color="0.4", ls=":", lw=1.0)
        ax[2, 0].set_title("dynamic half backlash (Eq. 27)")
        _label(ax[2, 0], "e")
        _time(ax[2, 1], [(lab, r.t_s, r["dte_m"], c, lw) for lab, r, c, lw in runs], "dte_m",
              t_win)
        ax[2, 1].set_title("dynamic transmission error δ (mesh deflection, Eq. 25 / model notes)")
        _label(ax[2, 1], "f")
        return _save(fig, path)


# --- sensitivity and consistency ------------------------------------------------------------
def sensitivity_figure(sens: dict, params, path: Path) -> Path:
    """Mean (static) centre distance against K_b and the driven support's stiffness."""
    kb0 = params.bearing.hertz_constant_N_per_m1p5
    ks0 = params.driven_support.stiffness_x_N_per_m
    with plt.rc_context(STYLE):
        fig, ax = _fig(1, 2, "Sensitivity of the mean centre distance to the stiffnesses the "
                       "paper leaves open\n(static equilibrium, dynamic model, "
                       "10 \u00b5m clearance)",
                       height=4.8)
        a = ax[0, 0]
        h = sens["hertz"]
        a.semilogx(h["values"], np.array(h["center_distance_m"]) * 1e3, "o-", color=DYN,
                   ms=3.5, label="model")
        for rpm, c in ((1000, "k"), (3500, "0.45")):
            a.axhline(PAPER_CENTRES[rpm]["center_distance_m"] * 1e3, color=c, ls="--", lw=0.9,
                      label=f"paper's centre, {rpm} rpm")
        a.axvline(kb0, color=CLS, ls=":", lw=1.2, label=f"Table 2: K_b = {kb0:.1e}")
        for key, marker in (("1000", "*"), ("3500", "D")):
            kb = sens["calibrated_hertz"].get(key)
            if kb:
                a.plot([kb], [PAPER_CENTRES[int(key)]["center_distance_m"] * 1e3], marker,
                       color="k", ms=9 if marker == "*" else 5,
                       label=f"K_b = {kb:.2e} reproduces {key} rpm")
        a.set_xlabel("Hertz constant of the driving ball bearing K_b (N/m\u00b9\u1420\u2075)")
        a.set_ylabel(QUANT["center_distance_m"][1])
        a.set_title(f"against K_b (driven support {ks0:.0e} N/m)")
        a.legend(loc="upper right")
        _label(a, "a")
        a = ax[0, 1]
        s = sens["support"]
        a.semilogx(s["values"], np.array(s["center_distance_m"]) * 1e3, "o-", color=DYN, ms=3.5,
                   label=f"model, K_b = {kb0:.0e}")
        for rpm, c in ((1000, "k"), (3500, "0.45")):
            a.axhline(PAPER_CENTRES[rpm]["center_distance_m"] * 1e3, color=c, ls="--", lw=0.9,
                      label=f"paper's centre, {rpm} rpm")
        a.axvline(ks0, color=CLS, ls=":", lw=1.2, label=f"our choice {ks0:.0e} N/m")
        a.set_xlabel("driven gear support stiffness k_x = k_y (N/m)")
        a.set_ylabel(QUANT["center_distance_m"][1])
        a.set_title("against the driven support (not given by the paper)")
        a.legend(loc="upper right")
        _label(a, "b")
        return _save(fig, path)


def consistency_figure(cons: dict, path: Path) -> Path:
    """The centre distance each of the paper's reported centres implies (Eq. 3, 11, 27)."""
    labels = {"pressure_angle_rad": "pressure angle", "contact_ratio": "contact ratio",
              "half_backlash_m": "half backlash"}
    with plt.rc_context(STYLE):
        fig, ax = _fig(1, 1, "The paper's fluctuation centres mapped back to a centre distance "
                       "through Eq. 3 (\u03b1), Eq. 8-11 (\u03b5) and Eq. 27 (b\u209c)",
                       height=4.2)
        a = ax[0, 0]
        ticks = []
        y = 0
        for rpm, c in (("1000", "tab:blue"), ("3500", "tab:orange")):
            a.axvline(PAPER_CENTRES[int(rpm)]["center_distance_m"] * 1e3, color=c, ls="--",
                      lw=1.0, label=f"paper's reported L, {rpm} rpm")
            for q, name in labels.items():
                l_q = cons["center_distance_implied_by"][rpm][q]
                if l_q is not None:
                    a.plot([l_q * 1e3], [y], "o", color=c, ms=7)
                    a.annotate(f"{l_q * 1e3:.4f}", (l_q * 1e3, y), xytext=(6, -3),
                               textcoords="offset points", fontsize=8)
                ticks.append(f"{name} ({rpm} rpm)")
                y += 1
        a.set_yticks(range(len(ticks)), ticks)
        a.invert_yaxis()
        a.set_xlabel("centre distance implied by the paper's reported value (mm)")
        a.legend(loc="lower right")
        return _save(fig, path)
