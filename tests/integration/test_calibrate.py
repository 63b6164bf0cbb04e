"""``twin calibrate``: a plant whose bearing Hertz constant is 20 % off the catalogue value is
calibrated back to its truth within the reported uncertainty; bad input gives one-line errors."""

from __future__ import annotations

import contextlib
import io
import json
import math

import pytest

from bridges.mcap_io import McapWriter
from twin.cli import main
from twin.params import load_parameters, song2025
from twin.signals import SpeedSample, TorqueSample

TRUE_KB = 1.2 * song2025().bearing.hertz_constant_N_per_m1p5
NOISE = 0.1


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """1.5 s at 3500 rpm, clearance 10 um, a plant with K_b x1.2 (5 us steps, its own noise)."""
    out = tmp_path_factory.mktemp("calib") / "kb.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "1.5",
                 "--bearing-clearance-um", "10", "--seed", "11", "--accel-noise-rms", f"{NOISE}",
                 "--set", f"bearing.hertz_constant_N_per_m1p5={TRUE_KB!r}",
                 "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def fitted(drive, tmp_path_factory):
    """Fitted without --fit: the list comes from an identifiability study's summary.json."""
    tmp = tmp_path_factory.mktemp("fit")
    out = tmp / "params.json"
    study = tmp / "summary.json"
    study.write_text(json.dumps({"recommended": {
        "augment": ["clearance"], "calibrate": ["clearance", "hertz_constant", "support_kx",
                                                "support_ky"]}}))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["calibrate", str(drive), "--known-clearance-um", "10", "--out", str(out),
                   "--study-summary", str(study), "--json"])
    assert rc == 0
    return out, json.loads(buf.getvalue())


def test_the_hertz_constant_is_recovered_within_its_two_sigma(fitted):
    _, summary = fitted
    kb = summary["fitted"]["bearing.hertz_constant"]
    err = kb["value"] - TRUE_KB
    assert abs(err) <= 2.0 * kb["std"], (kb, TRUE_KB)
    # a sane std: far below the 20 % it started from, not below what 1.3 s of 0.1 m/s^2
    # noise can tell (relative 1e-6 would be a numerical artefact)
    assert 1e-6 < kb["std"] / TRUE_KB < 1e-2
    # the study's list, less the clearance (known), was fitted
    assert set(summary["fitted"]) == {"bearing.hertz_constant", "driven_support.stiffness_x",
                                      "driven_support.stiffness_y"}
    # the supports were right all along: found where they are
    for axis in "xy":
        sup = summary["fitted"][f"driven_support.stiffness_{axis}"]
        assert abs(sup["value"] - 1e8) <= 2.0 * sup["std"] + 1e-4 * 1e8
    # with the right parameters what is left is the sensor's white noise
    for ch, rms in summary["residual_rms_m_per_s2"].items():
        assert 0.8 * NOISE < rms < 2.0 * NOISE, (ch, rms)
    assert all(v > 0.9999 for v in summary["explained_share"].values())
    assert summary["iterations"] >= 1 and summary["wall_s"] > 0
    assert math.isfinite(summary["log_likelihood"])
    # the fitted twin, replayed over the drive, finds the known clearance
    check = summary["check"]
    assert check["passed"] and abs(check["error_m"]) < 1e-6 and check["ok_share"] > 0.8


