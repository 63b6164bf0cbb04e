"""Strict JSON from whatever a summary holds (twin/json_values.py)."""

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from twin.cli.common import print_json
from twin.json_values import jsonable

_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(allow_nan=True, allow_infinity=True, width=32).map(np.float32),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
    st.integers(-2**62, 2**62).map(np.int64), st.booleans().map(np.bool_), st.booleans(),
    st.integers(), st.text(max_size=5), st.none())
_trees = st.recursive(_scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=4), kids, max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4).map(np.array)),
    max_leaves=20)


def _same(a, b) -> bool:
    """``b`` (parsed back) is ``a`` with non-finite floats as None."""
    if isinstance(a, dict):
        return list(map(str, a)) == list(b) and all(_same(v, b[str(k)]) for k, v in a.items())
    if isinstance(a, (list, tuple, np.ndarray)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (bool, np.bool_)):
        return b is bool(a)
    if isinstance(a, (float, np.floating)):
        return b is None if not math.isfinite(float(a)) else b == float(a)
    if isinstance(a, np.integer):
        return b == int(a)
    return a == b


@given(_trees)
def test_any_summary_becomes_strict_json_losing_only_non_finite_values(tree):
    text = json.dumps(jsonable(tree), allow_nan=False)
    assert _same(tree, json.loads(text))


def test_numpy_infinity_and_bool_print(capsys):
    # the identifiability study's bounds at 6000 rpm are np.float64 inf: the old converter
    # let them through (a NumPy float is a float) and --json failed after the whole study
    print_json({"crb": np.float64("inf"), "nan": np.float64("nan"), "flag": np.bool_(True),
                "n": np.int64(3), "v": np.array([1.0, -np.inf])})
    assert json.loads(capsys.readouterr().out) == {
        "crb": None, "nan": None, "flag": True, "n": 3, "v": [1.0, None]}
