"""JSON wire codec shared by Zenoh and MCAP: flat JSON Schemas, encode and validating decode.

The schemas are generated from the dataclasses of :mod:`twin.signals` (field names, annotations
and attribute docstrings), so the twin's sample types stay the single source of truth. Every
message is one flat JSON object: scalars directly as fields, the accelerometer block's samples
as one flat array per channel, keyed by the channel's name (``"a_xp": [...]``).

The schemas also parse in the Foxglove lineage of viewers (foxglove/studio, Lichtblick), whose
JSON Schema reader accepts only objects that list ``properties`` and arrays whose items are
scalars or such objects: hence one array per channel rather than an array of rows, and the
by-reason counts as an object with one property per known reason.

``decode`` does not run a JSON Schema validator (too slow for 100 blocks per second); it runs
hand-written checks that accept and reject the same documents as the generated schema. The
rules a JSON Schema cannot express (the channel arrays are exactly the names in ``channels``,
all of one length) are checked by ``decode`` only (reasons ``missing_field``,
``unknown_field``, ``bad_shape``). The payload size limit is a property of the bytes, not of
the document, and is likewise checked by ``decode`` only (reason ``oversized``). ``decode``
also reads the former block layout, ``samples`` as rows (one array per sample time), so that
recordings made before the change still replay; ``encode`` never writes it.

Run ``python -m bridges.codec --markdown`` to print the schema section of ``docs/protocol.md``.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import json
import math
import sys
import textwrap
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, fields
from itertools import chain
from typing import Any

import numpy as np

try:  # optional accelerator: ~7x faster parsing of full-precision floats than the stdlib
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

from twin import signals
from twin.signals import ACCEL_CHANNELS, SIGNAL_TYPES, AccelBlock

SCHEMA_ENCODING = "jsonschema"
"""MCAP schema encoding of every schema produced here."""
MESSAGE_ENCODING = "json"
"""MCAP message encoding (and Zenoh payload format): UTF-8 JSON text."""
JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_NAMESPACE = "gear_twin"
DEFAULT_PREFIX = "gearbox/demo"

MAX_BLOCK_SAMPLES = 10_000
"""Most rows (sample times) in one accelerometer block."""
MAX_CHANNELS = 64
"""Most accelerometer channels in one block."""
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024
"""Largest payload ``decode`` accepts, in bytes (4 MiB)."""
MAX_ACCEL_ABS = 1e6
"""Largest accepted accelerometer magnitude, m/s^2."""
MAX_TORQUE_ABS = 1e5
"""Largest accepted torque magnitude, N m."""
MAX_SPEED_RPM = 20_000.0
MAX_RATE_HZ = 1e6
MAX_INT = 2**63 - 1
"""Largest integer on the wire (times and counts fit an int64)."""
FLOAT_MAX = sys.float_info.max
"""Bound of otherwise unbounded numbers: in a JSON Schema, |x| <= FLOAT_MAX means finite."""

REASONS = (
    "not_json",
    "not_object",
    "missing_field",
    "unknown_field",
    "wrong_type",
    "not_finite",
    "out_of_range",
    "oversized",
    "bad_shape",
)
"""Machine-readable reasons of :class:`CodecError`."""


def known_reasons() -> tuple[str, ...]:
    """Every rejection reason the twin reports: the codec's, then the loop's.

    They are the properties of a by-reason count in ``twin/status`` (the loop is imported only
    here, when a schema is built, so that decoding stays light for plants and readers).
    """
    try:
        from twin.loop import LOOP_REASONS
    except ImportError:  # pragma: no cover - the loop is part of the package
        LOOP_REASONS = ()
    return REASONS + tuple(r for r in LOOP_REASONS if r not in REASONS)


BLOCK_FIXED_FIELDS = ("t0_ns", "rate_hz", "channels")
"""The accelerometer block's fields besides its channel arrays."""
LEGACY_SAMPLES_FIELD = "samples"
"""The former block layout's rows field, still read by ``decode`` (never written)."""


class CodecError(ValueError):
    """A sample that cannot be encoded or a payload that does not decode.

    ``reason`` is one of :data:`REASONS`; ``field`` names the offending field when there is one.
    """

    def __init__(self, reason: str, message: str, field: str | None = None):
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.field = field


# --------------------------------------------------------------------------- field specs

