"""The runtime dependencies resolve to wheels for a 64-bit ARM onboard computer (CPython 3.11,
manylinux aarch64) with pip's own resolver, nothing installed; the C extensions carry nothing
x86-only (scripts/arm_wheels.py)."""

from __future__ import annotations

import pytest

from scripts import arm_wheels as A


def _resolve(deps):
    try:
        return A.resolve(deps)
    except A.NoIndex as exc:
        pytest.skip(f"no package index reachable: {exc}")


def test_every_runtime_dependency_has_an_aarch64_wheel():
    deps = A.runtime_dependencies()
    wheels = _resolve(deps)
    names = {n.lower().replace("_", "-") for n in wheels}
    for d in deps:  # each one named in pyproject.toml is in the resolution
        base = d.split(">")[0].split("=")[0].split("<")[0].strip().lower().replace("_", "-")
        assert base in names, (base, sorted(names))
    for name, wheel in wheels.items():
        assert wheel.endswith(".whl"), (name, wheel)
        tags = wheel[:-4].split("-")[-1]  # the platform tag(s)
        assert tags == "any" or "aarch64" in tags, f"{name}: {wheel} is not an aarch64 or pure wheel"


def test_a_dependency_without_an_aarch64_wheel_is_named():
    with pytest.raises(A.NoWheel, match="pywin32"):  # Windows-only wheels
        _resolve(["numpy>=1.26", "pywin32"])


def test_the_c_extensions_carry_no_x86_only_flag_or_intrinsic(tmp_path):
    assert A.x86_only_in_extensions() == []
    (tmp_path / "x.c").write_text("#include <immintrin.h>\nint f(void) { return 0; }\n")
    (tmp_path / "pyproject.toml").write_text(
        '[tool.setuptools]\next-modules = [{ name = "m", sources = ["x.c"], extra-compile-args = ["-O2", "-march=native"] }]\n')
    found = A.x86_only_in_extensions(tmp_path / "pyproject.toml")
    assert any("-march=native" in f for f in found) and any("x.c:1" in f for f in found)
