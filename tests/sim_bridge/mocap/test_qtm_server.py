"""The simulator's QTM real-time server, read by Qualisys' own client library (qtm-rt) over a
real TCP socket, as a lab's QTM is read."""

import asyncio
import dataclasses
import math
import socket
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import qtm_rt
from numpy.testing import assert_allclose

from aerial_common.frames import R_frd2ned
from sim_bridge.mocap.camera import MocapCamera
from sim_bridge.mocap.profile import load_mocap_profile
from sim_bridge.mocap.qtm_server import QtmRtServer

pytestmark = pytest.mark.asyncio
ROOT = Path(__file__).resolve().parents[3]
LAB = dataclasses.replace(load_mocap_profile(ROOT / "configs/mocap/lab_default.yaml"), position_noise_m=0.0,
                          rotation_noise_rad=0.0, occlusion_rate_hz=0.0,
                          bodies=(("uav", "vehicle"), ("spare", "vehicle")))
POSES = {"vehicle": (np.zeros(3), np.eye(3))}
RPY = np.array([0.05, -0.1, 0.7])


async def _feed(server, camera, stop: asyncio.Event, pos=(1.0, 2.0, -3.0)):
    t = 0.0
    while not stop.is_set():
        server.publish(camera.observe(t, {"vehicle": (np.array(pos), R_frd2ned(RPY))}))
        t += 0.004
        await asyncio.sleep(0.004)


async def test_qtm_rt_reads_the_bodies_names_and_their_6d_frames():
    stop = asyncio.Event()
    async with QtmRtServer(LAB, port=0) as server:
        feeder = asyncio.create_task(_feed(server, MocapCamera(LAB), stop))
        conn = await qtm_rt.connect("127.0.0.1", port=server.port, timeout=2)
        assert conn is not None
        assert await conn.byte_order() == b"Byte order is little endian"
        xml = ET.fromstring(await conn.get_parameters(parameters=["6d"]))
        assert [n.text for n in xml.findall("*/Body/Name")] == ["uav", "spare"]
        general = ET.fromstring(await conn.get_parameters(parameters=["general"]))
        assert general.find("General/Frequency").text == "240"
        got = []
        await conn.stream_frames(components=["6dres"], on_packet=got.append)
        await asyncio.sleep(0.3)
        await conn.stream_frames_stop()
        n = len(got)
        await asyncio.sleep(0.05)
        stop.set()
        await feeder
        conn.disconnect()
    assert n >= 30 and len(got) <= n + 2  # stopped means stopped
    header, bodies = got[-1].get_6d_residual()
    assert header.body_count == 2
    pos, rot, res = bodies[0]
    assert_allclose([pos.x, pos.y, pos.z], [1000.0, -2000.0, 3000.0], atol=1e-3)
    M = np.diag([1.0, -1.0, -1.0])
    assert_allclose(np.array(rot.matrix).reshape(3, 3, order="F"), M @ R_frd2ned(RPY) @ M, atol=1e-6)
    frames = [p.framenumber for p in got]
    assert frames == sorted(frames) and len(set(frames)) == len(frames)
    assert_allclose(np.diff([p.timestamp for p in got]).mean(), 1e6 / 240, rtol=0.02)


async def test_a_frequency_request_thins_the_stream_and_6d_has_no_residual():
    stop = asyncio.Event()
    async with QtmRtServer(LAB, port=0) as server:
        feeder = asyncio.create_task(_feed(server, MocapCamera(LAB), stop))
        conn = await qtm_rt.connect("127.0.0.1", port=server.port, timeout=2)
        got = []
        await conn.stream_frames(frames="frequency:60", components=["6d"], on_packet=got.append)
        await asyncio.sleep(0.5)
        await conn.stream_frames_stop()
        stop.set()
        await feeder
        conn.disconnect()
    assert_allclose(np.diff([p.framenumber for p in got]), 4)
    header, bodies = got[-1].get_6d()
    assert header.body_count == 2 and got[-1].get_6d_residual() is None
    assert math.isclose(bodies[1][0].z, 3000.0, abs_tol=1e-3)


async def test_an_unsolved_body_is_nan_as_qtm_sends_it():
    stop = asyncio.Event()
    lab = dataclasses.replace(LAB, occlusion_rate_hz=1000.0, occlusion_s=10.0)  # never seen
    async with QtmRtServer(lab, port=0) as server:
        feeder = asyncio.create_task(_feed(server, MocapCamera(lab), stop))
        conn = await qtm_rt.connect("127.0.0.1", port=server.port, timeout=2)
        frame = await conn.get_current_frame(components=["6dres"])
        stop.set()
        await feeder
        conn.disconnect()
    _, bodies = frame.get_6d_residual()
    assert all(math.isnan(v) for v in (bodies[0][0].x, bodies[0][1].matrix[4], bodies[0][2].residual))


async def test_an_unknown_command_gets_an_error_packet_naming_it():
    async with QtmRtServer(LAB, port=0) as server:
        reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
        size, kind = struct.unpack("<II", await reader.readexactly(8))
        assert kind == 1 and (await reader.readexactly(size - 8)).rstrip(b"\0") == b"QTM RT Interface connected"
        cmd = b"Calibrate\0"
        writer.write(struct.pack("<II", 8 + len(cmd), 1) + cmd)
        size, kind = struct.unpack("<II", await reader.readexactly(8))
        text = (await reader.readexactly(size - 8)).rstrip(b"\0")
        writer.close()
        assert kind == 0 and b"'Calibrate' is not a command" in text
        assert server.stats.errors == 1


async def test_a_client_that_does_not_read_loses_frames_and_the_server_does_not_wait():
    async with QtmRtServer(LAB, port=0) as server:
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a small window fills fast
        sock.connect(("127.0.0.1", server.port))
        reader, writer = await asyncio.open_connection(sock=sock)
        cmd = b"StreamFrames AllFrames 6DRes\0"
        writer.write(struct.pack("<II", 8 + len(cmd), 1) + cmd)
        await asyncio.sleep(0.05)
        frame = MocapCamera(LAB).observe(1.0, POSES)[:1]
        for _ in range(100_000):  # 7 minutes of frames at once (15 MB), never read
            server.publish(frame)
        assert server.stats.frames_dropped > 0
        assert server.stats.frames_sent + server.stats.frames_dropped == 100_000
        writer.close()
