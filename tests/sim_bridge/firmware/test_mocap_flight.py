"""The paper's lab on real firmware: the physics serves the plant to Qualisys' real-time
protocol, the companion reads it with qtm-rt, turns it into NED and forwards it as
VISION_POSITION_ESTIMATE, and the firmware navigates on it with no GNSS at all
(configs/firmware/*_mocap.*). Each flight loses the body for 0.5 s mid-mission
(configs/mocap/lab_lost_half_second.yaml): the companion must log the loss and the recovery, the
firmware must dead-reckon through it, and the vehicle must stay within 5 cm.

The binaries are found through ``FIRMWARE_DIR`` or the shared folder beside the project; where
they are absent every test here skips with a message saying so."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.sim_bridge.firmware.test_real_firmware import ROOT, _fly

pytestmark = [pytest.mark.sitl, pytest.mark.firmware]
LOST = ROOT / "configs/mocap/lab_lost_half_second.yaml"
#: the README's mocap rows (paper mission, ANNB X / Y RMSE, m): the tests bound the short
#: mission at twice them
README_MOCAP_XY_M = {"px4": (0.0062, 0.0068), "arducopter": (0.0106, 0.0079)}
#: an outage of 0.5 s: the vehicle within this of where it was when the lab lost it (m)
OUTAGE_DRIFT_BOUND_M = 0.05


def _check_mocap_flight(out: Path, flight: dict, fw: str) -> None:
    events = flight["events"]
    text = "\n".join(events)
    assert flight["outcome"] == "landed and disarmed", text
    assert "step 4: land" in text and "mission aborted" not in text, text
    # the lab's stream through qtm-rt: 240 Hz frames, 100 Hz forwarded, one loss and its end
    c = flight["counters"]
    assert c["mocap_connections"] == 1 and c["mocap_jumps"] == 0, c
    assert c["mocap_losses"] == 1 and 0.45 <= c["mocap_longest_gap_s"] <= 0.65, c
    assert c["mocap_solved"] > 0.9 * c["mocap_frames"] > 2000, c
    assert c["mocap_forwarded"] > 0.35 * c["mocap_frames"], c  # 100 of 240 frames a second
    assert any(e.startswith("mocap: occluded -> lost (body not solved for 0.2") for e in events), text
    assert any(re.match(r"mocap: lost -> tracking \(body back after 0\.[45]\d s\)", e) for e in events), text
    rec = json.loads((out / "firmware_flight.json").read_text())
    (outage,) = rec["mocap"]["outages"]
    assert outage["drift_max_m"] <= OUTAGE_DRIFT_BOUND_M, outage
    assert rec["mocap"]["server"]["frames_dropped"] == 0 and rec["mocap"]["camera"]["outage"] >= 2 * 110
    # held on the lab alone: X / Y within twice the README's paper-mission figure, and the
    # firmware's own estimate within 5 mm of the truth
    res = json.loads((out / "flight" / "results.json").read_text())["controllers"]["annb"]
    m, est = res["metrics"]["arm_motion"], res["estimate_error"]["arm_motion"]
    bx, by = README_MOCAP_XY_M[fw]
    assert m["x"]["rmse"] <= 2 * bx and m["y"]["rmse"] <= 2 * by, m
    assert est["x"]["rmse"] < 0.005 and est["y"]["rmse"] < 0.005, est


def _check_preflight(out: Path, allowed: tuple[str, ...]) -> None:
    """``companion preflight``, run before the flight as a user runs it: the lab streams, the
    firmware is set for it, and the firmware's own estimate follows the lab's pose. The other
    failures allowed: the simulator's servos ship with the factory return delay (500 us), which
    the companion sets when it opens the arm and preflight asks to be 0 beforehand; ArduCopter
    SITL's TIMESYNC round trip on a busy machine (measured 11-88 ms)."""
    pre = (out / "preflight.txt").read_text()
    rows = {ln[:19].strip(): ln for ln in pre.splitlines()[2:] if ln[:19].strip() and not ln.startswith("preflight:")}
    for name in ("mocap parameters", "mocap stream", "mocap fused", "estimator"):
        assert " PASS " in rows[name], pre
    failed = {n for n, ln in rows.items() if " FAIL " in ln}
    assert failed <= set(allowed) and "return_delay: 500 us" in rows["arm servos"], pre


def test_px4_quad_flies_on_the_labs_motion_capture_alone(tmp_path):
    out, flight = _fly(tmp_path, "px4", "paper_quad.yaml", "annb", instance=5, speed=0.5,
                       extra=("--mocap", str(LOST), "--preflight"))
    _check_mocap_flight(out, flight, "px4")
    _check_preflight(out, allowed=("arm servos",))


def test_arducopter_hexa_flies_on_the_labs_motion_capture_alone(tmp_path):
    from pymavlink import mavutil

    out, flight = _fly(tmp_path, "arducopter", "paper_hexa.yaml", "annb", instance=5,
                       extra=("--mocap", str(LOST), "--preflight"))
    _check_mocap_flight(out, flight, "arducopter")
    _check_preflight(out, allowed=("arm servos", "time sync"))
    # ArduCopter's own log: the vision fixes consumed (VISP, none ignored), the lab's origin
    # taken (ORGN), and no GNSS (GPS)
    (log,) = (out / "firmware_log").glob("*.BIN")
    df = mavutil.mavlink_connection(str(log))
    n = {"VISP": 0, "GPS": 0, "ORGN": 0}
    ignored = 0
    while (m := df.recv_match(type=list(n))) is not None:
        n[m.get_type()] += 1
        ignored += m.get_type() == "VISP" and m.Ign
    assert n["VISP"] > 1000 and ignored == 0 and n["ORGN"] >= 1 and n["GPS"] == 0, n