_UNIT_SUFFIXES = (
    ("_N_per_m", "N/m"),
    ("_Nm", "N m"),
    ("_rpm", "rpm"),
    ("_ns", "ns"),
    ("_hz", "Hz"),
    ("_rad", "rad"),
    ("_m", "m"),
    ("_s", "s"),
    ("_N", "N"),
)
_UNIT_OVERRIDES = {
    "samples": "m/s^2",
    "channels": "",
    "accepted": "count",
    "rejected": "count",
    "rejected_by_reason": "count",
    "state": "",
    "health": "",
}
_DESCRIPTION_OVERRIDES = {
    "t_ns": "Data (source) time of the sample, integer nanoseconds.",
    "t0_ns": "Data time of the block's first sample, integer nanoseconds.",
    "rate_hz": "Sample rate; sample i (item i of every channel array) is taken at "
               "t0_ns + round(i * 1e9 / rate_hz).",
    "channels": "Channel names (non-empty, unique), in order; each names an array of "
                "samples in the block.",
    "samples": "Accelerations of one channel, one value per sample time: one array per name in "
               "channels, keyed by that name, all of one length.",
    "accepted": "Messages accepted since start.",
    "rejected": "Messages rejected since start.",
    "rejected_by_reason": "Rejected messages by reason (see the protocol document); a reason "
                          "with no rejection is absent.",
    "speed_rpm": "Speed of the driving gear (pinion).",
    "input_torque_Nm": "Input torque on the driving gear.",
    "load_torque_Nm": "Load torque on the driven gear.",
    "center_distance_m": "Dynamic centre distance of the gear pair.",
    "deflection_angle_rad": "Deflection angle of the line of centres.",
    "pressure_angle_rad": "Operating pressure angle.",
    "contact_ratio": "Operating contact ratio.",
    "half_backlash_m": "Half of the dynamic backlash.",
    "dte_m": "Dynamic transmission error along the line of action.",
    "mesh_stiffness_N_per_m": "Time-varying mesh stiffness.",
    "mesh_force_N": "Dynamic mesh force.",
    "x_p_m": "Pinion centre displacement, x.",
    "y_p_m": "Pinion centre displacement, y.",
    "x_g_m": "Gear centre displacement, x.",
    "y_g_m": "Gear centre displacement, y.",
    "bearing_clearance_m": "Radial clearance of the ball bearings.",
    "realtime_factor": "Data time advanced per second of wall time spent processing it.",
    "lag_s": "Wall-clock lag of the loop behind the newest input.",
}

# (minimum, maximum, exclusive_minimum) per field name; others get the defaults of their type.
_RANGES: dict[str, tuple[float, float, bool]] = {
    "speed_rpm": (0.0, MAX_SPEED_RPM, False),
    "input_torque_Nm": (-MAX_TORQUE_ABS, MAX_TORQUE_ABS, False),
    "load_torque_Nm": (-MAX_TORQUE_ABS, MAX_TORQUE_ABS, False),
    "rate_hz": (0.0, MAX_RATE_HZ, True),
}


@dataclass(frozen=True)
class _Field:
    name: str
    category: str  # int, float, bool, str, str_tuple, matrix, count_map
    unit: str
    description: str
    minimum: float
    maximum: float
    exclusive_minimum: bool
    optional: bool = False
    """May be omitted (an ``X | None`` field whose value is None is not written)."""


