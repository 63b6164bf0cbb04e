"""Headless inspection: the numbers reported are the numbers written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bridges import mcap_io as bm
from bridges import rerun_log as br
from bridges.inspection import format_inspection, inspect_file
from twin import signals as sig


def _twin_states(n: int) -> list[sig.TwinState]:
    rng = np.random.default_rng(11)
    t = 1_000_000_001 + np.arange(n, dtype=np.int64) * 1_000_003
    return [sig.TwinState(int(ti), *[float(v) for v in rng.normal(size=13)]) for ti in t]


def _blocks(n: int) -> list[sig.AccelBlock]:
    rng = np.random.default_rng(12)
    return [
        sig.AccelBlock(
            5_000 + 10_000_000 * k, 20_000.0, sig.ACCEL_CHANNELS, rng.normal(size=(200, 4))
        )
        for k in range(n)
    ]


def _statuses(n: int) -> list[sig.Status]:
    return [
        sig.Status(100 * k, "running", 1.0 + k, 0.001 * k, 10 * k, k, {"out_of_range": 2 * k})
        for k in range(n)
    ]


@pytest.fixture
def mcap_file(tmp_path):
    path = tmp_path / "run.mcap"
    states, blocks, statuses = _twin_states(300), _blocks(7), _statuses(4)
    with bm.McapWriter(path) as w:
        w.write_many(states + blocks + statuses)
    return path, states, blocks, statuses


def test_mcap_inspection_exact(mcap_file):
    path, states, blocks, statuses = mcap_file
    d = inspect_file(path)
    assert d["kind"] == "mcap" and d["recovered"] is False
    assert set(d["streams"]) == {"/twin/state", "/sensors/accel", "/twin/status"}
    json.dumps(d)  # plain data

    st = d["streams"]["/twin/state"]
    assert st["count"] == 300
    assert st["t_first_ns"] == states[0].t_ns and st["t_last_ns"] == states[-1].t_ns
    assert st["schema"]
    for f in sig.field_names(sig.TwinState)[1:]:
        vals = [getattr(s, f) for s in states]
        assert st["fields"][f]["min"] == min(vals)
        assert st["fields"][f]["max"] == max(vals)
        assert st["fields"][f]["mean"] == pytest.approx(np.mean(vals), rel=1e-12, abs=1e-15)
    assert "t_ns" not in st["fields"]

    acc = d["streams"]["/sensors/accel"]
    assert acc["count"] == 7 * 200  # samples, not blocks
    assert acc["t_first_ns"] == blocks[0].t0_ns
    assert acc["t_last_ns"] == int(blocks[-1].times_ns()[-1])
    all_rows = np.concatenate([b.samples for b in blocks])
    for j, ch in enumerate(sig.ACCEL_CHANNELS):
        assert acc["fields"][ch]["min"] == all_rows[:, j].min()
        assert acc["fields"][ch]["max"] == all_rows[:, j].max()
        assert acc["fields"][ch]["mean"] == pytest.approx(all_rows[:, j].mean(), abs=1e-12)

    status = d["streams"]["/twin/status"]
    assert status["count"] == 4
    assert status["fields"]["accepted"] == {"min": 0, "mean": 15.0, "max": 30}
    assert status["fields"]["rejected_by_reason.out_of_range"]["max"] == 6
    assert "state" not in status["fields"]

    text = format_inspection(d)
    assert "/twin/state" in text and "center_distance_m" in text and "a_yg" in text
    assert "recovered" not in text


def test_mcap_inspection_of_a_cut_file(mcap_file, tmp_path):
    path, *_ = mcap_file
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    with pytest.warns(bm.RecoveredFileWarning):
        n = len(list(bm.read_raw(cut)))
    d = inspect_file(cut)
    assert d["recovered"] is True
    assert (
        sum(
            s["count"] if name != "/sensors/accel" else s["count"] // 200
            for name, s in d["streams"].items()
        )
        == n
    )
    assert "recovered" in format_inspection(d)


def test_not_a_recording(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not mcap")
    with pytest.raises(bm.NotMcapError):
        inspect_file(junk)
    other = tmp_path / "junk.bin"
    other.write_bytes(b"\x00" * 20)
    with pytest.raises(ValueError, match="neither"):
        inspect_file(other)


def test_rrd_inspection_exact(tmp_path):
    path = tmp_path / "run.rrd"
    t = 7 + np.arange(400, dtype=np.int64) * 2_500_001
    v = np.random.default_rng(5).normal(size=400) * 1e-4
    blocks = _blocks(3)
    with br.RerunLogger(rrd_path=path) as lg:
        lg.log_series("/meshing/dte/twin", t, v)
        lg.log_samples(blocks)
        lg.log_spectrum("x_p", np.arange(8.0), np.arange(8.0), t_ns=123)
    d = inspect_file(path)
    json.dumps(d)
    assert d["kind"] == "rrd" and d["recovered"] is False
    dte = d["streams"]["/meshing/dte/twin"]
    assert dte["count"] == 400
    assert dte["t_first_ns"] == t[0] and dte["t_last_ns"] == t[-1]
    assert dte["fields"]["value"]["min"] == v.min()
    assert dte["fields"]["value"]["max"] == v.max()
    assert dte["fields"]["value"]["mean"] == pytest.approx(v.mean(), abs=1e-15)
    assert "Scalars" in dte["schema"]
    a = d["streams"]["/sensors/accel/a_xp"]
    assert a["count"] == 3 * 20  # decimated 20 kHz -> 2 kHz
    assert a["t_last_ns"] == int(blocks[-1].times_ns()[::10][-1])
    spec = d["streams"]["/spectrum/x_p"]
    assert spec["count"] == 1 and spec["t_first_ns"] == 123 and spec["fields"] == {}
    assert "/meshing/dte/twin" in format_inspection(d)
