"""The virtual sensor on a gearbox that is not song2025 in its geometry: a 25/40-tooth pair of
module 4 mm with a 2.5 kg pinion on a nine-ball bearing, whose fastest mode (5.46 kHz) is
1.6 times song2025's. On song2025's steps the twin's start state was thrown metres off
(RK4 unstable at 100 us) and it published a centre distance 27 cm off; with the steps of
``twin.step_limit`` it follows the plant as it does song2025."""

from __future__ import annotations

import json

import pytest

from twin.cli import main as cli_main
from twin.params import song2025


def rig_parameters() -> dict:
    d = json.loads(song2025().to_json())
    d["name"] = "rig25x40"
    d["gears"].update(teeth_pinion=25, teeth_gear=40, module_m=0.004, center_distance0_m=0.13,
                      face_width_m=0.04, mass_pinion_kg=2.47, mass_gear_kg=6.3,
                      inertia_pinion_kgm2=0.0031, inertia_gear_kgm2=0.0202,
                      bore_radius_m=0.015, half_backlash0_m=4e-5, ste_amplitude_m=3e-6)
    d["bearing"].update(n_balls=9, hertz_constant_N_per_m1p5=3e8, inner_radius_m=0.0125,
                        outer_radius_m=0.0225, width_m=0.012)
    d["loads"].update(input_torque_mean_Nm=250.0, load_torque_mean_Nm=400.0,
                      input_torque_amplitude_Nm=50.0, load_torque_amplitude_Nm=80.0)
    return d


@pytest.mark.parametrize("rpm", [1000, 3000])
def test_a_lighter_stiffer_gearbox_is_tracked_as_song2025_is(tmp_path, capsys, rpm):
    params = tmp_path / "rig.json"
    params.write_text(json.dumps(rig_parameters()))
    drive = tmp_path / "drive.mcap"
    assert cli_main(["record", "--parameters", str(params), "--profile", "constant",
                     "--speed-rpm", str(rpm), "--duration-s", "2", "--steady-torque",
                     "--bearing-clearance-um", "15", "--out", str(drive), "-q"]) == 0
    capsys.readouterr()
    assert cli_main(["replay", str(drive), "--parameters", str(params), "-q", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    err = s["error"]
    assert abs(err["bearing_clearance_m"]) < 0.35e-6, s["estimate"]
    assert abs(err["bearing_clearance_m"]) < 2.0 * s["estimate"]["bearing_clearance_std_m"]
    assert abs(err["center_distance_m"]) < 0.1e-6 and s["estimate"]["health"] == "ok"
