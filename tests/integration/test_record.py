"""``twin record`` and the shipped recordings: determinism, contents, argument errors."""

from __future__ import annotations

import dataclasses
import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from bridges.mcap_io import is_finished, read_attachments, read_metadata, read_raw, read_samples
from twin.cli import main
from twin.meshing import mesh_state
from twin.params import SystemParams
from twin.signals import AccelBlock, SpeedSample, TorqueSample, TruthState

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"
README = RECORDINGS / "README.md"
SHORT = ["record", "--profile", "steps", "--speed-rpm", "3500", "--duration-s", "0.3",
         "--bearing-clearance-um", "20", "--seed", "5", "--settle-s", "0.1"]


def _record(tmp_path: Path, name: str, extra: list[str] = ()) -> Path:
    out = tmp_path / name
    assert main([*SHORT, *extra, "--out", str(out)]) == 0
    return out


def test_same_arguments_give_the_same_file_byte_for_byte(tmp_path, capsys):
    a = _record(tmp_path, "a.mcap")
    (tmp_path / "sub").mkdir()
    b = _record(tmp_path / "sub", "b.mcap")  # another path: the file must not depend on it
    c = _record(tmp_path, "c.mcap", ["--seed", "6"])
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    assert is_finished(a)
    assert "wrote" in capsys.readouterr().out


def test_a_recording_holds_its_drive_truth_and_parameters(tmp_path):
    path = _record(tmp_path, "r.mcap")
    meta = read_metadata(path)["gear_twin"]
    assert meta["profile"] == "steps"
    assert float(meta["true_bearing_clearance_m"]) == 20e-6
    assert json.loads(meta["arguments"])["seed"] == 5
    assert meta["gear_twin_version"] and meta["version"]
    params = SystemParams.from_dict(json.loads(read_attachments(path)["true_parameters.json"]))
    assert params.bearing.clearance_m == 20e-6
    samples = list(read_samples(path))
    torques = {s.t_ns: s for s in samples if isinstance(s, TorqueSample)}
    truths = [s for s in samples if isinstance(s, TruthState)]
    # steps profile: +100 N m at T/3 = 0.1 s and -150 N m at 2T/3 = 0.2 s (steady means 300)
    fluct = {t: s.load_torque_Nm - s.input_torque_Nm for t, s in torques.items()}
    assert max(abs(v) for v in fluct.values()) < 1e-9  # equal ratio 1: T_in follows T_load
    load = np.array([torques[t].load_torque_Nm for t in sorted(torques)])
    mean_in = [load[a:b].mean() for a, b in ((10, 90), (110, 190), (210, 290))]
    # means over whole numbers of shaft turns would be 300, 400, 250; ~ within the ripple
    assert mean_in[1] - mean_in[0] == pytest.approx(100.0, abs=25.0)
    assert mean_in[2] - mean_in[1] == pytest.approx(-150.0, abs=25.0)
    assert all(t.bearing_clearance_m == 20e-6 for t in truths)
    ms = mesh_state(params.gears, center_distance_m=truths[-1].center_distance_m)
    assert truths[-1].contact_ratio == pytest.approx(ms.contact_ratio, rel=1e-12)


def test_the_truth_can_come_at_the_accelerometer_rate(tmp_path):
    """--truth-rate-hz 10000: a truth at every accelerometer sample instant (what a scorer of
    re-stamped estimates needs), the same truth values where the 1 kHz file has one, and
    the rate in the recorded arguments; a rate that does not divide 1e9 ns is refused."""
    fine = {s.t_ns: s for s in read_samples(_record(tmp_path, "f.mcap",
                                                    ["--truth-rate-hz", "10000"]))
            if isinstance(s, TruthState)}
    coarse = {s.t_ns: s for s in read_samples(_record(tmp_path, "c.mcap"))
              if isinstance(s, TruthState)}
    accel = [s for s in read_samples(tmp_path / "f.mcap") if isinstance(s, AccelBlock)]
    assert set(np.concatenate([b.times_ns() for b in accel]).tolist()) <= set(fine)
    assert set(coarse) < set(fine) and len(fine) == 10 * (len(coarse) - 1) + 1
    for t, s in coarse.items():
        assert fine[t].center_distance_m == s.center_distance_m
    args = json.loads(read_metadata(tmp_path / "f.mcap")["gear_twin"]["arguments"])
    assert args["truth_rate_hz"] == 10000.0
    assert "truth_rate_hz" not in json.loads(
        read_metadata(tmp_path / "c.mcap")["gear_twin"]["arguments"])
    assert main([*SHORT, "--truth-rate-hz", "3000", "--out", str(tmp_path / "x.mcap")]) == 2


