"""The companion's MAVLink over a UART to the real firmware (``sim-bridge firmware-flight
--link serial``): a pty pair with a 921600-baud wire's timing, PX4's mavlink module on the
device, ArduCopter's TELEM2 (SERIAL2) with MAVLink 2 signing provisioned by the ground station
on SERIAL0. Measured on the short mission (ANNB, X / Y RMSE over the arm motion, quiet
machine): PX4 serial 7.8-7.9 / 5.0-6.0 mm at 190-196 Hz against UDP 10.0 / 6.2 mm at 219 Hz
flown beside it; ArduCopter serial unsigned 7.8 / 6.8 mm at 242 Hz; signed 11.3 / 9.4 mm at
246 Hz in one flight and 11.9-15.6 / 13.2-23.0 mm at 146-148 Hz (175-178 stale cycles) in
three (the wire 50-60 % full; why the signed link runs slow is not found, docs/firmware_sitl.md).
The bounds are about twice the worst of those."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.sim_bridge.firmware.test_real_firmware import FW, MISSION, ROOT, _need

pytestmark = [pytest.mark.sitl, pytest.mark.firmware]
XY_BOUND_M = {"px4": 0.020, "arducopter": 0.047}
MIN_LOOP_HZ = {"px4": 150.0, "arducopter": 110.0}


def _serial_flight(tmp_path: Path, fw: str, instance: int, *extra: str) -> tuple[Path, dict]:
    _need(fw)
    out = tmp_path / fw
    vehicle = "paper_quad.yaml" if fw == "px4" else "paper_hexa.yaml"
    cmd = [str(Path(sys.executable).parent / "sim-bridge"), "firmware-flight", fw, str(ROOT / "configs/vehicles" / vehicle),
           "annb", str(MISSION), str(out), "--firmware-dir", str(FW), "--instance", str(instance), "--timeout", "600",
           "--link", "serial", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=700, cwd=ROOT)
    assert r.returncode == 0, "\n".join((r.stdout + r.stderr).splitlines()[-30:])
    return out, json.loads((out / "flight" / "flight.json").read_text())


def _check(out: Path, flight: dict, fw: str) -> None:
    assert flight["outcome"] == "landed and disarmed", flight["events"][-5:]
    assert flight["loop_rate_hz_mean"] > MIN_LOOP_HZ[fw], flight["loop_rate_hz_mean"]
    rec = json.loads((out / "firmware_flight.json").read_text())
    assert rec["serial_link"]["baud"] == 921600 and rec["serial_link"]["bytes_a_to_b"] > 100_000, rec["serial_link"]
    assert rec["argv"]["companion"][rec["argv"]["companion"].index("--mavlink") + 1].startswith("serial:")
    m = json.loads((out / "flight" / "results.json").read_text())["controllers"]["annb"]["metrics"]["arm_motion"]
    assert m["x"]["rmse"] < XY_BOUND_M[fw] and m["y"]["rmse"] < XY_BOUND_M[fw], m


def test_px4_flies_the_mission_over_a_921600_baud_uart(tmp_path):
    out, flight = _serial_flight(tmp_path, "px4", instance=6)
    _check(out, flight, "px4")


def test_arducopter_flies_the_mission_over_a_signed_uart_and_ignores_a_wrong_key(tmp_path):
    from aerial_common.signing import write_signing_key

    key = tmp_path / "signing.key"
    write_signing_key(key)
    out, flight = _serial_flight(tmp_path, "arducopter", 7, "--signing-key", str(key))
    _check(out, flight, "arducopter")
    assert any(e.startswith("MAVLink signing on") for e in flight["events"]), flight["events"][:5]
    # the same, with the companion holding another key: ArduCopter drops its packets on TELEM2
    # and it drops ArduCopter's, so no flight (GCS_Signing.cpp: only channel 0 takes unsigned)
    from sim_bridge.firmware.flight import FlightSpec, fly

    wrong = tmp_path / "wrong.key"
    write_signing_key(wrong)
    bad = tmp_path / "wrong_key"
    rc = asyncio.run(fly(FlightSpec("arducopter", ROOT / "configs/vehicles/paper_hexa.yaml", "annb", MISSION, bad, FW,
                                    instance=7, link="serial", signing_key=key, timeout_s=300.0,
                                    fly_args=("--signing-key", str(wrong)))))
    assert rc != 0
    said = json.loads((bad / "flight" / "flight.json").read_text())
    assert said["outcome"].startswith("aborted: no heartbeat"), said["outcome"]
    # nothing of ArduCopter's taken (its heartbeats, 1 Hz on TELEM2 until streams are asked, all
    # rejected on their signature)
    mav = said["counters"]["mavlink"]
    assert mav["received"] == 0 and mav["signing_rejects"] >= 3, mav
