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
    again = tuning_with(parse_assignments(tuning_assignments(tuning_changes(tu))))
    assert again == tu
    for name, v in tuning_changes(tu).items():
        assert not (isinstance(v, float) and math.isnan(v)), name
