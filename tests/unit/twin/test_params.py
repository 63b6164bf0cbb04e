"""Parameter sets: the paper's tables as printed, and clear errors for invalid values."""

import json
import math

import pytest

from twin.params import ParameterError, SystemParams, load_parameters, song2025


def test_song2025_holds_tables_1_and_2_as_printed():
    p = song2025()
    g, b = p.gears, p.bearing
    assert (g.teeth_pinion, g.teeth_gear, g.module_m) == (20, 20, 10e-3)
    assert g.youngs_modulus_Pa == 206e9 and math.degrees(g.pressure_angle0_rad) == pytest.approx(20)
    assert (g.face_width_m, g.center_distance0_m, g.ste_amplitude_m) == (30e-3, 200e-3, 20e-6)
    assert (g.mass_pinion_kg, g.inertia_pinion_kgm2, g.mesh_damping_ratio) == (6.57, 0.0365, 0.07)
    assert (p.loads.input_torque_mean_Nm, p.loads.input_torque_amplitude_Nm) == (300, 100)
    assert g.half_backlash0_m == 50e-6
    assert (b.inner_radius_m, b.outer_radius_m, b.width_m, b.n_balls) == (10e-3, 23.5e-3, 14e-3, 10)
    assert (b.damping_Ns_per_m, b.hertz_constant_N_per_m1p5) == (512.64, 2e8)


@pytest.mark.parametrize("change, name", [
    ({"gears.module_m": -1e-3}, "module_m"),
    ({"gears.face_width_m": 0.0}, "face_width_m"),
    ({"gears.teeth_pinion": 12}, "teeth_pinion"),
    ({"bearing.clearance_m": -1e-6}, "clearance_m"),
    ({"gears.pressure_angle0_rad": math.radians(50)}, "pressure_angle0_rad"),
    ({"gears.youngs_modulus_Pa": float("nan")}, "youngs_modulus_Pa"),
    ({"loads.speed_rpm": -5.0}, "speed_rpm"),
    ({"bearing.n_balls": 2}, "n_balls"),
])
def test_invalid_values_name_the_parameter_and_range(change, name):
    with pytest.raises(ParameterError) as info:
        song2025().replace(**change)
    assert isinstance(info.value, ValueError)
    assert name in str(info.value)
    assert "allowed" in str(info.value) or "finite" in str(info.value)


def test_round_trip_through_json(tmp_path):
    p = song2025().replace(**{"bearing.clearance_m": 20e-6})
    path = tmp_path / "p.json"
    path.write_text(p.to_json())
    q = load_parameters(str(path))
    assert q.bearing.clearance_m == 20e-6
    assert q.gears == p.gears


def test_unknown_parameter_set_and_bad_file(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter set"):
        load_parameters("nope")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        load_parameters(str(bad))
    data = json.loads(song2025().to_json())
    data["gears"]["wobble"] = 1
    with pytest.raises(ParameterError, match="unknown parameters"):
        SystemParams.from_dict(data)
