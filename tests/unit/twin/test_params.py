"""Parameter sets: the paper's tables as printed, and clear errors for invalid values."""

import dataclasses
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


def test_song2025_is_a_written_out_set_with_its_citation():
    from twin.parameter_sets import CITATIONS, PARAMETER_SETS

    assert "Machines 2025, 13, 230" in CITATIONS["song2025"]
    assert set(PARAMETER_SETS) == set(CITATIONS)
    # written out value by value; the dataclass defaults document the same set
    assert song2025() == SystemParams()


def test_numerics_are_not_part_of_a_parameter_set(tmp_path):
    from twin.model import build_model
    from twin.params import Solver

    assert "solver" not in song2025().to_dict()
    model = build_model(song2025(), solver=Solver(max_step_s=10e-6, stiffness_table_points=64))
    assert model.solver.max_step_s == 10e-6 and model.comp_p.shape == (64,)
    # an older file with a solver group still loads; the group is ignored
    old = song2025().to_dict() | {"solver": {"max_step_s": 1e-5}}
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    assert load_parameters(str(path)) == song2025()


@pytest.mark.parametrize("content, message", [
    ("[1, 2]", "must hold a JSON object of groups, got list"),
    ('{"bearing": 5}', "group 'bearing' must be a JSON object, got int"),
    ('{"gears": [1]}', "group 'gears' must be a JSON object, got list"),
    ('{"loads": null}', "group 'loads' must be a JSON object, got null"),
    ('{"bearings": {"clearance_m": 1e-5}}', "unknown parameter groups \\['bearings'\\]"),
    ('{"name": 3}', "name must be a string"),
    ('{"bearing": {"clearance_m": "big"}}', "clearance_m must be a number"),
    ("[" * 50 + "]" * 50, "nested deeper than"),
    ("[" * 100000 + "]" * 100000, "nested deeper than"),
    ('{"gears": {"mesh_deflection_form": []}}', "mesh_deflection_form"),
    ("\xff\xfe", "not valid JSON"),
    ('{"bearing": {"clearance_m": 1' + "0" * 400 + '}}', "clearance_m must be a finite number"),
    ('{"gears": {"teeth_gear": 1' + "0" * 400 + '}}', "teeth_gear = an integer of more than"),
    ('{"gears": {"teeth_gear": 1' + "0" * 5000 + '}}', "not valid JSON"),
    ('{"gears": {"addendum_coef": 1e308}}', "addendum_coef"),
])
def test_malformed_parameter_files_give_one_line_errors(tmp_path, content, message):
    path = tmp_path / "p.json"
    path.write_bytes(content.encode("latin-1") if content.startswith("\xff") else content.encode())
    with pytest.raises(ParameterError, match=message) as info:
        load_parameters(str(path))
    assert "\n" not in str(info.value)


def test_a_directory_as_parameter_file_is_a_one_line_error(tmp_path):
    with pytest.raises(ParameterError, match="cannot read parameter file"):
        load_parameters(str(tmp_path))


def test_teeth_of_an_unknown_gear_is_an_error():
    g = song2025().gears
    assert (g.teeth("pinion"), g.teeth("gear")) == (20, 20)
    with pytest.raises(ValueError, match="'pinon' is not one of"):
        g.teeth("pinon")
    with pytest.raises(ValueError):
        g.pitch_radius_m("wheel")


def test_the_speed_limit_is_one_number_for_drives_loads_and_the_cli():
    import argparse

    from twin.cli.common import speed_rpm
    from twin.drives import Drive
    from twin.limits import MAX_SPEED_RPM

    Drive(speed_rpm=MAX_SPEED_RPM)
    song2025().replace(**{"loads.speed_rpm": MAX_SPEED_RPM})
    assert speed_rpm(str(MAX_SPEED_RPM)) == MAX_SPEED_RPM
    over = MAX_SPEED_RPM * (1 + 1e-9)
    with pytest.raises(ParameterError):
        Drive(speed_rpm=over)
    with pytest.raises(ParameterError):
        song2025().replace(**{"loads.speed_rpm": over})
    with pytest.raises(argparse.ArgumentTypeError):
        speed_rpm(repr(over))


def test_drive_defaults_are_the_parameter_sets_operating_point():
    from twin.drives import Drive

    assert Drive() == Drive.from_params(song2025())
    with pytest.raises(ParameterError, match="input_torque_amplitude_Nm"):
        Drive(input_torque_amplitude_Nm=-1.0)


def _json_values():
    from hypothesis import strategies as st

    scalars = (st.none() | st.booleans() | st.integers(min_value=-(10**400), max_value=10**400)
               | st.floats(allow_nan=False) | st.text(max_size=80))
    return st.recursive(scalars, lambda c: st.lists(c, max_size=3)
                        | st.dictionaries(st.text(max_size=20), c, max_size=3), max_leaves=8)


def test_any_json_parameter_file_is_a_set_or_a_one_line_error():
    """Property: whatever a parameter file holds, from_dict gives a set or a ParameterError
    of one short line -- never another exception (issue 9, item 7.6)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from twin.params import _GROUPS

    field_names = {g: [f.name for f in dataclasses.fields(k)] for g, k in _GROUPS.items()}
    group = st.sampled_from(sorted(field_names)).flatmap(
        lambda g: st.tuples(st.just(g), st.dictionaries(
            st.sampled_from(field_names[g]) | st.text(max_size=10), _json_values(),
            max_size=3)))
    files = (st.dictionaries(st.text(max_size=10), _json_values(), max_size=3)
             | st.lists(group, max_size=3).map(dict) | _json_values())

    @settings(max_examples=300, deadline=None)
    @given(files)
    def check(data):
        try:
            SystemParams.from_dict(data)
        except ParameterError as exc:
            assert "\n" not in str(exc) and len(str(exc)) < 400

    check()


@pytest.mark.parametrize("changes", [
    {"speed_rpm": 10**400}, {"speed_rpm": float("nan")}, {"to_speed_rpm": "fast"},
    {"to_speed_rpm": 2000.0, "ramp_start_s": 1.0, "ramp_end_s": 0.5},
    {"load_steps": 3}, {"load_steps": ((1.0,),)}, {"load_steps": ((0.1, 10**400),)},
    {"load_steps": ((-1.0, 10.0),)}, {"gear_ratio": 0.0}, {"load_torque_mean_Nm": None},
])
def test_a_bad_drive_is_a_one_line_parameter_error(changes):
    from twin.drives import Drive

    with pytest.raises(ParameterError) as info:
        Drive(**changes)
    assert "\n" not in str(info.value) and len(str(info.value)) < 300
