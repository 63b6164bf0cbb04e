"""Faults that one schema-valid message could cause (issue 9, item 7), and overload (issue 12).

Each message below passes the wire schema; none may crash the twin, hang it, freeze a stream,
or cost it a later valid message. Then the live loop under more load than it can take: it
must stay bounded, say ``behind``, shed by counted reasons, and catch up.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter

import numpy as np
import pytest

from bridges import codec
from bridges import zenoh_io as bz
from bridges.sources import ZenohSource, decode_input
from twin.loop import LoopConfig, TwinLoop
from twin.model import build_model
from twin.params import song2025
from twin.ports import IterSource, OutputBatch, PacedSource
from twin.signals import (
    ACCEL_CHANNELS,
    MAX_TIME_NS,
    AccelBlock,
    LoopState,
    SpeedSample,
    TorqueSample,
    TruthState,
    sample_time_ns,
)
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

pytestmark = pytest.mark.timeout(180)

RATE, PERIOD, ROWS = 10_000.0, 100_000, 100
BLOCK_NS = ROWS * PERIOD


@pytest.fixture(scope="module")
def make_tracker():
    model = build_model(song2025())
    lo = model.params.loads
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)
    return lambda: OpenLoopTracker(model, y0)


def drive(n_blocks: int, t_start: int = 0, numbered: bool = False) -> list:
    """Speed and torque at 1 kHz up to each 10 ms block's end, then the block (plant order)."""
    out: list = []
    seq = {"drive/speed": 0, "drive/torque": 0, "sensors/accel": 0}

    def num(topic: str) -> int | None:
        if not numbered:
            return None
        seq[topic] += 1
        return seq[topic] - 1

    t = t_start
    for k in range(n_blocks):
        t0 = t_start + k * BLOCK_NS
        while t <= t0 + BLOCK_NS:
            out.append(SpeedSample(t, 1000.0, seq=num("drive/speed")))
            out.append(TorqueSample(t, 300.0, 300.0, seq=num("drive/torque")))
            t += 1_000_000
        rows = np.sin(np.arange(ROWS)[:, None] * 0.1 + np.arange(4)) * 0.1
        out.append(AccelBlock(t0, RATE, ACCEL_CHANNELS, rows, seq=num("sensors/accel")))
    return out


def wire(topic: str, obj: dict) -> object:
    """What a source makes of a JSON message: a decoded sample (or a Rejection)."""
    return decode_input(topic, json.dumps(obj).encode())


def accel(t0_ns: int, rate_hz: float, rows: int = 2) -> object:
    block = wire("sensors/accel", {"t0_ns": t0_ns, "rate_hz": rate_hz,
                                   "channels": list(ACCEL_CHANNELS),
                                   "samples": [[0.5, -0.5, 0.25, -0.25]] * rows})
    assert isinstance(block, AccelBlock), block  # it passes the schema
    return block


def run(make_tracker, items: list, **cfg):
    loop = TwinLoop(make_tracker(), config=LoopConfig(**cfg))
    return loop.run(IterSource(items)), loop


def inserted(good: list, at_block: int, *bad: object) -> list:
    """``good`` with ``bad`` inserted after its block number ``at_block``."""
    k = [i for i, x in enumerate(good) if isinstance(x, AccelBlock)][at_block] + 1
    return good[:k] + list(bad) + good[k:]


# ----------------------------------------------------------------------------- one message


def test_a_block_at_5e_324_hz_is_counted_and_every_later_message_kept(make_tracker):
    bad = accel(3 * BLOCK_NS, 5e-324)
    assert bad.t_end_ns == bad.t0_ns + MAX_TIME_NS  # saturated, no OverflowError
    good = drive(8)
    s, _ = run(make_tracker, inserted(good, 2, bad))
    assert s.rejected_by_reason == {"bad_rate": 1}
    assert s.accepted == len(good) and s.blocks == 8 and s.held_blocks == 0
    assert s.state == "stopped"
    # paced, it neither raises nor holds back what follows (its end is not a due time)
    paced = PacedSource(IterSource(inserted(good, 2, bad)), speedup=50.0)
    s2 = TwinLoop(make_tracker()).run(paced)
    assert s2.rejected_by_reason == {"bad_rate": 1} and s2.blocks == 8


