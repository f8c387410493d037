"""Faults of a real flight on real PX4 SITL (``sim-bridge firmware-flight --fault``), with a
pilot on the firmware's ground-station link: the companion killed in the air, the pilot taking
over, the companion started on a vehicle the pilot already flies. What each must do comes from
PX4's parameters as shipped (configs/firmware/px4_quad_x.params: COM_OF_LOSS_T 0.5 s, then
COM_OBL_RC_ACT 4 = Land) and from the rule that the companion never takes a vehicle it did not
arm nor fights for one it was taken from. The ArduCopter rows, and the hung companion, are
flown by ``scripts/faults --firmware`` (docs/faults.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.sim_bridge.firmware.test_real_firmware import FW, MISSION, ROOT, _need

pytestmark = [pytest.mark.sitl, pytest.mark.firmware]
#: m; the horizontal drift from the fault to the disarm, measured on these flights (quiet
#: machine): killed 0.23-0.47 m (PX4 flies the last rate setpoint until its offboard timeout),
#: pilot 0.12-0.26 m (the arm folding meanwhile), airborne 0.03-0.04 m. Bounds at about twice
KILL_DRIFT_M, PILOT_DRIFT_M, AIRBORNE_DRIFT_M = 0.9, 0.5, 0.1


def _fault_flight(tmp_path: Path, fault: str, instance: int) -> tuple[Path, dict]:
    _need("px4")
    out = tmp_path / fault.split(":")[0]
    cmd = [str(Path(sys.executable).parent / "sim-bridge"), "firmware-flight", "px4",
           str(ROOT / "configs/vehicles/paper_quad.yaml"), "annb", str(MISSION), str(out), "--firmware-dir", str(FW),
           "--instance", str(instance), "--timeout", "600", "--fault", fault]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=700, cwd=ROOT)
    tail = "\n".join((r.stdout + r.stderr).splitlines()[-30:])
    assert r.returncode == 0, tail
    rec = json.loads((out / "fault.json").read_text())
    assert rec["error"] is None and rec["disarmed"], rec
    return out, rec


def _modes_after(rec: dict) -> list[tuple[float, str, bool]]:
    return [(t, m, a) for t, m, a in rec["modes"] if t >= 0.0]


def test_a_companion_killed_in_the_air_leaves_px4_to_land_and_its_log_readable(tmp_path):
    from companion.flight_log import read_flight_log
    from companion.report import write_report

    out, rec = _fault_flight(tmp_path, "kill:8", instance=8)
    assert rec["companion_exit"] == -9
    after = _modes_after(rec)
    # COM_OF_LOSS_T 0.5 s, then COM_OBL_RC_ACT 4: AUTO.LAND; seen within the GCS link's 1 Hz heartbeat
    land = [t for t, m, _ in after if m == "AUTO.LAND"]
    assert land and 0.4 <= land[0] <= 2.5, after
    assert not rec["pilot_landed_it"], rec  # the firmware landed it by itself
    assert rec["drift_max_m"] < KILL_DRIFT_M, rec
    flight = json.loads((out / "flight" / "flight.json").read_text())
    assert flight["outcome"].startswith("in flight"), flight["outcome"]  # what a killed companion leaves
    assert flight["mission_start_autopilot_s"] is not None
    cols, meta = read_flight_log(out / "flight" / "flight_log.parquet", ("t_mission_s",))
    assert meta["recovered_from_journal"] is True and cols["t_mission_s"].max() > 3.0, meta
    write_report(out / "flight" / "flight_log.parquet", tmp_path / "report.html")
    assert "Flight report" in (tmp_path / "report.html").read_text()


def test_the_pilot_taking_over_ends_the_companions_control(tmp_path):
    out, rec = _fault_flight(tmp_path, "pilot:8", instance=9)
    flight = json.loads((out / "flight" / "flight.json").read_text())
    assert flight["outcome"].startswith("handed over (PX4 POSCTL)"), flight["outcome"]
    assert rec["companion_exit"] == 1
    after = _modes_after(rec)
    assert after[0][1] == "POSCTL" and "OFFBOARD" not in [m for _, m, armed in after if armed], after
    # PX4 heartbeats at 1 Hz on each link: the companion hears of the new mode up to 1 s after
    # the pilot's link showed it, and stops on that heartbeat (PX4 ignores offboard setpoints
    # outside OFFBOARD meanwhile)
    assert rec["last_setpoint_after_take_over_s"] <= 1.5, rec
    assert rec["drift_max_m"] < PILOT_DRIFT_M, rec
    # safety.on_hand_over: stow - the arm folded to its start pose for the pilot
    assert any(e.startswith("arm stowed at") for e in flight["events"]), flight["events"][-4:]


def test_a_companion_started_on_a_flying_vehicle_takes_no_control(tmp_path):
    from companion.fly_cli import FlyExit

    out, rec = _fault_flight(tmp_path, "airborne", instance=7)
    assert rec["companion_exit"] == FlyExit.HELD_OFF, rec
    # (PX4 reports its user-intended mode after a disarm, which can read OFFBOARD: armed only)
    assert "OFFBOARD" not in [m for _, m, armed in rec["modes"] if armed], rec["modes"]
    flight = json.loads((out / "flight" / "flight.json").read_text())
    assert flight["outcome"].startswith("held off") and flight["cycles"] == 0, flight["outcome"]
    assert rec["drift_max_m"] < AIRBORNE_DRIFT_M, rec