def test_rerun_log_agrees_with_the_mcap(tmp_path):
    rrd = tmp_path / "r.rrd"
    path = _record(tmp_path, "r.mcap", ["--rrd", str(rrd)])
    from bridges.rerun_log import read_series

    series = read_series(rrd)
    truths = [s for s in read_samples(path, topics="truth/state")]
    t_rr, l_rr = series["/meshing/center_distance/truth"]
    np.testing.assert_array_equal(t_rr, [s.t_ns for s in truths])
    np.testing.assert_array_equal(l_rr, [s.center_distance_m for s in truths])
    t_sp, v_sp = series["/drive/speed"]
    assert t_sp.size == 301 and np.all(v_sp == 3500.0)
    t_acc, _ = series["/sensors/accel/a_xp"]
    assert np.all(np.diff(t_acc) == 500_000)  # 10 kHz decimated to 2 kHz
    from bridges.rerun_log import chunk_times_ns, read_rrd

    view_times = {}
    for entity, batch in read_rrd(rrd).chunks:
        if entity.startswith("/gears/"):
            view_times.setdefault(entity, set()).update(chunk_times_ns(batch).tolist())
    expected = {0, 100_000_000, 200_000_000, 300_000_000}  # 10 Hz over [0, 0.3 s]
    for entity in ("/gears/pinion", "/gears/gear", "/gears/centers", "/gears/line_of_action"):
        assert view_times.get(entity) == expected, entity


def _readme_rows() -> list[dict]:
    text = README.read_text()
    rows = []
    for line in text.splitlines():
        m = re.match(r"\| `([^`]+\.mcap)` \| (\w+) \| ([^|]+) \| ([\d.]+) \| ([\d.]+) \| (\d+) "
                     r"\| (\d+) \|", line)
        if m:
            rows.append({"file": m[1], "profile": m[2], "speeds": m[3].strip(),
                         "duration_s": float(m[4]), "clearance_um": float(m[5]),
                         "seed": int(m[6]), "size": int(m[7])})
    commands = {}
    for line in text.splitlines():
        if line.startswith("twin record "):
            args = shlex.split(line)[1:]
            commands[Path(args[args.index("--out") + 1]).name] = args
    for r in rows:
        r["command"] = commands[r["file"]]
    return rows


ROWS = _readme_rows()


def test_readme_lists_every_shipped_recording():
    assert len(ROWS) == 3
    assert {r["file"] for r in ROWS} == {p.name for p in RECORDINGS.glob("*.mcap")}


