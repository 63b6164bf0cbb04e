"""``twin record`` with a non-ideal sensor model: what is applied is in the file, and only
there; bad sensor flags exit 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bridges.mcap_io import read_attachments, read_metadata, read_samples
from twin.cli import main
from twin.sensors import SensorModel
from twin.signals import AccelBlock

BASE = ["record", "--profile", "constant", "--speed-rpm", "3500", "--duration-s", "0.05",
        "--seed", "2", "--settle-s", "0.02", "--accel-noise-rms", "0"]


def _accel(path: Path) -> np.ndarray:
    return np.vstack([b.samples for b in read_samples(path) if isinstance(b, AccelBlock)])


def test_recording_notes_its_sensor_model_and_an_ideal_one_adds_nothing(tmp_path):
    ideal, real = tmp_path / "ideal.mcap", tmp_path / "real.mcap"
    assert main([*BASE, "--out", str(ideal)]) == 0
    assert main([*BASE, "--accel-gain", "1.1,1,1,1", "--accel-adc-lsb", "0.01",
                 "--accel-adc-range", "150", "--out", str(real)]) == 0
    meta = read_metadata(ideal)["gear_twin"]
    assert "sensor_model" not in meta and "accel_gain" not in json.loads(meta["arguments"])
    assert "sensor_model.json" not in read_attachments(ideal)
    meta = read_metadata(real)["gear_twin"]
    model = SensorModel.from_dict(json.loads(meta["sensor_model"]))
    assert model.gain == (1.1, 1.0, 1.0, 1.0) and model.adc_range_m_per_s2 == 150.0
    assert SensorModel.from_dict(json.loads(read_attachments(real)["sensor_model.json"])) == model
    assert json.loads(meta["arguments"])["accel_gain"] == [1.1, 1.0, 1.0, 1.0]
    a, b = _accel(ideal), _accel(real)
    assert np.max(np.abs(b)) == 150.0  # the range clips (a_yp runs to about 220 m/s^2 here)
    inside = np.abs(b[:, 0]) < 150.0
    np.testing.assert_allclose(b[inside, 0], 1.1 * a[inside, 0], atol=0.005 + 1e-9)


@pytest.mark.parametrize("change, message", [
    (["--accel-gain", "1,2"], "comma-separated"),
    (["--accel-housing", "5:3000"], "MASS_KG:FREQ_HZ:DAMPING_RATIO"),
    (["--accel-lowpass-hz", "150000"], "0.45 x"),
    (["--accel-misalignment-deg", "400"], "misalignment_deg"),
    (["--sensor-model", "/nonexistent.json"], "--sensor-model"),
])
def test_bad_sensor_flags_exit_2_with_one_line(change, message, tmp_path, capsys):
    out = tmp_path / "bad.mcap"
    try:
        rc = main([*BASE, *change, "--out", str(out)])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("twin record: error:"), err
    assert message in err
    assert not out.exists()
