"""Property-based fuzzing of the codec's decode and of the loop's feed (hypothesis).

Any bytes, any JSON and any schema-valid message: decode raises nothing but CodecError; the
loop never raises, never does more work for one block than its bounds allow, accounts for
every message, and loses no valid message to junk that lies outside the data-time window of
the streams (junk inside it is indistinguishable from data and may, rightly, displace some).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bridges import codec
from bridges.sources import decode_input
from twin.loop import LoopConfig, TwinLoop
from twin.model import SEG_H, build_model
from twin.params import song2025
from twin.ports import IterSource, OutputBatch
from twin.signals import (
    ACCEL_CHANNELS,
    MAX_TIME_NS,
    AccelBlock,
    SpeedSample,
    TorqueSample,
    TruthState,
)
from twin.simulation import static_equilibrium
from twin.tracking import OpenLoopTracker

pytestmark = pytest.mark.timeout(300)

FUZZ = settings(max_examples=120, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
INPUT_TOPICS = ("drive/speed", "drive/torque", "sensors/accel", "truth/state")
PERIOD, ROWS = 100_000, 100
T_START = 20_000_000_000  # the good drive starts at 20 s: junk can lie far before it
N_BLOCKS = 5
CFG = LoopConfig()
WINDOW_NS = int(CFG.max_time_jump_s * 1e9)

# ----------------------------------------------------------------------------- strategies

finite = st.floats(allow_nan=False, allow_infinity=False)
times = st.one_of(st.integers(0, 2**63 - 1), st.integers(0, 10**11),
                  st.sampled_from([0, 2**62, 2**63 - 1, 2**63 - 1000, T_START]))
seqs = st.integers(0, 2**63 - 1)
rates = st.one_of(st.floats(min_value=0.0, max_value=1e6, exclude_min=True),
                  st.sampled_from([5e-324, 1e-3, 1.0, 1e6, 10_000.0]))


@st.composite
def accel_messages(draw, t=times):
    channels = draw(st.lists(st.sampled_from((*ACCEL_CHANNELS, "z1", "temp")), min_size=1,
                             max_size=6, unique=True))
    rows = draw(st.integers(1, 30))
    value = st.floats(-1e6, 1e6, allow_nan=False)
    samples = draw(st.lists(st.lists(value, min_size=len(channels), max_size=len(channels)),
                            min_size=rows, max_size=rows))
    msg = {"t0_ns": draw(t), "rate_hz": draw(rates), "channels": channels, "samples": samples}
    if draw(st.booleans()):
        msg["seq"] = draw(seqs)
    return msg


def _with_seq(base: dict) -> st.SearchStrategy:
    return st.fixed_dictionaries(base, optional={"seq": seqs})


def messages(t=times) -> st.SearchStrategy:
    """(topic, schema-valid JSON object) on any input topic."""
    speed = _with_seq({"t_ns": t, "speed_rpm": st.floats(0.0, 20_000.0)})
    speed_angle = st.fixed_dictionaries({"t_ns": t, "speed_rpm": st.floats(0.0, 20_000.0),
                                         "angle_rad": finite})
    torque = _with_seq({"t_ns": t, "input_torque_Nm": st.floats(-1e5, 1e5),
                        "load_torque_Nm": st.floats(-1e5, 1e5)})
    truth = _with_seq({"t_ns": t, **{name: finite for name in (
        "center_distance_m", "bearing_clearance_m", "pressure_angle_rad", "contact_ratio",
        "half_backlash_m", "dte_m", "mesh_stiffness_N_per_m")}})
    return st.one_of(st.tuples(st.just("drive/speed"), st.one_of(speed, speed_angle)),
                     st.tuples(st.just("drive/torque"), torque),
                     st.tuples(st.just("sensors/accel"), accel_messages(t)),
                     st.tuples(st.just("truth/state"), truth))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | finite | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=20)

# ----------------------------------------------------------------------------- the codec


@FUZZ
@given(kind=st.sampled_from(codec.KINDS), data=st.one_of(
    st.binary(max_size=600),
    json_values.map(lambda v: json.dumps(v).encode()),
    st.integers(1, 5000).map(lambda n: b"[" * n + b"]" * n)))
def test_decode_of_any_bytes_raises_nothing_but_codec_errors(kind, data):
    try:
        codec.decode(kind, data)
    except codec.CodecError as exc:
        assert exc.reason in codec.REASONS


@FUZZ
@given(msg=messages())
def test_every_schema_valid_message_decodes_and_round_trips(msg):
    topic, obj = msg
    kind = codec.TOPIC_KINDS[topic]
    sample = codec.decode(kind, json.dumps(obj).encode())
    assert isinstance(sample, kind)
    again = codec.decode(kind, codec.encode(sample))
    assert again == sample
    if isinstance(sample, AccelBlock):
        np.testing.assert_array_equal(again.samples, sample.samples)
        assert sample.t_end_ns >= sample.t0_ns  # never an OverflowError, never a wrap

# ----------------------------------------------------------------------------- the loop


class BoundedTracker(OpenLoopTracker):
    """The open-loop model, checking that no call exceeds the work bounds of one block."""

    most_rows = 10_000 + 10_000  # a block's rows (codec limit) + a gap's (MAX_GAP_ROWS)
    most_data_s = CFG.max_block_s + CFG.max_gap_s + 2 * PERIOD * 1e-9

    def process(self, segs, t_ns, accel):
        assert segs.shape[0] <= self.most_rows
        assert float(segs[:, SEG_H].sum()) <= self.most_data_s
        assert (segs[:, SEG_H] > 0).all()
        self.times.append(np.asarray(t_ns))
        return super().process(segs, t_ns, accel)


class InputsSink:
    def __init__(self) -> None:
        self.inputs: list = []

    def write(self, batch: OutputBatch) -> None:
        self.inputs += batch.inputs

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def good():
    """A valid drive: speed and torque at 1 kHz up to each 10 ms block's end, then the block."""
    out: list = []
    t = T_START
    for k in range(N_BLOCKS):
        t0 = T_START + k * ROWS * PERIOD
        while t <= t0 + ROWS * PERIOD:
            out.append(SpeedSample(t, 1000.0))
            out.append(TorqueSample(t, 300.0, 300.0))
            t += 1_000_000
        out.append(AccelBlock(t0, 10_000.0, ACCEL_CHANNELS, np.full((ROWS, 4), 0.1)))
    out.insert(3, TruthState(T_START, 0.2, 1e-5, 0.35, 1.5, 1e-4, 1e-5, 4e8))
    return out


