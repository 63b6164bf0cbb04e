"""The twin's loop without a network: segments, interpolation, ordering, holding, epochs."""

from __future__ import annotations

import numpy as np
import pytest

from twin.cli.summary import summary_dict
from twin.drives import Drive
from twin.inputs import Stream
from twin.integrate import run_segments
from twin.loop import LoopConfig, TwinLoop
from twin.model import N_AUX, N_STATE, SEG_TIN0, SEG_TIN1, SEG_W0, SEG_W1, build_model
from twin.params import song2025
from twin.ports import IterSource, PacedSource, Rejection, SourceEvent
from twin.signals import (
    ACCEL_CHANNELS,
    AccelBlock,
    LoopState,
    SpeedSample,
    TorqueSample,
    TruthState,
)
from twin.simulation import segment_table, static_equilibrium
from twin.tracking import OpenLoopTracker

pytestmark = pytest.mark.timeout(120)

RATE = 10_000.0
PERIOD = 100_000  # ns
ROWS = 100


@pytest.fixture(scope="module")
def model():
    return build_model(song2025())


@pytest.fixture(scope="module")
def y0(model):
    lo = model.params.loads
    return static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)


class RecordingTracker(OpenLoopTracker):
    """The open-loop tracker, also keeping every segment table and sample time it was given."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.segs: list[np.ndarray] = []
        self.times: list[np.ndarray] = []
        self.accel: list[np.ndarray] = []
        self.resets = 0

    def process(self, segs, t_ns, accel):
        self.segs.append(segs.copy())
        self.times.append(np.array(t_ns))
        self.accel.append(np.array(accel))
        return super().process(segs, t_ns, accel)

    def reset(self, y0=None):
        self.resets += 1
        super().reset(y0)

    def all_segs(self) -> np.ndarray:
        return np.vstack(self.segs)


def _block(k: int, t_start: int = 0, rows: int = ROWS, value: float = 0.0) -> AccelBlock:
    t0 = t_start + k * rows * PERIOD
    data = np.full((rows, 4), value) + np.arange(rows)[:, None] * 1e-3
    return AccelBlock(t0, RATE, ACCEL_CHANNELS, data)


def _drive_items(n_blocks: int, *, drive_every: int = 10, speed=lambda t: 1000.0,
                 t_in=lambda t: 300.0, t_load=lambda t: 300.0, t_start: int = 0) -> list:
    """Speed/torque every ``drive_every`` rows up to each block's end, then the block."""
    items: list = []
    t_next = t_start
    for k in range(n_blocks):
        end = t_start + (k + 1) * ROWS * PERIOD
        while t_next <= end:
            ts = t_next * 1e-9
            items.append(SpeedSample(t_next, speed(ts)))
            items.append(TorqueSample(t_next, t_in(ts), t_load(ts)))
            t_next += drive_every * PERIOD
        items.append(_block(k, t_start))
    return items


def test_segments_reproduce_the_offline_simulation(model, y0):
    """With speed and torque sampled at every accelerometer row, the loop's segments are the
    offline simulator's segment table and its states its trajectory."""
    params = model.params
    drive = Drive.from_params(params, speed_rpm=1500.0)
    n_blocks = 5
    n = n_blocks * ROWS
    t = np.arange(n + 1) * PERIOD * 1e-9
    w, _phi, tin, tl = drive.sample(t)
    rpm = w * 30.0 / np.pi
    items = []
    for i in range(n + 1):
        items.append(SpeedSample(i * PERIOD, float(rpm[i])))
        items.append(TorqueSample(i * PERIOD, float(tin[i]), float(tl[i])))
        if i % ROWS == ROWS - 1:
            k = i // ROWS
            items.append(AccelBlock(k * ROWS * PERIOD + PERIOD, RATE, ACCEL_CHANNELS,
                                    np.zeros((ROWS, 4))))
    tracker = RecordingTracker(model, y0, state_every=1)
    loop = TwinLoop(tracker)
    s = loop.run(IterSource(items))
    assert s.blocks == n_blocks and s.held_blocks == 0 and s.rejected == 0
    # the reference: the simulator's own table from t = 0, one segment per sample period
    ref, _ = segment_table(drive, 0.0, n, PERIOD * 1e-9, 0.0)
    np.testing.assert_allclose(tracker.all_segs(), ref, rtol=1e-12, atol=1e-9)
    y = y0.copy()
    aux, st, acc = np.empty((n, N_AUX)), np.empty((n, N_STATE)), np.empty((n, 4))
    run_segments(y, ref, model.P, model.comp_p, model.comp_g, model.clearance_m,
                 params.solver.max_step_s, aux, st, acc)
    assert s.last_state is not None
    assert s.last_state.t_ns == n * PERIOD
    assert s.last_state.x_p_m == pytest.approx(st[-1, 0], rel=1e-9, abs=1e-15)
    assert s.last_state.center_distance_m == pytest.approx(aux[-1, 0], rel=1e-12)