def _attribute_docstrings(kind: type) -> dict[str, str]:
    """Docstrings written under dataclass fields (not kept at run time, so read the source)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(kind)))
    except (OSError, TypeError, SyntaxError):  # pragma: no cover - source not available
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for stmt, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs


def _optional_inner(annotation: Any) -> Any | None:
    """X for an annotation ``X | None``, else None."""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 2 \
            and type(None) in args:
        return args[0] if args[1] is type(None) else args[1]
    return None


def _category(annotation: Any) -> str:
    if annotation is bool:
        return "bool"
    if annotation is int:
        return "int"
    if annotation is float:
        return "float"
    if annotation is str:
        return "str"
    if annotation is np.ndarray:
        return "matrix"
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is tuple and args == (str, Ellipsis):
        return "str_tuple"
    if origin is dict and args == (str, int):
        return "count_map"
    raise TypeError(f"no wire type for annotation {annotation!r}")


def _unit(name: str) -> str:
    if name in _UNIT_OVERRIDES:
        return _UNIT_OVERRIDES[name]
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return "1"


def _make_fields(kind: type) -> tuple[_Field, ...]:
    hints = typing.get_type_hints(kind, vars(signals))
    docs = _attribute_docstrings(kind)
    out = []
    for f in fields(kind):
        inner = _optional_inner(hints[f.name])
        optional = inner is not None
        cat = _category(inner if optional else hints[f.name])
        if optional and cat == "matrix":
            raise TypeError(f"an array field cannot be optional on the wire ({f.name})")
        unit = _unit(f.name)
        if f.name in _DESCRIPTION_OVERRIDES:
            text = _DESCRIPTION_OVERRIDES[f.name]
        elif f.name in docs:
            text = docs[f.name]
        else:
            stem = f.name
            for suffix, _ in _UNIT_SUFFIXES:
                if stem.endswith(suffix):
                    stem = stem.removesuffix(suffix)
                    break
            text = stem.replace("_", " ").capitalize() + "."
        if f.name in docs and f.name in _DESCRIPTION_OVERRIDES and f.name != "samples":
            text = f"{text} {docs[f.name]}"
        if cat == "int":
            lo, hi, excl = 0, MAX_INT, False
        elif cat == "matrix":
            lo, hi, excl = -MAX_ACCEL_ABS, MAX_ACCEL_ABS, False
        elif cat == "float":
            lo, hi, excl = -FLOAT_MAX, FLOAT_MAX, False
        elif cat == "count_map":
            lo, hi, excl = 0, MAX_INT, False
        else:
            lo, hi, excl = 0, 0, False
        if f.name in _RANGES:
            lo, hi, excl = _RANGES[f.name]
        if optional:
            text += " Optional: may be omitted."
        out.append(_Field(f.name, cat, unit, text, lo, hi, excl, optional))
    return tuple(out)


_FIELDS: dict[type, tuple[_Field, ...]] = {k: _make_fields(k) for k in SIGNAL_TYPES}

KINDS: tuple[type, ...] = SIGNAL_TYPES
TOPIC_KINDS: dict[str, type] = {k.TOPIC: k for k in SIGNAL_TYPES}
"""Topic (``drive/speed``, ...) -> sample type."""


def _check_kind(kind: type) -> tuple[_Field, ...]:
    try:
        return _FIELDS[kind]
    except (KeyError, TypeError):
        raise TypeError(f"{kind!r} is not a signal type of twin.signals") from None


# --------------------------------------------------------------------------- schemas


def _number_schema(f: _Field, type_name: str) -> dict[str, Any]:
    s: dict[str, Any] = {"type": type_name}
    if f.exclusive_minimum:
        s["exclusiveMinimum"] = f.minimum
    else:
        s["minimum"] = f.minimum
    s["maximum"] = f.maximum
    return s


def _integer_count_schema() -> dict[str, Any]:
    return {"type": "integer", "minimum": 0, "maximum": MAX_INT}


def _channel_schema(f: _Field, channel: str | None) -> dict[str, Any]:
    """One channel's samples: a flat array of numbers (``channel`` None: any other name)."""
    which = f"Channel {channel}" if channel else "Any other channel named in channels"
    return {
        "description": f"{which}: {f.description} Unit: {f.unit}.",
        "type": "array",
        "items": _number_schema(f, "number"),
        "minItems": 1,
        "maxItems": MAX_BLOCK_SAMPLES,
    }


def _field_schema(f: _Field) -> dict[str, Any]:
    desc = f.description + (f" Unit: {f.unit}." if f.unit else "")
    if f.category == "int":
        s = _number_schema(f, "integer")
    elif f.category == "float":
        s = _number_schema(f, "number")
    elif f.category == "bool":
        s = {"type": "boolean"}
    elif f.category == "str":
        s = {"type": "string"}
    elif f.category == "str_tuple":
        s = {
            "type": "array",
            "items": {"type": "string", "minLength": 1},
            "minItems": 1,
            "maxItems": MAX_CHANNELS,
            "uniqueItems": True,
        }
    elif f.category == "count_map":
        # Foxglove's reader needs named properties: one per known reason (absent when 0);
        # additionalProperties keeps a reason added later valid.
        s = {
            "type": "object",
            "properties": {r: _integer_count_schema() for r in known_reasons()},
            "additionalProperties": _integer_count_schema(),
        }
    else:  # pragma: no cover - the matrix is written as channel arrays by schema_for
        raise AssertionError(f.category)
    return {"description": desc, **s}


def schema_name(kind: type) -> str:
    """Schema name, e.g. ``gear_twin.SpeedSample`` (the MCAP schema name)."""
    _check_kind(kind)
    return f"{SCHEMA_NAMESPACE}.{kind.__name__}"


