"""No twins: one copy of each piece of logic the product and the simulator both need.

A generic check (no two functions or methods with the same body, four statements or more,
docstrings aside) and the named twins a review found: the quaternion product, the
PX4 ``custom_mode`` packing and the mode numbers, the arm / disarm rule of the emulated
autopilots, the force-disarm magic, the CLI's signal handling, and ``results.json`` written once
per flight. Checked on the source's syntax trees, so a copy under a new name is still found."""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("aerial_common", "companion", "arm_driver", "sim_bridge")
MIN_STATEMENTS = 4


def _sources(root: Path = ROOT) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): p.read_text() for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}


def _body_key(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> str | None:
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
        body = body[1:]
    n = sum(1 for node in body for _ in ast.walk(node) if isinstance(_, ast.stmt))
    if n < MIN_STATEMENTS:
        return None
    return ast.dump(ast.Module(body=body, type_ignores=[]), annotate_fields=False, include_attributes=False)


def function_twins(sources: dict[str, str]) -> list[list[str]]:
    """Groups of two or more functions (``path:line name``) with the same body."""
    seen: dict[str, list[str]] = defaultdict(list)
    for path, text in sources.items():
        for node in ast.walk(ast.parse(text, filename=path)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                key = _body_key(node)
                if key is not None:
                    seen[key].append(f"{path}:{node.lineno} {node.name}")
    return [v for v in seen.values() if len(v) > 1]


def _defs(sources: dict[str, str], pattern: str) -> list[str]:
    rx = re.compile(pattern)
    return [f"{path} {node.name}" for path, text in sources.items() for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and rx.search(node.name)]


def _lines(sources: dict[str, str], pattern: str) -> list[str]:
    rx = re.compile(pattern)
    return [f"{path}:{i}" for path, text in sources.items() for i, line in enumerate(text.splitlines(), 1)
            if rx.search(line) and not line.lstrip().startswith("#")]


def test_no_two_functions_have_the_same_body():
    assert function_twins(_sources()) == []


def test_the_twin_check_finds_a_renamed_copy(tmp_path):
    body = "    a = x + 1\n    b = a * 2\n    c = b - x\n    return a + b + c\n"
    (tmp_path / "companion").mkdir()
    (tmp_path / "sim_bridge").mkdir()
    (tmp_path / "companion" / "m.py").write_text(f'def f(x):\n    """one"""\n{body}')
    (tmp_path / "sim_bridge" / "n.py").write_text(f"def g(x):\n{body}\n\ndef h(x):\n    return x\n")
    assert function_twins(_sources(tmp_path)) == [["companion/m.py:1 f", "sim_bridge/n.py:1 g"]]


def test_one_quaternion_product():
    src = _sources()
    assert _defs(src, r"(?i)(q|quat).*(mul|prod)|hamilton") == ["aerial_common/frames.py quat_mul_wxyz"]


def _shifts_by_mode_bytes(sources: dict[str, str]) -> list[str]:
    """Functions that shift a variable by 16 or 24 bits: PX4's main / sub mode bytes."""
    out = []
    for path, text in sources.items():
        for fn in ast.walk(ast.parse(text)):
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                if any(isinstance(b, ast.BinOp) and isinstance(b.op, ast.LShift | ast.RShift)
                       and isinstance(b.right, ast.Constant) and b.right.value in (16, 24)
                       and not isinstance(b.left, ast.Constant) for b in ast.walk(fn)):
                    out.append(f"{path} {fn.name}")
    return out


def test_px4_custom_mode_packing_and_mode_numbers_live_in_one_table():
    src = _sources()
    assert _shifts_by_mode_bytes(src) == ["aerial_common/modes.py px4_custom_mode", "aerial_common/modes.py px4_mode_of"]
    # no bare mode numbers compared against a custom_mode or a main mode
    assert _lines(src, r"custom_mode\s*[!=]=\s*\d|main_mode\s*[!=]=\s*\d|px4_mode_of\(.*\)\[0\]\s*[!=]=\s*\d") == []


def test_one_force_disarm_magic_and_one_arm_disarm_rule():
    src = _sources()
    magic = [path for path, text in src.items() for c in ast.walk(ast.parse(text))
             if isinstance(c, ast.Constant) and type(c.value) in (int, float) and c.value == 21196]
    assert magic == ["aerial_common/modes.py"]
    assert _defs(src, r"^_?arm_disarm$") == ["sim_bridge/autopilot/common.py _arm_disarm"]


def test_signals_are_handled_in_one_place():
    assert _lines(_sources(), r"add_signal_handler|signal\.signal\(") == [
        f"sim_bridge/stop_event.py:{i}" for i, l in enumerate((ROOT / "sim_bridge/stop_event.py").read_text().splitlines(), 1)
        if "add_signal_handler" in l]


def test_results_json_is_written_by_one_function_per_side():
    """A flight's ``results.json`` is written in one place, once (it was written twice in a
    row), on the simulator's side: the companion flies with no truth to score against. The
    simulator's scenario runs write theirs once per function."""
    writers = defaultdict(list)
    for path, text in _sources().items():
        for fn in ast.walk(ast.parse(text)):
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                n = sum(1 for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)
                        and c.func.attr in ("write_text", "write_json")
                        and any(isinstance(k, ast.Constant) and k.value == "results.json" for k in ast.walk(c)))
                if n:
                    writers[path.split("/")[0]].append((f"{path} {fn.name}", n))
    assert writers["companion"] == []
    assert ("sim_bridge/scenario/flight_score.py write_results", 1) in writers["sim_bridge"]
    assert all(n == 1 for ws in writers.values() for _, n in ws), dict(writers)
