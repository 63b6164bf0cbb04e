"""Every benchmark the README names imports and parses its arguments: a renamed symbol in
``twin`` once left ``bench/bench_estimator.py`` failing at its first line for weeks."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = sorted((ROOT / "bench").glob("*.py"))


def test_the_readme_names_only_benchmarks_that_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    named = {part.split()[0].rstrip("`,;:)") for part in readme.split("bench/")[1:]
             if part[:1].isalpha()}
    named = {n for n in named if n.endswith(".py")}
    assert {"bench_loop.py", "bench_mismatch.py", "yardstick.py"} <= named
    missing = named - {p.name for p in SCRIPTS}
    assert not missing, missing


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_a_benchmark_imports_and_has_a_main(script, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))  # they import the yardstick as a sibling
    spec = importlib.util.spec_from_file_location(f"_bench_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)  # the work runs under __main__ only
    assert callable(getattr(module, "main", None)) or script.stem == "yardstick"


def test_each_mismatch_list_names_its_cases_once(monkeypatch):
    # results are kept by case name: a repeated name would overwrite a row
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import bench_mismatch as bm

    for listed in (bm.cases(), bm.other_cases(), bm.more_cases()):
        names = [c.name for c in listed]
        assert len(names) == len(set(names)) > 0
    issue = {c.name for c in bm.cases()}
    assert not issue & ({c.name for c in bm.more_cases()} | {c.name for c in bm.other_cases()})
