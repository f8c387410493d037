"""The companion's mocap service against the simulator's QTM server over real sockets, read with
qtm-rt as in a lab: fixes in NED, forwarding, occlusion and loss, a dead server, a wrong body."""

import asyncio
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aerial_common.frames import R_frd2ned, R_from_quat_wxyz
from aerial_common.yamlio import ConfigError
from companion.app_config import load_mocap_params
from companion.mocap.forward import pose_covariance, vision_fields
from companion.mocap.service import MocapError, MocapService
from companion.mocap.track import MocapStatus
from sim_bridge.mocap.camera import MocapCamera
from sim_bridge.mocap.profile import Outage, load_mocap_profile
from sim_bridge.mocap.qtm_server import QtmRtServer

ROOT = Path(__file__).resolve().parents[3]
LAB = dataclasses.replace(load_mocap_profile(ROOT / "configs/mocap/lab_default.yaml"), position_noise_m=0.0,
                          rotation_noise_rad=0.0, occlusion_rate_hz=0.0)
PARAMS = load_mocap_params(ROOT / "configs/labs/qtm_sim.yaml")
POS = np.array([0.5, -1.5, -2.0])
RPY = np.array([0.1, 0.05, -2.5])


class Lab:
    """The QTM server fed by the camera at 250 physics frames per second of wall time."""

    def __init__(self, profile=LAB):
        self.profile = profile
        self.camera = MocapCamera(profile)

    async def __aenter__(self):
        self.server = await QtmRtServer(self.profile, port=0).__aenter__()
        self.t0 = time.monotonic()
        self.task = asyncio.create_task(self._feed())
        return self

    async def _feed(self):
        while True:
            t = time.monotonic() - self.t0
            self.server.publish(self.camera.observe(t, {"vehicle": (POS, R_frd2ned(RPY)),
                                                        "end_effector": (POS + 0.2, R_frd2ned(RPY))}))
            await asyncio.sleep(0.004)

    async def __aexit__(self, *exc):
        self.task.cancel()
        await self.server.__aexit__()


def service(port, sent, events, **kw):
    p = dataclasses.replace(PARAMS, port=port, **kw)
    return MocapService(p, lambda fix, rc: sent.append((fix, rc)), time.monotonic, events.append)


@pytest.mark.asyncio
async def test_fixes_arrive_in_ned_at_the_forwarding_rate():
    sent, events = [], []
    async with Lab() as lab, service(lab.server.port, sent, events) as mocap:
        await asyncio.sleep(1.0)
        summary, n_sent = mocap.summary(), len(sent)  # at the same moment (frames are callbacks)
    assert events[0] == "mocap: waiting -> tracking (first fix)"
    fix, rc = sent[-1]
    assert rc == 0
    assert_allclose(fix.pos_ned_m, POS, atol=1e-6)  # float32 millimetres on the wire
    assert_allclose(R_from_quat_wxyz(np.array(fix.quat_wxyz)), R_frd2ned(RPY), atol=1e-6)
    assert_allclose(fix.rpy_rad, RPY, atol=1e-6)
    assert 80 <= len(sent) <= 105  # 100 Hz over ~1 s (the first frame after connecting)
    assert summary["frames"] >= 200 and summary["forwarded"] == n_sent and summary["status"] == "tracking"


@pytest.mark.asyncio
async def test_a_lower_stream_rate_is_asked_of_the_lab_and_the_forwarding_keeps_its_clock():
    sent, events = [], []
    async with Lab() as lab, service(lab.server.port, sent, events, stream_rate_hz=120.0) as mocap:
        await asyncio.sleep(1.0)
        frames, n_sent = mocap.state.frames, len(sent)
    assert 100 <= frames <= 125  # every second frame of the lab's 240
    assert 75 <= n_sent <= 105  # 100 Hz asked, from 120 Hz frames


