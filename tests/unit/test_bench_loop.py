"""bench/bench_loop.py's figures from the loop's hand-over times: the pace after the
start-up, against closed forms."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))  # bench_loop imports its yardstick as a sibling
_spec = importlib.util.spec_from_file_location("bench_loop", ROOT / "bench" / "bench_loop.py")
bench_loop = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_loop)


def test_the_pace_after_the_start_up_leaves_the_start_up_out():
    """A run whose first second of data takes 1.5 s of wall time (the start-up) and whose
    next 3 s take 0.75 s: end to end 4 s / 2.25 s, after the first second 3 s / 0.75 s."""
    handed = []
    for k in range(400):  # one output per 10 ms block
        t_s = 0.01 * (k + 1)
        wall = 1.5 * t_s if t_s <= 1.0 else 1.5 + 0.25 * (t_s - 1.0)
        handed.append((round(t_s * 1e9), 100.0 + wall))
    assert bench_loop.settled_factor(handed) == pytest.approx(4.0, rel=1e-9)
    # from the first output (10 ms, at 15 ms of wall) on: the start-up's pace weighs in
    assert bench_loop.settled_factor(handed, after_s=0.0) == pytest.approx(3.99 / 2.235)


def test_a_run_shorter_than_the_start_up_has_no_settled_pace():
    handed = [(round(0.01 * (k + 1) * 1e9), 0.01 * k) for k in range(50)]
    assert math.isnan(bench_loop.settled_factor(handed))
    assert math.isnan(bench_loop.settled_factor([]))