def test_a_recording_holding_a_5e_324_hz_block_replays(make_tracker, tmp_path, capsys):
    from bridges.sinks import McapSink
    from twin.cli import main

    path = tmp_path / "bad.mcap"
    good = drive(5)
    sink = McapSink(path)
    sink.write(OutputBatch(inputs=inserted(good, 1, accel(2 * BLOCK_NS, 5e-324))))
    sink.close()
    assert main(["replay", str(path), "--estimator", "none", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["messages"]["rejected_by_reason"] == {"bad_rate": 1}
    assert out["messages"]["accepted"] == len(good) and out["blocks"] == 5


def test_a_1000_s_block_is_rejected_and_the_work_of_any_block_is_bounded(make_tracker):
    good = drive(6)
    hang = accel(3 * BLOCK_NS, 1e-3)  # 2 rows: one 1000 s segment
    long = accel(3 * BLOCK_NS, 1.0, rows=2)  # 2 s: beyond max_block_s
    s, _ = run(make_tracker, inserted(good, 2, hang, long))
    assert s.rejected_by_reason == {"bad_rate": 1, "block_too_long": 1} and s.blocks == 6
    # 1 row at 1 MHz just under 1 s ahead: predicted across at the stream's own 10 kHz,
    # not in 1 us steps (the old cost: a million segments, ~10 s of CPU)
    ahead = accel(6 * BLOCK_NS + 990_000_000, 1e6, rows=1)
    s, _ = run(make_tracker, good + [ahead])
    assert s.rejected == 0 and s.blocks == 7
    assert s.gap_samples == pytest.approx(990_000_000 / PERIOD, abs=1)
    assert s.samples == 6 * ROWS + s.gap_samples + 1


def test_a_shaft_angle_of_1e300_rad_is_rejected_not_integrated(make_tracker):
    """Finite on the wire, but the stepper never finished a segment at that angle."""
    good = drive(4)
    bad = wire("drive/speed", {"t_ns": 15_000_000, "speed_rpm": 1000.0, "angle_rad": 1e300})
    assert isinstance(bad, SpeedSample)
    ok = wire("drive/speed", {"t_ns": 40_500_000, "speed_rpm": 1000.0, "angle_rad": 1e9})
    s, _ = run(make_tracker, inserted(good, 1, bad) + [ok])
    assert s.rejected_by_reason == {"bad_angle": 1} and s.blocks == 4
    assert s.accepted == len(good) + 1


def test_data_time_near_int64_max_is_rejected_and_a_single_outlier_is_survived(make_tracker):
    good = drive(10)
    wrap = accel(MAX_TIME_NS - 1_000, 10_000.0, rows=100)  # its end would wrap int64
    far_block = accel(2**62 - BLOCK_NS, 10_000.0, rows=100)
    far_speed = wire("drive/speed", {"t_ns": 10**18, "speed_rpm": 1000.0})
    bad = [wrap, far_block, far_speed]
    s, loop = run(make_tracker, inserted(good, 3, *bad))
    assert s.rejected_by_reason == {"time_out_of_range": 1, "time_jump": 2}
    # nothing froze: every block integrated on its own speed samples, none held
    assert s.accepted == len(good) and s.blocks == 10 and s.held_blocks == 0
    assert loop.t_int_ns == 10 * BLOCK_NS - PERIOD
    assert s.duration_s == pytest.approx(0.1) and s.restarts == 0


def test_an_outlier_as_the_very_first_message_costs_no_later_message(make_tracker):
    good = drive(10)
    first = accel(10**18, 10_000.0, rows=100)
    s, loop = run(make_tracker, [first] + good)
    # the outlier started an epoch; the stream went back far, twice in a row: a new epoch
    assert s.restarts == 1 and s.rejected == 0
    assert s.accepted == len(good) + 1 and s.blocks == 11
    assert loop.t_int_ns == 10 * BLOCK_NS - PERIOD


class ResumeLog(OpenLoopTracker):
    """The open loop, noting the holes it is told to resume after."""

    def resume(self, gap_s):
        self.holes_s = [*getattr(self, "holes_s", []), gap_s]
        super().resume(gap_s)


def test_a_real_jump_of_the_clock_loses_nothing(make_tracker):
    """Beyond the window, but confirmed by the stream's next message: a gap, not an outlier."""
    good = drive(5) + drive(5, t_start=60_000_000_000)
    model = build_model(song2025())
    tracker = ResumeLog(model, make_tracker().y)
    s, _ = run(lambda: tracker, good)
    assert s.rejected == 0 and s.accepted == len(good) and s.blocks == 10
    # resumed at the first block after the gap (not reset: a tracker keeps what it knew),
    # told how long it was: from the last sample integrated to the block's first
    assert s.tracker_resumes == 1 and s.tracker_resets == 0
    assert tracker.holes_s == [pytest.approx(60.0 - 5 * BLOCK_NS * 1e-9 + PERIOD * 1e-9)]


def test_lag_is_the_backlog_in_data_time_not_a_queue_depth(make_tracker):
    """A live loop that cannot keep up: its lag is the newest data time released to it minus
    the model's, however deep the backlog (it drains its source always)."""
    good = drive(200)  # 2 s of data released in 1 s, integrated in 2 s or more

    class Released(PacedSource):
        newest = -1

        def poll(self, max_items):
            out = super().poll(max_items)
            for x in out:
                self.newest = max(self.newest, sample_time_ns(x))
            return out

    src = Released(IterSource(good), speedup=2.0)
    statuses = []
    loop = TwinLoop(SlowTracker(make_tracker(), 0.010), config=LoopConfig(
        shed_load=True, shed_lag_s=100.0, behind_lag_s=0.3, status_interval_s=0.05,
        max_pending_blocks=10_000))
    loop.run(src, on_status=lambda st: statuses.append((st, src.newest)))
    behind = [(st, newest) for st, newest in statuses if st.state == "behind"]
    assert behind, [st.state for st, _ in statuses]
    for st, newest in behind:
        assert st.lag_s == pytest.approx((newest - st.t_ns) * 1e-9, abs=1e-9)
    assert max(st.lag_s for st, _ in behind) > 0.8  # 80 blocks queued: no cap in sight


# ----------------------------------------------------------------------------- overload


class SlowTracker:
    """A tracker that spends ``s_per_block`` of wall time on every call while ``slow``."""

    def __init__(self, inner, s_per_block: float) -> None:
        self.inner = inner
        self.s_per_block = s_per_block
        self.slow = True

    def process(self, segs, t_ns, accel):
        if self.slow:
            time.sleep(self.s_per_block * segs.shape[0] / ROWS)
        return self.inner.process(segs, t_ns, accel)

    def reset(self, y0=None):
        self.inner.reset(y0)

    def resume(self, gap_s):
        self.inner.resume(gap_s)


def test_overload_is_bounded_behind_shed_counted_and_caught_up(make_tracker):
    """Data at 2x real time into a tracker that manages 1x while slow: the loop says
    ``behind``, sheds blocks by counted reasons with bounded queues, counts the messages lost
    on the way, and catches up once the tracker is fast again; nothing goes uncounted."""
    sent = drive(300, numbered=True)  # 3 s of data, released in 1.5 s
    lost = [sent.pop(i) for i in (5000, 3000, 1000, 700)]  # lost in transport (seq gaps)
    tracker = SlowTracker(make_tracker(), 0.010)
    cfg = LoopConfig(shed_load=True, behind_lag_s=0.2, shed_lag_s=0.5, catchup_lag_s=0.1,
                     max_pending_blocks=40, status_interval_s=0.02)
    loop = TwinLoop(tracker, config=cfg)
    states, most_pending = [], [0]

    def seen(st):
        states.append(st.state)
        most_pending[0] = max(most_pending[0], loop.pending_blocks)
        if loop.t_int_ns is not None and loop.t_int_ns > 1_200_000_000:
            tracker.slow = False  # the load drops

    s = loop.run(PacedSource(IterSource(sent), speedup=2.0), on_status=seen)
    c = s.counters
    assert c.accepted + c.rejected + c.shed + c.lost == len(sent) + len(lost)
    assert c.lost_by_stream == dict(Counter(x.TOPIC for x in lost)) and c.rejected == 0
    assert c.shed > 0 and set(c.shed_by_reason) <= {"backlog", "queue_full"}
    assert c.blocks + c.shed == 300 - sum(isinstance(x, AccelBlock) for x in lost)
    assert LoopState.BEHIND in states and most_pending[0] <= cfg.max_pending_blocks
    # caught up: running again while the data still flows, and the last block integrated
    last_behind = len(states) - 1 - states[::-1].index("behind")
    assert "running" in states[last_behind:], states
    assert states[-1] == "stopped" and loop.t_int_ns == 300 * BLOCK_NS - PERIOD
    assert 1 <= c.tracker_resumes <= c.shed and c.tracker_resets == 0  # after shed blocks


# ----------------------------------------------------------------------------- live


def test_oversized_payloads_are_discarded_without_copying_and_drains_bound_bytes():
    prefix = "test/bytes"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    with bz.open_session(bz.make_config(listen=[endpoint])) as ts, \
            bz.open_session(bz.make_config(connect=[endpoint])) as ps:
        source = ZenohSource(ts, prefix, watch_plant=False, max_poll_bytes=4 * 200_000)
        pub = bz.Publisher(ps, f"{prefix}/sensors/accel")
        try:
            assert pub.wait_for_subscribers(10)
            junk = b" " * (codec.MAX_PAYLOAD_BYTES + 1)
            rng = np.random.default_rng(1)
            good = [codec.encode(AccelBlock(k * BLOCK_NS, RATE, ACCEL_CHANNELS,
                                            rng.normal(size=(ROWS, 4)))) for k in range(60)]
            for _ in range(5):
                pub.put(junk)
            for payload in good:
                pub.put(payload)
            got: list = []
            deadline = time.monotonic() + 20
            while len(got) < 65 and time.monotonic() < deadline:
                batch = source.poll(1000)
                # one poll copies at most its byte share per key (plus one payload)
                assert sum(len(codec.payload_of(x)) for x in batch
                           if isinstance(x, AccelBlock)) <= 200_000 + len(good[0]) + 100
                got += batch
                time.sleep(0.01)
        finally:
            pub.close()
            source.close()
    reasons = [getattr(x, "reason", None) for x in got]
    assert reasons.count("oversized") == 5
    assert [x.t0_ns for x in got if isinstance(x, AccelBlock)] == [k * BLOCK_NS
                                                                   for k in range(60)]


THIRD_PARTY_FAULTS = r"""
import json, sys, time
import zenoh
endpoint, prefix = sys.argv[1], sys.argv[2]
conf = zenoh.Config()
for k, v in (("mode", '"peer"'), ("scouting/multicast/enabled", "false"),
             ("scouting/gossip/enabled", "false"), ("listen/endpoints", "[]"),
             ("connect/endpoints", json.dumps([endpoint]))):
    conf.insert_json5(k, v)
with zenoh.open(conf) as s:
    block = zenoh.CongestionControl.BLOCK
    pubs = {t: s.declare_publisher(prefix + "/" + t, congestion_control=block)
            for t in ("drive/speed", "drive/torque", "sensors/accel")}
    time.sleep(0.5)
    def send(topic, obj):
        pubs[topic].put(json.dumps(obj, separators=(",", ":")))
    ch = ["a_xp", "a_yp", "a_xg", "a_yg"]
    for k in range(30):
        t0 = k * 10_000_000
        for i in range(0 if k == 0 else 1, 11):
            send("drive/speed", {"t_ns": t0 + i * 1_000_000, "speed_rpm": 1500.0})
            send("drive/torque", {"t_ns": t0 + i * 1_000_000, "input_torque_Nm": 300.0,
                                  "load_torque_Nm": 300.0})
        send("sensors/accel", {"t0_ns": t0, "rate_hz": 10000.0, "channels": ch,
                               "samples": [[0.1, 0.2, 0.3, 0.4]] * 100})
        if k == 10:
            for rate in (5e-324, 1e-3, 1.0):
                send("sensors/accel", {"t0_ns": t0 + 10_000_000, "rate_hz": rate,
                                       "channels": ch, "samples": [[0.0] * 4] * 2})
            send("sensors/accel", {"t0_ns": 2**63 - 1000, "rate_hz": 10000.0,
                                   "channels": ch, "samples": [[0.0] * 4] * 100})
            send("drive/speed", {"t_ns": 10**18, "speed_rpm": 1500.0})
        time.sleep(0.002)
    print("sent", flush=True)
    time.sleep(30)  # stay: the twin is stopped by a signal, not by our leaving
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_live_twin_survives_every_fault_and_stops_on_a_signal(sig):
    prefix = "test/faults"
    endpoint = bz.loopback_endpoint(bz.free_loopback_port())
    twin = subprocess.Popen([sys.executable, "-m", "twin.cli", "run", "--listen", endpoint,
                             "--prefix", prefix, "--estimator", "none", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = None
    try:
        assert twin.stdout.readline().startswith("twin run: ready")
        client = subprocess.Popen([sys.executable, "-c", THIRD_PARTY_FAULTS, endpoint, prefix],
                                  stdout=subprocess.PIPE, text=True)
        assert client.stdout.readline().strip() == "sent"
        time.sleep(1.5)  # let the twin take everything in
        twin.send_signal(sig)
        out, err = twin.communicate(timeout=30)
    finally:
        for p in (twin, client):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(10)
    assert twin.returncode in (0, 130, 143), err
    summary = json.loads(out)
    assert summary["messages"]["rejected_by_reason"] == {
        "bad_rate": 2, "block_too_long": 1, "time_out_of_range": 1, "time_jump": 1}
    assert summary["messages"]["accepted"] == 2 * (1 + 30 * 10) + 30
    assert summary["blocks"] == 30 and summary["held_blocks"] == 0


def test_a_network_hole_costs_the_virtual_sensor_nothing_it_knew():
    """The real UKF through the loop: a simulated plant whose messages vanish for 1.2 s (past
    ``max_gap_s``). The loop resumes the filter at the first block after the hole; the
    clearance estimate goes on within its band from that block, where a reset would start
    again from its 10 +- 10 um prior."""
    from twin.cli.batch import EstimateCollector
    from twin.drives import Drive
    from twin.estimator import VirtualSensor
    from twin.plant import Plant

    p = song2025().replace(**{"bearing.clearance_m": 20e-6})
    plant = Plant(p, Drive.from_params(p, speed_rpm=1000.0), settle_s=0.1, seed=4,
                  accel_noise_rms_m_per_s2=0.1)
    hole = (1_000_000_000, 2_200_000_000)
    sent = [s for s in plant.samples(2.6) if not isinstance(s, TruthState)
            and not hole[0] <= sample_time_ns(s) < hole[1]]
    lo = song2025().loads
    sensor = VirtualSensor.from_params(song2025(), lo.input_torque_mean_Nm,
                                       lo.load_torque_mean_Nm)
    sink = EstimateCollector()
    s = TwinLoop(sensor, [sink]).run(IterSource(sent))
    assert s.counters.tracker_resumes == 1 and s.counters.tracker_resets == 0
    assert s.counters.rejected == 0
    before = [e for e in sink.estimates if 0.8e9 <= e.t_ns < hole[0]]
    after = [e for e in sink.estimates if e.t_ns >= hole[1]]
    assert before and len(after) >= 30
    assert all(abs(e.bearing_clearance_m - 20e-6) < 0.5e-6 for e in before)
    for e in after:  # from the first block after the hole
        assert abs(e.bearing_clearance_m - 20e-6) <= max(2 * e.bearing_clearance_std_m, 0.3e-6)
        assert e.bearing_clearance_std_m < 1.5e-6
    assert after[0].health == "recovering" and after[-1].health == "ok"
