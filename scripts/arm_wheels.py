"""Do the companion's runtime dependencies install on a 64-bit ARM onboard computer?

Resolves ``pyproject.toml``'s ``[project] dependencies`` for CPython 3.11 on manylinux aarch64
(a Raspberry Pi 4 / 5 or a Jetson on a 64-bit OS) with pip's own resolver, wheels only, nothing
installed (``pip install --dry-run --report``: wheel metadata is read from the index, the wheels
are not downloaded where the index serves it). Prints each package with the wheel pip would
take; exits 1 naming a package that has no such wheel, 2 when no index answered.

    python -m scripts.arm_wheels [--python 3.11]

Also checks the project's own C extensions: their compile flags carry nothing x86-only
(``-march=native``, ``-msse*``, ``-mavx*``, ``-mfma``) and their sources no x86 intrinsics, so
they build with the Pi's compiler.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLATFORMS = ("manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64")
X86_FLAGS = re.compile(r"^-(march=native|mtune=native|msse\S*|mavx\S*|mfma|mf16c|mbmi\S*|m64)$")
X86_HEADERS = re.compile(r"#\s*include\s*<(immintrin|xmmintrin|emmintrin|pmmintrin|tmmintrin|smmintrin|nmmintrin|"
                         r"avxintrin|x86intrin|cpuid)\.h>")


class NoWheel(RuntimeError):
    """A dependency with no wheel for the platform (the message names it)."""


class NoIndex(RuntimeError):
    """No package index answered: nothing could be resolved."""


def runtime_dependencies(pyproject: Path = ROOT / "pyproject.toml") -> list[str]:
    return list(tomllib.loads(pyproject.read_text())["project"]["dependencies"])


def resolve(deps: list[str], python: str = "3.11") -> dict[str, str]:
    """{package: wheel file name} pip would install on manylinux aarch64 / CPython ``python``.
    Raises NoWheel naming the package, NoIndex when offline."""
    abi = "cp" + python.replace(".", "")
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        cmd = [sys.executable, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--quiet",
               "--only-binary=:all:", *(a for p in PLATFORMS for a in ("--platform", p)),
               "--python-version", python, "--implementation", "cp", "--abi", abi,
               "--target", str(Path(tmp) / "target"), "--report", str(report), *deps]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if p.returncode != 0:
            err = p.stderr
            m = re.search(r"No matching distribution found for (\S+)", err) or re.search(
                r"Could not find a version that satisfies the requirement (\S+)", err)
            if m and not re.search(r"NewConnectionError|Temporary failure in name resolution|Network is unreachable",
                                   err):
                raise NoWheel(f"{m.group(1)}: no wheel for CPython {python} on manylinux aarch64 "
                              f"({', '.join(PLATFORMS)})")
            raise NoIndex(f"pip could not resolve (exit {p.returncode}): {err.strip().splitlines()[-1:]}")
        items = json.loads(report.read_text())["install"]
    return {it["metadata"]["name"]: Path(it["download_info"]["url"]).name for it in items}


def x86_only_in_extensions(pyproject: Path = ROOT / "pyproject.toml") -> list[str]:
    """What would keep the project's C extensions from building on ARM (empty: nothing)."""
    exts = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["ext-modules"]
    found = []
    for e in exts:
        for flag in e.get("extra-compile-args", []) + e.get("extra-link-args", []):
            if X86_FLAGS.match(flag):
                found.append(f"{e['name']}: compile flag {flag}")
        for src in e["sources"]:
            for n, line in enumerate((pyproject.parent / src).read_text().splitlines(), 1):
                if X86_HEADERS.search(line):
                    found.append(f"{src}:{n}: {line.strip()}")
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/arm_wheels", description=__doc__.split("\n\n")[0])
    ap.add_argument("--python", default="3.11", help="the onboard computer's CPython (default 3.11)")
    args = ap.parse_args(argv)
    bad = x86_only_in_extensions()
    for b in bad:
        print(f"x86-only: {b}", file=sys.stderr)
    try:
        wheels = resolve(runtime_dependencies(), args.python)
    except NoWheel as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except NoIndex as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, wheel in sorted(wheels.items(), key=lambda kv: kv[0].lower()):
        print(f"{name}: {wheel}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
