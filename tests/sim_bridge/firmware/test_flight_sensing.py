"""firmware-flight's sensing profiles without firmware: what each adds to the firmware's
parameters and the two command lines, and the drift the runner measures over an outage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sim_bridge.firmware.flight import MOCAP_BASE_PORT, FlightSpec, _sensing, mocap_report
from sim_bridge.firmware.sitl import FirmwareError

ROOT = Path(__file__).resolve().parents[3]


def spec(fw, tmp_path, **kw):
    return FlightSpec(fw, ROOT / "configs/vehicles/paper_quad.yaml", "annb", ROOT / "configs/missions/paper_sim.yaml",
                      tmp_path, ROOT, instance=3, **kw)


def test_the_lab_gives_the_firmware_no_gnss_and_the_companion_the_labs_address(tmp_path):
    px4 = _sensing(spec("px4", tmp_path, mocap=ROOT / "configs/mocap/lab_default.yaml"), tmp_path)
    assert [p.name for p in px4.param_files] == ["px4_mocap.params"]
    assert "--no-gps" in px4.physics_args and px4.physics_args[px4.physics_args.index("--mocap-port") + 1] == str(
        MOCAP_BASE_PORT + 3)
    assert px4.fly_args[-1] == f"127.0.0.1:{MOCAP_BASE_PORT + 3}"
    ac = _sensing(spec("arducopter", tmp_path, mocap=ROOT / "configs/mocap/lab_default.yaml"), tmp_path)
    assert [p.name for p in ac.param_files] == ["arducopter_mocap.parm"] and "--no-gps" not in ac.physics_args
    assert "GPS1_TYPE        0" in ac.param_files[0].read_text()


def test_a_gnss_receiver_tells_each_firmware_its_latency(tmp_path):
    px4 = _sensing(spec("px4", tmp_path, gnss=ROOT / "configs/gnss/rtk.yaml"), tmp_path)
    text = px4.param_files[0].read_text()
    assert "EKF2_GPS_DELAY   150" in text and "EKF2_GPS_P_NOISE 0.015" in text
    ac = _sensing(spec("arducopter", tmp_path, gnss=ROOT / "configs/gnss/rtk.yaml"), tmp_path)
    text = ac.param_files[0].read_text()
    assert "SIM_GPS1_LAG_MS  150" in text and "GPS1_DELAY_MS    150" in text and "SIM_GPS1_HZ      5" in text
    with pytest.raises(FirmwareError, match="one sensing profile per flight"):
        _sensing(spec("px4", tmp_path, gnss=ROOT / "configs/gnss/rtk.yaml",
                      mocap=ROOT / "configs/mocap/lab_default.yaml"), tmp_path)


def test_the_outage_drift_is_the_farthest_from_where_the_lab_lost_the_body(tmp_path):
    t = np.arange(0.0, 20.0, 0.004)
    x = np.where(t < 10.0, 0.0, np.minimum(t - 10.0, 0.5) * 0.02)  # 2 cm/s for the 0.5 s, then still
    y = np.where(t < 10.0, 0.0, -np.minimum(t - 10.0, 1.5) * 0.01)  # 1 cm/s for 1.5 s
    (tmp_path / "truth.csv").write_text("t_s,x_ned_m,y_ned_m\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, x, y)))
    (tmp_path / "mocap.json").write_text(json.dumps({"outages": [{"start_s": 10.0, "end_s": 10.5}]}))
    (o,) = mocap_report(tmp_path)["outages"]
    assert_allclose(o["drift_during_m"], np.hypot(0.01, 0.005), atol=2e-4)
    assert_allclose(o["drift_max_m"], np.hypot(0.01, 0.015), atol=2e-4)  # until 2 s after
    assert mocap_report(tmp_path / "nowhere") is None
