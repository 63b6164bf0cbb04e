"""Values made fit for strict JSON: what every ``--json`` output and summary file goes through.

NumPy's scalars and arrays become Python numbers and lists, and a non-finite float (NaN, an
infinite bound of a parameter the data cannot identify) becomes ``null``: strict JSON
(``allow_nan=False``, which Foxglove's and most readers' parsers expect) has no NaN or
Infinity.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj):
    """``obj`` with NumPy values turned into Python ones and non-finite floats into None;
    dict keys become strings."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):  # before the numbers: a bool is an int
        return bool(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
