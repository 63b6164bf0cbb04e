"""The calibration's fit coordinates: names, the map onto the parameters, the sensor map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.calibration_knobs import SensorMap, apply_physical, from_study, resolve
from twin.params import song2025


def test_names_groups_and_aliases_resolve_and_unknown_ones_are_named():
    knobs = resolve(["bearing.hertz_constant_N_per_m1p5", "sensor.gain", "bearing.hertz_constant"])
    assert [k.name for k in knobs] == ["bearing.hertz_constant", "sensor.gain.a_xp",
                                       "sensor.gain.a_yp", "sensor.gain.a_xg", "sensor.gain.a_yg"]
    with pytest.raises(ValueError, match="unknown parameter to fit 'bearing.hertz'.*choose"):
        resolve(["bearing.hertz"])
    assert from_study(["clearance", "hertz_constant", "turn_gear"]) == [
        "bearing.hertz_constant", "sensor.rotation.gear"]


def test_a_log_coordinate_scales_every_field_it_names_and_offsets_add():
    base = song2025()
    knobs = resolve(["driven_support.stiffness", "loads.gravity_direction",
                     "gears.mass_eccentricity_gear"])
    p = apply_physical(base, knobs, np.array([math.log(1.2), 90.0, 20.0]))
    assert p.driven_support.stiffness_x_N_per_m == pytest.approx(1.2e8, rel=1e-12)
    assert p.driven_support.stiffness_y_N_per_m == pytest.approx(1.2e8, rel=1e-12)
    assert p.loads.gravity_direction_deg == pytest.approx(0.0)
    assert p.gears.mass_eccentricity_gear_m == pytest.approx(20e-6)
    assert p.bearing == base.bearing


def test_sensor_map_gain_bias_rotation_and_fractional_delay_against_closed_forms():
    n = 1000
    k = np.arange(n)
    f = 37.0 / n  # whole cycles in the record: the frequency-domain delay is exact
    acc = np.column_stack([np.sin(2 * math.pi * f * k), np.zeros(n),
                           np.cos(2 * math.pi * f * k), np.ones(n) * 0.0])
    knobs = resolve(["sensor.delay"])
    late = SensorMap(knobs, np.array([0.5]))(acc)
    assert np.allclose(late[:, 0], np.sin(2 * math.pi * f * (k - 0.5)), atol=1e-12)
    # sensor axes turned +90 deg counter-clockwise: a vector along x reads along -y
    knobs = resolve(["sensor.rotation.pinion"])
    const = np.tile([1.0, 0.0, 1.0, 0.0], (4, 1))
    turned = SensorMap(knobs, np.array([90.0]))(const)
    assert np.allclose(turned[0], [0.0, -1.0, 1.0, 0.0], atol=1e-15)
    knobs = resolve(["sensor.gain.a_yg", "sensor.bias.a_xp"])
    out = SensorMap(knobs, np.array([math.log(1.05), 0.3]))(np.tile([1.0, 0.0, 1.0, 2.0], (4, 1)))
    assert np.allclose(out, [1.3, 0.0, 1.0, 2.1], atol=1e-15)


def test_every_parameter_of_the_identifiability_study_but_the_clearance_is_a_knob():
    from twin.study.identifiability import PARAMETERS

    names = [p.name for p in PARAMETERS]
    knobs = resolve(from_study(names))
    assert len(knobs) == len(names) - 2  # no clearance; one knob for both support dampings
    by_path = {p.path: p.name for p in PARAMETERS if p.path and p.name != "clearance"}
    for knob in knobs:
        for f in knob.fields:
            assert f in by_path  # the same physical parameter as the study's
