"""The MCAP and Rerun sinks: writer threads with counted shedding, split logs, retention,
epochs kept apart on the timeline."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from bridges import mcap_io as bm
from bridges.epochs import EPOCH_GAP_NS, epoch_metadata_name
from bridges.pieces import PIECE_PATTERN, Retention, SplitPolicy, read_pieces
from bridges.rerun_log import read_rrd, read_series
from bridges.sinks import McapSink, RerunSink
from bridges.sources import McapSource
from twin.loop import IterSource, OutputBatch, SourceEvent, TwinLoop
from twin.model import build_model
from twin.params import song2025
from twin.signals import ACCEL_CHANNELS, AccelBlock, SpeedSample, TruthState, TwinState
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

pytestmark = pytest.mark.timeout(300)

ROOT = Path(__file__).resolve().parents[3]
RECORDING = ROOT / "recordings" / "constant_1000rpm_10um.mcap"


@pytest.fixture(scope="module")
def tracker_factory():
    model = build_model(song2025())
    lo = model.params.loads
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return lambda: OpenLoopTracker(model, y0, state_every=10)


class ListSink:
    def __init__(self) -> None:
        self.states: list[TwinState] = []

    def write(self, batch: OutputBatch) -> None:
        self.states.extend(batch.states)

    def close(self) -> None:
        pass


def _key(m: bm.RawMessage) -> tuple:
    return (m.topic, m.log_time_ns, m.payload)


# --------------------------------------------------------------------------- writer thread


class SlowMcapSink(McapSink):
    """A real MCAP sink on a disk that takes 100 us per message written."""

    def _consume(self, parts):
        time.sleep(1e-4 * sum(len(p.batch) for p in parts))
        super()._consume(parts)


class SlowRerunSink(RerunSink):
    def _consume(self, frame):
        time.sleep(0.05)
        super()._consume(frame)


def _batches(n: int, inputs: int = 50, states: int = 150) -> list[OutputBatch]:
    out = []
    for b in range(n):
        t0 = b * 10_000_000
        out.append(OutputBatch(
            inputs=[SpeedSample(t0 + k * 10_000, 1000.0 + k) for k in range(inputs)],
            states=[TwinState(t0 + k * 10_000 // 3, 0.2, 0.0, 0.35, 1.5, 1e-4, 0.0, 4e8,
                              1e3, 0.0, 0.0, 0.0, 0.0, 1e-5) for k in range(states)]))
    return out


def test_a_slow_mcap_writer_sheds_states_never_inputs_and_counts_exactly(tmp_path):
    sink = SlowMcapSink(tmp_path / "slow.mcap", queue_items=1000, shed=True)
    batches = _batches(100)
    waits = []
    for b in batches:
        t0 = time.perf_counter()
        sink.write(b)
        waits.append(time.perf_counter() - t0)
    in_write = sum(waits)
    sink.close()  # drains: everything queued is written
    unshed_writer_s = 1e-4 * sum(len(b) for b in batches)  # 2 s
    # no call waited much beyond the stall timeout, and the loop spent far less time
    # handing over than the writer needed for everything
    assert max(waits) < sink.stall_timeout_s + 0.5
    assert in_write < 0.75 * unshed_writer_s
    dropped = sink.dropped_by_reason
    assert set(dropped) == {"backlog:twin/state"} and dropped["backlog:twin/state"] > 0
    msgs = list(bm.read_raw(sink.paths[0]))
    assert bm.is_finished(sink.paths[0])
    assert sink.offered == sum(len(b) for b in batches) == 20_000
    assert len(msgs) == sink.message_count == sink.offered - sink.dropped
    speeds = [m for m in msgs if m.topic == "/drive/speed"]
    assert len(speeds) == 50 * 100  # every input, once
    assert len({m.log_time_ns for m in speeds}) == len(speeds)


def test_a_slow_rerun_writer_sheds_whole_frames_counted(tmp_path):
    sink = SlowRerunSink(rrd_path=tmp_path / "slow.rrd", flush_interval_s=0.0, queue_items=400,
                         shed=True)
    batches = _batches(40, inputs=20, states=0)
    t0 = time.perf_counter()
    for b in batches:
        sink.write(b)
    in_write = time.perf_counter() - t0
    sink.close()
    assert in_write < 0.5 * 0.05 * len(batches)  # the loop never waited for a frame
    n = sum(len(b) for b in batches)
    assert sink.offered == n and sink.dropped_by_reason["backlog"] > 0
    assert set(sink.dropped_by_reason) == {"backlog"}
    assert sink.dropped_by_reason["backlog"] % 20 == 0  # whole frames
    times, _ = read_series(sink.paths[0])["/drive/speed"]
    assert times.size == sink.written == n - sink.dropped


def test_close_drains_everything_queued(tmp_path):
    gate = threading.Event()

    class Gated(McapSink):
        def _consume(self, parts):
            gate.wait(10)
            super()._consume(parts)

    sink = Gated(tmp_path / "g.mcap", queue_items=100_000)
    for b in _batches(20):
        sink.write(b)
    assert sink.queued_items > 0
    gate.set()
    sink.close()
    assert len(list(bm.read_raw(sink.paths[0]))) == 20 * 200 and sink.dropped == 0


# --------------------------------------------------------------------------- split logs


def _replay(tracker_factory, source, sinks):
    out = ListSink()
    loop = TwinLoop(tracker_factory(), [out, *sinks])
    summary = loop.run(source)
    for s in sinks:
        s.close()
    return summary, out.states


def test_split_pieces_lose_and_duplicate_nothing(tracker_factory, tmp_path):
    split = SplitPolicy(split_s=1.0)
    (tmp_path / "cut").mkdir()
    whole = McapSink(tmp_path / "whole.mcap")
    cut = McapSink(tmp_path / "cut" / "twin.mcap", split=split, asset="gearbox/pump-7",
                   attachments={"twin_parameters.json": song2025().to_json()})
    rr_whole = RerunSink(rrd_path=tmp_path / "whole.rrd")
    rr_cut = RerunSink(rrd_path=tmp_path / "cut" / "twin.rrd", split=split, asset="pump-7")
    _summary, states = _replay(tracker_factory, McapSource(RECORDING),
                               [whole, cut, rr_whole, rr_cut])
    pieces = cut.paths
    # data (0, 4] s in 1 s pieces: four, named with asset, UTC start and index
    assert len(pieces) == 4
    names = [PIECE_PATTERN.match(os.path.basename(p)) for p in pieces]
    assert all(n and n["stem"] == "twin" and n["asset"] == "pump-7" for n in names)
    assert [int(n["index"]) for n in names] == [0, 1, 2, 3]
    for p in pieces:  # each piece is complete and passes its CRCs on its own
        assert bm.is_finished(p)
        with open(p, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            n = sum(1 for _ in reader.iter_messages())
            assert n == reader.get_summary().statistics.message_count > 0
        md = bm.read_metadata(p)
        assert md[bm.METADATA_NAME]["recording_id"] == cut._pieces.recording_id
        assert epoch_metadata_name(0) in md
        assert bm.read_attachments(p) == {  # the parameters travel in every piece
            "twin_parameters.json": song2025().to_json().encode()}
    merged = [_key(m) for m in read_pieces(pieces)]
    assert merged == [_key(m) for m in bm.read_raw(whole.paths[0])]
    # blocks are whole and each in exactly one piece
    blocks = [m for p in pieces for m in bm.read_samples(p, topics="/sensors/accel")]
    assert len(blocks) == 400 and all(b.n_samples == 100 for b in blocks)
    assert len({b.t0_ns for b in blocks}) == 400
    # the replay of the pieces is the replay of the recording
    _s2, again = _replay(tracker_factory, McapSource(pieces), [])
    assert again == states
    # Rerun: the pieces hold the unsplit file's series, sample for sample
    assert len(rr_cut.paths) == 4
    full = read_series(rr_whole.paths[0])
    parts: dict[str, list] = {}
    for p in rr_cut.paths:
        assert not read_rrd(p).recovered
        for entity, (t, v) in read_series(p).items():
            parts.setdefault(entity, []).append((t, v))
    assert set(parts) == set(full)
    for entity, (t, v) in full.items():
        tt = np.concatenate([x[0] for x in parts[entity]])
        vv = np.concatenate([x[1] for x in parts[entity]])
        order = np.argsort(tt, kind="stable")
        assert np.array_equal(tt[order], t) and np.array_equal(vv[order], v), entity


def test_split_by_size_and_retention_keeps_exactly_n(tracker_factory, tmp_path):
    by_size = McapSink(tmp_path / "s.mcap", split=SplitPolicy(split_mb=0.4))
    kept = McapSink(tmp_path / "k.mcap", split=SplitPolicy(split_s=0.5),
                    retention=Retention(keep_files=3))
    rr_kept = RerunSink(rrd_path=tmp_path / "k.rrd", split=SplitPolicy(split_s=0.5),
                        retention=Retention(keep_files=1))
    _replay(tracker_factory, McapSource(RECORDING), [by_size, kept, rr_kept])
    sizes = [os.path.getsize(p) for p in by_size.paths]
    assert len(sizes) >= 4
    # a piece is cut once 0.4 MB reached the file; at most a chunk (SPLIT_CHUNK_BYTES, before
    # compression) and the summary more
    assert all(s < 0.4e6 + 200e3 for s in sizes)
    assert by_size.message_count == len(list(read_pieces(by_size.paths)))
    on_disk = sorted(p.name for p in tmp_path.glob("k_*.mcap"))
    assert len(on_disk) == 3 and len(kept.removed_paths) == 5
    assert [os.path.basename(p) for p in kept.paths] == on_disk
    assert [int(PIECE_PATTERN.match(n)["index"]) for n in on_disk] == [5, 6, 7]
    (last,) = tmp_path.glob("k_*.rrd")  # keep one: the last piece, whole
    assert [str(last)] == rr_kept.paths and int(PIECE_PATTERN.match(last.name)["index"]) == 7
    assert not read_rrd(last).recovered and read_series(last)["/drive/speed"][0].size > 0


def test_retention_by_age_and_count(tmp_path):
    finished = [("a", 0.0), ("b", 3600.0), ("c", 7000.0)]
    assert Retention(keep_hours=1.0).expired(finished, now_s=7200.0) == ["a"]
    assert Retention(keep_files=2).expired(finished, now_s=0.0) == ["a", "b"]
    assert Retention(keep_files=5).expired(finished) == []
    with pytest.raises(ValueError):
        Retention(keep_files=0)
    with pytest.raises(ValueError):
        SplitPolicy(split_s=float("inf"))
    with pytest.raises(ValueError, match="needs a split"):
        McapSink(tmp_path / "x.mcap", retention=Retention(keep_files=1))
    assert not (tmp_path / "x.mcap").exists()


# --------------------------------------------------------------------------- epochs


def _two_epochs() -> list:
    """The first second of the recording, the plant leaves, a new plant replays it again."""
    drive = [m for m in McapSource(RECORDING)._msgs if m.log_time_ns <= 1_000_000_000]
    from bridges.sources import decode_input

    first = [decode_input(m.topic.lstrip("/"), m.payload) for m in drive]
    return first + [SourceEvent("leave"), SourceEvent("join")] + first


def test_a_plant_restart_is_a_new_epoch_in_mcap_and_rrd(tracker_factory, tmp_path):
    mcap = McapSink(tmp_path / "e.mcap")
    rrd = RerunSink(rrd_path=tmp_path / "e.rrd")
    out = ListSink()
    loop = TwinLoop(tracker_factory(), [out, mcap, rrd])
    summary = loop.run(IterSource(_two_epochs()))
    mcap.close()
    rrd.close()
    assert summary.restarts == 1
    md = bm.read_metadata(mcap.paths[0])
    e0, e1 = md[epoch_metadata_name(0)], md[epoch_metadata_name(1)]
    offset = int(e1["log_time_offset_ns"])
    assert int(e0["log_time_offset_ns"]) == 0
    assert offset >= 1_000_000_000 + EPOCH_GAP_NS and offset % 1_000_000_000 == 0
    # payloads keep their data time; log time = t_ns + the epoch's offset, and the two
    # drives no longer share any stretch of the timeline
    by_epoch: dict[int, list[int]] = {0: [], 1: []}
    for m in bm.read_raw(mcap.paths[0]):
        obj = json.loads(m.payload)
        t = obj.get("t_ns", obj.get("t0_ns"))
        k = 0 if m.log_time_ns == t else 1
        assert m.log_time_ns == t + (0 if k == 0 else offset)
        by_epoch[k].append(m.log_time_ns)
    assert by_epoch[0] and by_epoch[1]
    assert max(by_epoch[0]) + EPOCH_GAP_NS <= min(by_epoch[1])
    n_states = len(out.states)
    states = list(bm.read_samples(mcap.paths[0], topics="/twin/state"))
    assert len(states) == n_states
    # Rerun: the same offset on data_time, and a text entry marking each epoch
    t_speed, _ = read_series(rrd.paths[0])["/drive/speed"]
    assert t_speed.min() == 0 and t_speed.max() == offset + 1_000_000_000
    assert not np.any((t_speed > 1_000_000_000) & (t_speed < offset))
    contents = read_rrd(rrd.paths[0])
    assert sum(1 for e, _b in contents.chunks if e == "/epoch") >= 1
    # a replay of the file sees the restart as live did, and gives the same states
    again = ListSink()
    s2 = TwinLoop(tracker_factory(), [again]).run(McapSource(mcap.paths[0]))
    assert s2.restarts == 1 and s2.rejected == 0
    assert again.states == out.states


def test_epoch_clock_cuts_a_batch_at_the_restart():
    from bridges.epochs import EpochClock

    def blk(t0):
        return AccelBlock(t0, 10_000.0, ACCEL_CHANNELS, np.zeros((10, 4)))

    clock = EpochClock()
    (p,) = clock.split(OutputBatch(inputs=[SpeedSample(0, 1.0), blk(100_000),
                                           SpeedSample(2_500_000_000, 1.0)]))
    assert p.epoch.index == 0 and p.epoch.offset_ns == 0
    old_state = TwinState(2_400_000_000, *([0.0] * 13))
    new_state = TwinState(50_000, *([0.0] * 13))
    # one batch holding the restart: the old epoch's last state, the new epoch's inputs and
    # first state
    old, new = clock.split(OutputBatch(inputs=[SpeedSample(0, 1.0), blk(100_000)],
                                       states=[old_state, new_state]))
    assert (old.epoch.index, new.epoch.index) == (0, 1)
    assert old.batch.states == [old_state] and not old.batch.inputs
    assert new.batch.states == [new_state] and len(new.batch.inputs) == 2
    # the new epoch starts on the first whole second at least 1 s after 2.5 s
    assert new.epoch.offset_ns == 4_000_000_000 and new.epoch.first_t_ns == 0
    assert re.fullmatch(r"\d{8}T\d{6}Z", new.epoch.started_utc)
    (p,) = clock.split(OutputBatch(inputs=[SpeedSample(1_000_000, 1.0)],
                                   states=[TwinState(60_000, *([0.0] * 13))]))
    assert p.epoch.index == 1 and len(clock.epochs) == 2
    # a restart seen first on truth/state (the streams of a plant are separate keys): the
    # truth sample belongs to the new epoch, and the speed after it does not start a third
    truth = TruthState(0, 0.2003, 1e-5, 0.35, 1.5, 1e-4, 1e-4, 4e8)
    clock.split(OutputBatch(inputs=[dataclasses.replace(truth, t_ns=3_000_000_000),
                                    SpeedSample(3_000_000_000, 1.0)]))
    (p,) = clock.split(OutputBatch(inputs=[truth, SpeedSample(0, 1.0)]))
    assert p.epoch.index == 2 and p.batch.inputs == [truth, SpeedSample(0, 1.0)]


def test_an_idle_writer_flushes_so_a_kill_loses_nothing_written(tmp_path):
    sink = McapSink(tmp_path / "idle.mcap", flush_interval_s=0.1)
    try:
        for b in _batches(3):
            sink.write(b)
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end:  # no more data comes; the writer flushes by itself
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", bm.RecoveredFileWarning)
                got = list(bm.read_raw(sink.paths[0]))  # read as a killed writer's file
            if len(got) == 3 * 200:
                break
            time.sleep(0.05)
        assert len(got) == 3 * 200 and not bm.is_finished(sink.paths[0])
    finally:
        sink.close()
    assert bm.is_finished(sink.paths[0])


# --------------------------------------------------------------------------- bounded memory


def _series_equal(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for entity, (t, v) in a.items():
        u, w = b[entity]
        oa, ob = np.argsort(t, kind="stable"), np.argsort(u, kind="stable")
        if not (np.array_equal(t[oa], u[ob]) and np.array_equal(v[oa], w[ob])):
            return False
    return True


def test_a_streamed_rrd_has_no_footer_while_written_and_gets_it_at_close(tracker_factory,
                                                                        tmp_path):
    from rerun_bindings import check_for_rrd_footer

    # the SDK writing its footer as it goes (its per-chunk manifest in memory) is the
    # reference: the streamed file must hold the same series, sample for sample
    ref = RerunSink(rrd_path=tmp_path / "ref.rrd", stream_file=False)
    streamed = RerunSink(rrd_path=tmp_path / "s.rrd")
    assert streamed.stream_file

    loop = TwinLoop(tracker_factory(), [ref, streamed])
    loop.run(McapSource(RECORDING))
    streamed._send()  # after the run, before close: everything written, and no footer yet
    streamed._thread.drain()
    streamed.logger.flush()
    assert not check_for_rrd_footer(str(tmp_path / "s.rrd"))
    assert os.path.getsize(tmp_path / "s.rrd") > 100_000
    for s in (ref, streamed):
        s.close()
    assert check_for_rrd_footer(str(tmp_path / "s.rrd"))  # added at close (rerun rrd optimize)
    assert not read_rrd(tmp_path / "s.rrd").recovered
    full = read_series(tmp_path / "ref.rrd")
    assert len(full["/drive/speed"][0]) > 1000
    assert _series_equal(read_series(tmp_path / "s.rrd"), full)
    assert streamed.written == ref.written == streamed.offered


def test_a_streamed_rrd_over_the_compaction_cap_is_left_complete_without_footer(
        tracker_factory, tmp_path, monkeypatch, caplog):
    from rerun_bindings import check_for_rrd_footer

    from bridges import rerun_log

    monkeypatch.setattr(rerun_log, "OPTIMIZE_MAX_BYTES", 10_000)  # the CLI holds a file whole
    ref = RerunSink(rrd_path=tmp_path / "ref.rrd", stream_file=False)
    big = RerunSink(rrd_path=tmp_path / "big.rrd")
    with caplog.at_level("WARNING", logger="bridges.sinks"):
        _replay(tracker_factory, McapSource(RECORDING), [ref, big])
    assert not check_for_rrd_footer(str(tmp_path / "big.rrd"))
    assert any("big.rrd" in r.message and "without its footer" in r.message
               for r in caplog.records)
    contents = read_rrd(tmp_path / "big.rrd")  # complete: read by a scan
    assert contents.recovered and contents.chunks
    assert _series_equal(read_series(tmp_path / "big.rrd"), read_series(tmp_path / "ref.rrd"))