def schema_for(kind: type) -> dict[str, Any]:
    """The flat JSON Schema (draft 2020-12) of one signal type.

    An array field (the accelerometer block's samples) becomes one array property per channel:
    the known channels (:data:`twin.signals.ACCEL_CHANNELS`) by name, others through
    ``additionalProperties``.
    """
    flds = _check_kind(kind)
    props: dict[str, Any] = {}
    additional: bool | dict[str, Any] = False
    for f in flds:
        if f.category == "matrix":
            props.update({ch: _channel_schema(f, ch) for ch in ACCEL_CHANNELS})
            additional = _channel_schema(f, None)
        else:
            props[f.name] = _field_schema(f)
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "$id": f"urn:{SCHEMA_NAMESPACE}:{kind.__name__}",
        "title": schema_name(kind),
        "description": " ".join((kind.__doc__ or "").split()),
        "type": "object",
        "properties": props,
        "required": [f.name for f in flds if not f.optional and f.category != "matrix"],
        "additionalProperties": additional,
    }


def schema_bytes(kind: type) -> bytes:
    """The schema as UTF-8 JSON, as registered in MCAP."""
    return json.dumps(schema_for(kind), separators=(",", ":")).encode()


def mcap_topic(kind: type) -> str:
    """MCAP topic of a signal type, e.g. ``/drive/speed``."""
    _check_kind(kind)
    return "/" + kind.TOPIC


_KEY_FORBIDDEN = set("*$?#") | {" ", "\t", "\n", "\r"}


def validate_prefix(prefix: str) -> str:
    """Check a Zenoh key prefix: no wildcards, no leading/trailing slash, no empty chunk."""
    if not isinstance(prefix, str) or not prefix:
        raise ValueError("Zenoh key prefix must be a non-empty string")
    if prefix.startswith("/") or prefix.endswith("/"):
        raise ValueError(f"Zenoh key prefix {prefix!r} must not start or end with '/'")
    if "//" in prefix:
        raise ValueError(f"Zenoh key prefix {prefix!r} has an empty chunk ('//')")
    bad = _KEY_FORBIDDEN.intersection(prefix)
    if bad:
        raise ValueError(f"Zenoh key prefix {prefix!r} contains forbidden {sorted(bad)!r}")
    return prefix


def zenoh_key(prefix: str, kind: type) -> str:
    """Zenoh key of a signal type, e.g. ``gearbox/demo/drive/speed``."""
    _check_kind(kind)
    return validate_prefix(prefix) + "/" + kind.TOPIC


def kind_for_key(prefix: str, key: str) -> type | None:
    """The signal type published on ``key`` under ``prefix``, or None."""
    head = validate_prefix(prefix) + "/"
    if not key.startswith(head):
        return None
    return TOPIC_KINDS.get(key[len(head) :])


# --------------------------------------------------------------------------- checks


def _fail(reason: str, name: str | None, message: str) -> CodecError:
    return CodecError(reason, f"{name}: {message}" if name else message, field=name)


def _check_int(f: _Field, v: Any) -> int:
    t = type(v)
    if t is not int:
        if t is float:
            if not math.isfinite(v):
                raise _fail("not_finite", f.name, f"{v!r} is not finite")
            if not v.is_integer():
                raise _fail("wrong_type", f.name, f"{v!r} is not an integer")
            v = int(v)
        else:
            raise _fail("wrong_type", f.name, f"expected integer, got {t.__name__}")
    if v < f.minimum or v > f.maximum:
        raise _fail("out_of_range", f.name, f"{v} outside [{f.minimum:g}, {f.maximum:g}]")
    return v


def _check_float(f: _Field, v: Any) -> float:
    t = type(v)
    if t is float:
        if v - v != 0.0:  # nan or inf, faster than math.isfinite
            raise _fail("not_finite", f.name, f"{v!r} is not finite")
    elif t is int:
        if v > f.maximum or v < f.minimum:  # compare as int: no overflow for huge ints
            raise _fail("out_of_range", f.name, f"{v} outside [{f.minimum:g}, {f.maximum:g}]")
        v = float(v)
    else:
        raise _fail("wrong_type", f.name, f"expected number, got {t.__name__}")
    if v > f.maximum or (v <= f.minimum if f.exclusive_minimum else v < f.minimum):
        lo = "(" if f.exclusive_minimum else "["
        raise _fail("out_of_range", f.name, f"{v!r} outside {lo}{f.minimum:g}, {f.maximum:g}]")
    return v


