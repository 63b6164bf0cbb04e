"""One-line errors for bad parameters: what is wrong, and the allowed range.

Used by the parameter groups (:mod:`twin.params`), the drive (:mod:`twin.drives`) and the
estimator's settings; :mod:`twin.params` re-exports these names.
"""

from __future__ import annotations

import math

from . import limits


class ParameterError(ValueError):
    """An invalid parameter: the message names the parameter and its allowed range."""


def show_value(value: object) -> str:
    """A value for an error message: short, and never a traceback of its own."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return "an integer of more than 30 digits"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def show_names(names: list[str]) -> str:
    """Up to five names for an error message, each shortened."""
    shown = ", ".join(show_value(n) for n in names[:5])
    return shown + (f", ... ({len(names)} in all)" if len(names) > 5 else "")


def check_number(name: str, value: float, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = True, hi_open: bool = True) -> None:
    """Raise a one-line ParameterError unless ``value`` is a finite number in the range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a number, got {show_value(value)}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int beyond any float
        finite = False
    if not finite:
        raise ParameterError(f"{name} must be a finite number, got {show_value(value)}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        bound = "(" if lo_open else "["
        upper = hi if hi is not None else "inf"
        raise ParameterError(
            f"{name} = {show_value(value)} is out of range: allowed {bound}{lo}, {upper}"
            f"{')' if hi_open else ']'}"
        )
    if hi is not None and (value >= hi if hi_open else value > hi):
        bound = ")" if hi_open else "]"
        raise ParameterError(
            f"{name} = {show_value(value)} is out of range: allowed {'(' if lo_open else '['}"
            f"{lo if lo is not None else '-inf'}, {hi}{bound}"
        )


def check_operating_point(point: object) -> None:
    """Validate speed_rpm and the four torque fields of a Loads or a Drive (twin.limits)."""
    check_number("speed_rpm", point.speed_rpm, 0.0, limits.MAX_SPEED_RPM, hi_open=False)
    t_max = limits.MAX_TORQUE_ABS_NM
    for name in ("input_torque_mean_Nm", "load_torque_mean_Nm"):
        check_number(name, getattr(point, name), -t_max, t_max)
    for name in ("input_torque_amplitude_Nm", "load_torque_amplitude_Nm"):
        check_number(name, getattr(point, name), 0.0, t_max, lo_open=False)
