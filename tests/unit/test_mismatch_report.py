"""bench/mismatch_report.py: a bench_mismatch results file as a Markdown table and a figure;
a file that is not one gets a one-line error."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("mismatch_report",
                                               ROOT / "bench" / "mismatch_report.py")
report_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(report_mod)


def _score(c_um, ok, dishonest, cov_l=1.0):
    return {"clearance_um": c_um, "clearance_std_um": 0.16, "truth_um": 17.0,
            "within_1um_after_s": 0.1 if abs(c_um - 17) < 1 else None,
            "coverage_clearance": 1.0, "coverage_center_distance": cov_l,
            "center_distance_rms_um": 0.02, "health": {"ok": ok, "degraded": 0.0,
                                                       "recovering": 1.0 - ok},
            "honest": dishonest == 0.0, "dishonest_share": dishonest}


REPORT = {
    "yardstick_s": [0.1, 0.11], "fit": ["bearing.hertz_constant"],
    "commissioning": {"profile": "constant", "speed_rpm": 3500.0, "duration_s": 2.0,
                      "clearance_um": 10.0, "seed": 2},
    "results": [
        {"case": "nothing", "uncalibrated": _score(17.03, 0.92, 0.0),
         "calibrated": _score(17.02, 0.92, 0.0), "calibration": {"check": {"passed": True}}},
        {"case": "K_b x1.2, 300 rpm", "uncalibrated": _score(17.05, 0.72, 0.223, 0.78),
         "calibrated": _score(16.49, 0.0, 0.0), "calibration": {"check": {"passed": False}}},
        {"case": "broken", "error": "RuntimeError: twin record exited 2"},
    ]}


def test_the_table_has_a_row_per_twin_and_says_who_was_not_honest(tmp_path):
    path = tmp_path / "mm.json"
    path.write_text(json.dumps(REPORT))
    md, png = tmp_path / "mm.md", tmp_path / "mm.png"
    assert report_mod.main([str(path), "--markdown", str(md), "--figure", str(png)]) == 0
    rows = [r for r in md.read_text(encoding="utf-8").splitlines() if r.startswith("| ")]
    assert len(rows) == 1 + 4 + 1  # header, two cases of two twins, the broken one
    kb = next(r for r in rows if r.startswith("| K_b x1.2, 300 rpm |"))
    assert "100 / 78 %" in kb and "**no (22.3 %)**" in kb and "72 / 0 / 28" in kb
    assert any("| calibrated, check failed |" in r for r in rows)
    assert any(r.startswith("| broken |") and "exited 2" in r for r in rows)
    assert "2.0 s, constant 3500 rpm, known clearance 10 µm" in md.read_text(encoding="utf-8")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_file_that_is_not_a_report_is_a_one_line_error(tmp_path, capsys):
    for content in (b"\x00\xff not json", b"[1, 2]", b'{"cases": []}'):
        bad = tmp_path / "bad.json"
        bad.write_bytes(content)
        assert report_mod.main([str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("mismatch_report: ") and "\n" not in err
    assert report_mod.main([str(tmp_path)]) == 2  # a directory
    assert "not a bench_mismatch results file" in capsys.readouterr().err
