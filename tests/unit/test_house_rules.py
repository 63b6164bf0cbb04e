"""The size rules of issue 10, kept: no module of ``twin/`` much over 450 lines, no function
of ``twin/`` or ``bridges/`` over 80 lines outside the compiled kernels (``@njit``)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MAX_MODULE_LINES = 470
MAX_FUNCTION_LINES = 80


def _compiled(node: ast.FunctionDef) -> bool:
    return any("njit" in ast.unparse(d) or "jit" in ast.unparse(d)
               for d in node.decorator_list)


def test_modules_of_twin_stay_small():
    big = {str(p.relative_to(ROOT)): n for p in (ROOT / "twin").rglob("*.py")
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"


def test_functions_stay_short_outside_compiled_kernels():
    long = {}
    for package in ("twin", "bridges"):
        for path in (ROOT / package).rglob("*.py"):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            for node in ast.walk(tree):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) \
                        and not _compiled(node):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        long[f"{path.relative_to(ROOT)}:{node.lineno} {node.name}"] = n
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def test_the_rules_see_a_long_function(tmp_path):
    """The scan counts what it should: an 81-line function is caught, a compiled one not."""
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    src = f"def plain():\n{body}\n\n@njit(cache=True)\ndef kernel():\n{body}\n"
    tree = ast.parse(src)
    funcs = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
    sizes = {f.name: (f.end_lineno - f.lineno + 1, _compiled(f)) for f in funcs}
    assert sizes["plain"] == (81, False)
    assert sizes["kernel"][1] is True
