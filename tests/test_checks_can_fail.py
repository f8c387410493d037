"""No line of the suite checks something that cannot fail: an expression statement that is a
boolean chain (``assert_allclose(a, b) and assert_allclose(c, d)``, ``check(x) and y == z``)
runs its first call, which returns None, and never reaches the rest; nor is its value asserted.
Found by walking each test module's syntax tree."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def _unasserted_chains(tree: ast.AST) -> list[int]:
    """Line numbers of expression statements whose value is ``and`` / ``or`` or a comparison:
    a check whose result is thrown away."""
    return [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Expr) and isinstance(node.value, (ast.BoolOp, ast.Compare))]


def test_no_test_line_throws_its_check_away():
    found = []
    for path in sorted(TESTS.rglob("*.py")):
        for line in _unasserted_chains(ast.parse(path.read_text(), filename=str(path))):
            found.append(f"{path.relative_to(TESTS.parent)}:{line}")
    assert not found, "checks whose result is thrown away (assert them, one per line): " + ", ".join(found)


def test_the_walk_finds_the_pattern():
    src = ("def t():\n    assert_allclose(a, b) and assert_allclose(c, d)\n    x == 1\n"
           "    assert a and b\n    f(a and b)\n")
    assert _unasserted_chains(ast.parse(src)) == [2, 3]
