"""``--tuning NAME=VALUE`` and ``--tuning-file``: the virtual sensor's settings from the
command line reach the filter (twice the states on half-length cycles), are noted in the
summary and the MCAP's metadata, pass to a batch's workers, and bad ones are one line."""

import json

import numpy as np
import pytest

from bridges.mcap_io import read_metadata, read_samples
from twin.cli import main
from twin.signals import TwinState


def _record(tmp_path_factory, seed: int):
    """0.6 s at 1000 rpm (below ``long_cycle_min_rpm``: the cycles stay as asked)."""
    out = tmp_path_factory.mktemp("tuning") / f"d{seed}.mcap"
    assert main(["record", "--profile", "constant", "--speed-rpm", "1000", "--duration-s",
                 "0.6", "--seed", str(seed), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return _record(tmp_path_factory, 3)


def _replay(capsys, drive, out, *extra):
    assert main(["replay", str(drive), "--json", "--mcap", str(out), "--no-progress",
                 *extra]) == 0
    summary = json.loads(capsys.readouterr().out)
    states = [s for s in read_samples(out) if isinstance(s, TwinState)]
    return summary, states


def test_half_length_cycles_asked_for_give_a_state_every_5_ms(drive, tmp_path, capsys):
    base, base_est = _replay(capsys, drive, tmp_path / "base.mcap")
    (tmp_path / "t.json").write_text(json.dumps({"update_every_samples": 20,
                                                 "accel_noise_std_m_per_s2": 0.3}))
    tuned, tuned_est = _replay(capsys, drive, tmp_path / "tuned.mcap", "--tuning-file",
                               str(tmp_path / "t.json"), "--tuning", "update_every_samples=50")
    assert base["tuning"] == {}
    assert tuned["tuning"] == {"update_every_samples": 50, "accel_noise_std_m_per_s2": 0.3}
    # the command line wins over the file: 50-sample cycles, a state at the end of each
    assert len(tuned_est) == pytest.approx(2 * len(base_est), abs=2)
    assert set(np.diff([s.t_ns for s in base_est])) == {10_000_000}
    assert set(np.diff([s.t_ns for s in tuned_est])) == {5_000_000}
    meta = read_metadata(tmp_path / "tuned.mcap")["gear_twin"]
    assert json.loads(meta["estimator_tuning"]) == tuned["tuning"]
    assert "estimator_tuning" not in read_metadata(tmp_path / "base.mcap")["gear_twin"]


def test_a_batch_hands_its_workers_the_same_settings(drive, tmp_path_factory, capsys):
    other = _record(tmp_path_factory, 4)
    capsys.readouterr()
    assert main(["replay", str(drive), str(other), "--jobs", "1", "--json", "--no-progress",
                 "--tuning", "update_every_samples=50"]) == 0
    rows = json.loads(capsys.readouterr().out)
    rows = rows["drives"] if isinstance(rows, dict) else rows
    assert [r["tuning"] for r in rows] == [{"update_every_samples": 50}] * 2


@pytest.mark.parametrize("extra, message", [
    (["--tuning", "update_every_sample=50"], "did you mean update_every_samples"),
    (["--tuning", "long_cycle_factor=0"], "long_cycle_factor must be a positive integer"),
    (["--tuning-file", "missing.json"], "--tuning-file: no such file"),
    (["--tuning-file", "."], "--tuning-file: . is not a file"),
    (["--estimator", "none", "--tuning", "sigma_points=merwe"], "do not apply"),
])
def test_a_bad_setting_is_one_line_and_status_2(drive, capsys, extra, message):
    assert main(["replay", str(drive), "--no-progress", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
