"""The wire codec: exact round trips, every rejection reason, agreement with the JSON Schemas."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from bridges import codec
from bridges.codec import CodecError, decode, encode, schema_for
from twin.signals import (
    ACCEL_CHANNELS,
    SIGNAL_TYPES,
    AccelBlock,
    Estimate,
    SpeedSample,
    Status,
    TorqueSample,
    TwinState,
)

PROTOCOL_DOC = Path(__file__).resolve().parents[3] / "docs" / "protocol.md"


@pytest.fixture(params=["orjson", "stdlib"])
def backend(request, monkeypatch):
    """Run a test with the optional fast JSON library and with the standard library alone."""
    if request.param == "orjson":
        if codec._orjson is None:
            pytest.skip("orjson not installed")
    else:
        monkeypatch.setattr(codec, "_orjson", None)
    return request.param


def _random_sample(kind: type, rng: np.random.Generator):
    values = {}
    for f in fields(kind):
        name = f.name
        if name in ("t_ns", "t0_ns"):
            values[name] = int(rng.integers(0, 2**63 - 1, dtype=np.int64))
        elif name == "speed_rpm":
            values[name] = float(rng.uniform(0, 20000))
        elif name.endswith("_torque_Nm"):
            values[name] = float(rng.uniform(-1e5, 1e5))
        elif name == "rate_hz":
            values[name] = 10_000.0
        elif name == "channels":
            values[name] = ACCEL_CHANNELS
        elif name == "samples":
            values[name] = rng.normal(scale=300.0, size=(100, 4))
        elif name in ("health", "state"):
            values[name] = 'ok\u00e9"\\'  # non-ASCII and JSON escapes survive
        elif name in ("accepted", "rejected"):
            values[name] = int(rng.integers(0, 2**62))
        elif name == "rejected_by_reason":
            values[name] = {"late": 3, "not_json": 2**63 - 1}
        else:
            # Magnitudes from 1e-300 to 1e300, both signs: every float must survive bit-exact.
            values[name] = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-300, 300))
    return kind(**values)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _assert_identical(a, b) -> None:
    assert type(a) is type(b)
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert y.dtype == np.float64 and y.shape == x.shape
            assert x.tobytes() == y.tobytes()
        elif isinstance(x, float):
            assert type(y) is float and _bits(x) == _bits(y), f.name
        else:
            assert type(y) is type(x) and y == x, f.name


@pytest.mark.parametrize("kind", SIGNAL_TYPES, ids=lambda k: k.__name__)
def test_round_trip_is_exact(kind, backend):
    rng = np.random.default_rng(7)
    for _ in range(20):
        sample = _random_sample(kind, rng)
        payload = encode(sample)
        assert isinstance(payload, bytes)
        assert b", " not in payload and b": " not in payload  # compact
        _assert_identical(sample, decode(kind, payload))


def test_round_trip_edge_values(backend):
    for x in (0.0, -0.0, 5e-324, 1e-300, 0.1, 1 / 3, 2.0**52 + 1, 1.7976931348623157e308):
        s = TwinState(2**63 - 1, *([x] * 13))
        _assert_identical(s, decode(TwinState, encode(s)))
    block = AccelBlock(0, 1.0, ("a",), np.array([[0.0], [-0.0], [1.0], [5e-324], [-1e6]]))
    _assert_identical(block, decode(AccelBlock, encode(block)))
    # ints in float fields are written as floats, even beyond 64 bits
    s = TwinState(1, 10**30, *([0] * 12))
    _assert_identical(decode(TwinState, encode(s)), TwinState(1, 1e30, *([0.0] * 12)))
    # numpy scalars are written as plain numbers
    s = SpeedSample(np.int64(5), np.float64(1500.5))
    assert decode(SpeedSample, encode(s)) == SpeedSample(5, 1500.5)


def test_integral_numbers_decode_as_int():
    """JSON Schema calls 5.0 an integer; so does decode, and it returns the int."""
    s = decode(SpeedSample, b'{"t_ns": 5.0, "speed_rpm": 3}')
    assert s == SpeedSample(5, 3.0) and type(s.t_ns) is int and type(s.speed_rpm) is float


@pytest.mark.parametrize(
    "sample, reason",
    [
        (SpeedSample(0, math.nan), "not_finite"),
        (TwinState(0, math.inf, *([0.0] * 12)), "not_finite"),
        (AccelBlock(0, 1e3, ("a",), np.array([[math.nan]])), "not_finite"),
        (SpeedSample(-1, 1.0), "out_of_range"),
        (SpeedSample(0, 20001.0), "out_of_range"),
        (AccelBlock(0, 1e3, ("a",), np.array([[2e6]])), "out_of_range"),
        (AccelBlock(0, 1e3, ("a", "b"), np.zeros((3, 1))), "bad_shape"),
        (AccelBlock(0, 1e3, ("a",), np.zeros(3)), "bad_shape"),
        (SpeedSample("5", 1.0), "wrong_type"),
    ],
)
def test_encode_refuses_what_decode_would_reject(sample, reason, backend):
    with pytest.raises(CodecError) as exc:
        encode(sample)
    assert exc.value.reason == reason


def _obj(kind: type, **changes) -> dict:
    base = {
        SpeedSample: {"t_ns": 1, "speed_rpm": 1500.0},
        TorqueSample: {"t_ns": 1, "input_torque_Nm": 10.0, "load_torque_Nm": -10.0},
        AccelBlock: {
            "t0_ns": 1,
            "rate_hz": 1e4,
            "channels": ["a", "b"],
            "a": [0.25, 3.5],
            "b": [-0.5, 4.0],
        },
        LEGACY: {
            "t0_ns": 1,
            "rate_hz": 1e4,
            "channels": ["a", "b"],
            "samples": [[0.25, -0.5], [3.5, 4.0]],
        },
        Status: {
            "t_ns": 1,
            "state": "running",
            "realtime_factor": 1.0,
            "lag_s": 0.0,
            "accepted": 1,
            "rejected": 0,
            "rejected_by_reason": {},
        },
        Estimate: json.loads(encode(_random_sample(Estimate, np.random.default_rng(1)))),
    }[kind]
    out = dict(base)
    kind = AccelBlock if kind is LEGACY else kind
    for k, v in changes.items():
        if v is _DROP:
            del out[k]
        else:
            out[k] = v
    return out


_DROP = object()
LEGACY = "legacy"
"""Stands for AccelBlock in the former layout (``samples`` as rows) in the helpers below."""


def _payload(kind, **changes) -> bytes:
    return json.dumps(_obj(kind, **changes)).encode()


def _raw(kind, field: str, literal: str) -> bytes:
    """A payload whose ``field`` is the raw JSON text ``literal`` (for NaN and the like)."""
    obj = _obj(kind, **{field: "@@"})
    return json.dumps(obj).replace('"@@"', literal).encode()


# (kind, payload, reason, JSON Schema also rejects?)
BAD = [
    (SpeedSample, b"{", "not_json", True),
    (SpeedSample, b"", "not_json", True),
    (SpeedSample, b"\xff\xfe\x00", "not_json", True),
    (SpeedSample, b'{"t_ns": 1, "speed_rpm": 1} trailing', "not_json", True),
    (SpeedSample, b"[1, 2]", "not_object", True),
    (SpeedSample, b"null", "not_object", True),
    (SpeedSample, b'"text"', "not_object", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=_DROP), "missing_field", True),
    (AccelBlock, _payload(AccelBlock, channels=_DROP), "missing_field", True),
    (Status, _payload(Status, rejected_by_reason=_DROP), "missing_field", True),
    (SpeedSample, _payload(SpeedSample, extra=1), "unknown_field", True),
    (SpeedSample, _payload(SpeedSample, t_ns="5"), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, t_ns=True), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, t_ns=1.5), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm="1500"), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=None), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=[1.0]), "wrong_type", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=False), "wrong_type", True),
    (Estimate, _payload(Estimate, health=3), "wrong_type", True),
    (Status, _payload(Status, rejected_by_reason=[]), "wrong_type", True),
    (Status, _payload(Status, rejected_by_reason={"late": 1.5}), "wrong_type", True),
    (Status, _payload(Status, rejected_by_reason={"late": "1"}), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, channels="ab"), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, channels=["a", 2]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a="x"), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[[1.0], [2.0]]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, "2"]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, None]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[0.5, True]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[True, True], b=[True, True]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, {}]), "wrong_type", True),
    (AccelBlock, _payload(AccelBlock, extra=1), "unknown_field", True),
    (LEGACY, _payload(LEGACY, samples="x"), "wrong_type", True),
    (LEGACY, _payload(LEGACY, samples=[1.0, 2.0]), "wrong_type", True),
    (LEGACY, _payload(LEGACY, samples=[[1.0, "2"], [3.0, 4.0]]), "wrong_type", True),
    (LEGACY, _payload(LEGACY, samples=[[0.5, True], [3.0, 4.0]]), "wrong_type", True),
    (LEGACY, _payload(LEGACY, samples=[[True, True], [True, True]]), "wrong_type", True),
    (LEGACY, _payload(LEGACY, samples=[[1.0, [2.0]], [3.0, 4.0]]), "wrong_type", True),
    (LEGACY, _payload(LEGACY, a=[1.0, 2.0]), "unknown_field", True),
    (SpeedSample, _raw(SpeedSample, "speed_rpm", "NaN"), "not_finite", True),
    (SpeedSample, _raw(SpeedSample, "speed_rpm", "Infinity"), "not_finite", True),
    (SpeedSample, _raw(SpeedSample, "speed_rpm", "1e400"), "not_finite", True),
    (SpeedSample, _raw(SpeedSample, "t_ns", "-Infinity"), "not_finite", True),
    (Estimate, _raw(Estimate, "nis", "-Infinity"), "not_finite", True),
    (Estimate, _raw(Estimate, "nis", "1e999"), "not_finite", True),
    (AccelBlock, _raw(AccelBlock, "a", "[1.0, NaN]"), "not_finite", True),
    (AccelBlock, _raw(AccelBlock, "b", "[1.0, 1e400]"), "not_finite", True),
    (LEGACY, _raw(LEGACY, "samples", "[[1.0, NaN], [0.0, 0.0]]"), "not_finite", True),
    (SpeedSample, _payload(SpeedSample, t_ns=-1), "out_of_range", True),
    (SpeedSample, _payload(SpeedSample, t_ns=2**63), "out_of_range", True),
    (SpeedSample, _payload(SpeedSample, t_ns=10**30), "out_of_range", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=-0.1), "out_of_range", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=20000.5), "out_of_range", True),
    (SpeedSample, _payload(SpeedSample, speed_rpm=10**400), "out_of_range", True),
    (TorqueSample, _payload(TorqueSample, input_torque_Nm=1e5 + 1), "out_of_range", True),
    (TorqueSample, _payload(TorqueSample, load_torque_Nm=-1e5 - 1), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, rate_hz=0), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, rate_hz=-5.0), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, rate_hz=1e6 + 1), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, t0_ns=-1), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, 2e6]), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, b=[1.0, -2e6]), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, 10**30]), "out_of_range", True),
    (AccelBlock, _payload(AccelBlock, a=[1.0, 10**400]), "out_of_range", True),
    (LEGACY, _payload(LEGACY, samples=[[1.0, 2e6], [3.0, 4.0]]), "out_of_range", True),
    (Status, _payload(Status, accepted=-1), "out_of_range", True),
    (Status, _payload(Status, rejected_by_reason={"late": -1}), "out_of_range", True),
    (
        AccelBlock,
        _payload(AccelBlock, a=[0.5] * (codec.MAX_BLOCK_SAMPLES + 1),
                 b=[0.5] * (codec.MAX_BLOCK_SAMPLES + 1)),
        "oversized",
        True,
    ),
    (
        LEGACY,
        _payload(LEGACY, samples=[[0.5, 0.5]] * (codec.MAX_BLOCK_SAMPLES + 1)),
        "oversized",
        True,
    ),
    (AccelBlock, _payload(AccelBlock, channels=[]), "bad_shape", True),
    (AccelBlock, _payload(AccelBlock, channels=["a", "a"]), "bad_shape", True),
    (AccelBlock, _payload(AccelBlock, channels=["a", ""]), "bad_shape", True),
    (AccelBlock, _payload(AccelBlock, channels=[f"c{i}" for i in range(65)]), "bad_shape", True),
    (AccelBlock, _payload(AccelBlock, a=[], b=[]), "bad_shape", True),
    (LEGACY, _payload(LEGACY, samples=[]), "bad_shape", True),
    (LEGACY, _payload(LEGACY, samples=[[], []]), "bad_shape", True),
    (LEGACY, _payload(LEGACY, samples=[[1.0, 2.0], [3.0]]), "bad_shape", True),
    # The rules a JSON Schema cannot state: decode alone enforces them.
    (SpeedSample, _payload(SpeedSample) + b" " * codec.MAX_PAYLOAD_BYTES, "oversized", False),
    (AccelBlock, _payload(AccelBlock, a=[1.0, 2.0], b=[3.0]), "bad_shape", False),
    (AccelBlock, _payload(AccelBlock, b=_DROP), "missing_field", False),
    (AccelBlock, _payload(AccelBlock, c=[1.0, 2.0]), "unknown_field", False),
    (AccelBlock, _payload(AccelBlock, channels=["a", "b", "samples"], samples=[1.0, 2.0]),
     "bad_shape", False),
]


@pytest.mark.parametrize("kind, payload, reason, schema_rejects", BAD)
def test_decode_rejects_with_reason(kind, payload, reason, schema_rejects, backend):
    kind = AccelBlock if kind is LEGACY else kind
    with pytest.raises(CodecError) as exc:
        decode(kind, payload)
    assert exc.value.reason == reason, exc.value
    assert reason in codec.REASONS


def _strict_json(payload: bytes):
    """RFC 8259 JSON: NaN and Infinity are not numbers; a number too big for a double is inf."""

    def refuse(token: str):
        raise ValueError(f"{token} is not JSON")

    return json.loads(payload, parse_constant=refuse)


def _schema_accepts(kind: type, payload: bytes) -> bool:
    try:
        obj = _strict_json(payload)
    except ValueError:
        return False
    return jsonschema.Draft202012Validator(schema_for(kind)).is_valid(obj)


@pytest.mark.parametrize("kind, payload, reason, schema_rejects",
                         [b for b in BAD if b[0] is not LEGACY])
def test_json_schema_rejects_the_same_inputs(kind, payload, reason, schema_rejects):
    # (the schema describes the current layout only; the former rows layout is read by
    # decode alone, see test_former_rows_layout_still_decodes_exactly)
    assert _schema_accepts(kind, payload) is (not schema_rejects)


@pytest.mark.parametrize("kind", SIGNAL_TYPES, ids=lambda k: k.__name__)
def test_json_schema_accepts_everything_encode_produces(kind, backend):
    jsonschema.Draft202012Validator.check_schema(schema_for(kind))
    validator = jsonschema.Draft202012Validator(schema_for(kind))
    rng = np.random.default_rng(3)
    for _ in range(5):
        payload = encode(_random_sample(kind, rng))
        validator.validate(_strict_json(payload))


@pytest.mark.parametrize("kind", SIGNAL_TYPES, ids=lambda k: k.__name__)
def test_schema_is_flat_and_complete(kind):
    schema = schema_for(kind)
    names = [f.name for f in fields(kind)]
    assert schema["title"] == codec.schema_name(kind) == f"gear_twin.{kind.__name__}"
    assert schema["description"]
    optional = [f.name for f in fields(kind) if f.default is None]
    if kind is AccelBlock:  # the samples travel as one array per channel
        assert list(schema["properties"]) == [*codec.BLOCK_FIXED_FIELDS, *ACCEL_CHANNELS]
        assert schema["required"] == list(codec.BLOCK_FIXED_FIELDS)
        assert schema["additionalProperties"]["type"] == "array"
    else:
        assert schema["additionalProperties"] is False
        assert list(schema["properties"]) == names
        assert schema["required"] == [n for n in names if n not in optional]
    for name, prop in schema["properties"].items():
        assert prop["description"], name
        assert prop["type"] in ("integer", "number", "string", "array", "object", "boolean")
        if prop["type"] in ("integer", "number"):
            assert "Unit:" in prop["description"], name
    json.dumps(schema)  # serialisable as is


def test_schema_types_follow_annotations():
    props = schema_for(AccelBlock)["properties"]
    assert props["t0_ns"]["type"] == "integer"
    assert props["rate_hz"]["type"] == "number" and props["rate_hz"]["exclusiveMinimum"] == 0
    assert props["channels"]["items"]["type"] == "string" and props["channels"]["uniqueItems"]
    for ch in ACCEL_CHANNELS:
        assert props[ch]["items"]["type"] == "number" and props[ch]["items"]["maximum"] == 1e6
        assert "m/s^2" in props[ch]["description"]
    status = schema_for(Status)["properties"]["rejected_by_reason"]
    assert status["additionalProperties"]["type"] == "integer"
    from twin.loop import LOOP_REASONS

    assert set(status["properties"]) == set(codec.REASONS) | set(LOOP_REASONS)
    assert all(p["type"] == "integer" and p["minimum"] == 0 for p in status["properties"].values())
    assert schema_for(SpeedSample)["properties"]["speed_rpm"]["maximum"] == 20000


def test_a_reason_added_later_still_decodes_and_validates():
    payload = _payload(Status, rejected_by_reason={"late": 2, "reason_of_a_newer_twin": 1})
    assert decode(Status, payload).rejected_by_reason["reason_of_a_newer_twin"] == 1
    assert _schema_accepts(Status, payload)


def test_block_layout_is_one_array_per_channel(backend):
    rng = np.random.default_rng(5)
    block = AccelBlock(7, 10_000.0, ("a_yg", "extra", "a_xp"), rng.normal(size=(50, 3)))
    obj = json.loads(encode(block))
    assert set(obj) == {"t0_ns", "rate_hz", "channels", "a_yg", "extra", "a_xp"}
    assert obj["channels"] == ["a_yg", "extra", "a_xp"]
    for j, ch in enumerate(block.channels):
        assert obj[ch] == block.samples[:, j].tolist()
    back = decode(AccelBlock, encode(block))
    _assert_identical(block, back)
    assert back.samples.shape == (50, 3) and back.samples.flags["C_CONTIGUOUS"]
    with pytest.raises(CodecError) as exc:
        encode(AccelBlock(7, 1e4, ("a", "t0_ns"), np.zeros((2, 2))))
    assert exc.value.reason == "bad_shape"


def test_former_rows_layout_still_decodes_exactly(backend):
    """Recordings made before the per-channel layout hold ``samples`` as rows: they decode
    into the same block, bit for bit, as the new layout of the same values."""
    rng = np.random.default_rng(11)
    rows = rng.normal(scale=300.0, size=(100, 4))
    rows[3, 1] = 0.0  # an exact 0 takes the careful path
    legacy = json.dumps({"t0_ns": 10**9, "rate_hz": 1e4, "channels": list(ACCEL_CHANNELS),
                         "samples": rows.tolist()}).encode()
    old = decode(AccelBlock, legacy)
    assert old.samples.tobytes() == rows.tobytes()
    new = decode(AccelBlock, encode(old))
    _assert_identical(old, new)
    assert b"samples" not in encode(old)
    # a logger writes what arrived, except the former layout: today's, so files match schemas
    assert codec.payload_of(old) == encode(old)
    fresh = decode(AccelBlock, encode(old))
    assert codec.payload_of(fresh) is not None and codec.payload_of(fresh) == encode(old)


def test_optional_fields_of_any_scalar_type_are_supported():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Probe:
        t_ns: int
        seq: int | None = None
        flag: bool | None = None
        note: str | None = None
        counts: dict[str, int] | None = None

    flds = {f.name: f for f in codec._make_fields(Probe)}
    assert flds["seq"].optional and flds["seq"].category == "int"
    assert codec._field_schema(flds["seq"])["type"] == "integer"
    assert codec._field_schema(flds["flag"])["type"] == "boolean"
    assert codec._field_schema(flds["counts"])["properties"]
    assert codec._check_bool(flds["flag"], True) is True
    with pytest.raises(CodecError):
        codec._check_bool(flds["flag"], 1)


def test_topics_keys_and_prefixes():
    assert set(codec.TOPIC_KINDS) == {
        "drive/speed",
        "drive/torque",
        "sensors/accel",
        "twin/state",
        "twin/estimate",
        "twin/status",
        "truth/state",
    }
    assert codec.mcap_topic(SpeedSample) == "/drive/speed"
    assert codec.zenoh_key(codec.DEFAULT_PREFIX, AccelBlock) == "gearbox/demo/sensors/accel"
    assert codec.zenoh_key("lab/rig-2", Status) == "lab/rig-2/twin/status"
    assert codec.kind_for_key("gearbox/demo", "gearbox/demo/drive/torque") is TorqueSample
    assert codec.kind_for_key("gearbox/demo", "other/drive/torque") is None
    for bad in ("", "/a", "a/", "a//b", "a/*", "a/**", "a/$*b", "a?b", "a#b", "a b"):
        with pytest.raises(ValueError):
            codec.zenoh_key(bad, SpeedSample)
    with pytest.raises(TypeError):
        codec.schema_for(dict)
    with pytest.raises(TypeError):
        decode(dict, b"{}")


def test_protocol_document_holds_the_generated_schemas():
    text = PROTOCOL_DOC.read_text(encoding="utf-8")
    begin, end = "<!-- BEGIN SCHEMAS -->\n", "<!-- END SCHEMAS -->"
    assert begin in text and end in text
    pasted = text.split(begin, 1)[1].split(end, 1)[0]
    assert pasted.strip() == codec.markdown().strip(), (
        "docs/protocol.md is out of date: paste the output of `python -m bridges.codec --markdown`"
    )


def test_markdown_command_line():
    out = subprocess.run(
        [sys.executable, "-m", "bridges.codec", "--markdown"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert out == codec.markdown()


def test_decode_is_fast_for_a_10ms_block(backend):
    block = AccelBlock(
        10**9, 10_000.0, ACCEL_CHANNELS, np.random.default_rng(0).normal(size=(100, 4))
    )
    payload = encode(block)
    decode(AccelBlock, payload)
    n = 300
    t = time.perf_counter()
    for _ in range(n):
        decode(AccelBlock, payload)
    per_block_s = (time.perf_counter() - t) / n
    print(f"decode of a 100x4 block ({backend}): {per_block_s * 1e6:.0f} us")
    # Generous bound against regressions (a slow shared machine); typical is far below.
    assert per_block_s < 2e-3


def test_optional_shaft_angle_may_be_omitted_but_not_null():
    with_angle = SpeedSample(t_ns=7, speed_rpm=1200.0, angle_rad=1234.5)
    without = SpeedSample(t_ns=7, speed_rpm=1200.0)
    assert decode(SpeedSample, encode(with_angle)) == with_angle
    assert decode(SpeedSample, encode(without)) == without
    assert b"angle_rad" not in encode(without)
    validator = jsonschema.Draft202012Validator(schema_for(SpeedSample))
    validator.validate(json.loads(encode(without)))
    validator.validate(json.loads(encode(with_angle)))
    for bad, reason in ((b'{"t_ns":1,"speed_rpm":5.0,"angle_rad":null}', "wrong_type"),
                        (b'{"t_ns":1,"speed_rpm":5.0,"angle_rad":NaN}', "not_finite"),
                        (b'{"t_ns":1,"angle_rad":5.0}', "missing_field")):
        with pytest.raises(CodecError) as info:
            decode(SpeedSample, bad)
        assert info.value.reason == reason
