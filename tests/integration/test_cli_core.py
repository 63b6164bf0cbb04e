"""`twin tvms`, `twin simulate`, `twin inspect`: outputs, the trends they show, and bad input."""

import json
import math
import subprocess
import sys

import pytest

from twin.cli import main
from twin.meshing import mesh_state
from twin.params import song2025

TVMS_KEYS = {
    "center_distance_m", "pressure_angle_deg", "contact_ratio", "half_backlash_m",
    "mesh_stiffness_mean_N_per_m", "mesh_stiffness_min_N_per_m", "mesh_stiffness_max_N_per_m",
    "single_pair_stiffness_pitch_N_per_m", "double_contact_fraction",
    "iso6336_c_gamma_alpha_N_per_m", "bore_radius_m",
}
SIM_QUANTITIES = ("center_distance_m", "pressure_angle_deg", "deflection_angle_deg",
                  "contact_ratio", "half_backlash_m", "dte_m", "mesh_stiffness_N_per_m",
                  "mesh_force_N", "x_p_m", "y_p_m")


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_tvms_json_at_the_standard_center_distance(capsys):
    out = run_json(capsys, "tvms", "--json")
    assert TVMS_KEYS <= set(out)
    assert out["contact_ratio"] == pytest.approx(1.5568, abs=1e-4)
    # ISO 6336-1 c_gamma_alpha B as the independent reference for the mean (within 15 %)
    assert out["mesh_stiffness_mean_N_per_m"] == pytest.approx(
        out["iso6336_c_gamma_alpha_N_per_m"], rel=0.15)
    # the double-contact share of a mesh cycle is epsilon - 1
    assert out["double_contact_fraction"] == pytest.approx(out["contact_ratio"] - 1, abs=2e-3)
    assert out["mesh_stiffness_min_N_per_m"] < out["single_pair_stiffness_pitch_N_per_m"] \
        < out["mesh_stiffness_max_N_per_m"]


def test_tvms_falls_as_the_center_distance_grows(capsys):
    """The paper's conclusion 1: the amplitude of the mesh stiffness falls as L grows."""
    rows = [run_json(capsys, "tvms", "--json", "--center-distance-mm", str(l))
            for l in (199.8, 200.0, 200.2, 200.5)]
    means = [r["mesh_stiffness_mean_N_per_m"] for r in rows]
    p2p = [r["mesh_stiffness_max_N_per_m"] - r["mesh_stiffness_min_N_per_m"] for r in rows]
    assert all(a > b for a, b in zip(means, means[1:], strict=False))
    assert all(a > b for a, b in zip(p2p, p2p[1:], strict=False))
    for r in rows:
        ms = mesh_state(song2025().gears, center_distance_m=r["center_distance_m"])
        assert r["contact_ratio"] == pytest.approx(ms.contact_ratio, rel=1e-12)
        assert r["pressure_angle_deg"] == pytest.approx(math.degrees(ms.pressure_angle_rad))


def test_tvms_plot(tmp_path, capsys):
    png = tmp_path / "tvms.png"
    assert main(["tvms", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_simulate_json_summary(capsys):
    out = run_json(capsys, "simulate", "--speed-rpm", "3500", "--duration-s", "0.2",
                   "--settle-s", "0.1", "--json")
    for key in ("speed_rpm", "duration_s", "model", "realtime_factor"):
        assert key in out
    assert out["model"] == "dynamic" and out["speed_rpm"] == 3500
    for q in SIM_QUANTITIES:
        st = out[q]
        assert st["min"] <= st["mean"] <= st["max"] and st["std"] >= 0
    # Eq. 3 and 11 hold through the run: a larger centre distance, a larger pressure angle
    assert out["center_distance_m"]["mean"] > 0.2
    assert out["pressure_angle_deg"]["mean"] > 20.0
    assert out["contact_ratio"]["mean"] < 1.5568
    peaks = out["spectrum"]["mesh_stiffness"]
    assert len(peaks) == 10
    assert peaks[0][0] == pytest.approx(3500 / 60 * 20, abs=out["spectrum_resolution_hz"])


def test_simulate_classic_keeps_meshing_parameters_constant(capsys):
    out = run_json(capsys, "simulate", "--model", "classic", "--duration-s", "0.1",
                   "--settle-s", "0.05", "--json")
    assert out["center_distance_m"]["std"] < 1e-15
    assert out["center_distance_m"]["mean"] == pytest.approx(0.2, rel=1e-14)
    assert out["pressure_angle_deg"]["mean"] == pytest.approx(20.0, rel=1e-12)


def test_simulate_writes_mcap_and_rrd_that_inspect_reads(tmp_path, capsys):
    mcap, rrd = tmp_path / "s.mcap", tmp_path / "s.rrd"
    assert main(["simulate", "--duration-s", "0.05", "--settle-s", "0.02", "--mcap", str(mcap),
                 "--rrd", str(rrd)]) == 0
    capsys.readouterr()
    info = run_json(capsys, "inspect", str(mcap), "--json")
    assert info["kind"] == "mcap" and info["streams"]["/twin/state"]["count"] == 500
    info = run_json(capsys, "inspect", str(rrd), "--json")
    assert info["kind"] == "rrd" and any("center_distance" in s for s in info["streams"])


@pytest.mark.parametrize("argv", [
    ["simulate", "--speed-rpm", "-5"],
    ["simulate", "--speed-rpm", "30000"],
    ["simulate", "--duration-s", "nan"],
    ["simulate", "--bearing-clearance-um", "-1"],
    ["simulate", "--bearing-clearance-um", "1000"],  # [0, 1000), as BallBearing allows
    ["record", "--profile", "constant", "--speed-rpm", "1000", "--duration-s", "1",
     "--bearing-clearance-um", "1000", "--out", "/tmp/never-written.mcap"],
    ["simulate", "--model", "quantum"],
    ["simulate", "--parameters", "no-such-set"],
    ["tvms", "--center-distance-mm", "150"],
    ["inspect", "/no/such/file.mcap"],
])
def test_bad_arguments_give_one_line_and_status_2(argv):
    proc = subprocess.run([sys.executable, "-m", "twin.cli", *argv], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "error" in lines[0]


def test_help_lists_the_commands():
    proc = subprocess.run([sys.executable, "-m", "twin.cli", "--help"], capture_output=True,
                          text=True, timeout=60)
    for name in ("tvms", "simulate", "record", "inspect", "study"):
        assert name in proc.stdout


def test_tvms_warns_where_the_teeth_interfere(capsys):
    # Eq. 27: nearer than L0 - 0.147 mm the dynamic half backlash of song2025 (50 um at L0)
    # is negative, both flanks touch and the pair jams; the JSON stays clean on stdout
    for l_mm, interferes in ((199.8, True), (199.86, False), (188.0, True)):
        assert main(["tvms", "--json", "--center-distance-mm", str(l_mm)]) == 0
        out, err = capsys.readouterr()
        b = json.loads(out)["half_backlash_m"]
        assert (b < 0.0) == interferes and ("interfere" in err) == interferes, (l_mm, b, err)
    jam_mm = float(err.split("nearer than ")[1].split(" mm")[0])
    g = song2025().gears
    assert abs(mesh_state(g, center_distance_m=jam_mm * 1e-3).half_backlash_m) < 2e-8
