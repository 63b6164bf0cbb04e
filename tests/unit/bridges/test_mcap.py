"""MCAP writer/reader: round trips, crash recovery, signals, and independent readers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from bridges import mcap_io as bm
from twin import signals as sig

RERUN = Path(sys.executable).with_name("rerun")
SCHEMA = {
    "type": "object",
    "properties": {"i": {"type": "integer"}, "x": {"type": "number"}},
    "required": ["i", "x"],
    "additionalProperties": False,
}


def _payload(i: int) -> bytes:
    return json.dumps({"i": i, "x": i * 0.125}).encode()


def _write_two_topics(path: Path, n: int = 500, **kw) -> None:
    with bm.McapWriter(path, **kw) as w:
        for i in range(n):
            w.write_raw("a/x", "test.A", SCHEMA, _payload(i), 1_000 + 2 * i)
            w.write_raw("/b/y", "test.B", SCHEMA, _payload(i), 1_001 + 2 * i)


# --------------------------------------------------------------------------- generic layer


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_raw_round_trip_ordered_and_filtered(tmp_path, compression):
    path = tmp_path / "raw.mcap"
    _write_two_topics(path, compression=compression, chunk_size=4096)
    assert bm.is_finished(path)
    msgs = list(bm.read_raw(path))
    assert len(msgs) == 1000
    assert [m.log_time_ns for m in msgs] == list(range(1_000, 2_000))
    assert msgs[0] == ("/a/x", 1_000, _payload(0), "test.A")
    assert msgs[1] == ("/b/y", 1_001, _payload(0), "test.B")
    # topic filter, with or without the leading slash
    only_b = list(bm.read_raw(path, topics="b/y"))
    assert {m.topic for m in only_b} == {"/b/y"} and len(only_b) == 500
    assert len(list(bm.read_raw(path, topics=["/a/x", "b/y"]))) == 1000
    # half-open time range
    window = list(bm.read_raw(path, start_ns=1_100, end_ns=1_200))
    assert [m.log_time_ns for m in window] == list(range(1_100, 1_200))
    both = list(bm.read_raw(path, start_ns=1_100, end_ns=1_200, topics="/a/x"))
    assert [m.log_time_ns for m in both] == list(range(1_100, 1_200, 2))


def test_a_bad_time_bound_is_an_argument_error_not_a_damaged_file(tmp_path):
    """Topics passed where the start time goes once read as 'the file is damaged'."""
    path = tmp_path / "raw.mcap"
    _write_two_topics(path, n=10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no CorruptFileWarning
        with pytest.raises(TypeError, match="start_ns must be whole nanoseconds"):
            list(bm.read_raw(path, ["/a/x"]))
        with pytest.raises(TypeError, match="end_ns"):
            list(bm.read_raw(path, end_ns=1.5e3))
        assert len(list(bm.read_raw(path, start_ns=np.int64(1_004)))) == 16


def test_out_of_order_writes_read_back_in_time_order(tmp_path):
    path = tmp_path / "ooo.mcap"
    with bm.McapWriter(path, chunk_size=256) as w:
        for i in range(200):
            w.write_raw("a", "A", SCHEMA, _payload(i), 10_000 - 7 * i)
    times = [m.log_time_ns for m in bm.read_raw(path)]
    assert times == sorted(times) and len(times) == 200


def test_metadata_and_attachments(tmp_path):
    path = tmp_path / "meta.mcap"
    params = json.dumps({"module_m": 0.002, "teeth": [25, 31]}).encode()
    with bm.McapWriter(
        path, metadata={"run": "r1", "param_set": "song2025"}, attachments={"params.json": params}
    ) as w:
        w.write_raw("a", "A", SCHEMA, _payload(1), 5)
    meta = bm.read_metadata(path)
    assert meta["gear_twin"]["run"] == "r1"
    assert meta["gear_twin"]["param_set"] == "song2025"
    assert meta["gear_twin"]["gear_twin_version"]
    assert bm.read_attachments(path) == {"params.json": params}


def test_finish_idempotent_and_context_manager_finishes_on_error(tmp_path):
    path = tmp_path / "err.mcap"
    with pytest.raises(RuntimeError), bm.McapWriter(path) as w:
        w.write_raw("a", "A", SCHEMA, _payload(1), 5)
        raise RuntimeError("boom")
    assert w.finished and bm.is_finished(path)
    w.finish()
    w.finish()
    assert [m.log_time_ns for m in bm.read_raw(path)] == [5]
    with pytest.raises(ValueError, match="finished"):
        w.write_raw("a", "A", SCHEMA, _payload(2), 6)


def test_one_schema_per_topic(tmp_path):
    with bm.McapWriter(tmp_path / "s.mcap") as w:
        w.write_raw("a", "A", SCHEMA, _payload(1), 5)
        with pytest.raises(ValueError, match="registered with schema"):
            w.write_raw("a", "B", SCHEMA, _payload(1), 6)


def test_garbage_and_empty_files_are_not_mcap(tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(bm.NotMcapError, match="not an MCAP file"):
        list(bm.read_raw(garbage))
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(bm.NotMcapError, match="empty"):
        list(bm.read_raw(empty))
    with pytest.raises(bm.NotMcapError):
        bm.read_metadata(empty)


def test_truncated_file_recovers_up_to_the_cut(tmp_path):
    path = tmp_path / "full.mcap"
    _write_two_topics(path, n=2000, chunk_size=2048, compression="none")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert not bm.is_finished(cut)
    with pytest.warns(bm.RecoveredFileWarning, match=r"recovered \d+ messages.*byte \d+"):
        msgs = list(bm.read_raw(cut))
    full = list(bm.read_raw(path))
    # about half of the messages survive, and they are exactly the first ones written
    assert 0.3 * len(full) < len(msgs) < 0.6 * len(full)
    assert msgs == full[: len(msgs)]
    # filters work on recovered files too
    with pytest.warns(bm.RecoveredFileWarning):
        a = list(bm.read_raw(cut, topics="a/x", start_ns=1_010))
    assert a == [m for m in full[: len(msgs)] if m.topic == "/a/x" and m.log_time_ns >= 1_010]
    # metadata survives a cut as well
    assert "gear_twin" in bm.read_metadata(cut)


_CHILD = textwrap.dedent(
    """
    import json, sys, time
    from bridges import mcap_io as bm

    path, mode = sys.argv[1], sys.argv[2]
    if mode == "term":
        bm.install_signal_handlers()
    schema = {"type": "object"}
    w = bm.McapWriter(path, flush_interval_s=0.2)
    i = 0
    last = time.monotonic()
    print("started", time.monotonic(), flush=True)
    while True:
        t_ns = 1_000_000 * i
        w.write_raw("twin/state", "S", schema, json.dumps({"i": i, "t_ns": t_ns}).encode(), t_ns)
        i += 1
        if i % 20 == 0:
            time.sleep(0.002)  # ~ 8 k msg/s
        now = time.monotonic()
        if now - last > 0.05:
            print("progress", i, t_ns, now, flush=True)
            last = now
    """
)


def _run_child(tmp_path: Path, mode: str, run_s: float):
    path = tmp_path / f"child_{mode}.mcap"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path), mode],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    progress: list[tuple[int, int, float]] = []
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("started"), first
        start = time.monotonic()
        while time.monotonic() - start < run_s:
            line = proc.stdout.readline()
            if line.startswith("progress"):
                _, n, t_ns, mono = line.split()
                progress.append((int(n), int(t_ns), float(mono)))
        kill_at = time.monotonic()
        proc.send_signal(signal.SIGKILL if mode == "kill" else signal.SIGTERM)
        proc.stdout.read()
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return path, progress, kill_at, rc


def test_sigkill_mid_stream_loses_at_most_the_last_second(tmp_path):
    path, progress, kill_at, rc = _run_child(tmp_path, "kill", run_s=2.0)
    assert rc == -signal.SIGKILL
    assert not bm.is_finished(path)
    with pytest.warns(bm.RecoveredFileWarning):
        msgs = list(bm.read_raw(path))
    # every message written up to one second before the kill must be there
    safe = [n for n, _t, mono in progress if mono <= kill_at - 1.0]
    assert safe, progress
    assert len(msgs) >= safe[-1]
    # and they are exactly the first messages written, intact
    assert [json.loads(m.payload)["i"] for m in msgs] == list(range(len(msgs)))
    assert all(m.log_time_ns == 1_000_000 * i for i, m in enumerate(msgs))


def test_sigterm_finishes_the_file(tmp_path):
    path, progress, _kill_at, rc = _run_child(tmp_path, "term", run_s=0.6)
    assert rc == 128 + signal.SIGTERM
    assert bm.is_finished(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished file reads without recovery warnings
        msgs = list(bm.read_raw(path))
    assert len(msgs) >= progress[-1][0]
    assert [json.loads(m.payload)["i"] for m in msgs] == list(range(len(msgs)))


def test_signal_handlers_in_process_install_twice_and_restore(tmp_path):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    w = bm.McapWriter(tmp_path / "sig.mcap")
    w.write_raw("a", "A", SCHEMA, _payload(1), 5)
    bm.install_signal_handlers()
    bm.install_signal_handlers()  # harmless
    try:
        with pytest.raises(SystemExit) as exc:
            signal.raise_signal(signal.SIGINT)
        assert exc.value.code == 128 + signal.SIGINT
    finally:
        bm.uninstall_signal_handlers()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert w.finished and bm.is_finished(tmp_path / "sig.mcap")


# --------------------------------------------------------------------------- typed layer


def _samples() -> list:
    rng = np.random.default_rng(7)
    out: list = []
    for k in range(5):
        t = 1_000_000_007 * k + 3
        out.append(sig.SpeedSample(t, 1500.0 + 0.1 * k))
        out.append(sig.TorqueSample(t + 1, 30.5 + k, -28.25 - k))
        out.append(
            sig.AccelBlock(t + 2, 20_000.0, sig.ACCEL_CHANNELS, rng.normal(size=(200, 4)) * 3.7)
        )
        vals = rng.normal(size=13) * 1e-3
        out.append(sig.TwinState(t + 4, *[float(v) for v in vals]))
        out.append(
            sig.Estimate(
                t + 5, *[float(v) for v in rng.normal(size=12) * 1e-4], nis=1.25, health="ok"
            )
        )
        out.append(sig.Status(t + 6, "running", 1.5, 0.002, 10 * k, k, {"out_of_range": k}))
        out.append(sig.TruthState(t + 7, *[float(v) for v in rng.normal(size=7) * 1e-5]))
    return out


def _same(a, b) -> bool:
    if type(a) is not type(b) or a != b:
        return False
    if isinstance(a, sig.AccelBlock):
        return a.samples.shape == b.samples.shape and np.array_equal(a.samples, b.samples)
    return True


@pytest.fixture
def codec():
    from bridges import codec

    return codec


def test_typed_round_trip_every_signal_type_exact(tmp_path, codec):
    samples = _samples()
    path = tmp_path / "typed.mcap"
    with bm.McapWriter(path) as w:
        w.write_many(samples)
    back = list(bm.read_samples(path))
    assert len(back) == len(samples)
    for a, b in zip(samples, back, strict=True):
        assert _same(a, b), (a, b)
    assert {type(s) for s in back} == set(sig.SIGNAL_TYPES)
    # times to the ns, topics as the codec names them
    raw = list(bm.read_raw(path))
    assert [m.log_time_ns for m in raw] == [sig.sample_time_ns(s) for s in samples]
    assert [m.topic for m in raw] == [codec.mcap_topic(type(s)) for s in samples]
    # typed filters
    speeds = list(bm.read_samples(path, topics="drive/speed"))
    assert speeds == [s for s in samples if isinstance(s, sig.SpeedSample)]


def test_typed_malformed_messages_are_skipped_and_reported(tmp_path, codec):
    path = tmp_path / "bad.mcap"
    kind = sig.SpeedSample
    with bm.McapWriter(path) as w:
        w.write(sig.SpeedSample(1, 100.0))
        w.write_raw(codec.mcap_topic(kind), codec.schema_name(kind), {}, b"{not json", 2)
        w.write(sig.SpeedSample(3, 300.0))
    with pytest.warns(bm.MalformedMessageWarning, match="not_json"):
        back = list(bm.read_samples(path))
    assert back == [sig.SpeedSample(1, 100.0), sig.SpeedSample(3, 300.0)]


# --------------------------------------------------------------------------- other readers


def _records(path: Path):
    with open(path, "rb") as f:
        return list(StreamReader(f, validate_crcs=True).records)


def test_independent_stream_reader_and_json_schema(tmp_path, codec):
    jsonschema = pytest.importorskip("jsonschema")
    samples = _samples()
    path = tmp_path / "indep.mcap"
    with bm.McapWriter(path, chunk_size=1024) as w:
        w.write_many(samples)
    records = _records(path)
    schemas = {r.id: r for r in records if isinstance(r, Schema)}
    channels = {r.id: r for r in records if isinstance(r, Channel)}
    messages = [r for r in records if isinstance(r, Message)]
    assert len(messages) == len(samples) == len(list(bm.read_raw(path)))
    assert len(channels) == len(sig.SIGNAL_TYPES)
    for m in messages:
        ch = channels[m.channel_id]
        sc = schemas[ch.schema_id]
        assert sc.encoding == "jsonschema" and ch.message_encoding == "json"
        schema = json.loads(sc.data)
        jsonschema.validate(json.loads(m.data), schema)
        assert sc.name == codec.schema_name(codec.TOPIC_KINDS[ch.topic.lstrip("/")])


@pytest.mark.skipif(not RERUN.exists(), reason="rerun CLI not installed")
def test_rerun_mcap_info_reads_finished_and_recovered_files(tmp_path):
    path = tmp_path / "info.mcap"
    _write_two_topics(path, n=300, chunk_size=1024)
    out = subprocess.run(
        [str(RERUN), "mcap", "info", str(path)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert "/a/x" in out.stdout and "/b/y" in out.stdout
    assert "600" in out.stdout  # message count
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    out = subprocess.run(
        [str(RERUN), "mcap", "info", "--recover", str(cut)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    with pytest.warns(bm.RecoveredFileWarning):
        n = len(list(bm.read_raw(cut)))
    assert str(n) in out.stdout


def test_rerun_rust_mcap_reader_agrees_on_finished_and_cut_files(tmp_path, codec):
    chunk = pytest.importorskip("rerun.chunk")
    samples = _samples() * 40
    path = tmp_path / "rust.mcap"
    with bm.McapWriter(path, chunk_size=4096) as w:
        w.write_many(samples)
    info = chunk.McapReader(path).info()
    assert info.summary_source == "embedded"
    assert info.message_count == len(samples)
    per_topic = {c.topic: c.message_count for c in info.channels}
    for kind in sig.SIGNAL_TYPES:
        assert per_topic[codec.mcap_topic(kind)] == sum(type(s) is kind for s in samples)
    assert {c.schema.name for c in info.channels} == {
        codec.schema_name(k) for k in sig.SIGNAL_TYPES
    }
    cut = tmp_path / "rust_cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.warns(bm.RecoveredFileWarning):
        ours = len(list(bm.read_raw(cut)))
    theirs = chunk.McapReader(cut, recover=True).info()
    assert theirs.summary_source == "reconstructed"
    assert theirs.message_count == ours > 0


def test_finish_from_another_thread_while_writing(tmp_path):
    import threading

    path = tmp_path / "threads.mcap"
    w = bm.McapWriter(path, chunk_size=512)
    errors: list[Exception] = []

    def worker() -> None:
        i = 0
        try:
            while True:
                w.write_raw("a", "A", SCHEMA, _payload(i), i)
                i += 1
        except ValueError as exc:  # finished under our feet: the only acceptable error
            errors.append(exc)

    th = threading.Thread(target=worker)
    th.start()
    time.sleep(0.2)
    w.finish()
    th.join(timeout=5)
    assert not th.is_alive()
    assert errors and "finished" in str(errors[0])
    msgs = list(bm.read_raw(path))  # complete, indexed, no warning
    assert bm.is_finished(path) and len(msgs) > 100
    assert [m.log_time_ns for m in msgs] == list(range(len(msgs)))


def test_fast_message_records_are_the_librarys_bytes(tmp_path):
    """bridges.mcap_io writes Message records with one pack, through a Writer subclass; the
    bytes must be those of the mcap library's own Writer, and the library is left untouched
    (no process-wide patch)."""
    import io

    import mcap.writer as mw
    from mcap.records import Message

    def write(writer_class):
        out = io.BytesIO()
        w = writer_class(out, chunk_size=4096)
        w.start(profile="", library="test")
        sid = w.register_schema("A", "jsonschema", b"{}")
        cids = [w.register_channel(t, "json", sid) for t in ("a", "b")]
        for k in range(300):
            w.add_message(cids[k % 3 == 0], 1000 * k + 7, _payload(k), 1000 * k + 9,
                          sequence=k)
            if k % 97 == 0:
                w.flush()
        w.finish()
        return out.getvalue()

    assert write(bm._FastWriter) == write(mw.Writer)
    assert mw.Message is Message  # the library's module is not patched
    assert mw.Writer.add_message is not bm._FastWriter.add_message
    # and McapWriter's files are the stock writer's bytes too
    with bm.McapWriter(tmp_path / "f.mcap", compression="none", flush_interval_s=1e12) as f:
        for k in range(50):
            f.write_raw("a", "A", SCHEMA, _payload(k), 1000 * k)
    assert [m.payload for m in bm.read_raw(tmp_path / "f.mcap")] == [
        _payload(k) for k in range(50)]


def test_decoded_samples_are_logged_as_the_bytes_they_came_from(tmp_path):
    from bridges import codec

    raw = b'{"speed_rpm": 1500, "t_ns": 5}'  # valid, but not the canonical encoding
    s = codec.decode(sig.SpeedSample, raw)
    assert codec.payload_of(s) == raw
    assert codec.payload_of(sig.SpeedSample(t_ns=5, speed_rpm=1500.0)) == codec.encode(s)
    with bm.McapWriter(tmp_path / "raw.mcap") as w:
        w.write(s)
    (msg,) = list(bm.read_raw(tmp_path / "raw.mcap"))
    assert msg.payload == raw
