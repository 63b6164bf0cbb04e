"""Settings of the virtual sensor given as text or JSON (``twin run|replay|demo|calibrate
--tuning NAME=VALUE``, ``--tuning-file FILE.json``): each value is typed by its field's default
in ``EstimatorTuning``, and a wrong name, type or range is a one-line ``ParameterError``."""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping

from .estimator_tuning import EstimatorTuning
from .params import ParameterError

_DEFAULT = EstimatorTuning()
_FIELDS = {f.name for f in dataclasses.fields(EstimatorTuning)}
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _unknown(name: str) -> ParameterError:
    close = difflib.get_close_matches(name, sorted(_FIELDS), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return ParameterError(f"unknown estimator setting {name!r}{hint} (the fields of "
                          "twin.estimator_tuning.EstimatorTuning)")


def _restart_starts(name: str, value: object) -> tuple[tuple[str, float], ...]:
    """``restart_starts`` from JSON ([[parameter, sigmas], ...]) or text (``p:s;p:s``)."""
    if isinstance(value, str):
        value = [item.split(":", 1) for item in value.split(";") if item.strip()]
    try:
        return tuple((str(p).strip(), float(s)) for p, s in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ParameterError(f"{name} wants pairs of a parameter and a number of prior "
                             f"sigmas, e.g. support_stiffness:-0.5;hertz_constant:0.5, got "
                             f"{value!r}") from None


def _typed(name: str, value: object) -> object:
    """``value`` (text, or a JSON number, bool or string) as the type of ``name``'s default."""
    default = getattr(_DEFAULT, name)
    text = value.strip() if isinstance(value, str) else None
    if isinstance(default, tuple):
        return _restart_starts(name, value)
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if text is not None and text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ParameterError(f"{name} wants true or false, got {value!r}")
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        try:
            return int(text)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ParameterError(f"{name} wants a whole number, got {value!r}") from None
    if isinstance(default, float):
        try:
            if isinstance(value, bool):
                raise ValueError
            v = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ParameterError(f"{name} wants a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ParameterError(f"{name} must be finite, got {value!r}")
        return v
    if isinstance(value, str):
        return text
    raise ParameterError(f"{name} wants a word (e.g. {default!r}), got {value!r}")


def parse_assignments(items: Iterable[str]) -> dict[str, str]:
    """``NAME=VALUE`` texts as {name: value text}; a later one wins."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParameterError(f"--tuning wants NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def tuning_with(changes: Mapping[str, object],
                base: EstimatorTuning | None = None) -> EstimatorTuning:
    """``base`` (the defaults) with ``changes`` {field: text or JSON value}; every value is
    typed and the result range-checked (``estimator_tuning_checks``)."""
    typed = {}
    for name, value in changes.items():
        if name not in _FIELDS:
            raise _unknown(name)
        typed[name] = _typed(name, value)
    return dataclasses.replace(_DEFAULT if base is None else base, **typed)


def tuning_changes(tuning: EstimatorTuning) -> dict[str, object]:
    """The fields of ``tuning`` that differ from the defaults, JSON-ready (for metadata and
    summaries: what a run was told)."""
    out: dict[str, object] = {}
    for f in dataclasses.fields(tuning):
        v = getattr(tuning, f.name)
        if v != getattr(_DEFAULT, f.name):
            out[f.name] = [list(x) for x in v] if isinstance(v, tuple) else v
    return out


def tuning_assignments(tuning: EstimatorTuning) -> list[str]:
    """``NAME=VALUE`` texts of the settings that differ from the defaults, which
    :func:`parse_assignments` and :func:`tuning_with` turn back into ``tuning``."""
    out = []
    for name, v in tuning_changes(tuning).items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, list | tuple):
            text = ";".join(f"{p}:{s!r}" for p, s in v)
        else:
            text = repr(v) if isinstance(v, float) else str(v)
        out.append(f"{name}={text}")
    return out