def _check_bool(f: _Field, v: Any) -> bool:
    if type(v) is not bool:
        raise _fail("wrong_type", f.name, f"expected boolean, got {type(v).__name__}")
    return v


def _check_str(f: _Field, v: Any) -> str:
    if type(v) is not str:
        raise _fail("wrong_type", f.name, f"expected string, got {type(v).__name__}")
    return v


def _check_str_tuple(f: _Field, v: Any) -> tuple[str, ...]:
    if type(v) is not list:
        raise _fail("wrong_type", f.name, f"expected array of strings, got {type(v).__name__}")
    if not all(type(s) is str for s in v):
        raise _fail("wrong_type", f.name, "expected array of strings")
    if not v or len(v) > MAX_CHANNELS:
        raise _fail("bad_shape", f.name, f"{len(v)} names, need 1..{MAX_CHANNELS}")
    if not all(v):
        raise _fail("bad_shape", f.name, "empty channel name")
    if len(set(v)) != len(v):
        raise _fail("bad_shape", f.name, "duplicate channel names")
    return tuple(v)


_NUMBER_TYPES = {int, float}


def _check_matrix(f: _Field, v: Any) -> np.ndarray:
    """Rows of numbers; the row length against ``channels`` is checked by the caller."""
    if type(v) is not list:
        raise _fail("wrong_type", f.name, f"expected array of arrays, got {type(v).__name__}")
    n = len(v)
    if n == 0:
        raise _fail("bad_shape", f.name, "no rows")
    if n > MAX_BLOCK_SAMPLES:
        raise _fail("oversized", f.name, f"{n} rows > MAX_BLOCK_SAMPLES={MAX_BLOCK_SAMPLES}")
    if set(map(type, v)) != {list}:
        raise _fail("wrong_type", f.name, "every row must be an array of numbers")
    lengths = set(map(len, v))
    if len(lengths) != 1:
        raise _fail("bad_shape", f.name, "rows of different lengths")
    width = lengths.pop()
    if width == 0 or width > MAX_CHANNELS:
        raise _fail("bad_shape", f.name, f"rows of {width} values, need 1..{MAX_CHANNELS}")
    if not set(map(type, chain.from_iterable(v))) <= _NUMBER_TYPES:
        raise _fail("wrong_type", f.name, "non-numeric value in a row")
    try:
        a = np.array(v, dtype=np.float64)
    except OverflowError:
        raise _fail("out_of_range", f.name, "integer too large") from None
    peak = np.abs(a).max()
    if not peak <= f.maximum:  # also true for nan
        if not np.isfinite(a).all():
            raise _fail("not_finite", f.name, "non-finite value")
        raise _fail("out_of_range", f.name, f"|a| = {peak:g} > {f.maximum:g}")
    return a


def _check_matrix_fast(f: _Field, v: Any) -> np.ndarray:
    """The same rules as :func:`_check_matrix`, vectorised; falls back to it on any anomaly.

    ``np.array`` of a flat list yields a float or int array only if every item is a number
    (strings, nulls, arrays and objects give other dtypes or errors), except that it silently
    turns JSON booleans into 0 or 1: a block holding an exact 0 or 1 takes the careful path.
    """
    if type(v) is list and 0 < len(v) <= MAX_BLOCK_SAMPLES and set(map(type, v)) == {list}:
        lengths = set(map(len, v))
        width = len(v[0])
        if len(lengths) == 1 and 0 < width <= MAX_CHANNELS:
            try:
                a = np.array(list(chain.from_iterable(v)))
            except (ValueError, TypeError, OverflowError):
                a = None
            if a is not None and a.ndim == 1 and a.dtype.kind in "fi":
                a = a.astype(np.float64, copy=False).reshape(len(v), width)
                if np.abs(a).max() <= f.maximum and not ((a == 0.0) | (a == 1.0)).any():
                    return a
    return _check_matrix(f, v)