def test_speed_and_torque_interpolate_between_samples_and_hold_after(model, y0):
    # a ramp sampled at 1 kHz: the 10 kHz segment ends must lie on the same line
    tracker = RecordingTracker(model, y0)
    items = _drive_items(3, speed=lambda t: 1000.0 + 1e4 * t, t_in=lambda t: 200.0 + 5e3 * t)
    # drop the last drive samples so that the end of the last block is not covered
    last_block_t0 = 2 * ROWS * PERIOD
    items = [x for x in items if isinstance(x, AccelBlock) or x.t_ns <= last_block_t0 + 5 * 10
             * PERIOD]
    loop = TwinLoop(tracker)
    s = loop.run(IterSource(items))
    assert s.blocks == 3 and s.held_blocks == 1
    segs = tracker.all_segs()
    t_end = np.concatenate(tracker.times) * 1e-9
    last_t = (last_block_t0 + 50 * PERIOD) * 1e-9  # the last speed sample
    w_expect = (1000.0 + 1e4 * np.minimum(t_end, last_t)) * np.pi / 30.0
    np.testing.assert_allclose(segs[:, SEG_W1], w_expect, rtol=1e-12)
    np.testing.assert_allclose(segs[1:, SEG_W0], segs[:-1, SEG_W1])
    np.testing.assert_allclose(segs[:, SEG_TIN1], 200.0 + 5e3 * np.minimum(t_end, last_t),
                               rtol=1e-12)
    # before the first sample (the very first segment starts one period before t = 0): held
    assert segs[0, SEG_TIN0] == pytest.approx(200.0)


def test_rejections_are_counted_by_reason_and_nothing_accepted_is_lost(model, y0):
    good = _drive_items(6)
    bad: list = [
        Rejection("drive/speed", "not_json"),
        Rejection("sensors/accel", "oversized"),
        Rejection("drive/torque", "not_finite"),
    ]
    stream: list = []
    for x in good:
        stream.append(x)
        if isinstance(x, AccelBlock) and x.t0_ns == 2 * ROWS * PERIOD:
            stream += bad
            stream.append(x)  # duplicate block
            stream.append(_block(1))  # goes back: out of order
            stream.append(AccelBlock(x.t0_ns + 50 * PERIOD, RATE, ACCEL_CHANNELS,
                                     np.zeros((ROWS, 4))))  # overlaps: out of order
            stream.append(SpeedSample(0, 1000.0))  # out of order on its key
            stream.append(AccelBlock(x.t_end_ns, RATE, ("z1",), np.zeros((ROWS, 1))))
    tracker = RecordingTracker(model, y0)
    loop = TwinLoop(tracker)
    s = loop.run(IterSource(stream))
    assert s.rejected_by_reason == {"not_json": 1, "oversized": 1, "not_finite": 1,
                                    "duplicate": 1, "out_of_order": 3, "unknown_channels": 1}
    assert s.accepted == len(good)
    assert s.blocks == 6 and s.samples == 6 * ROWS
    # every accepted block's rows reached the tracker, once, in order
    times = np.concatenate(tracker.times)
    np.testing.assert_array_equal(times, np.arange(1, 6 * ROWS + 1) * PERIOD - PERIOD)
    accel = np.vstack(tracker.accel)
    np.testing.assert_allclose(accel[:ROWS], _block(0).samples)