def test_a_fit_that_cannot_explain_the_drive_fails_its_check(tmp_path, capsys):
    """Gravity along +x (the twin assumes -y) with only the mesh damping to fit: the fit ends
    somewhere, but the twin with it does not find the known clearance on the same drive, and
    calibrate says so with exit status 1, its files written and marked."""
    drive = tmp_path / "gravity.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "1.5",
                 "--bearing-clearance-um", "10", "--seed", "12", "--accel-noise-rms", f"{NOISE}",
                 "--set", "loads.gravity_direction_deg=0", "--out", str(drive),
                 "--no-progress"]) == 0
    out = tmp_path / "params.json"
    rc = main(["calibrate", str(drive), "--known-clearance-um", "10", "--out", str(out),
               "--fit", "gears.mesh_damping_ratio", "--no-figure"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "check FAILED" in text and "do not monitor with this fit" in text
    cal = json.loads((tmp_path / "params.calibration.json").read_text())
    assert cal["check"]["passed"] is False
    assert abs(cal["check"]["error_m"]) > 2.0 * cal["check"]["clearance_std_m"] or \
        cal["check"]["ok_share"] < 0.5


def test_the_parameter_file_loads_and_carries_the_fit(fitted):
    path, summary = fitted
    params = load_parameters(str(path))
    assert params.bearing.hertz_constant_N_per_m1p5 == pytest.approx(
        summary["fitted"]["bearing.hertz_constant"]["value"], rel=1e-12)
    assert params.bearing.clearance_m == pytest.approx(10e-6)
    cal = json.loads((path.parent / "params.calibration.json").read_text())
    assert cal["fitted"] == summary["fitted"]
    # the fit explains the drive: before it, the 20 % error left residuals far above noise
    assert max(cal["nominal_residual_rms_m_per_s2"].values()) > 20 * NOISE
    bands = cal["residual_spectrum"]
    assert len(bands["a_xp_residual_m_per_s2"]) == len(bands["band_edges_hz"]) - 1
    assert path.with_suffix("").as_posix().endswith("params")
    assert (path.parent / "params.residual.png").stat().st_size > 10000


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err
    return err


@pytest.mark.parametrize("clearance", ["-1", "1000", "nan"])
def test_a_clearance_out_of_range_is_a_one_line_error(drive, tmp_path, capsys, clearance):
    err = _one_line_error(capsys, ["calibrate", str(drive), "--known-clearance-um", clearance,
                                   "--out", str(tmp_path / "p.json")])
    assert "out of range" in err
    assert not (tmp_path / "p.json").exists()


def test_bad_inputs_are_one_line_errors(drive, tmp_path, capsys):
    out = str(tmp_path / "p.json")
    err = _one_line_error(capsys, ["calibrate", str(tmp_path / "missing.mcap"),
                                   "--known-clearance-um", "10", "--out", out])
    assert "no such file" in err
    err = _one_line_error(capsys, ["calibrate", str(drive), "--known-clearance-um", "10",
                                   "--out", out, "--fit", "bearing.stiffnes"])
    assert "unknown parameter to fit 'bearing.stiffnes'" in err
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("not a recording")
    _one_line_error(capsys, ["calibrate", str(not_mcap), "--known-clearance-um", "10",
                             "--out", out])
    # speed and torque but no accelerometers
    silent = tmp_path / "silent.mcap"
    with McapWriter(str(silent)) as w:
        for k in range(200):
            t = k * 1_000_000
            w.write(SpeedSample(t_ns=t, speed_rpm=3500.0, angle_rad=None))
            w.write(TorqueSample(t_ns=t, input_torque_Nm=300.0, load_torque_Nm=300.0))
    err = _one_line_error(capsys, ["calibrate", str(silent), "--known-clearance-um", "10",
                                   "--out", out])
    assert "accelerometer" in err
    assert not (tmp_path / "p.json").exists()


def test_without_fit_the_offsets_are_fitted_too(tmp_path, capsys):
    """A commissioning drive from accelerometers with offsets (0.5 m/s^2, gravity on a
    DC-coupled one, 2 and 1), K_b x1.2: without ``--fit`` the default list (K_b, the driven
    support, each channel's offset) finds the plant's K_b and every offset within a tenth of
    the noise, and the fitted twin finds the known clearance. Fitted without the offsets
    (``--fit bearing.hertz_constant driven_support.stiffness``), the same drive gave K_b
    0.75 % off at a std of 0.1 %, and residuals of 0.6-9.8 m/s^2 per channel: the offsets,
    read as misfit."""
    bias = (0.5, -9.81, 2.0, 1.0)
    drive = tmp_path / "biased.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "1.2",
                 "--bearing-clearance-um", "10", "--seed", "11", "--accel-noise-rms", f"{NOISE}",
                 "--accel-bias=" + ",".join(map(str, bias)),
                 "--set", f"bearing.hertz_constant_N_per_m1p5={TRUE_KB!r}",
                 "--out", str(drive), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(drive), "--known-clearance-um", "10", "--out",
                 str(tmp_path / "p.json"), "--no-figure", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    fitted = summary["fitted"]
    assert set(fitted) == {"bearing.hertz_constant", "driven_support.stiffness",
                           *(f"sensor.bias.{ch}" for ch in ("a_xp", "a_yp", "a_xg", "a_yg"))}
    for ch, b in zip(("a_xp", "a_yp", "a_xg", "a_yg"), bias, strict=True):
        assert abs(fitted[f"sensor.bias.{ch}"]["value"] - b) < 0.1 * NOISE, ch
    assert abs(fitted["bearing.hertz_constant"]["value"] / TRUE_KB - 1.0) < 0.01
    assert summary["check"]["passed"]


def test_a_model_that_does_not_follow_the_drive_reports_no_std(tmp_path, capsys):
    """At 6000 rpm the teeth rattle and the plant does not repeat: the open-loop model cannot
    follow it, its residual exceeds the signal, and the delta method's std (K_b +/- 1e-19 %
    once) means nothing. The fit says so: std null, the share explained, a warning."""
    drive = tmp_path / "rattle.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "6000", "--duration-s", "1",
                 "--bearing-clearance-um", "10", "--seed", "3", "--out", str(drive),
                 "--no-progress"]) == 0
    capsys.readouterr()
    out = tmp_path / "params.json"
    base = ["calibrate", str(drive), "--known-clearance-um", "10", "--out", str(out),
            "--fit", "bearing.hertz_constant", "--no-figure", "--no-check"]
    assert main(base + ["--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["fitted"]["bearing.hertz_constant"]["std"] is None
    assert all(v < 0.5 for v in summary["explained_share"].values())
    record = json.loads((tmp_path / "params.calibration.json").read_text())
    assert record["fitted"]["bearing.hertz_constant"]["std"] is None
    assert main(base) == 0
    text = capsys.readouterr().out
    assert "does not follow this drive" in text and "(std not known)" in text
    assert "low-passed" not in text  # the spectrum of a model that misses says nothing
