"""The onboard unit (deploy/companion.service) as systemd runs it: the file verifies, its
command line expands the way systemd expands it, and two flights in a row through that very
command line leave two complete logs in two folders (a fixed output path once made every
flight write over the last one)."""

from __future__ import annotations

import json
import random
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "deploy/companion.service"
BIN = Path(sys.executable).parent
INSTALLED = "/opt/companion/.venv/bin/companion"


def _service_key(key: str) -> str:
    lines = [ln.split("=", 1)[1] for ln in UNIT.read_text().splitlines() if ln.startswith(f"{key}=")]
    assert len(lines) == 1, f"{key}= appears {len(lines)} times in {UNIT}"
    return lines[0]


def expand_exec(line: str, env: dict[str, str]) -> list[str]:
    """An Exec line the way systemd.service(5) expands it: ``%%`` is a literal %, any other
    specifier is refused here (the unit must not need one); ``${VAR}`` is one word, ``$VAR``
    alone is split into words at whitespace (an empty one vanishes)."""
    spec = re.findall(r"%(.)", line.replace("%%", ""))
    assert not spec, f"specifiers %{spec} in {line!r}: the unit must not rely on them"
    words = []
    for w in shlex.split(line.replace("%%", "%")):
        m = re.fullmatch(r"\$([A-Za-z_][A-Za-z0-9_]*)", w)
        if m:
            words += env.get(m.group(1), "").split()
            continue
        words.append(re.sub(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}", lambda g: env[g.group(1)], w))
    return words


def test_the_unit_verifies_and_restarts_only_after_a_crash(tmp_path):
    if shutil.which("systemd-analyze") is None:
        pytest.skip("systemd-analyze not on this machine")
    unit = tmp_path / "companion.service"  # the executables as installed do not exist here
    unit.write_text(UNIT.read_text().replace(INSTALLED, shutil.which("true")))
    r = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "companion.service" not in r.stderr, r.stderr
    assert _service_key("Restart") == "on-failure"
    # the exit statuses `companion fly` ends a flight with are not retried; a crash (70) is
    from companion.fly_cli import FlyExit

    prevent = {int(x) for x in _service_key("RestartPreventExitStatus").split()}
    assert prevent == {FlyExit.NOT_COMPLETED, FlyExit.USAGE, FlyExit.HELD_OFF, FlyExit.REFUSED}
    assert FlyExit.INTERNAL_ERROR not in prevent


def test_expand_exec_follows_systemd():
    env = {"A": "x y", "B": "--one --two"}
    assert expand_exec("prog ${A} $B %%Y", env) == ["prog", "x y", "--one", "--two", "%Y"]
    assert expand_exec("prog $EMPTY z", {"EMPTY": ""}) == ["prog", "z"]
    with pytest.raises(AssertionError, match="specifiers"):
        expand_exec("prog --out /x/%Y", env)


def _bridge(tmp: Path, port: int) -> subprocess.Popen:
    pty = tmp / "omx"
    p = subprocess.Popen([str(BIN / "sim-bridge"), "run", "--vehicle", str(ROOT / "configs/vehicles/paper_hexa.yaml"),
                          "--dialect", "px4", "--lockstep", "--mavlink", f"udpout:127.0.0.1:{port}",
                          "--arm-pty", str(pty)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    while not pty.exists():
        assert p.poll() is None and time.monotonic() - t0 < 120, "bridge did not start"
        time.sleep(0.05)
    return p


#: a short flight: up, a second of hover, down (the unit's mission is the operator's)
HOP = """name: hop
arm_start_q_rad: [0.0, 0.0, -1.5707963267948966, 0.0]
steps:
  - {step: takeoff, alt_m: 0.5, at_s: 0.5}
  - {step: hover, duration_s: 1.0}
  - {step: land}
"""


@pytest.mark.sitl
def test_two_flights_through_the_units_command_line_leave_two_logs(tmp_path):
    from companion.flight_log import read_flight_log

    flights = tmp_path / "flights"
    mission = tmp_path / "hop.yaml"
    mission.write_text(HOP)
    for k in range(2):
        port = random.randint(20000, 40000)
        run = tmp_path / f"run{k}"
        run.mkdir()
        env = {"COMPANION_CONFIG": str(ROOT / "configs/companion/sitl_px4.yaml"),
               "COMPANION_MISSION": str(mission),
               "COMPANION_CONTROLLER": "pid",
               "COMPANION_FLY_ARGS": f"--mavlink udpin:127.0.0.1:{port} --arm-port {run / 'omx'}"}
        argv = expand_exec(_service_key("ExecStart"), env)
        assert argv[0] == INSTALLED
        argv = [str(BIN / "companion"), *argv[1:]]
        argv[argv.index("--flights-dir") + 1] = str(flights)  # /var/lib/companion/flights on the aircraft
        bridge = _bridge(run, port)
        try:
            r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)
        finally:
            bridge.terminate()
            bridge.wait(timeout=10)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    folders = sorted(p for p in flights.iterdir() if p.is_dir())
    assert len(folders) == 2, folders
    for d in folders:
        assert re.fullmatch(r"\d{8}-\d{6}(-\d+)?", d.name), d.name
        fl = json.loads((d / "flight.json").read_text())
        assert fl["outcome"] == "landed and disarmed", fl["outcome"]
        cols, meta = read_flight_log(d / "flight_log.parquet", ("t_mission_s",))
        assert len(cols["t_mission_s"]) == fl["log_rows"] == fl["cycles"] > 250  # > one batch: a whole log
        assert "recovered_from_journal" not in meta and not (d / "flight_log.parquet.journal").exists()