@pytest.fixture(scope="module")
def make_tracker():
    model = build_model(song2025())
    lo = model.params.loads
    y0 = static_equilibrium(model, lo.input_torque_mean_Nm, lo.load_torque_mean_Nm)

    def make():
        tr = BoundedTracker(model, y0)
        tr.times = []
        return tr
    return make


def _run(make_tracker, items: list):
    tracker, sink = make_tracker(), InputsSink()
    loop = TwinLoop(tracker, [sink], CFG)
    summary = loop.run(IterSource(items))
    return summary, tracker, sink


def _junk(raw) -> object:
    topic, what = raw
    return decode_input(topic, what if isinstance(what, bytes) else json.dumps(what).encode())


GOOD_END = T_START + N_BLOCKS * ROWS * PERIOD
far_times = st.one_of(st.integers(0, T_START - WINDOW_NS - 1),
                      st.integers(GOOD_END + WINDOW_NS + 1, 2**63 - 1))
junk_any = st.one_of(messages(), st.tuples(st.sampled_from(INPUT_TOPICS),
                                           st.binary(max_size=200)))


@FUZZ
@given(junk=st.lists(junk_any, min_size=1, max_size=3), where=st.integers(0, 200))
def test_the_loop_takes_any_message_within_bounds_and_accounts_for_it(make_tracker, good,
                                                                       junk, where):
    where = min(where, len(good))
    items = good[:where] + [_junk(j) for j in junk] + good[where:]
    s, _tracker, _sink = _run(make_tracker, items)  # BoundedTracker checks every call
    assert s.accepted + s.rejected == len(items)
    assert s.state == "stopped" and s.shed == 0


@FUZZ
@given(junk=st.lists(st.one_of(messages(far_times), junk_any.filter(
    lambda j: isinstance(j[1], bytes))), min_size=1, max_size=3),
    where=st.integers(0, 200))
def test_junk_outside_the_time_window_costs_no_valid_message(make_tracker, good, junk, where):
    where = min(where, len(good))
    items = good[:where] + [_junk(j) for j in junk] + good[where:]
    s, tracker, sink = _run(make_tracker, items)
    taken = {id(x) for x in sink.inputs}
    assert all(id(x) in taken for x in good), "a valid message was lost"
    integrated = set(np.concatenate(tracker.times).tolist())
    for b in (x for x in good if isinstance(x, AccelBlock)):
        assert set(b.times_ns().tolist()) <= integrated
    assert s.accepted + s.rejected == len(items)


def test_the_far_windows_are_far():
    """The strategy above must keep its promise (or the property would be vacuous)."""
    assert T_START - WINDOW_NS - 1 > 0 and GOOD_END + WINDOW_NS + 1 < MAX_TIME_NS
