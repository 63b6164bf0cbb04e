"""A plant whose accelerometer on one axis has died (gain 0: its own noise only): the twin
leaves that channel out, says so, reads ``degraded``, and still finds the clearance and the
centre distance from the other three. It had held the clearance's prior (16.49 +/- 21.61
um, ``recovering``) for the whole drive."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from twin.api import replay
from twin.cli import main
from twin.params import song2025


@pytest.mark.parametrize("gains", ["1,1,0,1", "0.03,1,1,1"])
def test_the_twin_goes_on_without_a_deaf_accelerometer(gains, tmp_path, caplog):
    drive = tmp_path / "deaf.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "2",
                 "--bearing-clearance-um", "17", "--seed", "6", "--accel-gain", gains,
                 "--out", str(drive), "--no-progress", "-q"]) == 0
    with caplog.at_level(logging.WARNING, logger="twin.estimator"):
        out = replay(str(drive), song2025())
    dead = "a_xg" if gains.startswith("1,1,0") else "a_xp"
    assert any(f"accelerometer {dead}" in r.message and "left out" in r.message
               for r in caplog.records)
    est = out.estimates
    late = np.asarray(est["t_ns"]) > 1.0e9
    c = np.asarray(est["bearing_clearance_m"])[late]
    c_std = np.asarray(est["bearing_clearance_std_m"])[late]
    assert abs(c[-1] - 17e-6) < 0.35e-6 and c_std[-1] < 0.3e-6
    assert np.mean(np.abs(c - 17e-6) <= 2.0 * c_std) > 0.95
    health = [str(h) for h in np.asarray(est["health"])[late]]
    assert "ok" not in health[-20:] and health[-1] == "degraded"  # a sensor is out
    truth = out.summary.truth  # the plant's at the last estimate's time
    assert truth.t_ns == int(np.asarray(est["t_ns"])[-1])
    assert abs(np.asarray(est["center_distance_m"])[-1] - truth.center_distance_m) < 0.2e-6
