"""Faults that one file can cause (issue 9, items 7.4, 7.6 and 7.8): damaged MCAPs are
reported and never read silently, `twin inspect` and `twin replay` answer damaged or hostile
files with one-line errors or counted skips, never tracebacks or hangs; a replay stopped by
SIGTERM leaves finished files."""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from bridges import mcap_io as bm
from bridges.pieces import read_pieces
from twin.cli import main as cli_main

pytestmark = pytest.mark.timeout(300)

ROOT = Path(__file__).resolve().parents[2]
RECORDING = ROOT / "recordings" / "constant_1000rpm_10um.mcap"
INPUTS = ["/drive/speed", "/drive/torque", "/sensors/accel", "/truth/state"]


def _one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"twin {command}: error: "), err
    return lines[0]


def _records(path: Path) -> list[tuple[int, int, int]]:
    """(opcode, offset, length) of the records of an MCAP file."""
    data = path.read_bytes()
    out, off = [], len(bm.MAGIC)
    while off + 9 <= len(data) - len(bm.MAGIC):
        op, n = struct.unpack_from("<BQ", data, off)
        out.append((op, off, n))
        off += 9 + n
    return out


def _flip(src: Path, dst: Path, offset: int) -> None:
    data = bytearray(src.read_bytes())
    data[offset] ^= 0x04
    dst.write_bytes(bytes(data))


# --------------------------------------------------------------------------- 7.4


