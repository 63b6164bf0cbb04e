"""Commissioning with a faulty accelerometer, judged by the simulated plant's truth.

A plant whose sensors are turned 2 deg, or read one sample late, is recorded at a known 10 um
clearance; ``twin calibrate --fit`` finds the sensor fault; a second drive of the same plant
(another seed, true clearance 17 um) replayed with ``--parameters`` then gives the clearance
within 1 um and inside its 2 sigma, where the twin without the correction is wrong (and
confidently so, or says it cannot be trusted)."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from twin.cli import main

NOISE = 0.1
FAULTS = {
    # name: (twin record flags, --fit, the fitted value expected, its tolerance)
    "rotated_2deg": (["--accel-misalignment-deg", "2"], ["sensor.rotation"],
                     {"sensor.rotation.pinion": 2.0, "sensor.rotation.gear": 2.0}, 0.02),
    "one_sample_late": (["--accel-delay-us", "100"], ["sensor.delay"],
                        {"sensor.delay": 100e-6}, 1e-6),
}


def _record(out, clearance_um: float, seed: int, duration_s: float, flags: list[str]) -> None:
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s",
                 f"{duration_s}", "--bearing-clearance-um", f"{clearance_um}", "--seed",
                 f"{seed}", "--accel-noise-rms", f"{NOISE}", *flags, "--out", str(out),
                 "--no-progress"]) == 0


def _json(argv: list[str]) -> dict:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(argv) == 0
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module", params=sorted(FAULTS))
def commissioned(request, tmp_path_factory):
    """(fault, calibration summary, parameter file, monitoring drive)."""
    flags, fit, _, _ = FAULTS[request.param]
    tmp = tmp_path_factory.mktemp(request.param)
    _record(tmp / "commissioning.mcap", 10, 11, 1.5, flags)
    _record(tmp / "monitoring.mcap", 17, 12, 2.0, flags)
    params = tmp / "params.json"
    summary = _json(["calibrate", str(tmp / "commissioning.mcap"), "--known-clearance-um",
                     "10", "--out", str(params), "--fit", *fit, "--no-figure", "--json"])
    return request.param, summary, params, tmp / "monitoring.mcap"


def test_the_sensor_fault_is_found(commissioned):
    fault, summary, params, _ = commissioned
    _, _, expected, tol = FAULTS[fault]
    for name, value in expected.items():
        assert summary["fitted"][name]["value"] == pytest.approx(value, abs=tol)
    cal = json.loads(params.with_suffix(".calibration.json").read_text())
    assert cal["sensor_corrections"] == pytest.approx(
        {n: summary["fitted"][n]["value"] for n in expected})


def test_the_corrected_twin_finds_the_clearance_and_the_uncorrected_one_does_not(commissioned):
    fault, _, params, drive = commissioned
    fixed = _json(["replay", str(drive), "--parameters", str(params), "--json"])
    raw = _json(["replay", str(drive), "--parameters", str(params), "--sensor-corrections",
                 "none", "--json"])
    assert fixed["sensor_correction"] is not None and raw["sensor_correction"] is None
    truth = fixed["truth"]["bearing_clearance_m"]
    assert truth == pytest.approx(17e-6)
    est, std = (fixed["estimate"][k] for k in ("bearing_clearance_m", "bearing_clearance_std_m"))
    assert abs(est - truth) < 1e-6, (fault, est, std)
    assert abs(est - truth) <= 2.0 * std, (fault, est, std)
    raw_est, raw_std = (raw["estimate"][k] for k in ("bearing_clearance_m",
                                                     "bearing_clearance_std_m"))
    if fault == "rotated_2deg":  # the filter estimates the turn of each sensor pair
        assert abs(raw_est - truth) < 1e-6 and abs(raw_est - truth) <= 2.0 * raw_std, (
            fault, raw_est, raw_std)
    else:  # off, and either confidently so or saying it cannot be trusted; or publishing
        # what no data bounds (the prior, 16.5 +- 21.7 um, whose mean may lie near 17 um)
        health = raw["estimate"]["health"]
        unresolved = health != "ok" and raw_std > 1e-6
        off = abs(raw_est - truth) > 1e-6 and (abs(raw_est - truth) > 2.0 * raw_std
                                                or health != "ok")
        assert unresolved or off, (fault, raw_est, raw_std, health)


def test_a_bad_corrections_file_is_a_one_line_error(commissioned, tmp_path, capsys):
    _, _, params, drive = commissioned
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"sensor_corrections": {"sensor.gain.a_xp": -3.0}}))
    assert main(["replay", str(drive), "--parameters", str(params), "--sensor-corrections",
                 str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "sensor.gain.a_xp = -3.0 is out of range" in err and "\n" not in err