@pytest.mark.asyncio
async def test_a_lost_body_is_logged_lost_and_back_and_nothing_is_sent_meanwhile():
    lab_profile = dataclasses.replace(LAB, outages=(Outage(0.6, 0.5),))
    sent, events = [], []
    async with Lab(lab_profile) as lab, service(lab.server.port, sent, events) as mocap:
        await asyncio.sleep(1.6)
        summary = mocap.summary()
    assert any(e.startswith("mocap: occluded -> lost") for e in events)
    assert any(e.startswith("mocap: lost -> tracking (body back after 0.5") for e in events)
    times = np.array([f.t_rx_s for f, _ in sent])
    assert np.diff(times).max() > 0.45
    assert summary["losses"] == 1 and summary["longest_gap_s"] > 0.45


@pytest.mark.asyncio
async def test_a_server_that_goes_away_is_stale_then_reconnected():
    sent, events = [], []
    lab = Lab()
    await lab.__aenter__()
    port = lab.server.port
    async with service(port, sent, events) as mocap:
        await asyncio.sleep(0.3)
        await lab.__aexit__()
        await asyncio.sleep(0.4)
        assert mocap.status is MocapStatus.STALE
        again = Lab()
        again.server = await QtmRtServer(LAB, port=port).__aenter__()
        again.t0 = time.monotonic()
        again.task = asyncio.create_task(again._feed())
        await asyncio.sleep(2.0)
        status = mocap.status
        await again.__aexit__()
    assert any("connection to" in e and "closed" in e for e in events)
    assert any(e.startswith("mocap: tracking -> stale (no frame for") for e in events)
    assert any(e.startswith("mocap: reconnected to 127.0.0.1") for e in events)
    assert status is MocapStatus.TRACKING


@pytest.mark.asyncio
async def test_no_server_and_an_unknown_body_are_refused_with_their_reason():
    with pytest.raises(MocapError, match=r"no QTM real-time server at 127.0.0.1:1\b"):
        async with service(1, [], [], connect_timeout_s=1.0):
            pass
    async with Lab() as lab:
        with pytest.raises(MocapError, match=r"the lab has no body 'drone' \(it has \['uav', 'gripper'\]\)"):
            async with service(lab.server.port, [], [], body="drone"):
                pass


def test_the_vision_message_carries_the_fix_its_covariance_and_reset_counter():
    from pymavlink.dialects.v20 import common as mavlink

    from companion.mocap.track import MocapFix

    mav = mavlink.MAVLink(None)
    fix = MocapFix(12.345678, 3.0, 7, (1.0, -2.0, -0.5), (1.0, 0.0, 0.0, 0.0), (0.1, -0.2, 3.0), 0.0)
    m = mavlink.MAVLink_vision_position_estimate_message(*vision_fields(fix, 3, pose_covariance(0.001, 0.002)))
    assert m.usec == 12345678 and m.reset_counter == 3
    assert_allclose([m.x, m.y, m.z, m.roll, m.pitch, m.yaw], [1.0, -2.0, -0.5, 0.1, -0.2, 3.0], rtol=1e-6)
    cov = np.array(m.covariance)
    assert_allclose(cov[[0, 6, 11]], 1e-6, rtol=1e-5)
    assert_allclose(cov[[15, 18, 20]], 4e-6, rtol=1e-5)
    assert np.count_nonzero(cov) == 6
    # decoded back by pymavlink as the firmware's parser sees the bytes
    back = mavlink.MAVLink(None).decode(bytearray(m.pack(mav)))
    assert math.isclose(back.yaw, 3.0, rel_tol=1e-6) and back.reset_counter == 3


@pytest.mark.parametrize("line, key", [("lab_axes: x_up", "lab_axes"), ("port: 70000", "port"),
                                       ("origin_lat_lon_alt: [95.0, 0.0, 0.0]", "origin_lat_lon_alt")])
def test_a_bad_lab_file_names_its_key(tmp_path, line, key):
    name = line.split(":")[0]
    text = [ln for ln in (ROOT / "configs/labs/qtm_sim.yaml").read_text().splitlines() if not ln.startswith(name + ":")]
    f = tmp_path / "lab.yaml"
    f.write_text("\n".join([*text, line]) + "\n")
    with pytest.raises(ConfigError) as exc:
        load_mocap_params(f)
    assert exc.value.key == key
