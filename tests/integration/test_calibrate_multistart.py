"""The calibration's multi-start: a plant whose gravity points along +x (the twin assumes -y)
is calibrated back to its direction, which the fit from the nominal start alone misses (it
stops near -19 deg, K_b and the support traded against the direction)."""

from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest

from twin.calibrate import start_grid
from twin.calibration_knobs import apply_physical, reported_value, resolve
from twin.cli import main
from twin.params import song2025


def test_the_start_grid_combines_the_knobs_starts_default_first():
    knobs = resolve(["bearing.hertz_constant", "loads.gravity_direction",
                     "gears.ste_amplitude"])
    grid = start_grid(knobs)
    assert grid.shape == (100, 3)
    np.testing.assert_array_equal(grid[0], [0.0, 0.0, 0.0])
    assert set(grid[:, 1]) == {0.0, 90.0, 180.0, -90.0}
    for col in (0, 2):  # K_b and the STE amplitude
        assert set(np.round(np.exp(grid[:, col]), 12)) == {0.64, 0.8, 1.0, 1.25, 1.5625}
    # every start inside the bounds, none on them
    lo, hi = [k.lower for k in knobs], [k.upper for k in knobs]
    assert np.all((grid > lo) & (grid < hi))
    # too many combinations: each knob's starts alone
    one_at_a_time = start_grid(knobs, max_points=8)
    assert one_at_a_time.shape == (1 + 4 + 3 + 4, 3)


def test_every_k_b_factor_the_issue_names_lies_near_a_start():
    """A K_b 20-40 % off the catalogue value (the paper's own is 4.5x off) starts within
    12 % of one of the screened starts, where the fit finds it (the comment on the knob in
    twin.calibration_knobs)."""
    (knob,) = resolve(["bearing.hertz_constant"])
    starts = np.exp(np.array(knob.start_coordinates))
    for factor in np.geomspace(0.6, 1.7, 57):
        assert np.min(np.abs(np.log(factor / starts))) <= 0.5 * math.log(1.25) + 1e-12


def test_the_gravity_direction_is_reported_and_set_wrapped_into_one_turn():
    base = song2025()  # gravity at -90 deg
    (knob,) = resolve(["loads.gravity_direction"])
    assert reported_value(base, knob, 200.0, 0.5) == pytest.approx((110.0, 0.5))
    assert reported_value(base, knob, -150.0, 0.5) == pytest.approx((120.0, 0.5))
    p = apply_physical(base, [knob], np.array([-150.0]))
    assert p.loads.gravity_direction_deg == pytest.approx(120.0)


@pytest.fixture(scope="module")
def gravity_along_x(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gravity")
    drive = tmp / "commissioning.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "1.0",
                 "--bearing-clearance-um", "10", "--seed", "11", "--accel-noise-rms", "0.1",
                 "--set", "loads.gravity_direction_deg=0", "--out", str(drive),
                 "--no-progress"]) == 0
    out = tmp / "params.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        # one fit, from the best screened start, keeps the test within seconds
        assert main(["calibrate", str(drive), "--known-clearance-um", "10", "--out", str(out),
                     "--fit", "bearing.hertz_constant", "driven_support.stiffness",
                     "loads.gravity_direction", "--multistart-fits", "1", "--no-figure",
                     "--json"]) == 0
    return json.loads(buf.getvalue()), out


def test_gravity_along_x_is_recovered_with_the_constants(gravity_along_x):
    summary, out = gravity_along_x
    g = summary["fitted"]["loads.gravity_direction"]
    assert abs(g["value"]) < 2.0 and math.isfinite(g["std"]), g
    kb = summary["fitted"]["bearing.hertz_constant"]["value"]
    assert kb == pytest.approx(2e8, rel=5e-3)
    sup = summary["fitted"]["driven_support.stiffness"]["value"]
    assert sup == pytest.approx(1e8, rel=5e-3)
    record = json.loads(out.with_suffix(".calibration.json").read_text())
    ms = record["multistart"]
    # the fit started a quarter turn from the nominal, not at it
    assert ms["screened"] == 5 * 4 and ms["best_start"][2] == 90.0
    assert json.loads(out.read_text())["loads"]["gravity_direction_deg"] == pytest.approx(
        g["value"])