def _check_vector(f: _Field, name: str, v: Any) -> np.ndarray:
    """One channel's samples: a non-empty flat array of finite numbers within range."""
    if type(v) is not list:
        raise _fail("wrong_type", name, f"expected array of numbers, got {type(v).__name__}")
    n = len(v)
    if n == 0:
        raise _fail("bad_shape", name, "no samples")
    if n > MAX_BLOCK_SAMPLES:
        raise _fail("oversized", name, f"{n} samples > MAX_BLOCK_SAMPLES={MAX_BLOCK_SAMPLES}")
    if not set(map(type, v)) <= _NUMBER_TYPES:
        raise _fail("wrong_type", name, "non-numeric value")
    try:
        a = np.array(v, dtype=np.float64)
    except OverflowError:
        raise _fail("out_of_range", name, "integer too large") from None
    peak = np.abs(a).max()
    if not peak <= f.maximum:  # also true for nan
        if not np.isfinite(a).all():
            raise _fail("not_finite", name, "non-finite value")
        raise _fail("out_of_range", name, f"|a| = {peak:g} > {f.maximum:g}")
    return a


def _check_vector_fast(f: _Field, name: str, v: Any) -> np.ndarray:
    """:func:`_check_vector`, vectorised; falls back to it on any anomaly (as
    :func:`_check_matrix_fast` does, an exact 0 or 1 takes the careful path: it may be a
    JSON boolean that ``np.array`` turned into a number)."""
    if type(v) is list and 0 < len(v) <= MAX_BLOCK_SAMPLES:
        try:
            a = np.array(v)
        except (ValueError, TypeError, OverflowError):
            a = None
        if a is not None and a.ndim == 1 and a.dtype.kind in "fi":
            a = a.astype(np.float64, copy=False)
            if np.abs(a).max() <= f.maximum and not ((a == 0.0) | (a == 1.0)).any():
                return a
    return _check_vector(f, name, v)


def _check_count_map(f: _Field, v: Any) -> dict[str, int]:
    if type(v) is not dict:
        raise _fail("wrong_type", f.name, f"expected object, got {type(v).__name__}")
    return {k: _check_int(f, x) for k, x in v.items()}


_CHECKERS: dict[str, Callable[[_Field, Any], Any]] = {
    "int": _check_int,
    "float": _check_float,
    "bool": _check_bool,
    "str": _check_str,
    "str_tuple": _check_str_tuple,
    "matrix": _check_matrix,
    "count_map": _check_count_map,
}


@dataclass(frozen=True)
class _Plan:
    names: tuple[str, ...]
    name_set: frozenset[str]
    checks: tuple[tuple[str, Callable[[_Field, Any], Any], _Field], ...]
    required_set: frozenset[str]


_PLANS: dict[type, _Plan] = {
    k: _Plan(
        names=tuple(f.name for f in fl),
        name_set=frozenset(f.name for f in fl),
        checks=tuple((f.name, _CHECKERS[f.category], f) for f in fl),
        required_set=frozenset(f.name for f in fl if not f.optional),
    )
    for k, fl in _FIELDS.items()
}


def _build(kind: type, plan: _Plan, obj: dict[str, Any]) -> Any:
    if kind is AccelBlock:
        return _build_block(plan, obj)
    if obj.keys() != plan.name_set:
        for name in plan.names:
            if name not in obj and name in plan.required_set:
                raise _fail("missing_field", name, "required field missing")
        extra = sorted(set(obj) - plan.name_set)
        if extra:
            raise _fail("unknown_field", extra[0], "field not in the schema")
        # only optional fields are missing
        return kind(**{name: check(f, obj[name]) for name, check, f in plan.checks
                       if name in obj})
    return kind(**{name: check(f, obj[name]) for name, check, f in plan.checks})


_RESERVED_CHANNEL_NAMES = frozenset(BLOCK_FIXED_FIELDS) | {LEGACY_SAMPLES_FIELD}