def test_a_late_sample_is_rejected_after_the_twin_held_past_it(model, y0):
    items = _drive_items(2)
    # no drive sample covers block 1; the source ends, block 1 is held ...
    items = [x for x in items if isinstance(x, AccelBlock) or x.t_ns <= ROWS * PERIOD]
    tracker = RecordingTracker(model, y0)
    loop = TwinLoop(tracker)
    for x in items:
        loop.feed(x)
    loop.process(final=True)
    assert loop.held_blocks == 1
    # ... and a speed sample inside it now comes too late
    loop.feed(SpeedSample(ROWS * PERIOD + 5 * PERIOD, 1000.0))
    loop.feed(SpeedSample(2 * ROWS * PERIOD + 5 * PERIOD, 1000.0))  # in the future: fine
    assert loop.rejected_by_reason == {"late": 1}
    assert loop.accepted == len(items) + 1


def test_the_result_does_not_depend_on_chunking_or_interleaving(model, y0):
    items = _drive_items(8, speed=lambda t: 1200.0 + 3e3 * t)
    blocks = [x for x in items if isinstance(x, AccelBlock)]
    drive = [x for x in items if not isinstance(x, AccelBlock)]
    # all blocks first, then all drive samples: the loop must wait for coverage
    reordered = blocks + drive
    runs = []
    for stream, batch in ((items, 512), (items, 1), (reordered, 7)):
        tracker = RecordingTracker(model, y0)
        loop = TwinLoop(tracker, config=LoopConfig(poll_batch=batch))
        s = loop.run(IterSource(stream))
        assert s.held_blocks == 0 and s.rejected == 0
        runs.append((tracker.all_segs(), s.last_state))
    for segs, last in runs[1:]:
        np.testing.assert_array_equal(segs, runs[0][0])
        assert last == runs[0][1]


def test_gap_between_blocks_is_predicted_across_without_measurements(model, y0):
    items = [x for x in _drive_items(4) if not (isinstance(x, AccelBlock) and x.t0_ns ==
                                                  2 * ROWS * PERIOD)]
    tracker = RecordingTracker(model, y0)
    s = TwinLoop(tracker).run(IterSource(items))
    assert s.blocks == 3 and s.gap_samples == ROWS
    accel = np.vstack(tracker.accel)
    assert np.isnan(accel[2 * ROWS:3 * ROWS]).all()
    assert not np.isnan(accel[3 * ROWS:]).any()
    np.testing.assert_array_equal(np.concatenate(tracker.times),
                                  np.arange(4 * ROWS) * PERIOD)


class LongCycleTracker(RecordingTracker):
    samples_wanted = 2 * ROWS  # a UKF settled on long cycles (EstimatorTuning)


