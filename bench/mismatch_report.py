"""The results of ``bench/bench_mismatch.py`` as a Markdown table and a figure.

Reads the JSON that bench_mismatch writes (``--json``) and renders, per case and twin
(uncalibrated, calibrated): the clearance at the end with its sigma and truth, the time to
1 um, the 2-sigma coverage of clearance and centre distance after the first second, the
centre distance RMS, the health shares and whether health was honest. The figure shows, case
by case, the coverage, the share of estimates that read ``ok`` (and of those off by more than
2 sigma while ``ok``), and the centre distance RMS.

    python bench/mismatch_report.py bench_mismatch.json --markdown docs/bench_mismatch.md \\
        --figure docs/bench_mismatch.png
"""

from __future__ import annotations

import argparse
import json
import sys

HALVES = ("uncalibrated", "calibrated")
TITLE = "bench_mismatch: the virtual sensor on plants that are not its model"

MD_HEADER = ("| plant differs by (truth 17 µm unless named) | twin | clearance µm (truth) "
             "| t < 1 µm s | 2σ coverage clearance / centre distance | centre distance RMS µm "
             "| ok / degraded / recovering % | honest |\n|---|---|---|---|---|---|---|---|")


def _label(result: dict, half: str) -> str:
    check = result.get("calibration", {}).get("check")
    if half == "calibrated" and check is not None and not check.get("passed", True):
        return "calibrated, check failed"
    return half


def markdown_rows(results: list[dict]) -> list[str]:
    """One Markdown table row per case and twin (errors and pending cases as a note)."""
    rows = []
    for r in results:
        if "pending" in r or ("error" in r and "uncalibrated" not in r):
            rows.append(f"| {r['case']} | - | {r.get('pending') or r.get('error')} "
                        "| | | | | |")
            continue
        for half in HALVES:
            s = r.get(half)
            if s is None:
                continue
            name = r["case"] if half == "uncalibrated" else ""
            if "error" in s:
                rows.append(f"| {name} | {half} | {s['error']} | | | | | |")
                continue
            h = s["health"]
            t1 = s["within_1um_after_s"]
            honest = "yes" if s["honest"] else f"**no ({100 * s['dishonest_share']:.1f} %)**"
            rows.append(
                f"| {name} | {_label(r, half)} | {s['clearance_um']:.2f} ± "
                f"{s['clearance_std_um']:.2f} ({s['truth_um']:g}) | "
                f"{'never' if t1 is None else f'{t1:.2f}'} | "
                f"{100 * s['coverage_clearance']:.0f} / "
                f"{100 * s['coverage_center_distance']:.0f} % | "
                f"{s['center_distance_rms_um']:.2f} | {100 * h['ok']:.0f} / "
                f"{100 * h['degraded']:.0f} / {100 * h['recovering']:.0f} | {honest} |")
    return rows


def markdown(report: dict, title: str) -> str:
    ys = report.get("yardstick_s", [])
    yard = " and ".join(f"{1e3 * y:.0f} ms" for y in ys)
    cm = report.get("commissioning") or {}
    commissioning = (f"{cm.get('duration_s', '?')} s, {cm.get('profile', '?')} "
                     f"{cm.get('speed_rpm', '?'):g} rpm, known clearance "
                     f"{cm.get('clearance_um', '?'):g} µm, seed {cm.get('seed', '?')}"
                     if cm else "none")
    intro = (f"# {title}\n\n4 s monitoring drives at 3500 rpm unless named, UKF virtual "
             "sensor, replayed through the twin's loop; calibrated: `twin calibrate` on a "
             f"separate commissioning drive ({commissioning}) fitting "
             f"`{' '.join(report.get('fit', []))}`. Coverage and RMS after the first second. "
             f"\"honest\": health not `ok` whenever the clearance or the centre distance is "
             f"off by more than 2σ. Yardstick {yard} (bench/yardstick.py).\n\n")
    return intro + MD_HEADER + "\n" + "\n".join(markdown_rows(report["results"])) + "\n"


def figure(report: dict, path: str, title: str) -> None:
    """Coverage, ok / dishonest shares and centre distance RMS per case, both twins."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    results = [r for r in report["results"] if "uncalibrated" in r]
    names = [r["case"] for r in results]
    y = np.arange(len(names))
    fig, axes = plt.subplots(1, 3, figsize=(15, 0.32 * len(names) + 1.6), sharey=True)
    colors = {"uncalibrated": "#ff7f0e", "calibrated": "#1f77b4"}
    offsets = {"uncalibrated": -0.18, "calibrated": 0.18}

    def values(half: str, fn):
        return np.array([fn(r[half]) if half in r and "error" not in r[half] else np.nan
                         for r in results])

    for half in HALVES:
        yy = y + offsets[half]
        cov_c = values(half, lambda s: 100 * s["coverage_clearance"])
        cov_l = values(half, lambda s: 100 * s["coverage_center_distance"])
        axes[0].barh(yy, np.fmin(cov_c, cov_l), height=0.34, color=colors[half],
                     label=f"{half}: min of clearance, centre distance")
        ok = values(half, lambda s: 100 * s["health"]["ok"])
        bad = values(half, lambda s: 100 * s["dishonest_share"])
        axes[1].barh(yy, ok, height=0.34, color=colors[half], alpha=0.5,
                     label=f"{half}: ok")
        axes[1].barh(yy, bad, height=0.34, color="#d62728",
                     label="ok while off by > 2σ" if half == "uncalibrated" else None)
        rms = values(half, lambda s: s["center_distance_rms_um"])
        axes[2].plot(rms, yy, "o", color=colors[half], label=half)
    axes[0].axvline(95, color="k", lw=0.8, ls="--")
    axes[0].set_xlim(0, 100)
    axes[0].set_xlabel("2σ coverage after 1 s, %")
    axes[1].set_xlim(0, 100)
    axes[1].set_xlabel("share of estimates after 1 s, %")
    axes[2].set_xscale("log")
    axes[2].axvline(0.1, color="k", lw=0.8, ls="--")
    axes[2].set_xlabel("centre distance RMS error, µm")
    axes[0].set_yticks(y, names, fontsize=8)
    axes[0].invert_yaxis()
    for ax in axes:
        ax.grid(axis="x", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", help="the JSON file of bench_mismatch.py --json")
    ap.add_argument("--markdown", metavar="FILE.md", help="write the table here")
    ap.add_argument("--figure", metavar="FILE.png", help="write the figure here")
    ap.add_argument("--title", default=TITLE)
    args = ap.parse_args(argv)
    try:
        with open(args.results, encoding="utf-8") as fh:
            report = json.load(fh)
        report["results"]  # noqa: B018 - the one key every report has
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"mismatch_report: {args.results}: not a bench_mismatch results file ({exc})",
              file=sys.stderr)
        return 2
    text = markdown(report, args.title)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        print(text)
    if args.figure:
        figure(report, args.figure, args.title)
    return 0


if __name__ == "__main__":
    sys.exit(main())
