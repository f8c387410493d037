"""Outdoors on an RTK receiver (configs/gnss/rtk.yaml: 15 mm, 5 Hz, 150 ms): the physics sends
PX4 its fixes at the receiver's rate, late by its latency, and PX4 is told the latency; the
firmware's own GNSS fusion carries the hold. The binaries are found through ``FIRMWARE_DIR``;
where they are absent the test skips saying so."""

from __future__ import annotations

import json
import re

import pytest

from tests.sim_bridge.firmware.test_real_firmware import ROOT, _fly

pytestmark = [pytest.mark.sitl, pytest.mark.firmware]
#: the README's RTK row (PX4 quad, paper mission, ANNB X / Y RMSE, m): bound at twice it
README_RTK_XY_M = (0.0189, 0.0179)


def test_px4_quad_holds_on_an_rtk_receiver(tmp_path):
    out, flight = _fly(tmp_path, "px4", "paper_quad.yaml", "annb", instance=5, speed=0.5,
                       extra=("--gnss", str(ROOT / "configs/gnss/rtk.yaml")))
    assert flight["outcome"] == "landed and disarmed", flight["events"]
    # PX4 told of the receiver, and the fixes at its rate
    params = (out / "gnss.params").read_text()
    assert re.search(r"^EKF2_GPS_DELAY\s+150\b", params, re.M) and re.search(r"^EKF2_GPS_P_NOISE\s+0.015\b", params, re.M)
    fw = (out / "firmware.txt").read_text()
    assert re.search(r"EKF2_GPS_DELAY: curr: \S+ -> new: 150", fw), "PX4 did not take EKF2_GPS_DELAY"
    stats = re.findall(r"stopped at t=([\d.]+) s .*gps_out=(\d+)", (out / "physics.txt").read_text())
    (t, n), = stats
    assert abs(int(n) / float(t) - 5.0) < 0.3, stats
    res = json.loads((out / "flight" / "results.json").read_text())["controllers"]["annb"]
    m = res["metrics"]["arm_motion"]
    bx, by = README_RTK_XY_M
    assert m["x"]["rmse"] <= 2 * bx and m["y"]["rmse"] <= 2 * by, m