@pytest.mark.parametrize("where", ["chunk", "chunk_index"])
def test_a_flipped_bit_in_a_finished_mcap_is_reported_never_read_silently(where, tmp_path,
                                                                          capsys):
    from mcap.opcode import Opcode

    originals = {(m.topic, m.log_time_ns, m.payload) for m in bm.read_raw(RECORDING)}
    recs = _records(RECORDING)
    op = Opcode.CHUNK if where == "chunk" else Opcode.CHUNK_INDEX
    _op, off, n = [r for r in recs if r[0] == op][3]
    bad = tmp_path / "flipped.mcap"
    _flip(RECORDING, bad, off + 9 + (n // 2 if where == "chunk" else 8 + 8 + 2))
    assert bm.is_finished(bad)  # it still looks finished: only a check can tell
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = list(bm.read_raw(bad))
    (w,) = [w for w in caught if issubclass(w.category, bm.CorruptFileWarning)]
    assert "damaged" in str(w.message)
    # whatever is read is what was written: no corrupted value gets through
    assert all((m.topic, m.log_time_ns, m.payload) in originals for m in got)
    if where == "chunk":
        lost = len(originals) - len(got)
        assert lost > 0 and f"{lost} lost" in str(w.message)
    else:  # the index lied; the chunks are sound, so everything is recovered, in order
        assert len(got) == len(originals)
        assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    assert cli_main(["inspect", str(bad), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recovered"] is True and any("damaged" in n for n in out["notes"])


# --------------------------------------------------------------------------- 7.6


def test_inspect_reads_a_directory_of_pieces_as_one_recording(tmp_path, capsys):
    out_dir = tmp_path / "logs"
    out_dir.mkdir()
    assert cli_main(["replay", str(RECORDING), "--estimator", "none", "--mcap",
                     str(out_dir / "run.mcap"), "--rrd", str(out_dir / "run.rrd"),
                     "--split-s", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    pieces = summary["sinks"]["mcap"]["files"]
    assert len(pieces) == 4 and summary["sinks"]["mcap"]["dropped_by_reason"] == {}
    assert cli_main(["inspect", str(out_dir), "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert set(both) == {"mcap", "rrd"}
    assert both["mcap"]["files"] == 4 and both["rrd"]["files"] == 4
    assert cli_main(["inspect", str(RECORDING), "--json"]) == 0
    whole = json.loads(capsys.readouterr().out)
    for topic in INPUTS:  # the pieces hold the recording's inputs, nothing more or less
        assert both["mcap"]["streams"][topic] == whole["streams"][topic]
    # and replay reads the directory as the drive
    assert cli_main(["replay", str(out_dir), "--estimator", "none", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["messages"] == summary["messages"] and again["estimate"] == summary["estimate"]


def test_damaged_rrd_files_give_one_line_errors_or_are_recovered(tmp_path, capsys):
    good = tmp_path / "good.rrd"
    assert cli_main(["replay", str(RECORDING), "--estimator", "none", "--rrd", str(good)]) == 0
    capsys.readouterr()
    data = good.read_bytes()

    def flipped(k: int) -> bytes:
        b = bytearray(data)
        b[k] ^= 0xFF
        return bytes(b)

    cases = {
        "empty": b"",
        "magic_only": data[:4],
        "header_only": data[:12],
        "cut_in_first_message": data[:100],
        "cut_half": data[:len(data) // 2],
        "flipped_header": flipped(20),
        "flipped_middle": flipped(len(data) // 2),
        "zeros": data[:16] + bytes(4096),
    }
    outcomes = {}
    for name, content in cases.items():
        p = tmp_path / f"{name}.rrd"
        p.write_bytes(content)
        rc = cli_main(["inspect", str(p), "--json"])
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err
        if rc == 0:
            outcomes[name] = "recovered" if json.loads(captured.out)["recovered"] else "read"
        else:
            assert rc == 2
            lines = captured.err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("twin inspect: error:"), captured.err
            outcomes[name] = "error"
    assert outcomes["cut_half"] == "recovered"  # a killed writer's file: read up to the cut
    assert outcomes["empty"] == outcomes["magic_only"] == outcomes["zeros"] == "error"


def _payload_fault_file(path: Path) -> None:
    schema = {"type": "object"}
    good_block = {"t0_ns": 100_000, "rate_hz": 10_000.0, "channels": ["a_xp", "a_yp"],
                  "samples": [[1.0, 2.0], [3.0, 4.0]]}
    with bm.McapWriter(path) as w:
        def put(topic: str, payload: bytes | dict, t: int) -> None:
            if isinstance(payload, dict):
                payload = json.dumps(payload).encode()
            w.write_raw(topic, "x", schema, payload, t)

        put("/sensors/accel", good_block, 100_000)
        put("/sensors/accel", {**good_block, "t0_ns": 300_000, "rate_hz": 0}, 300_000)
        put("/sensors/accel", b'{"t0_ns": Infinity, "rate_hz": 10000.0, "channels": ["a_xp"],'
                              b' "samples": [[1.0]]}', 400_000)
        put("/drive/speed", {"t_ns": 1000, "speed_rpm": 1000.0}, 1000)
        put("/drive/speed", b'{"t_ns": Infinity, "speed_rpm": 1000.0}', 2000)
        put("/drive/speed", b'{"t_ns": 3000, "speed_rpm": 1' + b"0" * 400 + b"}", 3000)
        put("/drive/speed", b"[" * 100_000 + b"]" * 100_000, 4000)
        put("/drive/speed", {"t_ns": 5000, "speed_rpm": 2000.0}, 5000)


def test_inspect_counts_hostile_payloads_and_replay_rejects_them(tmp_path, capsys):
    p = tmp_path / "hostile.mcap"
    _payload_fault_file(p)
    assert cli_main(["inspect", str(p), "--json"]) == 0
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    streams = json.loads(cap.out)["streams"]
    accel, speed = streams["/sensors/accel"], streams["/drive/speed"]
    assert accel["skipped"] == {"bad_block_time": 2}  # rate_hz 0, t0_ns Infinity
    assert accel["count"] == 2 and accel["fields"]["a_xp"] == {"min": 1.0, "mean": 2.0,
                                                               "max": 3.0}
    assert speed["skipped"] == {"bad_t_ns": 1, "unrepresentable_number": 1, "not_json": 1}
    assert speed["count"] == 5
    assert speed["fields"]["speed_rpm"] == {"min": 1000.0, "mean": 4000.0 / 3, "max": 2000.0}
    assert cli_main(["inspect", str(p)]) == 0  # the table, too
    assert "skipped" in capsys.readouterr().out
    # replay: the codec rejects the same messages by reason, nothing raises
    assert cli_main(["replay", str(p), "--estimator", "none", "--json"]) == 0
    cap = capsys.readouterr()
    msgs = json.loads(cap.out)["messages"]
    # (and the one good block has no torque to integrate with)
    assert msgs["rejected_by_reason"] == {"out_of_range": 2, "not_finite": 2, "not_json": 1,
                                          "no_inputs": 1}
    assert msgs["accepted"] == 2


def test_directories_and_missing_paths_give_one_line_errors(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    for command in ("inspect", "replay"):
        assert cli_main([command, str(empty)]) == 2
        assert "without any" in _one_line_error(capsys, command)
        assert cli_main([command, str(tmp_path / "missing.mcap")]) == 2
        assert ("no such recording" if command == "replay" else "no such file") in (
            _one_line_error(capsys, command))
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    assert cli_main(["replay", str(junk)]) == 2
    assert "not an MCAP file" in _one_line_error(capsys, "replay")


# --------------------------------------------------------------------------- 7.8


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("command", ["inspect", "replay"])
def test_a_fifo_as_input_is_refused_not_waited_on(command, tmp_path):
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    # a subprocess: a reader blocked on the FIFO would hang the test run itself
    proc = subprocess.run([sys.executable, "-m", "twin.cli", command, str(fifo)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not a regular file" in lines[0], proc.stderr


# --------------------------------------------------------------------------- SIGTERM


def _decoded(m: bm.RawMessage) -> tuple:
    """A message by its meaning (a twin rewrites old-layout blocks in the current layout)."""
    from bridges import codec
    from twin.signals import AccelBlock

    s = codec.decode(codec.TOPIC_KINDS[m.topic.lstrip("/")], m.payload)
    if isinstance(s, AccelBlock):
        s = (s.t0_ns, s.rate_hz, tuple(s.channels), s.samples.tobytes())
    return (m.topic, m.log_time_ns, s)


def test_sigterm_during_a_split_replay_leaves_every_piece_finished(tmp_path):
    out = tmp_path / "logs"
    out.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin.cli", "replay", str(RECORDING), "--pace", "--estimator",
         "none", "--mcap", str(out / "r.mcap"), "--rrd", str(out / "r.rrd"), "--split-s",
         "0.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        t_end = time.monotonic() + 120
        while len(list(out.glob("*.mcap"))) < 3 and time.monotonic() < t_end:
            time.sleep(0.1)
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(60)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 128 + signal.SIGTERM, err
    pieces = sorted(str(p) for p in out.glob("*.mcap"))
    assert 3 <= len(pieces) < 8
    assert all(bm.is_finished(p) for p in pieces)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no recovery needed anywhere
        got = [_decoded(m) for m in read_pieces(pieces, topics=INPUTS)]
    want = [_decoded(m) for m in bm.read_raw(RECORDING)]
    # what the twin accepted before the signal, written whole: a prefix of the drive, in
    # log-time order (the last instant may be cut between topics)
    assert got and set(got) <= set(want)
    t_cut = got[-1][1]
    assert [x for x in got if x[1] < t_cut] == [x for x in want if x[1] < t_cut]
    shutil.rmtree(out)


def test_a_cut_file_replays_with_its_warning_on_stderr_and_json_intact(tmp_path, capsys):
    # the warning once went to stdout, ahead of --json's object, which no reader could parse
    cut = tmp_path / "cut.mcap"
    data = RECORDING.read_bytes()
    cut.write_bytes(data[:len(data) * 3 // 5])
    assert cli_main(["replay", str(cut), "--estimator", "none", "--json", "--no-progress"]) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)
    (w,) = summary["warnings"]
    assert "unfinished" in w and "recovered" in w
    assert f"twin replay: warning: {w}" in err
    assert 0 < summary["duration_s"] < 5.0 and summary["messages"]["rejected"] == 0
