"""Every topic's JSON Schema parses under the rules of Foxglove's JSON Schema reader.

Foxglove and its open-source lineage (foxglove/studio, Lichtblick: ``parseJsonSchema.ts``)
turn a ``jsonschema`` channel into message datatypes by a walk that fails the whole topic
("Error in topic") on anything it cannot type. The rules, written here independently of the
codec so that the test can catch the codec out:

- the root, and every nested object, has ``"type": "object"``; it must list ``properties``
  (an object typed only by ``additionalProperties`` yields no fields: nothing to plot);
- a property is typed by one ``type`` string: ``boolean``, ``string`` (no ``contentEncoding``
  except ``base64``), ``number``, ``integer``, ``object`` (walked again) or ``array``; or by a
  ``oneOf`` whose alternatives are all numeric ``const`` values (an enumeration);
- an array's ``items`` is one schema of type ``boolean``, ``string`` (no ``contentEncoding``),
  ``number``, ``integer`` or ``object`` (walked again): an array of arrays is refused.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from bridges import codec
from bridges.sinks import McapSink
from twin.loop import OutputBatch
from twin.signals import (
    ACCEL_CHANNELS,
    SIGNAL_TYPES,
    AccelBlock,
    Estimate,
    SpeedSample,
    Status,
    TorqueSample,
    TruthState,
    TwinState,
)

_SCALARS = ("boolean", "string", "number", "integer")


class FoxgloveSchemaError(ValueError):
    pass


def foxglove_walk(schema: dict, type_name: str = "root", key_path: tuple[str, ...] = ()
                  ) -> dict[str, list[tuple[str, str, bool]]]:
    """The datatypes Foxglove would derive, ``{type name: [(field, type, is_array)]}``;
    raises :class:`FoxgloveSchemaError` where Foxglove would fail the topic."""
    if schema.get("type") != "object":
        raise FoxgloveSchemaError(f"expected type object for {type_name}, got "
                                  f"{json.dumps(schema.get('type'))}")
    props = schema.get("properties")
    if not isinstance(props, dict) or not props:
        raise FoxgloveSchemaError(f"object {'.'.join(key_path) or type_name} has no properties")
    types: dict[str, list[tuple[str, str, bool]]] = {}
    fields: list[tuple[str, str, bool]] = []
    for name, sub in props.items():
        where = ".".join((*key_path, name))
        if isinstance(sub.get("oneOf"), list):
            if not all(isinstance(alt.get("const"), int | float) for alt in sub["oneOf"]):
                raise FoxgloveSchemaError(f"{where}: oneOf alternatives must be numbers")
            fields.append((name, "uint32", False))
            continue
        kind = sub.get("type")
        if kind in _SCALARS:
            if kind == "string" and sub.get("contentEncoding") not in (None, "base64"):
                raise FoxgloveSchemaError(f"unsupported contentEncoding in {where}")
            fields.append((name, kind, False))
        elif kind == "object":
            nested = f"{type_name}.{name}"
            types.update(foxglove_walk(sub, nested, (*key_path, name)))
            fields.append((name, nested, False))
        elif kind == "array":
            items = sub.get("items")
            item_kind = items.get("type") if isinstance(items, dict) else None
            if item_kind in _SCALARS:
                if item_kind == "string" and items.get("contentEncoding") is not None:
                    raise FoxgloveSchemaError(f"contentEncoding for array item {where}")
                fields.append((name, item_kind, True))
            elif item_kind == "object":
                nested = f"{type_name}.{name}"
                types.update(foxglove_walk(items, nested, (*key_path, name)))
                fields.append((name, nested, True))
            else:
                raise FoxgloveSchemaError(
                    f"Unsupported type {json.dumps(item_kind)} for array item {where}")
        else:
            raise FoxgloveSchemaError(f"Unsupported type {json.dumps(kind)} for {where}")
    types[type_name] = fields
    return types


# --------------------------------------------------------------------------- the walk itself


def test_the_walk_refuses_what_foxglove_refuses():
    """The two failures seen in Foxglove on the former schemas, and the other rules."""
    rows = {"type": "object", "properties": {
        "samples": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}}
    with pytest.raises(FoxgloveSchemaError, match='Unsupported type "array" for array item '
                                                  "samples"):
        foxglove_walk(rows)
    counts = {"type": "object", "properties": {
        "rejected_by_reason": {"type": "object", "additionalProperties": {"type": "integer"}}}}
    with pytest.raises(FoxgloveSchemaError, match="rejected_by_reason has no properties"):
        foxglove_walk(counts)
    for bad in ({"type": ["number", "null"]}, {"type": "null"}, {},
                {"type": "array"}, {"type": "string", "contentEncoding": "gzip"},
                {"oneOf": [{"const": "a"}]}):
        with pytest.raises(FoxgloveSchemaError):
            foxglove_walk({"type": "object", "properties": {"x": bad}})
    with pytest.raises(FoxgloveSchemaError):
        foxglove_walk({"type": "array", "items": {"type": "number"}})


def test_the_walk_types_what_foxglove_types():
    schema = {"type": "object", "properties": {
        "t": {"type": "integer"}, "x": {"type": "number"}, "on": {"type": "boolean"},
        "v": {"type": "array", "items": {"type": "number"}},
        "p": {"type": "object", "properties": {"a": {"type": "number"}}},
        "ps": {"type": "array", "items": {"type": "object", "properties": {
            "b": {"type": "string"}}}},
        "e": {"oneOf": [{"const": 0, "title": "A"}, {"const": 1, "title": "B"}]},
        "blob": {"type": "string", "contentEncoding": "base64"}}}
    types = foxglove_walk(schema)
    assert types["root"] == [("t", "integer", False), ("x", "number", False),
                             ("on", "boolean", False), ("v", "number", True),
                             ("p", "root.p", False), ("ps", "root.ps", True),
                             ("e", "uint32", False), ("blob", "string", False)]
    assert types["root.p"] == [("a", "number", False)]
    assert types["root.ps"] == [("b", "string", False)]


# --------------------------------------------------------------------------- the twin's schemas


@pytest.mark.parametrize("kind", SIGNAL_TYPES, ids=lambda k: k.__name__)
def test_every_topic_schema_parses_in_foxglove(kind):
    types = foxglove_walk(codec.schema_for(kind), codec.schema_name(kind))
    top = {name for name, _t, _a in types[codec.schema_name(kind)]}
    if kind is AccelBlock:
        # the 10 kHz signal stays plottable: one number array per known channel
        assert set(ACCEL_CHANNELS) <= top
        assert all((ch, "number", True) in types[codec.schema_name(kind)]
                   for ch in ACCEL_CHANNELS)
    else:
        assert top == set(codec.schema_for(kind)["properties"])


def test_by_reason_counts_are_plottable_per_reason():
    from twin.loop import LOOP_REASONS

    name = codec.schema_name(Status)
    types = foxglove_walk(codec.schema_for(Status), name)
    reasons = {f for f, t, is_array in types[f"{name}.rejected_by_reason"]
               if t == "integer" and not is_array}
    assert reasons == set(codec.REASONS) | set(LOOP_REASONS)


def _demo_like_batch() -> OutputBatch:
    """One of every message a `twin demo` writes; inputs decoded from wire payloads, as the
    live source does (the MCAP sink then writes the received bytes as they are)."""
    rng = np.random.default_rng(2)
    block = AccelBlock(10_000_000, 10_000.0, ACCEL_CHANNELS, rng.normal(size=(100, 4)))
    inputs = [codec.decode(type(s), codec.encode(s)) for s in (
        SpeedSample(10_000_000, 1000.0, 1.25), TorqueSample(10_000_000, 50.0, -49.0), block,
        TruthState(10_000_000, 0.1, 1e-5, 0.35, 1.6, 1e-4, 2e-6, 4e8))]
    # a block from a recording made before the per-channel layout (samples as rows)
    rows = rng.normal(size=(100, 4))
    inputs.append(codec.decode(AccelBlock, json.dumps({
        "t0_ns": 20_000_000, "rate_hz": 10_000.0, "channels": list(ACCEL_CHANNELS),
        "samples": rows.tolist()}).encode()))
    state = TwinState(10_000_000, *rng.normal(size=13))
    est = Estimate(10_000_000, *np.abs(rng.normal(size=13)), health="ok")
    status = Status(10_000_000, "running", 1.5, 0.01, 12, 3,
                    {"not_json": 1, "late": 1, "out_of_order": 1})
    return OutputBatch(inputs=inputs, states=[state], estimates=[est], statuses=[status])


def test_an_mcap_written_by_the_sinks_has_only_parseable_schemas(tmp_path):
    import jsonschema

    path = tmp_path / "twin_demo.mcap"
    sink = McapSink(path, metadata={"command": "test"})
    try:
        sink.write(_demo_like_batch())
    finally:
        sink.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        channels = {c.id: c for c in summary.channels.values()}
        seen = set()
        n_blocks = 0
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            parsed = json.loads(schema.data)
            foxglove_walk(parsed, schema.name)
            # and each message is what its schema says (what Foxglove then reads)
            jsonschema.Draft202012Validator(parsed).validate(json.loads(message.data))
            seen.add(channel.topic)
            n_blocks += channel.topic == "/sensors/accel"
    assert n_blocks == 2  # the old-layout block too, written in today's layout
    assert {c.topic for c in channels.values()} == seen
    assert seen == {codec.mcap_topic(k) for k in SIGNAL_TYPES}
    assert {s.name for s in schemas.values()} == {codec.schema_name(k) for k in SIGNAL_TYPES}


# --------------------------------------------------------------------------- the shipped layout

LAYOUT = Path(__file__).resolve().parents[3] / "docs" / "foxglove-layout.json"


def _panels_in(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels_in(tree["first"]) + _panels_in(tree["second"])


def _script_fields(source: str) -> dict[str, set[str]]:
    """Field names of the object types a user script declares (``type X = { a: ..; }``)."""
    out = {}
    for name, body in re.findall(r"type (\w+) = \{([^}]*)\}", source):
        out[name] = set(re.findall(r"(\w+)\s*:", body))
    return out


def test_the_shipped_foxglove_layout_plots_fields_that_exist():
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    configs = layout["configById"]
    root = configs[layout["layout"]]
    used = {layout["layout"]}
    for tab in root["tabs"]:
        used.update(_panels_in(tab["layout"]))
    assert used == set(configs), "every panel is placed, every placed panel is configured"
    (script,) = layout["userNodes"].values()
    src = script["sourceCode"]
    out_topic = re.search(r'export const output = "([^"]+)"', src).group(1)
    assert re.search(r'export const inputs = \["/twin/estimate"\]', src)
    types = _script_fields(src)
    estimate = codec.schema_for(Estimate)["properties"]
    for m in re.finditer(r"m\.(\w+)", src):  # the script reads fields the estimate has
        assert m.group(1) in estimate, m.group(1)
    paths = [p["value"] for cfg in configs.values() for p in cfg.get("paths", [])]
    assert len(paths) > 15
    topics = {codec.mcap_topic(k): codec.schema_for(k)["properties"] for k in SIGNAL_TYPES}
    for value in paths:
        m = re.fullmatch(r"(/[\w/]+)\.(\w+)(\[:\])?(?:\.(\w+))?", value)
        assert m, value
        topic, name, whole_array, sub = m.groups()
        if topic == out_topic:
            assert name in types["Output"] and sub in types["Band"], value
            continue
        assert topic in topics and name in topics[topic], value
        prop = topics[topic][name]
        assert (prop["type"] == "array") == bool(whole_array), value
        assert sub is None, value
    plotted = {p.split("[")[0] for p in paths}
    for ch in ACCEL_CHANNELS:
        assert f"/sensors/accel.{ch}" in plotted
    for q in ("center_distance_m", "bearing_clearance_m"):
        assert {f"{out_topic}.{q}.lo", f"{out_topic}.{q}.hi", f"/truth/state.{q}"} <= plotted
    assert {"/twin/status.realtime_factor", "/twin/status.lag_s", "/twin/status.rejected"} \
        <= plotted


def test_the_protocol_document_points_to_the_layout():
    text = (LAYOUT.parent / "protocol.md").read_text(encoding="utf-8")
    assert "(foxglove-layout.json)" in text
