"""Settings of the virtual sensor as text or JSON (``--tuning``, ``--tuning-file``): typed by
each field's default, round-tripped through the texts a batch passes on, and refused with
one line naming the field when wrong."""

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.estimator_tuning import EstimatorTuning
from twin.estimator_tuning_overrides import (
    parse_assignments,
    tuning_assignments,
    tuning_changes,
    tuning_with,
)
from twin.params import ParameterError


def test_texts_take_the_type_of_each_fields_default():
    tu = tuning_with(parse_assignments([
        "update_every_samples=50", "accel_noise_std_m_per_s2=0.5", "alternate_simplex=off",
        "sensor_gain=estimate", "sigma_points= merwe ",
        "restart_starts=hertz_constant:-1;support_stiffness:1.5"]))
    assert tu.update_every_samples == 50 and isinstance(tu.update_every_samples, int)
    assert tu.accel_noise_std_m_per_s2 == 0.5
    assert tu.alternate_simplex is False
    assert tu.sensor_gain == "estimate" and tu.sigma_points == "merwe"
    assert tu.restart_starts == (("hertz_constant", -1.0), ("support_stiffness", 1.5))
    untouched = {f.name for f in dataclasses.fields(tu)} - set(tuning_changes(tu))
    assert all(getattr(tu, n) == getattr(EstimatorTuning(), n) for n in untouched)


def test_json_values_are_taken_as_they_are_typed():
    tu = tuning_with({"accel_noise_std_m_per_s2": 1, "update_every_samples": 20,
                      "restart_starts": [["hertz_constant", 0.5]], "alternate_simplex": True})
    assert tu.accel_noise_std_m_per_s2 == 1.0 and tu.update_every_samples == 20
    assert tu.restart_starts == (("hertz_constant", 0.5),)
    with pytest.raises(ParameterError, match="update_every_samples wants a whole number"):
        tuning_with({"update_every_samples": 20.5})
    with pytest.raises(ParameterError, match="accel_noise_std_m_per_s2 wants a number"):
        tuning_with({"accel_noise_std_m_per_s2": True})
    with pytest.raises(ParameterError, match="alternate_simplex wants true or false"):
        tuning_with({"alternate_simplex": 1})


@pytest.mark.parametrize("items, message", [
    (["update_every_sample=50"], "unknown estimator setting 'update_every_sample'; did you "
                                 "mean update_every_samples"),
    (["update_every_samples"], "--tuning wants NAME=VALUE"),
    (["=3"], "--tuning wants NAME=VALUE"),
    (["update_every_samples=ten"], "update_every_samples wants a whole number"),
    (["update_every_samples=0"], "update_every_samples must be a positive integer"),
    (["accel_noise_std_m_per_s2=nan"], "accel_noise_std_m_per_s2 must be finite"),
    (["sigma_points=julier"], "sigma_points = 'julier' is out of range"),
    (["hertz_constant=guess"], "hertz_constant = 'guess' is out of range"),
    (["restart_starts=hertz_constant"], "restart_starts wants pairs"),
])
def test_a_wrong_setting_is_one_line_naming_it(items, message):
    with pytest.raises(ParameterError) as err:
        tuning_with(parse_assignments(items))
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name, value", [
    ("position_scale_m", "1e12"), ("initial_position_std_m", "1e12"),
    ("process_accel_std_m_per_s2", "1e12"),  # each made one cycle run for minutes
    ("clearance_prior_std_m", "1e-3"), ("hertz_constant_ln_std", "1e12"),  # overflowed
    ("sensor_turn_gear_std_rad", "2"), ("mesh_damping_walk_per_sqrt_s", "5"),
])
def test_absurd_settings_that_broke_the_filter_are_refused(name, value):
    with pytest.raises(ParameterError, match=f"^{name} = .* is out of range"):
        tuning_with({name: value})


def test_the_largest_settings_allowed_still_make_a_filter():
    """At their upper bounds the settings that used to break the arithmetic start a filter
    whose first cycle is finite."""
    import numpy as np

    from twin.drives import Drive
    from twin.estimator import VirtualSensor
    from twin.estimator_tuning_checks import UPPER_BOUNDS
    from twin.params import song2025
    from twin.simulation import segment_table

    p = song2025()
    segs, _ = segment_table(Drive.from_params(p, speed_rpm=3500.0), 0.0, 100, 1e-4, 0.0)
    for name in ("position_scale_m", "initial_position_std_m", "process_accel_std_m_per_s2",
                 "initial_velocity_std_m_per_s", "max_position_std_m"):
        tu = tuning_with({name: UPPER_BOUNDS[name]})
        vs = VirtualSensor.from_params(p, p.loads.input_torque_mean_Nm,
                                       p.loads.load_torque_mean_Nm, tuning=tu)
        out = vs.process(segs, np.arange(1, 101) * 100_000, np.zeros((100, 4)))
        assert np.isfinite(out.estimate.bearing_clearance_std_m), name


def test_a_later_assignment_wins():
    assert tuning_with(parse_assignments(["update_every_samples=20",
                                          "update_every_samples=40"])).update_every_samples == 40


_CHANGES = st.fixed_dictionaries({}, optional={
    "update_every_samples": st.integers(1, 400),
    "accel_noise_std_m_per_s2": st.floats(1e-3, 10.0),
    "alternate_simplex": st.booleans(),
    "sensor_gain": st.sampled_from(["estimate", "consider", "fixed"]),
    "restart_starts": st.lists(st.tuples(st.sampled_from(["hertz_constant",
                                                          "support_stiffness"]),
                                         st.floats(-3.0, 3.0)), min_size=1, max_size=4),
})


@settings(max_examples=60, deadline=None)
@given(_CHANGES)
def test_the_texts_a_batch_passes_on_give_the_same_settings(changes):
    """A batch hands its workers ``NAME=VALUE`` texts: they must rebuild the settings exactly
    (floats by repr, bools as words, the restart starts as pairs)."""
    tu = tuning_with(changes)
    again = tuning_with(parse_assignments(tuning_assignments(tu)))
    assert again == tu
    for name, v in tuning_changes(tu).items():
        assert not (isinstance(v, float) and math.isnan(v)), name
