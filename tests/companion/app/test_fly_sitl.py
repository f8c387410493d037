"""End to end, two processes: `sim-bridge run --lockstep` and `companion fly`, through UDP
MAVLink and the arm's pty, the shortened paper mission; checked from the bridge's truth log."""

import ast
import json
import math
import random
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
BIN = Path(sys.executable).parent
pytestmark = pytest.mark.sitl
#: m; the issue's bound on ANNB's X / Y RMSE during the arm motion. Measured on the shortened
#: mission (2026-12-20, two runs each): PX4 body rates 4.2 / 5.7 mm, PX4 attitude 3.9-4.1 /
#: 5.9-6.1 mm, ArduCopter hexa with its frame file 4.7-4.8 / 5.4 mm
ANNB_BOUND_M = 0.015


def _fly(tmp_path: Path, dialect: str, controller: str, bridge_args: tuple[str, ...] = (),
         config: str | None = None, mission: Path | None = None,
         returncode: int = 0) -> tuple[dict, dict, subprocess.CompletedProcess]:
    """Fly the shortened paper mission (or ``mission``); ``config`` a file in configs/companion
    (default the dialect's SITL one); the companion must exit with ``returncode``. Returns
    (results.json, flight.json plus the bridge's lockstep and setpoint counters, the process)."""
    port = random.randint(20000, 40000)
    tmp_path.mkdir(parents=True, exist_ok=True)
    pty = tmp_path / "omx"
    truth = tmp_path / "truth.csv"
    out = tmp_path / "flight"
    bridge = subprocess.Popen(
        [str(BIN / "sim-bridge"), "run", "--vehicle", str(ROOT / "configs/vehicles/paper_hexa.yaml"),
         "--dialect", dialect, "--lockstep", "--mavlink", f"udpout:127.0.0.1:{port}",
         "--arm-pty", str(pty), "--log", str(truth),
         "--sensors", str(ROOT / "configs/sensors/realistic.yaml"), *bridge_args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.monotonic()
        while not pty.exists():
            assert bridge.poll() is None, bridge.communicate()[0][-3000:]
            assert time.monotonic() - t0 < 120, "bridge did not open its arm pty in 120 s"
            time.sleep(0.05)
        cfg = config or ("sitl_px4.yaml" if dialect == "px4" else "sitl_ardupilot.yaml")
        p = subprocess.run(
            [str(BIN / "companion"), "fly", "--config", str(ROOT / "configs/companion" / cfg),
             "--mission", str(mission or ROOT / "configs/missions/paper_sim_short.yaml"), "--controller", controller,
             "--mavlink", f"udpin:127.0.0.1:{port}", "--arm-port", str(pty),
             "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    finally:
        bridge.terminate()
        bridge_out, _ = bridge.communicate(timeout=10)
    assert p.returncode == returncode, p.stdout[-3000:] + p.stderr[-3000:]
    flight = json.loads((out / "flight.json").read_text())
    m = re.search(r"lockstep (\d+) waits, (\d+) steps without a setpoint", bridge_out)
    assert m is not None, bridge_out[-2000:]
    flight["bridge_lockstep_waits"], flight["bridge_steps_without_setpoint"] = int(m.group(1)), int(m.group(2))
    # the emulated autopilot's own count of what arrived on the wire
    m = re.search(r"'setpoints': (\d+).*'setpoints_attitude': (\d+)", bridge_out)
    assert m is not None, bridge_out[-2000:]
    flight["bridge_setpoints"], flight["bridge_setpoints_attitude"] = int(m.group(1)), int(m.group(2))
    # scored against the truth the way users do, once the bridge has stopped (the simulator's side)
    sc = subprocess.run([str(BIN / "sim-bridge"), "score", str(out), str(truth)], cwd=ROOT, capture_output=True,
                        text=True, timeout=120)
    assert sc.returncode == 0, sc.stdout[-2000:] + sc.stderr[-2000:]
    assert "arm_motion" in sc.stdout and (out / "table.md").read_text() == sc.stdout.rstrip("\n") + "\n"
    return json.loads((out / "results.json").read_text()), flight, p


def test_annb_flies_the_shortened_paper_mission_px4(tmp_path):
    """Realistic sensors on the telemetry; the issue's bounds: X, Y RMSE <= 1.5 cm during the
    arm motion, >= 5x lower than the companion's PID (flown in the second test)."""
    res, flight, _ = _fly(tmp_path, "px4", "annb")
    assert flight["outcome"] == "landed and disarmed"
    m = res["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] <= ANNB_BOUND_M and m["y"]["rmse"] <= ANNB_BOUND_M, m
    # one control cycle per state of the mission: in lockstep the autopilot-time period is exact
    # (so its rate and jitter say nothing); what can fail is a state left unanswered
    mission_s = flight["mission_end_autopilot_s"] - flight["mission_start_autopilot_s"]
    assert flight["log_rows"] == flight["cycles"] >= 0.99 * mission_s * 250.0, flight
    # In lockstep the companion's stale cycles are wall-clock waits for the bridge (they measured
    # 10-19 % beside two CPU hogs, 7 % on CI), not lost state: the plant does not step until the
    # setpoint answering its state arrives. What would be lost is a plant step taken without one
    # (after 100 ms of wall time with no answer): bounded here, with 25 periods of margin.
    assert flight["bridge_steps_without_setpoint"] <= 0.01 * flight["cycles"], flight
    assert flight["bridge_lockstep_waits"] >= 0.9 * flight["cycles"], flight
    assert any("OFFBOARD accepted" in e for e in flight["events"])
    # body rates + thrust: no setpoint carried an attitude (type_mask bit 128 set on every one)
    assert flight["bridge_setpoints"] >= flight["cycles"] and flight["bridge_setpoints_attitude"] == 0, flight
    pid, _, _ = _fly(tmp_path / "pid", "px4", "pid")
    mp = pid["controllers"]["pid"]["metrics"]["arm_motion"]
    assert mp["x"]["rmse"] >= 5 * m["x"]["rmse"] and mp["y"]["rmse"] >= 5 * m["y"]["rmse"], (m, mp)


def test_attitude_setpoints_fly_the_shortened_mission_px4(tmp_path):
    """setpoint_mode: attitude (configs/companion/sitl_px4_attitude.yaml): the companion sends
    an attitude quaternion + thrust, which the autopilot's attitude P turns into the rates the
    controller wanted; the mission lands with the arm-motion error of the rates mode's bound."""
    from companion.flight_log import read_flight_log

    res, flight, _ = _fly(tmp_path, "px4", "annb", config="sitl_px4_attitude.yaml")
    assert flight["outcome"] == "landed and disarmed", flight["outcome"]
    _, meta = read_flight_log(tmp_path / "flight" / "flight_log.parquet", ("t_ap_s",))
    assert meta["setpoint_mode"] == "attitude", meta
    # every setpoint the emulated PX4 accepted in flight carried an attitude (bit 128 clear)
    assert flight["bridge_setpoints_attitude"] >= flight["cycles"] > 0, flight
    m = res["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] <= ANNB_BOUND_M and m["y"]["rmse"] <= ANNB_BOUND_M, m


def test_annb_flies_the_shortened_paper_mission_ardupilot(tmp_path):
    """The ArduPilot dialect end to end (GUIDED_NOGPS, SET_ATTITUDE_TARGET with thrust, ArduCopter's
    arming and LAND): ANNB lands with the arm-motion error within the bound. With the frame's
    parameter file, as the real binary flies: on ArduCopter's defaults the input shaping
    (ATC_ACCEL_*_MAX) lags the rate input and the yaw limit-cycles (the companion's caution);
    that flight aborts, measured 0.10 / 0.50 m."""
    res, flight, _ = _fly(tmp_path, "ardupilot", "annb",
                          ("--param-file", str(ROOT / "configs/firmware/arducopter_hexa_x.parm")))
    assert flight["outcome"] == "landed and disarmed", flight["outcome"]
    assert any("GUIDED_NOGPS accepted" in e for e in flight["events"]), flight["events"]
    mission_s = flight["mission_end_autopilot_s"] - flight["mission_start_autopilot_s"]
    assert flight["log_rows"] == flight["cycles"] >= 0.99 * mission_s * 250.0, flight
    m = res["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] <= ANNB_BOUND_M and m["y"]["rmse"] <= ANNB_BOUND_M, m


def test_an_aborted_mission_lands_and_says_so(tmp_path):
    """The arm-motion step's abort bound tightened to 3 cm, which the companion's PID (about
    10 cm there) passes: the mission ends early, the vehicle lands, and the outcome and the exit
    status say the mission was not flown (they said "landed and disarmed" and 0 before)."""
    text = (ROOT / "configs/missions/paper_sim_short.yaml").read_text()
    tight = text.replace("abort: {pos_err_above_m: 0.5, tilt_above_rad: 0.6}",
                         "abort: {pos_err_above_m: 0.03, tilt_above_rad: 0.6}")
    assert tight != text
    mission = tmp_path / "tight.yaml"
    mission.write_text(tight)
    _, flight, p = _fly(tmp_path, "px4", "pid", mission=mission, returncode=1)
    assert re.fullmatch(r"mission aborted \(step 3 \(arm_joints, line 9\): position error 0\.\d+ m > 0\.03 m\); "
                        r"landed and disarmed", flight["outcome"]), flight["outcome"]
    assert f"flight: {flight['outcome']}" in p.stdout
    # it ended within the arm motion (6-14 s), not at the mission's end
    assert 6.0 < flight["mission_end_autopilot_s"] - flight["mission_start_autopilot_s"] < 14.0, flight


def test_autopilot_baseline_flies_and_logs_every_column(tmp_path):
    """The baseline (the autopilot's own position hold; the companion only moves the arm and
    logs) writes the same log columns as a controller flight."""
    from companion.flight_log import read_flight_log
    from companion.flight_record import LOG_COLUMNS

    res, flight, _ = _fly(tmp_path, "px4", "autopilot")
    assert flight["outcome"] == "landed and disarmed"
    cols, _ = read_flight_log(tmp_path / "flight" / "flight_log.parquet")
    assert list(cols) == list(LOG_COLUMNS) and len(cols["t_ap_s"]) == flight["cycles"] == flight["log_rows"] > 0
    assert set(cols["controller"]) == {"autopilot"}
    assert "autopilot" in res["controllers"] and res["controllers"]["autopilot"]["metrics"]["arm_motion"]["x"]["rmse"] > 0


def _bridge_with_gcs(tmp_path: Path, lockstep: bool, out) -> tuple[int, Path, object, subprocess.Popen]:
    """The emulated PX4 with a second link, a ground station's (system 255): (the companion's
    port, the arm's pty, the ground station's pymavlink connection, the bridge's process)."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    port, gcs_port = random.randint(20000, 30000), random.randint(30001, 40000)
    pty = tmp_path / "omx"
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    bridge = subprocess.Popen(
        [str(BIN / "sim-bridge"), "run", "--vehicle", str(ROOT / "configs/vehicles/paper_hexa.yaml"),
         *(("--lockstep",) if lockstep else ()), "--mavlink", f"udpout:127.0.0.1:{port}",
         "--mavlink", f"udpout:127.0.0.1:{gcs_port}", "--arm-pty", str(pty)],
        cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, text=True)
    return port, pty, gcs, bridge


def test_operator_mode_switch_is_respected_at_once(tmp_path):
    """A ground station on the bridge's second link switches OFFBOARD -> POSCTL mid-mission:
    the companion stops at once and reports it; it does not fight for the vehicle."""
    port, pty, gcs, bridge = _bridge_with_gcs(tmp_path, lockstep=True, out=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while not pty.exists():
            assert time.monotonic() - t0 < 20
            time.sleep(0.05)
        comp = subprocess.Popen(
            [str(BIN / "companion"), "fly", "--config", str(ROOT / "configs/companion/sitl_px4.yaml"),
             "--mission", str(ROOT / "configs/missions/paper_sim_short.yaml"), "--mavlink",
             f"udpin:127.0.0.1:{port}", "--arm-port", str(pty), "--out", str(tmp_path / "f")],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
        seen_offboard = None
        while True:
            assert time.monotonic() - t0 < 120
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if m is not None and (m.custom_mode >> 16) & 0xFF == 6 and seen_offboard is None:
                seen_offboard = time.monotonic()
            if seen_offboard and time.monotonic() - seen_offboard > 2.0:
                gcs.mav.command_long_send(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)  # POSCTL
                break
        # a hang guard, not a speed bound: beside two CPU hogs the companion's wind-down (results,
        # log, plots) once took past 60 s of wall time after it had handed over at once
        out, _ = comp.communicate(timeout=300)
    finally:
        bridge.terminate()
        bridge.wait(timeout=10)
        gcs.close()
    flight = json.loads((tmp_path / "f" / "flight.json").read_text())
    assert flight["outcome"].startswith("handed over (PX4 POSCTL)"), out[-2000:]
    assert comp.returncode == 1


def test_a_land_that_never_disarms_ends_in_the_companions_own_disarm(tmp_path):
    """After a crash real ArduCopter's LAND never disarmed and the companion
    waited 120 s. Here the emulated PX4's auto-disarm is off (COM_DISARM_LAND -1): the companion
    disarms itself once the vehicle has stood still on the ground for 5 s, and says why."""
    _, flight, _ = _fly(tmp_path, "px4", "pid", ("--param", "COM_DISARM_LAND=-1"))
    assert flight["outcome"].startswith("landed and disarmed by the companion"), flight["outcome"]
    assert "5 s after touch-down" in flight["forced_disarm"]
    assert any(e.startswith("disarming: on the ground") for _, e in flight["safety_events"])


@pytest.mark.parametrize("missed", [2, None], ids=["a missed reply", "a dead bus"])
def test_the_arm_bus_before_take_off_retries_a_missed_reply_and_aborts_on_a_dead_bus(tmp_path, missed):
    """All four joints stop answering on the way to the start pose: one missed cycle is retried
    and the flight goes on (a loaded machine's virtual servos missed one reply and the whole
    flight aborted); as many in a row as make an arm fault in flight (safety.arm_fault_cycles)
    abort it, saying why, before take-off."""
    faults = tmp_path / "f.yaml"
    # the miss is counted in replies (missed_replies), not in seconds of plant time: a 6 ms
    # window fell between two reads of the companion, paced by the wall clock, on a CI run.
    # 0.25 s of plant time is mid-way through the arm's travel to the start pose (0.05-0.51 s).
    # The companion's bus tries each transaction twice (retries=1), so two missed replies are
    # one failed cycle.
    count = f", missed_replies: {missed}" if missed is not None else ""
    lands = missed is not None
    faults.write_text("name: dxl_silent_at_start\nseed: 1\nfaults:\n"
                      f"  - {{kind: dxl_silent, start_s: 0.25, ids: [11, 12, 13, 14]{count}}}\n")
    if lands:
        res, flight, _ = _fly(tmp_path, "px4", "annb", ("--faults", str(faults)))
        assert flight["outcome"] == "landed and disarmed", flight["outcome"]
        retried = [e for e in flight["events"] if e.startswith("arm bus on the way to the start pose")]
        # the withheld replies fail exactly one cycle; beside two CPU hogs the virtual servos'
        # own late replies failed one more (fresh-clone run): fewer than arm_fault_cycles (3)
        assert 1 <= len(retried) < 3 and all("(retrying)" in e for e in retried), flight["events"]
        assert any(e.startswith("arm at start pose") for e in flight["events"])
        return
    with pytest.raises(AssertionError) as err:  # _fly asserts a zero exit status
        _fly(tmp_path, "px4", "annb", ("--faults", str(faults)))
    flight = json.loads((tmp_path / "flight" / "flight.json").read_text())
    assert flight["outcome"].startswith("aborted: arm bus on the way to the start pose, 3 cycles in a row"), \
        flight["outcome"]
    assert flight["cycles"] == 0 and flight["airborne_mission_s"] is None, str(err.value)[-500:]


def test_a_vehicle_armed_before_the_companion_started_is_never_taken(tmp_path):
    """A companion restarted in the air (systemd) or started beside a pilot who flies: the
    vehicle is armed in the firmware's own hold when it starts. It sends no command and no
    setpoint (the emulated autopilot counts what arrived), says so, watches until the pilot has
    landed and disarmed, and exits with status 4, which the unit does not restart on."""
    from pymavlink import mavutil

    from companion.fly_cli import FlyExit

    # real time, not lockstep: the pilot's hold flies with no companion setpoints at all
    port, pty, gcs, bridge = _bridge_with_gcs(tmp_path, lockstep=False, out=subprocess.PIPE)
    comp = None
    try:
        assert gcs.wait_heartbeat(timeout=60) is not None
        gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, *[math.nan] * 4)
        t0 = time.monotonic()
        while True:  # up at its 1 m take-off height
            assert time.monotonic() - t0 < 60, "the pilot's take-off did not climb"
            m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1.0)
            if m is not None and m.z < -0.8:
                break
        comp = subprocess.Popen(
            [str(BIN / "companion"), "fly", "--config", str(ROOT / "configs/companion/sitl_px4.yaml"),
             "--mission", str(ROOT / "configs/missions/paper_sim_short.yaml"), "--mavlink",
             f"udpin:127.0.0.1:{port}", "--arm-port", str(pty), "--out", str(tmp_path / "f")],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(5.0)
        assert comp.poll() is None, "the companion must watch while the vehicle flies"
        gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0)  # AUTO.LAND
        out, _ = comp.communicate(timeout=120)
    finally:
        if comp is not None and comp.poll() is None:
            comp.kill()
        bridge.terminate()
        bridge_out, _ = bridge.communicate(timeout=10)
        gcs.close()
    assert comp.returncode == FlyExit.HELD_OFF, out[-2000:]
    flight = json.loads((tmp_path / "f" / "flight.json").read_text())
    assert flight["outcome"].startswith("held off: the vehicle was armed (PX4 AUTO.LOITER)"), flight["outcome"]
    assert flight["outcome"].endswith("disarmed by its pilot") and flight["cycles"] == 0
    counters = ast.literal_eval(re.search(r"counters (\{.*\})", bridge_out).group(1))  # the bridge's own dict
    assert counters["setpoints"] == 0, counters
    assert counters["commands"] == 3, counters  # the pilot's arm, take-off and land: none of the companion's