def test_a_tracker_wanting_longer_cycles_gets_blocks_that_follow_in_one_call(model, y0):
    """Blocks that follow without a hole go to the tracker together, up to the samples it
    wants; a hole, and the end of the data, end a call early; nothing is lost or moved."""
    items = [x for x in _drive_items(9) if not (isinstance(x, AccelBlock) and x.t0_ns ==
                                                  5 * ROWS * PERIOD)]  # a hole: block 5
    runs = {}
    for cls in (RecordingTracker, LongCycleTracker):
        tracker = cls(model, y0)
        s = TwinLoop(tracker).run(IterSource(items))
        assert s.blocks == 8 and s.gap_samples == ROWS and s.held_blocks == 0
        runs[cls] = tracker, s
    short, long_ = runs[RecordingTracker][0], runs[LongCycleTracker][0]
    assert [t.size for t in short.times] == [ROWS] * 5 + [2 * ROWS, ROWS, ROWS]
    # 0+1, 2+3, 4 alone (the hole follows), 6 after the hole's rows with 7 (the blocks'
    # own samples count), then 8 alone (the end)
    assert [t.size for t in long_.times] == [2 * ROWS, 2 * ROWS, ROWS, 3 * ROWS, ROWS]
    # the same segments (the torque's cubic to rounding: its spans are cut elsewhere)
    np.testing.assert_allclose(long_.all_segs(), short.all_segs(), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(np.vstack(long_.accel), np.vstack(short.accel))
    np.testing.assert_array_equal(np.concatenate(long_.times), np.concatenate(short.times))
    a, b = runs[LongCycleTracker][1].last_state, runs[RecordingTracker][1].last_state
    assert a.t_ns == b.t_ns and a.center_distance_m == pytest.approx(b.center_distance_m,
                                                                      rel=1e-12)


def test_a_long_cycle_waits_for_the_next_block_but_not_past_a_silence(model, y0):
    items = _drive_items(3)
    tracker = LongCycleTracker(model, y0)
    loop = TwinLoop(tracker, config=LoopConfig(hold_timeout_s=0.5))
    blocks = [i for i, x in enumerate(items) if isinstance(x, AccelBlock)]
    for x in items[:blocks[0] + 1]:
        loop.feed(x, now=10.0)
    assert loop.process(now=10.1) == 0  # block 0 waits for block 1
    for x in items[blocks[0] + 1:blocks[1] + 1]:
        loop.feed(x, now=10.2)
    assert loop.process(now=10.2) == 2 and [t.size for t in tracker.times] == [2 * ROWS]
    for x in items[blocks[1] + 1:]:
        loop.feed(x, now=10.3)
    assert loop.process(now=10.4) == 0
    assert loop.process(now=10.81) == 1  # the accelerometers silent for 0.5 s: alone
    assert [t.size for t in tracker.times] == [2 * ROWS, ROWS]


class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_stale_on_silence_and_leave_then_a_new_plant_starts_a_new_epoch(model, y0):
    clock = FakeClock()
    tracker = RecordingTracker(model, y0)
    loop = TwinLoop(tracker, config=LoopConfig(stale_after_s=1.0), clock=clock)
    assert loop.state == LoopState.WAITING
    cut = 3 * ROWS * PERIOD  # the drive samples covering block 2 have not come yet

    def t_of(x):
        return x.t0_ns if isinstance(x, AccelBlock) else x.t_ns

    first = [x for x in _drive_items(3) if isinstance(x, AccelBlock) or x.t_ns < cut]
    for x in first:
        loop.feed(x)
    loop.process()
    loop.tick()
    assert loop.state == LoopState.RUNNING and loop.blocks == 2  # block 2 waits for its coverage
    clock.t += 1.5
    loop.tick()
    assert loop.state == LoopState.STALE and loop.blocks == 3 and loop.held_blocks == 1
    st = loop.status()
    assert st.state == LoopState.STALE and st.t_ns == 3 * ROWS * PERIOD - PERIOD
    # the data comes back (same clock): running again, same epoch
    for x in _drive_items(5):
        if t_of(x) >= cut:
            loop.feed(x)
    loop.process()
    assert loop.state == LoopState.RUNNING and loop.restarts == 0 and loop.blocks == 5
    assert loop.rejected_by_reason == {}  # the 30 ms sample is at t_int + 1 period: not late
    # the plant leaves; a new one joins and starts its clock at 0 again
    loop.feed(SourceEvent("leave"))
    loop.settle(drained=False)  # what it sent may still be queued: keep going
    assert loop.state == LoopState.RUNNING and loop.plant_left
    loop.settle(drained=True)
    assert loop.state == LoopState.STALE
    resets = tracker.resets
    loop.feed(SourceEvent("join"))
    assert loop.restarts == 0 and not loop.plant_left
    first_new = _drive_items(3)
    loop.feed(first_new[0])  # time goes back: the new plant's epoch starts here
    assert loop.restarts == 1 and tracker.resets == resets + 1 and loop.state == LoopState.WAITING
    for x in first_new[1:]:
        loop.feed(x)
    loop.process()
    assert loop.state == LoopState.RUNNING and loop.rejected == 0
    assert loop.t_int_ns == 3 * ROWS * PERIOD - PERIOD
    # a plant without a token: silence, then time goes back -> a new epoch too
    clock.t += 2.0
    loop.tick()
    assert loop.state == LoopState.STALE
    for x in _drive_items(2):
        loop.feed(x)
    loop.process()
    assert loop.restarts == 2 and loop.state == LoopState.RUNNING and loop.rejected == 0


def test_a_new_plant_whose_truth_comes_first_starts_the_epoch_and_loses_nothing(model, y0):
    """A plant's streams are separate keys: after a leave, its truth state may arrive before
    its speed. Whichever stream goes back first starts the new epoch, and nothing the new
    plant sent is rejected."""
    def truth(t_ns, clearance_m=1e-5):
        return TruthState(t_ns, 0.2003, clearance_m, 0.35, 1.5, 1e-4, 1e-4, 4e8)

    tracker = RecordingTracker(model, y0)
    loop = TwinLoop(tracker)
    # the first plant's truth at the very times the second's states will have
    old = [truth(k * ROWS * PERIOD, 3e-5) for k in range(1, 4)]
    for x in _drive_items(3) + old:
        loop.feed(x)
    loop.process()
    loop.feed(SourceEvent("leave"))
    loop.settle(drained=True)
    assert loop.state == LoopState.STALE and loop.restarts == 0
    loop.feed(truth(0))  # the new plant's clock, seen first on truth/state
    assert loop.restarts == 1 and loop.rejected == 0
    for x in _drive_items(3):
        loop.feed(x)
    loop.process()
    assert loop.restarts == 1 and loop.rejected == 0 and loop.state == LoopState.RUNNING
    assert loop.blocks == 6
    # the summary scores the second plant's estimates against its own truth only
    assert loop.summary().truth == truth(0)


def test_the_last_message_again_after_a_silence_is_a_duplicate_not_a_new_plant(model, y0):
    clock = FakeClock()
    tracker = RecordingTracker(model, y0)
    loop = TwinLoop(tracker, config=LoopConfig(stale_after_s=1.0), clock=clock)
    items = _drive_items(4)
    first = items[:items.index(next(x for x in items if isinstance(x, AccelBlock))) + 1]
    for x in first:
        loop.feed(x)
    loop.process()
    clock.t += 1.5
    loop.tick()
    assert loop.state == LoopState.STALE
    resets = tracker.resets
    loop.feed(first[-2])  # re-sent on reconnect: the same time again
    assert loop.restarts == 0 and tracker.resets == resets
    assert loop.rejected_by_reason == {"duplicate": 1}
    for x in items[len(first):]:  # the same plant goes on
        loop.feed(x)
    loop.process()
    assert loop.restarts == 0 and loop.state == LoopState.RUNNING and loop.blocks == 4


def test_status_and_summary_report_counts_pace_and_truth(model, y0):
    items = _drive_items(10)
    truth = [TruthState(k * 1_000_000, 0.2003, 1e-5, 0.35, 1.5, 1e-4, 1e-4, 4e8)
             for k in range(11)]
    items = sorted(items + truth, key=lambda x: getattr(x, "t_ns", getattr(x, "t0_ns", 0)))
    items.insert(5, Rejection("drive/speed", "wrong_type"))
    statuses = []
    loop = TwinLoop(OpenLoopTracker(model, y0))
    s = loop.run(IterSource(items), on_status=statuses.append)
    assert statuses[-1].state == "stopped"
    assert statuses[-1].accepted == len(items) - 1 and statuses[-1].rejected == 1
    assert statuses[-1].rejected_by_reason == {"wrong_type": 1}
    d = summary_dict(s)
    assert d["duration_s"] == pytest.approx(0.1)
    assert d["realtime_factor"] > 0
    assert d["messages"] == {"accepted": len(items) - 1, "rejected": 1,
                             "rejected_by_reason": {"wrong_type": 1}}
    assert d["truth"]["bearing_clearance_m"] == 1e-5
    assert d["error"]["center_distance_m"] == pytest.approx(
        d["estimate"]["center_distance_m"] - 0.2003)
    assert d["estimate"]["source"] == "open_loop"


def test_paced_source_releases_at_data_time(model):
    clock = FakeClock()
    items = _drive_items(3)
    src = PacedSource(IterSource(items), speedup=2.0, clock=clock)
    first = src.poll(1000)
    assert first and all(getattr(x, "t_ns", 0) == 0 for x in first)
    clock.t += 0.0051  # 10.2 ms of data at 2x
    got = src.poll(1000)
    assert max(x.t_ns for x in got if not isinstance(x, AccelBlock)) == 10 * PERIOD * 10
    assert any(isinstance(x, AccelBlock) for x in got)  # block 0 ends at 10 ms
    clock.t += 1.0
    rest = src.poll(1000)
    assert len(first) + len(got) + len(rest) == len(items) and src.exhausted


def test_torque_interpolation_is_cubic_held_outside_and_blind_beyond_the_cover():
    st = Stream(2)
    ts = np.array([0, 1_000_000, 2_000_000, 3_100_000, 4_000_000, 5_000_000])  # uneven
    poly = np.poly1d([2.0, -3.0, 0.5, 7.0])  # a cubic in ms: reproduced exactly
    for t in ts:
        st.add(int(t), (poly(t * 1e-6), -poly(t * 1e-6)))
    x = np.arange(0, 5_000_001, 50_000)
    got = st.at(x, 1_000_000, points=4)
    np.testing.assert_allclose(got[:, 0], poly(x * 1e-6), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got[:, 1], -got[:, 0], rtol=0, atol=0)
    outside = st.at(np.array([-5_000_000, 9_000_000]), 0, points=4)
    assert outside[0, 0] == poly(0.0) and outside[1, 0] == poly(5.0)
    # samples after the covering one must not change what a block sees (replay = live)
    early = st.at(x[x <= 3_100_000], 0, points=4, upto_ns=3_100_000)
    st2 = Stream(2)
    for t in ts[:4]:
        st2.add(int(t), (poly(t * 1e-6), -poly(t * 1e-6)))
    np.testing.assert_array_equal(early, st2.at(x[x <= 3_100_000], 0, points=4))


def test_six_point_torques_reproduce_a_quintic_and_follow_the_shaft_fluctuation():
    """Six points reproduce a quintic exactly, and the fluctuation of Eq. 31-32 at 3500 rpm
    (100 N m at the shaft's 58.3 Hz) sampled at 1 kHz is followed to within the Lagrange
    bound omega^6 h^6 / 6! x (the stencil's node product: 3.52 centred, 16.9 at the ends)
    x 100 N m: 0.0012 N m inside, 0.006 at the ends, where the cubic is 0.04 N m off."""
    poly = np.poly1d([0.3, -1.0, 2.0, 0.5, -3.0, 7.0])
    ts = np.arange(0, 12_000_001, 1_000_000)
    st = Stream(1)
    for t in ts:
        st.add(int(t), (poly(t * 1e-6),))
    x = np.arange(0, 12_000_001, 37_000)
    np.testing.assert_allclose(st.at(x, 0, points=6)[:, 0], poly(x * 1e-6), rtol=1e-9)
    w = 3500.0 * np.pi / 30.0
    sine = Stream(1)
    for t in ts:
        sine.add(int(t), (100.0 * np.sin(w * t * 1e-9),))
    x = np.arange(0, 12_000_001, 10_000)
    exact = 100.0 * np.sin(w * x * 1e-9)
    err6 = np.abs(sine.at(x, 0, points=6)[:, 0] - exact)
    err4 = np.abs(sine.at(x, 0, points=4)[:, 0] - exact)
    inside = (x >= 2_000_000) & (x <= 10_000_000)
    bound = (w * 1e-3) ** 6 / 720.0 * 100.0
    assert err6[inside].max() <= 3.52 * bound and err6.max() <= 16.9 * bound
    assert err4[inside].max() > 20 * err6[inside].max()


def test_interpolation_over_a_long_stream_equals_numpy_over_all_its_samples():
    # a replay feeds seconds of input ahead; the stream interpolates over a window around
    # the times asked for, which must give what interpolating over every sample gives
    rng = np.random.default_rng(7)
    ts = np.cumsum(rng.integers(500_000, 1_500_000, 3000)).astype(np.int64)
    vals = rng.normal(size=(ts.size, 2))
    st = Stream(2)
    for t, v in zip(ts, vals, strict=True):
        st.add(int(t), tuple(v))
    st.prune(int(ts[40]))  # forgets samples 0-39
    for start in (ts[40] - 5_000_000, ts[41] + 1, ts[1500], ts[-3]):
        x = np.sort(rng.integers(int(start), int(start) + 12_000_000, 50))
        got = st.at(x, int(ts[0]))
        for k in range(2):
            expect = np.interp((x - ts[0]).astype(float), (ts[40:] - ts[0]).astype(float),
                               vals[40:, k])
            np.testing.assert_array_equal(got[:, k], expect)
    poly = np.poly1d([1.5, -2.0, 0.3, 4.0])  # the cubic reproduces a cubic anywhere
    cub = Stream(1)
    for t in ts:
        cub.add(int(t), (poly((t - ts[0]) * 1e-9),))
    x = np.sort(rng.integers(int(ts[2000]), int(ts[2010]), 40))
    np.testing.assert_allclose(cub.at(x, int(ts[0]), points=4)[:, 0],
                               poly((x - ts[0]) * 1e-9), rtol=1e-9)