def _build_block(plan: _Plan, obj: dict[str, Any]) -> AccelBlock:
    """An accelerometer block from its channel arrays, or from the former ``samples`` rows."""
    for name in BLOCK_FIXED_FIELDS:
        if name not in obj:
            raise _fail("missing_field", name, "required field missing")
    legacy = LEGACY_SAMPLES_FIELD in obj
    values = {name: check(f, obj[name]) for name, check, f in plan.checks
              if name in BLOCK_FIXED_FIELDS}
    channels = values["channels"]
    clash = [c for c in channels if c in _RESERVED_CHANNEL_NAMES]
    if clash:
        raise _fail("bad_shape", "channels", f"channel name {clash[0]!r} is reserved")
    if legacy:
        extra = sorted(set(obj) - _RESERVED_CHANNEL_NAMES)
        if extra:
            raise _fail("unknown_field", extra[0], "field not in the schema (rows layout)")
    else:
        extra = sorted(set(obj) - set(BLOCK_FIXED_FIELDS) - set(channels))
        if extra:
            raise _fail("unknown_field", extra[0], "not a field, nor a name in channels")
    if legacy:
        samples = _check_matrix_fast(_SAMPLES_FIELD, obj[LEGACY_SAMPLES_FIELD])
        if samples.shape[1] != len(channels):
            raise _fail("bad_shape", LEGACY_SAMPLES_FIELD,
                        f"rows of {samples.shape[1]} values for {len(channels)} channels")
        block = AccelBlock(samples=samples, **values)
        object.__setattr__(block, _LEGACY, True)  # payload_of writes it in today's layout
        return block
    for ch in channels:
        if ch not in obj:
            raise _fail("missing_field", ch, "no samples for this channel of channels")
    cols = [_check_vector_fast(_SAMPLES_FIELD, ch, obj[ch]) for ch in channels]
    if len({c.size for c in cols}) != 1:
        raise _fail("bad_shape", channels[0], "channel arrays of different lengths: "
                    + ", ".join(f"{ch} {c.size}" for ch, c in zip(channels, cols, strict=True)))
    return AccelBlock(samples=np.column_stack(cols), **values)


_SAMPLES_FIELD = next(f for f in _FIELDS[AccelBlock] if f.category == "matrix")


# --------------------------------------------------------------------------- encode / decode


def _to_wire(f: _Field, v: Any) -> Any:
    if f.category == "str_tuple":
        return list(v)
    if f.category == "count_map":
        return {str(k): int(x) if isinstance(x, np.integer) else x for k, x in dict(v).items()}
    if isinstance(v, np.generic):
        return v.item()
    return v


def _encode_block(sample: AccelBlock, plan: _Plan) -> bytes:
    obj = {
        name: _to_wire(f, getattr(sample, name))
        for name, check, f in plan.checks
        if check is not _check_matrix
    }
    for name, check, f in plan.checks:
        if check is not _check_matrix:
            obj[name] = check(f, obj[name])
    channels = obj["channels"]
    a = np.asarray(sample.samples, dtype=np.float64)
    if a.ndim != 2:
        raise _fail("bad_shape", "samples", f"expected a 2-D array, got shape {a.shape}")
    if not (0 < a.shape[0] <= MAX_BLOCK_SAMPLES) or a.shape[1] != len(channels):
        raise _fail("bad_shape", "samples", f"shape {a.shape} for {len(channels)} channels")
    clash = [c for c in channels if c in _RESERVED_CHANNEL_NAMES]
    if clash:
        raise _fail("bad_shape", "channels", f"channel name {clash[0]!r} is reserved")
    if not np.isfinite(a).all():
        raise _fail("not_finite", "samples", "non-finite value")
    if a.size and np.abs(a).max() > MAX_ACCEL_ABS:
        raise _fail("out_of_range", "samples", f"|a| > {MAX_ACCEL_ABS:g}")
    columns = np.ascontiguousarray(a.T)  # each row of it is one channel, contiguous
    if _orjson is not None:
        obj.update(zip(channels, columns, strict=True))
        return _orjson.dumps(obj, option=_orjson.OPT_SERIALIZE_NUMPY)
    obj.update(zip(channels, columns.tolist(), strict=True))
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def encode(sample: Any) -> bytes:
    """Compact UTF-8 JSON of one sample; raises :class:`CodecError` if it would not decode.

    Floats are written in shortest round-trip form, so ``decode(encode(x))`` is bit-exact.
    """
    kind = type(sample)
    plan = _PLANS.get(kind)
    if plan is None:
        raise TypeError(f"{kind!r} is not a signal type of twin.signals")
    if kind is AccelBlock:
        return _encode_block(sample, plan)
    # The same checks as decode (never emit what decode rejects); they also normalise values
    # (an int in a float field is written as a float, an integral float in an int field as int).
    obj = {name: check(f, _to_wire(f, getattr(sample, name))) for name, check, f in plan.checks
           if not (f.optional and getattr(sample, name) is None)}
    if _orjson is not None:
        return _orjson.dumps(obj)
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _loads(payload: bytes) -> Any:
    if _orjson is not None:
        try:
            return _orjson.loads(payload)
        except _orjson.JSONDecodeError:
            pass  # let the stdlib classify it (it reads NaN, Infinity and 1e400 as floats)
    try:
        return json.loads(payload)
    except (ValueError, TypeError, RecursionError) as exc:
        raise CodecError("not_json", str(exc)) from None


