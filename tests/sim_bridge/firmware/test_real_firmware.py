"""Short flights through the real ArduCopter and PX4 SITL binaries (not our emulator), as a user
runs them: ``sim-bridge firmware-flight`` starting the physics backend, the firmware in a fresh
folder and ``companion fly``. Each flight must arm, take off, fly every mission step, land and
disarm, with no abort and no control-loop gap (the flight log's writer included), and hold X/Y
within a bound that the torque-path work tightens.

The binaries are found through ``FIRMWARE_DIR`` or the shared folder beside the project; where
they are absent every test here skips with a message saying so.

Findings each flight guards: ArduCopter holds its motors off for 2 s after arming
(an ANNB flown from arming flipped on spool-up), PX4's validators refuse exactly constant
sensors, PX4's lockstep runs ahead of a companion outside it unless paced, and the first
Parquet flush blocked the loop 350-520 ms (real PX4 then flew a stale saturated setpoint).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

ROOT = Path(__file__).resolve().parents[3]
FW = Path(os.environ.get("FIRMWARE_DIR", ROOT.parent / "shared" / "firmware"))
BIN = {"px4": FW / "px4/bin/px4", "arducopter": FW / "arducopter/arducopter"}
MISSION = ROOT / "configs/missions/paper_sim_short.yaml"
PERIOD_MS = 4.0  # companion control period (250 Hz)
#: X / Y RMSE bound over the arm motion (m); measured 0.016-0.062 m on these flights
XY_RMSE_BOUND_M = 0.10
#: closed-loop replay of an excited real-PX4 flight (roll, pitch): body-rate and torque RMS
#: error relative to the real signal; the aim is 10 % (measured: see the test)
CLOSED_LOOP_RATE_BOUND = 0.15
CLOSED_LOOP_TORQUE_BOUND = 0.20

pytestmark = [pytest.mark.sitl, pytest.mark.firmware]


def _need(fw: str) -> None:
    if not (BIN[fw].is_file() and os.access(BIN[fw], os.X_OK)):
        pytest.skip(f"real {fw} SITL binary not found at {BIN[fw]} (set FIRMWARE_DIR to the folder holding "
                    f"arducopter/arducopter and px4/bin/px4)")


def _fly(tmp_path: Path, fw: str, vehicle: str, controller: str, instance: int,
         speed: float = 1.0, extra: tuple[str, ...] = (), mission: Path = MISSION) -> tuple[Path, dict]:
    _need(fw)
    out = tmp_path / f"{fw}_{controller}"
    cmd = [str(Path(sys.executable).parent / "sim-bridge"), "firmware-flight", fw,
           str(ROOT / "configs/vehicles" / vehicle), controller, str(mission), str(out),
           "--firmware-dir", str(FW), "--instance", str(instance), "--timeout", "900", "--speed", str(speed),
           *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1000, cwd=ROOT)
    tail = "\n".join((r.stdout + r.stderr).splitlines()[-40:])
    assert r.returncode == 0, tail
    flight = json.loads((out / "flight" / "flight.json").read_text())
    return out, flight


def _check_flight(out: Path, flight: dict, controller: str, fw: str) -> dict:
    events = flight["events"]
    text = "\n".join(events)
    assert flight["outcome"] == "landed and disarmed", text
    if controller != "autopilot":
        assert any(e.startswith("armed") for e in events), text
        assert flight["airborne_mission_s"] is not None, text  # took off
    for step in ("step 2: hover", "step 3: arm_joints", "step 4: land"):
        assert step in text, f"{step!r} not flown:\n{text}"
    assert "mission aborted" not in text and "controller fault" not in text, text
    assert flight["forced_disarm"] is None
    assert flight["counters"]["log_rows_dropped"] == 0
    assert flight["log_rows"] == flight["cycles"] > 2000
    # no loop gap: 99 % of periods within 5 control periods; the worst under 100 ms (the Parquet
    # stall this guards was 350-520 ms). The firmware flies at wall-clock time, so the period is
    # the machine's: 99th percentile 12-13 ms on real-time ArduCopter beside two CPU hogs
    assert flight["period_ms_p99"] <= 5 * PERIOD_MS + 0.5, flight["period_ms_p99"]
    assert flight["period_ms_max"] < 100.0, flight["period_ms_max"]
    res = json.loads((out / "flight" / "results.json").read_text())["controllers"][controller]
    m = res["metrics"]["arm_motion"]
    assert m["x"]["rmse"] < XY_RMSE_BOUND_M and m["y"]["rmse"] < XY_RMSE_BOUND_M, m
    # the firmware's estimator told the bench's sensors (params files): its estimate within 2 cm
    est = res["estimate_error"]["arm_motion"]
    assert est["x"]["rmse"] < 0.02 and est["y"]["rmse"] < 0.02, est
    sp = res["setpoints"]["arm_motion"]
    assert all(sp[a]["at_limit_fraction"] <= 0.02 for a in ("p", "q", "r")), sp  # <= 2 % of the cycles at a limit
    logs = list((out / "firmware_log").iterdir())
    assert logs and logs[0].suffix.lower() in (".ulg", ".bin") and logs[0].stat().st_size > 10_000
    rec = json.loads((out / "firmware_flight.json").read_text())
    assert rec["exit_codes"]["firmware_before_stop"] is None  # the firmware ran to the end
    _check_firmware_report(out, controller, fw)
    return m


def _check_firmware_report(out: Path, controller: str, fw: str) -> None:
    """``companion report`` reads the firmware's own log beside the flight: its clock is the
    companion's to a few ms, and what the firmware logged is what the companion asked. Measured
    on the paper mission (code of this commit's parent, 14 real flights): PX4 flew 100 % of its
    rate setpoints as sent; the firmware's roll / pitch torque against the companion's asked
    torque through its mixer model, gain 0.98-1.01, R2 0.95-1.00 (ANNB, PID; both firmwares,
    both frames); clock offset 0 (PX4) and -1 ms (ArduCopter). On the short mission flown here
    the gain is 0.97-1.02 except ArduCopter ANNB pitch, 1.14 (R2 0.88): the bound is 0.2."""
    from companion.fwlog import find_firmware_log
    from companion.report import write_report

    got = write_report(out / "flight" / "flight_log.parquet", out / "report.html",
                       firmware_log=find_firmware_log(out / "flight"))["firmware"]
    assert got is not None and got["firmware"] == ("px4" if fw == "px4" else "ardupilot"), got
    assert "The firmware's own log" in (out / "report.html").read_text()
    ck = got["clock"]
    assert ck["determined"] and abs(ck["offset_ms"]) <= 5.0, ck
    assert set(got["innovation_rms"]) == {"innov_vel_ned_m_s", "innov_pos_ned_m"}, got
    if controller == "autopilot":  # the firmware's own take-off runs its motors to a limit
        return
    assert max(got["motor_at_limit_fraction"].values()) <= 0.02, got["motor_at_limit_fraction"]
    if fw == "px4":  # PX4 flies the offboard rate setpoint as it arrives
        assert got["rate_sp_sent_fraction"] >= 0.99, got
    gain, r2 = np.array(got["torque_gain_fw_over_model"]), np.array(got["torque_r2"])
    assert (np.abs(gain[:2] - 1.0) < 0.2).all() and (r2[:2] > 0.8).all(), got


@pytest.mark.parametrize("controller", ["annb", "pid"])
def test_px4_quad_real_firmware_short_flight(tmp_path, controller):
    # half real time: PX4 does not wait for the companion, and with two CPU hogs beside it the
    # companion's 250 Hz loop fell to 140 Hz at real time (period p99 16 ms); the demo flies 1x
    out, flight = _fly(tmp_path, "px4", "paper_quad.yaml", controller, instance=3, speed=0.5)
    _check_flight(out, flight, controller, "px4")
    fw = flight["firmware"]
    assert fw["mixer"].startswith("PX4 pseudo-inverse over CA_ROTOR0..3")
    assert fw["cautions"] == []  # the parameter file removes what the companion cannot invert
    # 1 s after arming (COM_SPOOLUP_TIME) + margin before the mission clock starts
    assert any("waiting 1.5 s for the motors" in e for e in flight["events"])
    if controller == "annb":
        # the emulator's PX4 rate loop and mixer, replayed open loop on this flight's setpoints (each
        # frame's by the send stamps both logs carry) and the gyro real PX4 was sent (the truth
        # log's), give the torque real PX4 gave: within 4 % RMS on roll and pitch over the frames
        # less the worst 5 %. Measured (roll / pitch): 0.8 / 1.5 % quiet, 1.7-2.2 / 1.2-2.0 % beside
        # three or four CPU hogs; a loop without PX4's gyro filters 11-14 %. Over all frames it was
        # 1.0 / 1.7 % quiet but 3.4-4.3 / 3.5-5.2 % loaded, and with a fixed lag 7.8 / 10.0 % on a
        # loaded CI run that failed a 5 % bound: PX4's own threads, late on a loaded machine, take
        # some setpoints a frame off what any log records. Yaw's 0.01 N m is not held to it
        from sim_bridge.firmware.conformance import replay_px4_rate_loop

        r = replay_px4_rate_loop(out, ROOT / "configs/vehicles/paper_quad.yaml", window_s=(6.0, 14.0))
        assert r.lag_frames is None, r.as_dict()  # both logs carry the stamps
        assert (r.rel_rms_error_trimmed[:2] < 0.04).all(), r.as_dict()
        assert (r.rel_rms_error[:2] < 0.15).all(), r.as_dict()  # the worst frames are a few, not a drift
        assert r.real_rms_nm[:2].min() > 0.1, r.as_dict()  # the arm moved: there was torque to compare


def test_px4_closed_loop_conformance_on_an_excited_flight(tmp_path):
    """The setpoints of a real-PX4 flight whose inner loop is excited (torque
    chirps and doublets on roll and pitch while the arm moves) flown again through the
    emulator's rate loop and the truth plant, from the real state every 2 s: the body rates and
    the rotor torque agree with the real firmware's. Measured on the 34 s excitation mission
    with PX4's logged gyro: rates 3.1 / 10.4 / 9.9 %, torque 11.5 / 7.2 / 5.9 % (roll / pitch /
    yaw); on this short one with the gyro the physics sent: rates 1.7 / 4.8 / 8.3 %, torque
    7.8 / 5.3 / 10.1 %."""
    from sim_bridge.firmware.conformance_closed import replay_px4_closed_loop

    out, flight = _fly(tmp_path, "px4", "paper_quad.yaml", "annb", instance=4, speed=0.5,
                       mission=ROOT / "configs/missions/conformance_excite_short.yaml")
    assert flight["outcome"] == "landed and disarmed", flight["events"]
    r = replay_px4_closed_loop(out, ROOT / "configs/vehicles/paper_quad.yaml", window_s=(6.0, 14.0))
    d = r.as_dict()
    assert r.real_rate_rms_rad_s[:2].min() > 0.03, d  # the excitation moved both axes
    assert (r.rate_rel_rms_error[:2] < CLOSED_LOOP_RATE_BOUND).all(), d
    assert (r.torque_rel_rms_error[:2] < CLOSED_LOOP_TORQUE_BOUND).all(), d
    assert len(r.segment_rate_error) >= 3


@pytest.mark.parametrize("controller", ["annb", "pid"])
def test_arducopter_hexa_real_firmware_short_flight(tmp_path, controller):
    # half real time (ArduCopter's --speedup 0.5), as PX4 above: ArduCopter does not wait for the
    # companion, and beside two CPU hogs at real time its period p99 reached 25 ms and the
    # torque fit of the firmware's log R2 0.72 (an older
    # companion as well: gain 1.27, 328 stale cycles); the demo flies 1x
    out, flight = _fly(tmp_path, "arducopter", "paper_hexa.yaml", controller, instance=3, speed=0.5)
    _check_flight(out, flight, controller, "arducopter")
    fw = flight["firmware"]
    assert fw["mixer"] == "ArduPilot matrix, FRAME_CLASS 2 FRAME_TYPE 1" and fw["cautions"] == []
    # ARMING_DELAY_SEC 2 s + MOT_SPOOL_TIME 0.5 s + margin: no mission clock while the motors are off
    assert any("waiting 3.0 s for the motors" in e for e in flight["events"])
    assert flight["airborne_mission_s"] < 3.0
    # the emulator's ArduCopter loops (AC_AttitudeControl, AC_PID, AP_MotorsMatrix), replayed open
    # loop on this flight with the firmware's own parameters and attitude target from its
    # dataflash log, give the torque real ArduCopter gave. Below 5 Hz (the arm's band; the full
    # band needs the two records aligned to a ms, which a loaded machine's real-time firmware
    # does not give: 48 % full band on a loaded run, 8-18 % quiet): measured 2 / 2 % (PID) and
    # 2 / 4 % (ANNB) on the paper mission; gain real / emulated 0.99-1.01 with the battery
    # (12.6 V of 12.8) and air-density (584 m) compensation, 1.04-1.06 without the density
    from sim_bridge.firmware.conformance_ac import ac_inputs, replay_arducopter

    inp = ac_inputs(out, ROOT / "configs/vehicles/paper_hexa.yaml")  # read once for both replays
    r = replay_arducopter(out, ROOT / "configs/vehicles/paper_hexa.yaml", window_s=(6.0, 14.0), inputs=inp)
    d = r.as_dict()
    assert (r.rel_rms_error_below_5hz[:2] < 0.15).all(), d
    assert (np.abs(r.gain_below_5hz[:2] - 1.0) < 0.1).all(), d
    assert r.real_rms_nm[:2].min() > 0.1, d  # the arm moved: there was torque to compare
    # closed loop through the truth plant (sim_bridge/firmware/conformance_ac_closed.py): the
    # emulator's loops fly the companion's setpoints again from the real state of each 2 s
    # segment. Roll / pitch torque below 5 Hz, paper mission: 0.9 / 1.1 % (PID), 2.3 / 3.6 %
    # (ANNB); full band 4.6 / 5.1 % and 10.8 / 11.4 %. The body rates miss: 28-56 % below 5 Hz,
    # of real rates of 0.015-0.024 rad/s RMS; the emulated attitude walks 0.2-1.2 mrad (median)
    # from the real one over a segment on a quiet machine, 5.9 / 0.4 mrad beside two CPU hogs
    # (a fresh-clone run of 4a98b96: the loaded real-time firmware's loop timing, which the
    # replay's fixed-rate loops do not follow; its torque still within 4.5 %). Bounded at 10 mrad
    # (0.6 deg), 8x the quiet machine's worst
    from sim_bridge.firmware.conformance_ac_closed import replay_arducopter_closed_loop

    c = replay_arducopter_closed_loop(out, ROOT / "configs/vehicles/paper_hexa.yaml", window_s=(6.0, 14.0),
                                      open_loop=r, inputs=inp)
    dc = c.as_dict()
    assert len(c.segment_rate_error) >= 3, dc
    assert (c.torque_rel_rms_error_below_5hz[:2] < 0.10).all(), dc
    assert (np.median(c.segment_end_attitude_error_rad[:, :2], axis=0) < 0.010).all(), dc


def _truth_path_gain(out: Path) -> np.ndarray:
    """Roll / pitch gain of the torque path from the plant's side, independent of the companion's
    identification: the plant's rotor torque (truth log) against the torque the companion asked
    (its flight log), least squares with an offset over the arm motion, the best of lags 0-12
    cycles."""
    import pyarrow.csv as pacsv

    from companion.app_config import load_companion_config
    from companion.flight_log import read_flight_log

    scale = load_companion_config(ROOT / "configs/companion/sitl_px4.yaml").torque_scale_for("annb")
    tr = pacsv.read_csv(out / "truth.csv").to_pydict()
    lg, _ = read_flight_log(out / "flight" / "flight_log.parquet",
                            ("t_ap_s", "t_mission_s", "tau_x_nm", "tau_y_nm", "tq_gain_x", "tq_gain_y"))
    w = (lg["t_mission_s"] >= 10.0) & (lg["t_mission_s"] <= 25.0)
    gains = []
    for ax in ("x", "y"):
        asked = lg[f"tau_{ax}_nm"][w] * scale / lg[f"tq_gain_{ax}"][w]
        best = None
        for lag in range(13):
            real = np.interp(lg["t_ap_s"][w] + lag * 0.004, np.array(tr["t_s"]), np.array(tr[f"torque_cmd_{ax}_nm"]))
            A = np.stack((asked, np.ones_like(asked)), axis=1)
            c, res, *_ = np.linalg.lstsq(A, real, rcond=None)
            r = float(np.sum((real - A @ c) ** 2))
            if best is None or r < best[0]:
                best = (r, c[0])
        gains.append(best[1])
    return np.array(gains)


def test_px4_quad_weak_motors_the_torque_path_gain_is_identified(tmp_path):
    """A plant whose motors give 15 % less thrust than the vehicle file (and so the firmware's
    parameters and the companion's model) says: the companion's identification finds the path's
    roll and pitch gain, checked against the gain seen from the plant's side."""
    out, flight = _fly(tmp_path, "px4", "paper_quad.yaml", "annb", instance=3, speed=0.5,
                       extra=("--plant-vehicle", str(ROOT / "configs/vehicles/variants/paper_quad_weak_motors.yaml")))
    assert flight["outcome"] == "landed and disarmed", flight["events"]
    tid = flight["torque_id"]
    assert tid["enabled"] and tid["trusted_fraction"][0] > 0.3 and tid["trusted_fraction"][1] > 0.3, tid
    truth = _truth_path_gain(out)
    assert_allclose(tid["gain_estimate"][:2], truth, rtol=0.08)
    assert_allclose(tid["gain_estimate"][:2], 0.855, rtol=0.1)  # 786^2 / 850^2: the motors' own ratio
    assert 4.0 <= min(tid["lag_ms"][:2]) and max(tid["lag_ms"][:2]) <= 40.0, tid


def test_arducopter_firmware_hold_baseline(tmp_path):
    """ArduCopter's own position hold (GUIDED take-off, then it holds) with the arm moving: the
    baseline every firmware row carries beside ANNB and PID."""
    out, flight = _fly(tmp_path, "arducopter", "paper_hexa.yaml", "autopilot", instance=4)
    assert any("GUIDED take-off to 1.00 m" in e for e in flight["events"])
    m = json.loads((out / "flight" / "results.json").read_text())["controllers"]["autopilot"]["metrics"]["arm_motion"]
    assert flight["outcome"] == "landed and disarmed" and m["z"]["rmse"] < 0.1, m
    _check_firmware_report(out, "autopilot", "arducopter")
