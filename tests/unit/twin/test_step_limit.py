"""The coarse steps a gearbox needs (twin.step_limit): song2025 keeps the tuned steps, a
gearbox with faster modes gets shorter ones, and no step leaves RK4's stability region."""

from __future__ import annotations

import json

import numpy as np
import pytest

from twin.estimator_tuning import EstimatorTuning
from twin.model import build_model
from twin.params import SystemParams, song2025
from twin.simulation import static_equilibrium
from twin.step_limit import (
    STABLE_STEP_RATIO,
    TUNED_FASTEST_RAD_S,
    fastest_mode_rad_s,
    gearbox_steps,
    stable_tuning,
)

DEFAULTS = (EstimatorTuning.sigma_max_step_s, EstimatorTuning.reference_max_step_s)


def _fastest(params: SystemParams) -> float:
    model = build_model(params)
    lo = params.loads
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm, 10e-6)
    return fastest_mode_rad_s(model, y0, 10e-6)


def test_song2025_keeps_the_steps_it_was_tuned_on():
    p = song2025()
    assert _fastest(p) == pytest.approx(TUNED_FASTEST_RAD_S, rel=0.01)
    model = build_model(p)
    y0 = static_equilibrium(model, 300.0, 300.0, 10e-6)
    tu = EstimatorTuning()
    assert stable_tuning(tu, model, y0, 1e-4) is tu


def test_the_fastest_mode_scales_as_one_over_the_root_of_the_masses():
    """Every mass and inertia x1/4: every natural frequency x2 (gravity's share of the
    bearing load, 2 % of the mesh force, shifts the Hertz stiffness a little)."""
    d = json.loads(song2025().to_json())
    for k in ("mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2", "inertia_gear_kgm2"):
        d["gears"][k] *= 0.25
    ratio = _fastest(SystemParams.from_dict(d)) / _fastest(song2025())
    assert ratio == pytest.approx(2.0, rel=0.02)


def test_faster_modes_shorten_the_default_steps_evenly_within_a_sample():
    fastest = TUNED_FASTEST_RAD_S / 0.62  # the 25/40-tooth rig of the module docstring
    sigma, ref = gearbox_steps(*DEFAULTS, fastest, 1e-4, DEFAULTS)
    assert sigma == pytest.approx(1e-4 / 3) and ref == pytest.approx(1e-4 / 20)
    # within the margin of the tuned gearbox: unchanged
    assert gearbox_steps(*DEFAULTS, TUNED_FASTEST_RAD_S * 1.05, 1e-4, DEFAULTS) == DEFAULTS


@pytest.mark.parametrize("fastest", [2.2e4, 3e4, 6e4, 2e5, 1e6])
def test_a_chosen_step_is_kept_unless_rk4_would_be_unstable(fastest):
    sigma, ref = gearbox_steps(80e-6, 0.0, fastest, 1e-4, DEFAULTS)
    assert ref == 0.0  # no reference stays none
    if 80e-6 * fastest <= STABLE_STEP_RATIO:
        assert sigma == 80e-6
    else:  # cut, evenly within the sample
        assert sigma * fastest <= STABLE_STEP_RATIO
        assert np.isclose(1e-4 / sigma, round(1e-4 / sigma))


def test_the_default_steps_are_stable_on_the_tuned_gearbox():
    assert DEFAULTS[0] * TUNED_FASTEST_RAD_S < STABLE_STEP_RATIO < 2.0 * np.sqrt(2.0)


def test_a_far_faster_gearbox_never_steps_its_points_finer_than_its_reference():
    """f = 0.01 (a mode 100 times song2025's): f^2 alone would ask for 0.01 us points, finer
    than the 0.083 us reference they are corrected by; they step as the reference, within
    RK4's stability."""
    fastest = TUNED_FASTEST_RAD_S * 100.0
    sigma, ref = gearbox_steps(*DEFAULTS, fastest, 1e-4, DEFAULTS)
    assert ref == pytest.approx(1e-4 / 1200)
    assert sigma == ref and sigma * fastest <= STABLE_STEP_RATIO


def test_a_much_faster_gearbox_is_a_warning(caplog):
    d = json.loads(song2025().to_json())
    for k in ("mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2", "inertia_gear_kgm2"):
        d["gears"][k] *= 0.05  # modes about 4.5 times faster
    p = SystemParams.from_dict(d)
    model = build_model(p)
    y0 = static_equilibrium(model, 300.0, 300.0, 10e-6)
    with caplog.at_level("INFO", logger="twin.step_limit"):
        tu = stable_tuning(EstimatorTuning(), model, y0, 1e-4)
    assert tu.sigma_max_step_s < 0.25 * DEFAULTS[0]
    assert [r.levelname for r in caplog.records] == ["WARNING"]
    assert "several times slower" in caplog.records[0].getMessage()