def decode(kind: type, payload: bytes | bytearray | memoryview) -> Any:
    """Parse and validate one payload into a sample of ``kind``; raises :class:`CodecError`."""
    plan = _PLANS.get(kind)
    if plan is None:
        raise TypeError(f"{kind!r} is not a signal type of twin.signals")
    if not isinstance(payload, bytes):
        if isinstance(payload, str):
            payload = payload.encode()
        else:
            payload = bytes(payload)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise CodecError("oversized", f"{len(payload)} bytes > {MAX_PAYLOAD_BYTES}")
    obj = _loads(payload)
    if type(obj) is not dict:
        raise CodecError("not_object", f"expected a JSON object, got {type(obj).__name__}")
    sample = _build(kind, plan, obj)
    # samples are frozen: the bytes they came from stay their exact wire form (see payload_of)
    if not sample.__dict__.get(_LEGACY):
        object.__setattr__(sample, _WIRE, payload)
    return sample


_WIRE = "_wire_payload"
_LEGACY = "_legacy_layout"


def payload_of(sample: Any) -> bytes:
    """The wire form of a sample: the exact payload it was decoded from, or ``encode(sample)``.

    A logger of received messages (the MCAP sink) thus writes what arrived, byte for byte,
    without encoding it again; except a block that arrived in the former rows layout, which
    is encoded afresh (bit-exact values), so that a file's messages always match its schema.
    """
    wire = sample.__dict__.get(_WIRE) if hasattr(sample, "__dict__") else None
    return wire if wire is not None else encode(sample)


# --------------------------------------------------------------------------- documentation


def _range_text(f: _Field) -> str:
    if f.category in ("str", "str_tuple"):
        return f"non-empty, unique, 1..{MAX_CHANNELS} names" if f.category == "str_tuple" else ""
    if f.category == "float" and f.minimum == -FLOAT_MAX and f.maximum == FLOAT_MAX:
        return "finite"
    lo = "(" if f.exclusive_minimum else "["
    hi = "2^63 - 1" if f.maximum == MAX_INT else f"{f.maximum:g}"
    text = f"{lo}{f.minimum:g}, {hi}]"
    if f.category == "matrix":
        text = f"1..{MAX_BLOCK_SAMPLES} values; each finite, in {text}"
    return text


_TYPE_TEXT = {
    "int": "integer",
    "float": "number",
    "bool": "boolean",
    "str": "string",
    "str_tuple": "array of strings",
    "matrix": "array of numbers (one per channel)",
    "count_map": "object of integers (one per reason)",
}


def markdown() -> str:
    """The schema section of ``docs/protocol.md``: field tables and the JSON Schemas."""
    out: list[str] = []
    for kind in KINDS:
        out.append(f"### `<prefix>/{kind.TOPIC}` (`{schema_name(kind)}`)")
        out.append("")
        out.append(" ".join((kind.__doc__ or "").split()))
        out.append("")
        out.append(f"MCAP topic `{mcap_topic(kind)}`, schema name `{schema_name(kind)}`.")
        out.append("")
        out.append("| field | type | unit | range | meaning |")
        out.append("|---|---|---|---|---|")
        for f in _FIELDS[kind]:
            unit = f.unit or "-"
            rng = _range_text(f) or "-"
            kind_text = _TYPE_TEXT[f.category]
            name = f"`{f.name}`"
            if f.category == "matrix":
                name = ", ".join(f"`{c}`" for c in ACCEL_CHANNELS)
                name += ", ... (each name in `channels`)"
            out.append(f"| {name} | {kind_text} | {unit} | {rng} | {f.description} |")
        out.append("")
        out.append("```json")
        out.append(json.dumps(schema_for(kind), indent=2))
        out.append("```")
        out.append("")
    return "\n".join(out).rstrip("\n") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bridges.codec", description=__doc__)
    parser.add_argument("--markdown", action="store_true", help="print the schema section")
    parser.add_argument("--schema", metavar="TOPIC", help="print the JSON Schema of one topic")
    args = parser.parse_args(argv)
    if args.schema:
        kind = TOPIC_KINDS.get(args.schema.strip("/"))
        if kind is None:
            parser.error(f"unknown topic {args.schema!r}; known: {', '.join(TOPIC_KINDS)}")
        print(json.dumps(schema_for(kind), indent=2))
    elif args.markdown:
        sys.stdout.write(markdown())
    else:
        parser.print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