@pytest.mark.parametrize("row", ROWS, ids=[r["file"] for r in ROWS])
def test_shipped_recording_matches_its_readme(row):
    path = RECORDINGS / row["file"]
    assert path.stat().st_size == row["size"]
    assert path.stat().st_size < 5e6
    meta = read_metadata(path)["gear_twin"]
    assert meta["profile"] == row["profile"]
    assert float(meta["true_bearing_clearance_m"]) == pytest.approx(row["clearance_um"] * 1e-6,
                                                                     rel=1e-12)
    assert json.loads(meta["arguments"])["seed"] == row["seed"]
    samples = list(read_samples(path))
    speed = [s for s in samples if isinstance(s, SpeedSample)]
    torque = [s for s in samples if isinstance(s, TorqueSample)]
    truth = [s for s in samples if isinstance(s, TruthState)]
    blocks = [s for s in samples if isinstance(s, AccelBlock)]
    n = int(round(row["duration_s"] * 1000))
    for stream in (speed, torque, truth):  # 1 kHz over [0, T], exact ns
        assert [s.t_ns for s in stream] == [1_000_000 * k for k in range(n + 1)]
    # blocks cover (t, t + 10 ms], ending on the 1 kHz grid
    assert [b.t0_ns for b in blocks] == [100_000 + 10_000_000 * j for j in range(n // 10)]
    assert all(b.rate_hz == 10000.0 and b.n_samples == 100 for b in blocks)
    clearances = {t.bearing_clearance_m for t in truth}
    assert len(clearances) == 1
    assert clearances.pop() == pytest.approx(row["clearance_um"] * 1e-6, rel=1e-12)
    rpm = np.array([s.speed_rpm for s in speed])
    lo, _, hi = row["speeds"].partition(" to ")
    assert rpm[0] == float(lo) and rpm[-1] == float(hi or lo)
    assert np.isfinite(np.vstack([b.samples for b in blocks])).all()


@pytest.mark.parametrize("row", ROWS, ids=[r["file"] for r in ROWS])
def test_shipped_recording_comes_from_its_readme_command(row, tmp_path):
    """The file's recorded arguments are the README command's, and re-recording its first
    0.3 s gives the same messages, values to 1e-9 relative: for a constant drive every stream
    (speed with its shaft angle, torque, accelerometers, truth), so the shipped files are what
    the current model computes (regenerate them with recordings/README.md's commands when it
    changes);
    for a run-up, whose ramp scales with the duration, the drive before the ramp."""
    from twin.cli import build_parser
    from twin.cli.record import recording_arguments

    parsed = build_parser().parse_args(row["command"])
    meta = read_metadata(RECORDINGS / row["file"])["gear_twin"]
    assert json.loads(meta["arguments"]) == json.loads(
        json.dumps(recording_arguments(parsed), sort_keys=True))
    args = []
    for flag, value in zip(row["command"][1::2], row["command"][2::2], strict=True):
        if flag == "--load-step" and float(value.split(":")[0]) >= 0.3:
            continue  # outside the re-recorded head
        args += [flag, value]
    args = ["record", *args]
    args[args.index("--duration-s") + 1] = "0.3"
    args[args.index("--out") + 1] = str(tmp_path / "head.mcap")
    assert main(args) == 0
    # a run-up's ramp starts at 10 % of the duration: compare before the shorter one's
    end = 30_000_000 if row["profile"] == "runup" else 300_000_000
    topics = ["drive/speed", "drive/torque"]
    if row["profile"] == "constant":
        topics += ["sensors/accel", "truth/state"]
    fresh = list(read_raw(tmp_path / "head.mcap", end_ns=end, topics=topics))
    shipped = list(read_raw(RECORDINGS / row["file"], end_ns=end, topics=topics))
    drive_msgs = [m for m in fresh if m.topic in ("/drive/speed", "/drive/torque")]
    assert len(drive_msgs) == 2 * end // 1_000_000
    # Same messages in the same order; values equal to a tight relative tolerance, not byte
    # for byte: compiled float code rounds differently on another CPU (byte identity on one
    # machine is test_same_arguments_give_the_same_file_byte_for_byte's business).
    assert [(m.topic, m.log_time_ns, m.schema_name) for m in fresh] == [
        (m.topic, m.log_time_ns, m.schema_name) for m in shipped]
    assert_same_values(_decoded(fresh), _decoded(shipped), rtol=RECORDING_RTOL)


RECORDING_RTOL = 1e-9


def _decoded(messages) -> list[object]:
    from bridges.codec import TOPIC_KINDS, decode

    return [decode(TOPIC_KINDS[m.topic.lstrip("/")], m.payload) for m in messages]


def assert_same_values(a: list[object], b: list[object], rtol: float) -> None:
    """Field by field: integers, strings and types exactly; floats to ``rtol`` of the largest
    magnitude the field takes in the stream (so noise-sized values near zero are judged on
    the signal's scale, not their own)."""
    assert [type(x) for x in a] == [type(x) for x in b]
    names = {type(x): [f.name for f in dataclasses.fields(x)] for x in a}
    for kind, fields in names.items():
        xa = [x for x in a if type(x) is kind]
        xb = [x for x in b if type(x) is kind]
        for name in fields:
            va = [getattr(x, name) for x in xa]
            vb = [getattr(x, name) for x in xb]
            floats = [v for v in va if isinstance(v, float | np.ndarray)]
            if not floats:
                assert va == vb, f"{kind.__name__}.{name}"
                continue
            if any(v is None for v in va + vb):
                assert [v is None for v in va] == [v is None for v in vb], name
                va = [v for v in va if v is not None]
                vb = [v for v in vb if v is not None]
            fa = np.concatenate([np.ravel(np.asarray(v, float)) for v in va])
            fb = np.concatenate([np.ravel(np.asarray(v, float)) for v in vb])
            scale = float(np.max(np.abs(fb))) if fb.size else 0.0
            np.testing.assert_allclose(fa, fb, rtol=rtol, atol=rtol * scale,
                                       err_msg=f"{kind.__name__}.{name}")


def test_value_comparison_tolerates_last_bits_and_catches_real_changes():
    from twin.signals import TruthState

    base = list(read_samples(RECORDINGS / ROWS[0]["file"], end_ns=20_000_000,
                             topics=["truth/state", "sensors/accel"]))
    last_bit = [dataclasses.replace(x, center_distance_m=np.nextafter(x.center_distance_m, 1.0))
                if isinstance(x, TruthState) else x for x in base]
    assert_same_values(last_bit, base, rtol=RECORDING_RTOL)
    moved = [dataclasses.replace(x, center_distance_m=x.center_distance_m * (1 + 1e-7))
             if isinstance(x, TruthState) else x for x in base]
    with pytest.raises(AssertionError, match="center_distance_m"):
        assert_same_values(moved, base, rtol=RECORDING_RTOL)
    noisy = [dataclasses.replace(x, samples=x.samples + 1e-3)
             if isinstance(x, AccelBlock) else x for x in base]
    with pytest.raises(AssertionError, match="samples"):
        assert_same_values(noisy, base, rtol=RECORDING_RTOL)


@pytest.mark.parametrize("change, message", [
    (["--bearing-clearance-um", "-5"], "bearing-clearance-um"),
    (["--bearing-clearance-um", "5000"], "1000 um"),
    (["--speed-rpm", "0"], "speed-rpm"),
    (["--speed-rpm", "25000"], "(0, 20000]"),
    (["--profile", "sprint"], "unknown profile"),
    (["--profile", "runup"], "--to-speed-rpm"),
    (["--to-speed-rpm", "2000"], "only for --profile runup"),
    (["--duration-s", "0.305"], "whole number of"),
    (["--duration-s", "nan"], "duration-s"),
    (["--seed", "x"], "seed"),
    (["--load-step", "0.5:10"], "not inside"),
    (["--load-step", "abc"], "TIME_S:DELTA_NM"),
    (["--set", "gears.no_such=1"], "no such numeric parameter"),
    (["--set", "bearing.n_balls=9.5"], "integer"),
    (["--accel-rate-hz", "3000"], "whole number of"),
    (["--parameters", "/nonexistent.json"], "unknown parameter set"),
])
def test_bad_arguments_exit_2_with_one_line(change, message, tmp_path, capsys):
    args = list(SHORT)
    flag = change[0]
    if flag in args:
        i = args.index(flag)
        args[i:i + 2] = change
    else:
        args += change
    out = tmp_path / "bad.mcap"
    try:
        rc = main([*args, "--out", str(out)])
    except SystemExit as exc:  # argparse's own checks exit from parse_args
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("twin record: error:"), err
    assert message in err
    assert not out.exists()
