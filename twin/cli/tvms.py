"""``twin tvms``: the mesh at one centre distance (Eq. 3, 11, 13, 27) beside ISO 6336-1."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from twin.meshing import mesh_state, static_tvms
from twin.model import UGMAX, UGMIN, UPMAX, UPMIN, build_model
from twin.params import load_parameters
from twin.stiffness import hertz_stiffness_N_per_m, iso6336_stiffness, pair_stiffness_N_per_m

from . import CliError
from .common import add_parameters_arg, bounded_float, check_output_path, print_json

CENTER_DISTANCE_MM = (1.0, 10_000.0)


def add_parser(sub) -> None:
    p = sub.add_parser("tvms", help="time-varying mesh stiffness at one centre distance",
                       description="Mesh geometry and time-varying mesh stiffness at one centre "
                                   "distance, with the ISO 6336-1 mean as a reference.")
    p.add_argument("--center-distance-mm", type=bounded_float(*CENTER_DISTANCE_MM,
                                                                low_inclusive=True),
                   default=None,
                   help="centre distance in [1, 10000] mm (default: the standard one, L0)")
    add_parameters_arg(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.add_argument("--plot", metavar="FILE.png", help="plot the TVMS over two mesh cycles")


def _jam_distance_m(g) -> float:
    """The centre distance at which the dynamic half backlash (Eq. 27) reaches zero."""
    from scipy.optimize import brentq

    rsum = g.base_radius_m("pinion") + g.base_radius_m("gear")
    return brentq(lambda l: mesh_state(g, center_distance_m=l).half_backlash_m,
                  rsum * (1.0 + 1e-12), g.center_distance0_m, xtol=1e-12)


def compute(params, center_distance_m: float | None = None, n_per_cycle: int = 2000) -> dict:
    g = params.gears
    l = g.center_distance0_m if center_distance_m is None else center_distance_m
    try:
        ms = mesh_state(g, center_distance_m=l)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if ms.contact_ratio < 1.0:
        raise CliError(
            f"at {l * 1e3:.4f} mm the contact ratio is {ms.contact_ratio:.4f} < 1: the gears "
            "would lose contact between tooth pairs"
        )
    model = build_model(params)
    pitch = 2.0 * math.pi / g.teeth_pinion
    phi = np.linspace(0.0, 2.0 * pitch, 2 * n_per_cycle, endpoint=False)
    k, npairs = static_tvms(
        phi, l, 0.0, g.base_radius_m("pinion"), g.base_radius_m("gear"),
        g.addendum_radius_m("pinion"), g.addendum_radius_m("gear"), float(g.teeth_pinion),
        g.pressure_angle0_rad, 1.0 / hertz_stiffness_N_per_m(g), model.comp_p,
        model.P[UPMIN], model.P[UPMAX], model.comp_g, model.P[UGMIN], model.P[UGMAX])
    # single pair at the operating pitch point: u_p = tan(alpha)
    u_p = math.tan(ms.pressure_angle_rad)
    u_g = (l * math.sin(ms.pressure_angle_rad) - g.base_radius_m("pinion") * u_p) / \
        g.base_radius_m("gear")
    iso = iso6336_stiffness(g, ms.contact_ratio)
    return {
        "center_distance_m": l,
        "pressure_angle_deg": math.degrees(ms.pressure_angle_rad),
        "deflection_angle_deg": 0.0,
        "contact_ratio": ms.contact_ratio,
        "half_backlash_m": ms.half_backlash_m,
        "mesh_stiffness_mean_N_per_m": float(k.mean()),
        "mesh_stiffness_min_N_per_m": float(k.min()),
        "mesh_stiffness_max_N_per_m": float(k.max()),
        "single_pair_stiffness_pitch_N_per_m": float(pair_stiffness_N_per_m(g, u_p, u_g)),
        "double_contact_fraction": float(np.mean(npairs >= 2)),
        "iso6336_c_gamma_alpha_N_per_m": float(iso["mesh_stiffness_N_per_m"]),
        "iso6336_c_gamma_alpha_N_per_m_per_m": float(iso["c_gamma_alpha_N_per_m_per_m"]),
        "tvms_over_iso": float(k.mean() / iso["mesh_stiffness_N_per_m"]),
        "hertz_stiffness_N_per_m": hertz_stiffness_N_per_m(g),
        "bore_radius_m": g.bore_radius_m,
        "_curve": (phi, k, npairs),
    }


def plot(result: dict, path: str, params) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phi, k, npairs = result["_curve"]
    z = params.gears.teeth_pinion
    x = phi / (2.0 * math.pi / z)
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    two = npairs >= 2
    ax.fill_between(x, 0, 1, where=two, transform=ax.get_xaxis_transform(), color="tab:orange",
                    alpha=0.15, step="mid", label="double contact")
    ax.fill_between(x, 0, 1, where=~two, transform=ax.get_xaxis_transform(), color="tab:blue",
                    alpha=0.08, step="mid", label="single contact")
    ax.plot(x, k / 1e8, color="black", lw=1.6, label="TVMS (potential energy)")
    iso = result["iso6336_c_gamma_alpha_N_per_m"]
    ax.axhline(iso / 1e8, color="tab:red", ls="--", lw=1.2,
               label=f"ISO 6336-1 $c_{{\\gamma\\alpha}}B$ = {iso / 1e8:.3f}e8 N/m")
    ax.axhline(result["mesh_stiffness_mean_N_per_m"] / 1e8, color="tab:green", ls=":", lw=1.4,
               label=f"TVMS mean = {result['mesh_stiffness_mean_N_per_m'] / 1e8:.3f}e8 N/m")
    ax.set_xlabel("pinion rotation (mesh cycles, 1 cycle = 360/z_p deg)")
    ax.set_ylabel("mesh stiffness (1e8 N/m)")
    ax.set_xlim(0, 2)
    ax.set_ylim(0, 1.15 * k.max() / 1e8)
    ax.set_title(f"TVMS at L = {result['center_distance_m'] * 1e3:.3f} mm, "
                 f"contact ratio {result['contact_ratio']:.4f}, "
                 f"pressure angle {result['pressure_angle_deg']:.3f} deg")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    check_output_path(args.plot, "--plot")
    params = load_parameters(args.parameters)
    l = None if args.center_distance_mm is None else args.center_distance_mm * 1e-3
    result = compute(params, l)
    if result["half_backlash_m"] < 0.0:  # stderr: stdout may be --json's
        print(f"twin tvms: warning: at {result['center_distance_m'] * 1e3:.4f} mm the teeth "
              f"interfere: the half backlash is {result['half_backlash_m'] * 1e6:.1f} um (Eq. "
              f"27), both flanks touch and the pair jams nearer than "
              f"{_jam_distance_m(params.gears) * 1e3:.4f} mm; the stiffness is the drive "
              "flank's", file=sys.stderr)
    if args.plot:
        plot(result, args.plot, params)
    public = {k: v for k, v in result.items() if not k.startswith("_")}
    if args.json:
        print_json(public)
        return 0
    rows = [
        ("centre distance", f"{public['center_distance_m'] * 1e3:.4f} mm"),
        ("operating pressure angle", f"{public['pressure_angle_deg']:.4f} deg"),
        ("contact ratio", f"{public['contact_ratio']:.5f}"),
        ("half backlash", f"{public['half_backlash_m'] * 1e6:.3f} um"),
        ("TVMS mean / min / max", f"{public['mesh_stiffness_mean_N_per_m']:.4e} / "
         f"{public['mesh_stiffness_min_N_per_m']:.4e} / "
         f"{public['mesh_stiffness_max_N_per_m']:.4e} N/m"),
        ("single pair at pitch point", f"{public['single_pair_stiffness_pitch_N_per_m']:.4e} N/m"),
        ("double-contact fraction", f"{public['double_contact_fraction']:.4f}"),
        ("ISO 6336-1 c_gamma_alpha * B", f"{public['iso6336_c_gamma_alpha_N_per_m']:.4e} N/m"),
        ("TVMS mean / ISO", f"{public['tvms_over_iso']:.3f}"),
        ("bore radius (fillet foundation)", f"{public['bore_radius_m'] * 1e3:.2f} mm"),
    ]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    if args.plot:
        print(f"plot written to {args.plot}")
    return 0
