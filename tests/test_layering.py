"""The product never imports the simulator: ``companion/`` and ``arm_driver/`` fly a real aircraft
with no ``sim_bridge`` installed. The only faces of the companion that drive the simulator are
its in-process simulation commands (``companion sim``, ``companion sweep``), which import it
when they run. ``arm_driver`` imports nothing of the companion either: it is the bottom layer.
Checked on the source's import statements (every module, top level and inside functions)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the companion's modules that may import sim_bridge: the simulation faces, nothing that flies
SIM_FACES = {"companion/sim_cli.py", "companion/sweep.py"}


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def _offenders(package: str, forbidden: tuple[str, ...], allowed: set[str], root: Path = ROOT) -> list[str]:
    bad = []
    for path in sorted((root / package).rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in allowed:
            continue
        for line, mod in _imports(path):
            if mod.split(".")[0] in forbidden:
                bad.append(f"{rel}:{line} imports {mod}")
    return bad


def test_the_companion_imports_the_simulator_only_in_its_simulation_faces():
    assert _offenders("companion", ("sim_bridge",), SIM_FACES) == []
    for face in SIM_FACES:  # the faces exist and do import it (else the allowance is stale)
        assert any(m.startswith("sim_bridge") for _, m in _imports(ROOT / face)), face


def test_the_arm_driver_imports_neither_the_companion_nor_the_simulator():
    assert _offenders("arm_driver", ("companion", "sim_bridge"), set()) == []


def test_the_check_finds_an_offender(tmp_path):
    pkg = tmp_path / "companion"
    pkg.mkdir()
    (pkg / "bad.py").write_text("import os\n\ndef f():\n    from sim_bridge.plant import plant\n")
    (pkg / "fine.py").write_text("from companion.model import frames\n")
    assert _offenders("companion", ("sim_bridge",), set(), root=tmp_path) == [
        "companion/bad.py:4 imports sim_bridge.plant"]
