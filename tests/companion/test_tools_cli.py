"""The bench-day commands as a user runs them: exit codes and what they print."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def test_mission_check_prints_the_timeline_or_the_offending_line(tmp_path):
    r = _run("mission", "check", "configs/missions/pick_and_place.yaml")
    assert r.returncode == 0 and "15 steps" in r.stdout and "arm_pose" in r.stdout and "(IK, " in r.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\narm_start_q_rad: [0, 0, -1.5, 0]\nsteps:\n  - {step: takeoff, alt_m: 1}\n"
                   "  - {step: goto, position_ned_m: [1, 0, -1], sped_m_s: 1}\n")
    r = _run("mission", "check", str(bad))
    assert r.returncode == 2 and f"{bad}:5:" in r.stderr and "sped_m_s" in r.stderr


def test_mission_plot_writes_a_png(tmp_path):
    out = tmp_path / "m.png"
    r = _run("mission", "plot", "configs/missions/paper_experiment.yaml", "--out", str(out))
    assert r.returncode == 0 and out.stat().st_size > 20_000


def test_preflight_without_an_autopilot_fails_with_a_table(tmp_path):
    r = _run("preflight", "--config", "configs/companion/sitl_px4.yaml", "--mavlink", "udpin:127.0.0.1:29871",
             "--arm-port", str(tmp_path / "none"), "--timeout", "1", "--log-dir", str(tmp_path))
    assert r.returncode == 1
    assert "heartbeat" in r.stdout and "FAIL" in r.stdout and "preflight: FAIL" in r.stdout
    assert "arm servos" in r.stdout and "disk space" in r.stdout


def test_sweep_command_writes_its_table_and_plot(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text("controller: pid\nparameters:\n  payload_kg: [0.0, 0.3]\n")
    r = _run("sweep", "--scenario", "configs/scenarios/paper_sim_realistic.yaml", "--grid", str(spec),
             "--workers", "2", "--duration", "1.0", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "2 runs" in r.stdout and "simulated s per wall s" in r.stdout
    assert (tmp_path / "o/sweep.csv").read_text().count("\n") == 3
